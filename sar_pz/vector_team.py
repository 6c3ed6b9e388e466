"""``TeamVectorEnv``: N worlds of the robots-only Parallel env (several robots each), stepped at once
in NumPy.

>>> from sar_pz.vector import make_parallel_vec
>>> envs = make_parallel_vec(1024, level="Ordered", size=10, n_robots=3, reward_sharing="team")
>>> obs, infos = envs.reset(seed=0)        # world i is reset with seed 0 + i
>>> obs["observation"].shape, obs["action_mask"].shape
((1024, 3, 704), (1024, 3, 14))
>>> obs, rewards, terminated, truncated, infos = envs.step(actions)   # actions: int (1024, 3)

Keyword arguments: those of ``sar_v0.scripted_parallel_env`` (``scenario``, ``reward``,
``max_cycles``, ``language``, ``reward_sharing``, ``episode_end``, ``ditch_reward``,
``expert_advice``, ``extractor``, ``extractor_options``; ``observation="vector"``, the only
numeric form a batch returns), or a level's (``level=``, ``size=``, ``map_seed=``,
``n_robots=``, as ``pettingzoo.make("parallel", "sar_pz/<Level>-v0", ...)``: every world draws
its maps at each reset as the level's Parallel env does, from a `sar_pz.vector._MapPool`), plus
``autoreset_mode`` and ``infos``.

Every step runs the cycle of `sar_pz.env` on every world: robot 0, then robot 1, ... (each one
batch call of `sar_pz.world.transition` on the world's compiled tables, so a later robot sees the
saves of an earlier one in the same cycle), then the informants' scripts (only in the worlds where
one is asked or speaks unasked, and only with a ``language``: in the vector form nothing else
reads an utterance), then the end of the cycle (`sar_pz.world.episode_end`:
deaths, the team's failure or success, the step limit and its timeouts), then one batch call of
`sar_pz.observation.VectorLayout.batch_team`. There is no second copy of the dynamics.

It returns what the Parallel env returns for the same seeds and actions, row ``(i, r)`` being
``robot_r`` of world ``i`` (a test checks observations, action masks, rewards, terminations,
truncations and infos, milestones included):

* ``obs``: ``{"observation": (N, R, n) float32, "action_mask": (N, R, 14) int8}``;
* ``rewards`` ``(N, R)`` float64, ``terminated`` and ``truncated`` ``(N, R)`` bool;
* ``infos``: ``event`` (the index in `sar_pz.world.EVENTS`), ``collisions``, ``hazard_entries``
  ``(N, R)`` int64, ``milestones`` ``(N, R, M)`` int8 (`sar_pz.milestones.milestone_names`),
  ``expert_action`` ``(N, R)`` with ``expert_advice=True``, and (after a step) ``active``
  ``(N, R)`` bool: which rows hold a robot of the Parallel env's ``agents`` (it stepped, or its
  world was reset in this step).

Rows of robots no longer in the episode (a robot that entered a ditch, with ``episode_end="all"``,
while its team goes on; the Parallel env drops it from ``agents``) are what a library with a
fixed agent set expects: observation 0, every action allowed in the mask (so masked samplers stay
defined; the action is ignored), reward 0, infos 0, ``active`` False, and ``terminated`` /
``truncated`` as the robot ended. A world's episode is over when every robot's is; with
``autoreset_mode="next_step"`` (the default, as Gymnasium's) the step after that resets it
(unseeded: its episodes go on counting, as an unseeded reset of the Parallel env does) and returns
its first observation with rewards 0 and done flags False; with ``"disabled"`` it stays over until
``reset(options={"reset_mask": which})`` (what TorchRL's partial resets call).
"""

from __future__ import annotations

import functools
from collections import deque
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

from informants import Informant
from sar_pz import scenarios
from sar_pz.env import EPISODE_ENDS, REWARD_SHARING
from sar_pz.milestones import Milestones
from sar_pz.observation import (GROUNDED_MODES, LANGUAGE_MODES, Grounder, VectorLayout, apply_facts, check_mode,
                                informant_knowledge)
from sar_pz.vector import _MapPool, _WorldEpisodes
from sar_pz.world import EV_DITCH, N_ACTIONS, SAVE, World, episode_end, transition
from sar_pz.wrappers import InformantView, clean_utterance, episode_script_seed, make_script

__all__ = ["TeamVectorEnv", "make_parallel_vec", "AUTORESET_MODES"]

AUTORESET_MODES = ("next_step", "disabled")


def make_parallel_vec(num_envs: int, **kwargs: Any) -> "TeamVectorEnv":
    """`num_envs` worlds of ``sar_v0.scripted_parallel_env(**kwargs)`` (or, with ``level=``, of
    ``pettingzoo.make("parallel", "sar_pz/<level>-v0", **kwargs)``) as one `TeamVectorEnv`."""
    level = kwargs.pop("level", None)
    if level is None:
        for key in ("size", "map_seed", "n_robots"):
            if key in kwargs:
                raise ValueError(f"{key}= is a level's option: pass level= too (or a scenario with its robots)")
        return TeamVectorEnv(num_envs, **kwargs)
    from sar_pz import levels

    lv = levels.get(level)
    size, map_seed, n_robots = kwargs.pop("size", None), kwargs.pop("map_seed", "train"), kwargs.pop("n_robots", 1)
    lv.scenario(lv.check_size(size), lv.seeds("train")[0] if not lv.fixed else 0, n_robots)  # checks n_robots
    maps = levels.MapSource(lv, size, map_seed, n_robots, lambda sc: None)
    return TeamVectorEnv(num_envs, maps=maps, **levels._env_options(lv, kwargs))


@functools.lru_cache(maxsize=4096)
def _level_world(level: str, size: int, n_robots: int, map_seed: int, reward: str, max_cycles: int | None,
                 ditch_reward: str) -> World:
    """A level's map compiled, kept for the process: the maps of a level are fixed, and every new
    env (each BenchMARL experiment makes several) would otherwise generate and compile them anew."""
    from sar_pz import levels

    return World(levels.get(level).scenario(size, map_seed, n_robots), reward, max_cycles, ditch_reward=ditch_reward)


class _TeamPool(_MapPool):
    """`_MapPool` with every robot's start state per map (``starts``, ``(capacity, R)``), its maps
    compiled once per process (`_level_world`)."""

    def slots_for(self, map_seeds: list[int]) -> list[int]:
        new = [m for m in dict.fromkeys(map_seeds) if m not in self._slot_of]
        if new:
            m = self.maps
            self._add(new, [_level_world(m.level.name, m.size, m.n_robots, seed, *self._world_args) for seed in new])
        return [self._slot_of[seed] for seed in map_seeds]

    def _reserve(self, first: World, capacity: int) -> None:
        old, filled = getattr(self, "starts", None), len(self.scenarios)
        super()._reserve(first, capacity)
        self.starts = np.zeros((capacity, first.scenario.n_robots), np.int64)
        if old is not None:
            self.starts[:filled] = old[:filled]

    def _add(self, seeds: list[int], worlds: list[World]) -> None:
        start = len(self.scenarios)
        super()._add(seeds, worlds)
        for slot, w in enumerate(worlds, start):
            self.starts[slot] = self.offsets[slot] + np.array(w.start_states(), np.int64)


class TeamVectorEnv(_WorldEpisodes):
    """`num_envs` robots-only Parallel worlds of one scenario or level (see the module docstring)."""

    def __init__(self, num_envs: int = 1, scenario: scenarios.ScenarioLike = "paper", reward: str = "dense",
                 max_cycles: int | None = None, observation: str = "vector", language: str = "none",
                 reward_sharing: str = "individual", extractor: Any = None,
                 extractor_options: Mapping[str, Any] | None = None, episode_end: str = "all",
                 ditch_reward: str = "scenario", expert_advice: bool = False,
                 informants: Mapping[Any, Informant] | None = None, render_mode: str | None = None,
                 autoreset_mode: str = "next_step", infos: bool = True, maps: Any = None) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if observation != "vector":
            raise ValueError(f"the multi-robot vector env returns observation='vector' batches, got {observation!r}")
        if render_mode is not None:
            raise ValueError("the multi-robot vector env does not render; render one sar_v0.scripted_parallel_env")
        if informants:
            raise ValueError("informants= overrides are per env object: use sar_v0.scripted_parallel_env with them")
        if not isinstance(expert_advice, bool):
            raise ValueError(f"expert_advice must be True or False, got {expert_advice!r}")
        self.language = check_mode("language", language, LANGUAGE_MODES)
        self.team = check_mode("reward_sharing", reward_sharing, REWARD_SHARING) == "team"
        self.any_ends = check_mode("episode_end", episode_end, EPISODE_ENDS) == "any"
        self.autoreset_mode = check_mode("autoreset_mode", autoreset_mode, AUTORESET_MODES)
        self._pool: _TeamPool | None = None
        if maps is not None:  # a level's split (`levels.MapSource`)
            self._pool = _TeamPool(maps, reward, max_cycles, ditch_reward, language, extractor, extractor_options,
                                   False)
            scenario = self._pool.scenarios[0]
        self.scenario = scenarios.load(scenario)
        self.world = World(self.scenario, reward, max_cycles, ditch_reward=ditch_reward)
        self.num_envs, self.n_robots = int(num_envs), self.scenario.n_robots
        self.n_informants = self.scenario.n_informants
        self.with_infos = bool(infos)
        self.agents = [f"robot_{r}" for r in range(self.n_robots)]
        self.layout = VectorLayout(self.world, self.n_robots, told=language in GROUNDED_MODES,
                                   words=language == "tokens")
        self.single_observation_space = spaces.Dict({"observation": self.layout.space(),
                                                     "action_mask": spaces.Box(0, 1, (N_ACTIONS,), np.int8)})
        self.single_action_space = spaces.Discrete(N_ACTIONS)
        self._milestones = Milestones(self.scenario)
        self._experts: dict[int, Any] = {}
        self.expert_advice = expert_advice
        self._grounder = (Grounder(self.scenario, language, extractor, extractor_options)
                          if language in GROUNDED_MODES and self._pool is None else None)
        N, R = self.num_envs, self.n_robots
        told = self.layout.blocks.get("told")
        self.told = np.zeros((N, R, told[1] - told[0]), np.float32) if told else None
        self.words = np.zeros((N, R, self.layout.words_size), np.float32) if self.layout.tokens else None
        self._slot = np.zeros(N, np.int64)
        self._map_rng = [np.random.default_rng() for _ in range(N)]
        self.map_seed = np.full(N, self._pool.pool[0] if self._pool else -1, np.int64)
        self._scripts: list[list[Informant] | None] = [None] * N
        first = [make_script(self.scenario, j) for j in range(self.n_informants)]
        self._proactive = [j for j, s in enumerate(first) if not s.speaks_only_when_asked]
        self._knowledge = informant_knowledge(self.scenario)
        self._rng_seeds = [np.random.default_rng() for _ in range(N)]
        self._has_base = np.zeros(N, bool)
        self._base = [0] * N
        self._episode = np.zeros(N, np.int64)
        self._fresh = np.zeros((N, self.n_informants), bool)
        self.s = np.zeros((N, R), np.int64)
        self.saved = np.zeros(N, np.int64)
        self.cycle = np.zeros(N, np.int64)
        self.alive = np.ones((N, R), bool)  # not in a ditch (the others block, who hears)
        self.terminated = np.zeros((N, R), bool)  # sticky within an episode
        self.truncated = np.zeros((N, R), bool)
        self.collisions = np.zeros((N, R), np.int64)
        self.hazard_entries = np.zeros((N, R), np.int64)
        self.event = np.zeros((N, R), np.int64)
        self._said: list[dict] = [{} for _ in range(N)]
        self._queues: dict[int, deque] = {}  # world -> utterances its live robots have still to hear
        self._autoreset = np.zeros(N, bool)
        self._started = False

    # -- episodes -------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Reset every world (``seed=s`` seeds world ``i`` with ``s + i``, or a list of seeds), or,
        with ``options={"reset_mask": which}`` (bool ``(N,)``), only those worlds (the others'
        rows show their current observation, as TorchRL's partial resets expect)."""
        N = self.num_envs
        which = np.ones(N, bool)
        if options and "reset_mask" in options:
            which = np.asarray(options["reset_mask"], bool).reshape(-1)
            if which.shape != (N,):
                raise ValueError(f"reset_mask must hold {N} booleans, got shape {which.shape}")
        if seed is None:
            seeds: list | None = None
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"{len(seeds)} seeds for {N} envs")
        if not self._started and not which.all():
            raise RuntimeError("the first reset() resets every world")
        self._start(which, seeds)
        self._started = True
        self._autoreset[which] = False
        rows = ~(self.terminated | self.truncated)  # the reset worlds' robots and those still running elsewhere
        obs = self._observe(rows)
        return obs, self._infos(rows) if self.with_infos else {}

    def _start(self, which: np.ndarray, seeds: list | None = None) -> None:
        """Begin a new episode in the worlds `which` (bool): as `SARVectorEnv._start`, for R robots."""
        idx = which.nonzero()[0]
        if self._pool is not None:
            seeds = self._draw_maps(idx, seeds)
        self._seed_episodes(idx, seeds)
        for i in idx.tolist():
            self._queues.pop(i, None)
            if self._said[i]:
                self._said[i] = {}
        self._fresh[idx] = True
        self.s[idx] = self.world.start_states() if self._pool is None else self._pool.starts[self._slot[idx]]
        for arr in (self.saved, self.cycle, self.collisions, self.hazard_entries, self.event, self.terminated,
                    self.truncated):
            arr[idx] = 0
        self.alive[idx] = True
        if self.told is not None:
            self.told[idx] = 0.0
        if self.words is not None:
            self.words[idx] = 0.0

    def _local(self) -> np.ndarray:
        """Every robot's state within its own map's tables."""
        return self.s if self._pool is None else self.s - self._pool.offsets[self._slot][:, None]

    def step(self, actions: Any) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One cycle in every world; `actions` int ``(num_envs, n_robots)`` (see the module docstring)."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        N, R = self.num_envs, self.n_robots
        if a.shape != (N, R) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be integers of shape ({N}, {R}) in 0..{N_ACTIONS - 1}, got shape "
                             f"{a.shape} of {a.dtype}")
        if a.min() < 0 or a.max() >= N_ACTIONS:
            raise ValueError(f"actions must lie in 0..{N_ACTIONS - 1}")
        resetting = self._autoreset.copy()
        if resetting.any():
            self._start(resetting)
        stepping = ~resetting & ~(self.terminated | self.truncated).all(1)
        active = stepping[:, None] & ~(self.terminated | self.truncated)  # the Parallel env's agents
        t = self._tables()
        rewards = np.zeros((N, R))
        gained = np.zeros(N)
        ending = np.zeros((N, R), bool)
        asked = np.zeros((N, self.n_informants), np.int64) if self.language != "none" else None
        for r in range(R):  # robots in index order: a later one sees the saves of an earlier one
            run = active[:, r]
            s2, ev, rew, saved2, entered, collided, ask = transition(t, self.s[:, r], a[:, r], self.saved)
            self.s[:, r] = np.where(run, s2, self.s[:, r])
            self.saved = np.where(run, saved2, self.saved)
            self.event[:, r] = np.where(run, ev, self.event[:, r])
            self.collisions[:, r] += run * collided
            self.hazard_entries[:, r] += run * entered
            rew = np.where(run, rew, 0.0)
            if self.team:
                gained += rew
            else:
                rewards[:, r] = rew
            term, _ = episode_end(t, ev, saved2, self.cycle + 1)
            ending[:, r] = run & term
            self.alive[:, r] &= ~(run & (ev == EV_DITCH))
            if asked is not None:
                who = (run & (ask > 0)).nonzero()[0]
                np.bitwise_or.at(asked, (who, ask[who].astype(np.int64) - 1), 1 << r)
        if self.team:
            rewards += active * gained[:, None]
        if asked is not None:
            self._speak(asked, stepping)
        self._end_cycle(stepping, active, ending, rewards, t)
        if self.autoreset_mode == "next_step":
            self._autoreset = (self.terminated | self.truncated).all(1)
        rows = active | resetting[:, None]
        obs = self._observe(rows)
        infos = self._infos(rows) if self.with_infos else {}
        if self.with_infos:
            infos["active"] = rows
        return obs, rewards, self.terminated.copy(), self.truncated.copy(), infos

    def _end_cycle(self, stepping: np.ndarray, active: np.ndarray, ending: np.ndarray, rewards: np.ndarray,
                   t: Any) -> None:
        """`raw_env._end_cycle` in every stepped world: hearing, deaths, the team's end, the step limit."""
        self.cycle += stepping
        self._hear()
        lost = ~self.alive.all(1) if self.any_ends else ~self.alive.any(1)
        everyone = (self.saved == t.all_saved) | lost
        _, limit = episode_end(t, 0, self.saved, self.cycle)
        term = active & (everyone[:, None] | ending)
        trunc = active & ~term & limit[:, None]
        if self.team:
            rewards += active * (trunc.sum(1) * t.timeout_reward)[:, None]
        else:
            rewards += trunc * t.timeout_reward
        self.terminated |= term
        self.truncated |= trunc

    # -- informants ---------------------------------------------------------------------------
    def _script(self, i: int, j: int) -> Informant:
        """World `i`'s script of seat `j`, reset for its episode when it first speaks in it."""
        if self._scripts[i] is None:
            sc = self.scenario if self._pool is None else self._pool.scenarios[self._slot[i]]
            self._scripts[i] = [make_script(sc, k) for k in range(sc.n_informants)]
        script = self._scripts[i][j]
        if self._fresh[i, j]:
            script.reset(seed=episode_script_seed(self._base[i], int(self._episode[i]), j))
            self._fresh[i, j] = False
        return script

    def _speak(self, asked: np.ndarray, stepping: np.ndarray) -> None:
        """The informants' turn in every stepped world where one is asked (or speaks unasked):
        what they say is queued for the world's robots still out of the ditches."""
        speaking = (stepping if self._proactive else stepping & (asked != 0).any(1)).nonzero()[0].tolist()
        for i in speaking:
            for j in range(self.n_informants):
                bits = int(asked[i, j])
                script = self._script(i, j) if (bits or j in self._proactive) else None
                if script is None or (script.speaks_only_when_asked and not bits):
                    if script is not None:
                        script.said = []
                    continue
                text = clean_utterance(script.act(InformantView(_TeamSlot(self, i, bits), j)))
                if not text:
                    continue
                self._said[i][(j + 1, text)] = [dict(f) for f in (script.said or [])]
                if self.alive[i].any():
                    self._queues.setdefault(i, deque()).append((text, j + 1))

    def _hear(self) -> None:
        """End of the cycle: every live robot hears the next utterance queued in its world and
        writes what it grounds into its ``told`` channels (or, with ``language="tokens"``, the
        words into its ``utterance`` blocks)."""
        for i in list(self._queues):
            text, speaker = self._queues[i].popleft()
            if not self._queues[i]:
                del self._queues[i]
            hearing = self.alive[i].nonzero()[0].tolist()
            if self.words is not None:
                for r in hearing:
                    self.layout.hear(self.words[i, r], text, speaker)
                continue
            grounder = self._grounder if self._pool is None else self._pool.grounder(int(self._slot[i]))
            facts = grounder.ground(speaker, text, self._said[i].get((speaker, text)))
            for r in hearing:
                apply_facts(self.told[i, r], facts, self.world.cols)

    # -- observations and infos -------------------------------------------------------------------
    def _observe(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The batch observation; the rows not in `rows` (robots out of the episode) zero."""
        local = self._local()
        map_rows = None if self._pool is None or self.layout._map is None else self._pool.map_rows[self._slot]
        lm = None if self._pool is None or self.words is None else self._pool.landmark_rows[self._slot]
        obs = self.layout.batch_team(local, self.saved, self.alive, self.told, map_rows, self.words, lm)
        mask = self.action_mask()
        out = ~rows
        if out.any():
            obs[out] = 0.0
            mask[out] = 1
        return {"observation": obs, "action_mask": mask}

    def action_mask(self) -> np.ndarray:
        """(num_envs, n_robots, 14) int8: every robot's current action mask (a new array)."""
        t = self._tables()
        mask = t.mask.reshape(-1, N_ACTIONS)[self.s]
        if t.mask_saved_victims:
            blocked = (self.saved[:, None] & t.victim_bit.reshape(-1, N_ACTIONS)[self.s, SAVE]) != 0
            mask[..., SAVE] &= ~blocked
        return mask.astype(np.int8, copy=False)

    def _infos(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The Parallel env's robot infos (``observation="vector"``), batched; 0 outside `rows`."""
        held = self._local() % self.world.n_held
        ms = self._milestones
        parts = [held[..., None] > np.arange(ms.types)] if ms.types else []
        parts += [((self.saved[:, None, None] >> np.arange(ms.victims)) & 1).astype(bool).repeat(self.n_robots, 1),
                  (self.collisions == 0)[..., None]]
        infos = {"event": self.event * rows, "collisions": self.collisions * rows,
                 "hazard_entries": self.hazard_entries * rows,
                 "milestones": (np.concatenate(parts, axis=2) & rows[..., None]).astype(np.int8)}
        if self.expert_advice:
            infos["expert_action"] = self._expert_actions() * rows
        return infos

    def _expert_actions(self) -> np.ndarray:
        """`sar_pz.expert.Expert.actions` of every world (the team plan), one world at a time."""
        from sar_pz.expert import Expert

        out = np.zeros((self.num_envs, self.n_robots), np.int64)
        local = self._local()
        for i in range(self.num_envs):
            slot = int(self._slot[i])
            expert = self._experts.get(slot)
            if expert is None:
                world = self.world if self._pool is None else World(
                    self._pool.scenarios[slot], self.world.reward_mode, self.world.max_cycles,
                    ditch_reward=self.world.ditch_reward)
                expert = self._experts[slot] = Expert(world)
            out[i] = expert.actions(local[i].tolist(), int(self.saved[i]), self.alive[i].tolist())
        return out

    def close(self) -> None:
        pass


class _TeamSlot:
    """World `i` of a `TeamVectorEnv` as one env to an informant script (`InformantView`); `asked`
    is the bit mask of the robots that asked it this cycle."""

    __slots__ = ("env", "i", "asked")

    def __init__(self, env: TeamVectorEnv, i: int, asked: int) -> None:
        self.env, self.i, self.asked = env, i, asked

    def informant_obs_item(self, j: int, key: str) -> Any:
        env, i, w = self.env, self.i, self.env.world
        if key == "asked":
            return np.array([(self.asked >> r) & 1 for r in range(env.n_robots)], np.int8)
        if key == "time":
            return np.array([min(int(env.cycle[i]), w.max_cycles)], np.int64)
        if key == "robot_positions":
            cells = env._local()[i] // w.n_held
            return np.stack(np.divmod(cells, w.cols), axis=1).astype(np.int64)
        knowledge = env._knowledge if env._pool is None else env._pool.knowledge[env._slot[i]]
        return knowledge[j][key]
