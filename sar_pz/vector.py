"""``SARVectorEnv``: N worlds of ``sar_pz/SAR-v0`` stepped at once, in NumPy.

>>> import gymnasium as gym, sar_pz
>>> envs = gym.make_vec("sar_pz/SAR-v0", num_envs=4096, vectorization_mode="vector_entry_point")

A `gymnasium.vector.VectorEnv` whose every step is one batch call of `sar_pz.world.transition`
on the world's compiled NumPy tables (the function and tables the single env steps with on
Python lists), one batch call of the observation builder (`sar_pz.observation.VectorLayout.batch`)
and, only in the worlds where an informant is asked (or speaks unasked), the scenario's own
informant scripts, heard and grounded as in the single env (`sar_pz.observation.Grounder`, one
for all worlds, so an extractor grounds each (speaker, text) once). There is no second copy of
the dynamics.

It returns what ``gym.make_vec(..., vectorization_mode="sync")`` returns for the same seeds and
actions: the same observations, rewards, terminations, truncations and infos (every key of the
single env's ``info``, batched as Gymnasium batches them, with its ``_key`` mask), under
Gymnasium 1.x autoreset (``autoreset_mode="next_step"``, the default: the step after an
episode's end resets that world and returns its first observation with reward 0; or
``"same_step"``: the world resets at once and ``infos["final_obs"]`` / ``infos["final_info"]``
hold the last observation and info). Seeds: ``reset(seed=s)`` seeds world ``i`` with ``s + i``,
as the sync vector env does. In one step's ``facts`` and ``ground_truth``, the worlds with nothing
to report share one empty list. ``infos=False`` leaves the infos out (``{}``), which trainers that
do not read them (``baselines/ppo.py``) use for speed. `SB3VecEnv` adapts it to Stable-Baselines3.
"""

from __future__ import annotations

from collections import deque
from types import SimpleNamespace
from typing import Any, Mapping

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from informants import Informant
from sar_pz import scenarios
from sar_pz.env import EPISODE_ENDS
from sar_pz.milestones import Milestones
from sar_pz.observation import GROUNDED_MODES, LANGUAGE_MODES, Grounder, VectorLayout, apply_facts, check_mode
from sar_pz.observation import LANDMARK_TOKENS, informant_knowledge, landmark_tokens, map_grid
from sar_pz.world import EV_DITCH, EVENTS, N_ACTIONS, SAVE, World, episode_end, transition
from sar_pz.wrappers import InformantView, clean_utterance, episode_script_seed, make_script

__all__ = ["SARVectorEnv", "SB3VecEnv", "make_parallel_vec"]


class _WorldEpisodes:
    """The per-world bookkeeping of a new episode that both native vector envs share (this one and
    `sar_pz.vector_team`): its seed (that of `sar_pz.wrappers.ScriptedInformants`: a seeded reset
    starts a new base, an unseeded one the next episode of it) and, with a map pool, its map."""

    def _seed_episodes(self, idx: np.ndarray, seeds: list | None) -> None:
        for i in idx.tolist():
            seed = seeds[i] if seeds is not None else None
            if seed is not None or not self._has_base[i]:
                if seed is not None:
                    self._rng_seeds[i] = np.random.default_rng(seed)
                self._base[i] = seed if seed is not None else int(self._rng_seeds[i].integers(2**62))
                self._has_base[i] = True
                self._episode[i] = 0
            else:
                self._episode[i] += 1

    def _draw_maps(self, idx: np.ndarray, seeds: list | None) -> list:
        """Draw the map of each world of `idx` for its new episode (`sar_pz.levels.draw_map`: by its
        reset seed, or continuing its own sequence); returns the seeds its episode starts from."""
        from sar_pz.levels import draw_map

        out = [None] * self.num_envs
        drawn = {}
        for i in idx.tolist():
            self._map_rng[i], drawn[i], out[i] = draw_map(self._pool.pool, self._map_rng[i],
                                                          seeds[i] if seeds is not None else None)
        slots = self._pool.slots_for([drawn[i] for i in idx.tolist()])
        for i, slot in zip(idx.tolist(), slots):
            if slot != self._slot[i] or not self._started:
                self._scripts[i] = None
            self._slot[i], self.map_seed[i] = slot, drawn[i]
        return out

    def _tables(self) -> Any:
        return self.world.tables if self._pool is None else self._pool.tables


class SARVectorEnv(_WorldEpisodes, VectorEnv):
    """`num_envs` single-robot worlds of one scenario (see the module docstring). Keyword
    arguments as `sar_pz.single_agent.SAREnv` (``scenario``, ``reward``, ``language``,
    ``max_cycles``, ``informants``, ``extractor``, ``extractor_options``, ``episode_end``,
    ``ditch_reward``, ``expert_advice``), plus ``autoreset_mode`` and ``infos``."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, scenario: scenarios.ScenarioLike = "paper", reward: str = "dense",
                 language: str = "none", max_cycles: int | None = None, render_mode: str | None = None,
                 informants: Mapping[Any, Informant] | None = None, extractor: Any = None,
                 extractor_options: Mapping[str, Any] | None = None,
                 episode_end: str = "all", ditch_reward: str = "scenario", expert_advice: bool = False,
                 autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, infos: bool = True,
                 maps: Any = None) -> None:
        if not isinstance(num_envs, (int, np.integer)) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("the native vector env does not render; use vectorization_mode='sync' to render")
        if informants:
            raise ValueError("informants= overrides are per env object: use vectorization_mode='sync' with them")
        self.language = check_mode("language", language, LANGUAGE_MODES)
        check_mode("episode_end", episode_end, EPISODE_ENDS)  # one robot: "any" and "all" are the same
        modes = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}
        try:
            self.autoreset_mode = AutoresetMode(modes.get(autoreset_mode, autoreset_mode))
        except ValueError:
            self.autoreset_mode = AutoresetMode.DISABLED
        if self.autoreset_mode == AutoresetMode.DISABLED:
            raise ValueError(f"autoreset_mode must be 'next_step' or 'same_step' (or an AutoresetMode), "
                             f"got {autoreset_mode!r}")
        self.metadata = {"autoreset_mode": self.autoreset_mode}
        self._pool = None
        if maps is not None:  # a level's split: `levels.MapSource`-like (pool, scenario_of)
            self._pool = _MapPool(maps, reward, max_cycles, ditch_reward, language, extractor, extractor_options,
                                  expert_advice)
            scenario = self._pool.scenarios[0]
        self.scenario = scenarios.load(scenario)
        if self.scenario.n_robots != 1:
            raise ValueError(f"SAR-v0 drives one robot; scenario {self.scenario.name!r} has {self.scenario.n_robots}")
        self.world = World(self.scenario, reward, max_cycles, ditch_reward=ditch_reward)
        if not isinstance(expert_advice, bool):
            raise ValueError(f"expert_advice must be True or False, got {expert_advice!r}")
        self._milestones = Milestones(self.scenario)
        self._expert = None
        if expert_advice and self._pool is None:
            from sar_pz.expert import Expert

            self._expert = Expert(self.world)
        self.num_envs = int(num_envs)
        self.render_mode = None
        self.with_infos = bool(infos)
        self.layout = VectorLayout(self.world, 1, told=language in GROUNDED_MODES, words=language == "tokens")
        self.single_observation_space = self.layout.space()
        self.single_action_space = gym.spaces.Discrete(N_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._grounder = (Grounder(self.scenario, language, extractor, extractor_options)
                          if language in GROUNDED_MODES and self._pool is None else None)
        w, N = self.world, self.num_envs
        self._events = np.array(EVENTS, object)
        told = self.layout.blocks.get("told")
        self._told = np.zeros((N, told[1] - told[0]), np.float32) if told else None
        self._words = np.zeros((N, self.layout.words_size), np.float32) if self.layout.tokens else None
        self._proactive: list[int] = []
        self._slot = np.zeros(N, np.int64)  # with a map pool: each world's map (its slot in the pool)
        self._map_rng: list[np.random.Generator] = [np.random.default_rng() for _ in range(N)]
        self.map_seed = np.full(N, self._pool.pool[0] if self._pool else -1, np.int64)
        self._scripts: list[list[Informant] | None] = [self._new_scripts() for _ in range(N)]
        self._proactive = [j for j, s in enumerate(self._scripts[0]) if not s.speaks_only_when_asked]
        self._knowledge = informant_knowledge(self.scenario)
        self._rng_seeds: list[np.random.Generator] = [np.random.default_rng() for _ in range(N)]
        self._has_base = np.zeros(N, bool)
        self._base = [0] * N
        self._episode = np.zeros(N, np.int64)
        self._fresh = np.zeros((N, self.scenario.n_informants), bool)  # a script's reset is still due
        self.s = np.zeros(N, np.int64)
        self.saved = np.zeros(N, np.int64)
        self.cycle = np.zeros(N, np.int64)
        self.collisions = np.zeros(N, np.int64)
        self.hazard_entries = np.zeros(N, np.int64)
        self.event = np.zeros(N, np.int64)
        self.final_obs: np.ndarray | None = None  # same_step mode: the last observations of the step
        self._speaker = np.zeros(N, np.int64)
        self._utterance = np.full(N, "", object)
        self._facts: dict[int, list] = {}  # world -> what its robot grounded this cycle (when any)
        self._said: list[dict] = [{} for _ in range(N)]  # (speaker, text) -> what the text literally said
        self._queues: dict[int, deque] = {}  # world -> utterances its robot has still to hear
        self._log: dict[int, list] = {}  # world -> who said what this cycle
        self._started = False

    # -- scripts ------------------------------------------------------------------------------
    def _new_scripts(self, scenario: Any = None) -> list[Informant]:
        scenario = scenario or self.scenario
        return [make_script(scenario, j) for j in range(scenario.n_informants)]

    def _script(self, i: int, j: int) -> Informant:
        """World `i`'s script of seat `j`, reset for its episode when it first speaks in it (its
        seed is that of `sar_pz.wrappers.ScriptedInformants`: a reset it never speaks after
        changes nothing)."""
        if self._scripts[i] is None:  # a world that drew a new map: its scripts, made when first needed
            self._scripts[i] = self._new_scripts(self._pool.scenarios[self._slot[i]])
        script = self._scripts[i][j]
        if self._fresh[i, j]:
            script.reset(seed=episode_script_seed(self._base[i], int(self._episode[i]), j))
            self._fresh[i, j] = False
        return script

    # -- episodes -------------------------------------------------------------------------------
    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset every world; ``seed=s`` seeds world ``i`` with ``s + i`` (or a list of seeds)."""
        N = self.num_envs
        if seed is None:
            seeds: list = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
            if len(seeds) != N:
                raise ValueError(f"{len(seeds)} seeds for {N} envs")
        super().reset(seed=None if seed is None else seeds[0])
        self._start(np.ones(N, bool), seeds)
        self._started = True
        self._autoreset = np.zeros(N, bool)
        obs = self._observe()
        return obs, self._infos(obs, np.ones(N, bool), None) if self.with_infos else {}

    def _start(self, which: np.ndarray, seeds: list | None = None) -> None:
        """Begin a new episode in the worlds `which` (bool); `seeds` (per world) as env.reset's."""
        w, idx = self.world, which.nonzero()[0]
        if self._pool is not None:
            seeds = self._draw_maps(idx, seeds)
        self._seed_episodes(idx, seeds)
        self._fresh[idx] = True
        self.s[idx] = w.start_states()[0] if self._pool is None else self._pool.start[self._slot[idx]]
        for arr in (self.saved, self.cycle, self.collisions, self.hazard_entries, self.event, self._speaker):
            arr[idx] = 0
        self._utterance[idx] = ""
        for i in idx.tolist():
            self._facts.pop(i, None)
            self._queues.pop(i, None)
            self._log.pop(i, None)
            if self._said[i]:
                self._said[i] = {}
        if self._told is not None:
            self._told[idx] = 0.0
        if self._words is not None:
            self._words[idx] = 0.0

    def _local(self) -> np.ndarray:
        """Every world's robot state within its own map's tables."""
        return self.s if self._pool is None else self.s - self._pool.offsets[self._slot]

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions must be {self.num_envs} integers in 0..{N_ACTIONS - 1}, got shape {a.shape} "
                             f"of {a.dtype}")
        if a.min() < 0 or a.max() >= N_ACTIONS:
            raise ValueError(f"actions must lie in 0..{N_ACTIONS - 1}")
        t = self._tables()
        stepping = ~self._autoreset
        s2, ev, r, saved2, entered, collided, asked = transition(t, self.s, a, self.saved)
        self.cycle += 1
        terminated, truncated = episode_end(t, ev, saved2, self.cycle)  # one robot: its end is everyone's
        reward = r + truncated * t.timeout_reward
        resetting = self._autoreset
        keep = np.where(stepping)
        self.s[keep], self.saved[keep], self.event[keep] = s2[keep], saved2[keep], ev[keep]
        self.collisions += np.where(stepping, collided, 0)
        self.hazard_entries += np.where(stepping, entered, 0)
        self._speak(asked * stepping, stepping, stepping & (ev != EV_DITCH))
        if resetting.any():
            self._start(resetting)
            reward[resetting], terminated[resetting], truncated[resetting] = 0.0, False, False
        done = terminated | truncated
        obs = self._observe()
        infos = self._infos(obs, stepping, asked) if self.with_infos else {}
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            self.final_obs = obs.copy()
            if self.with_infos:
                final = _only(infos, done)
                infos["final_obs"] = np.full(self.num_envs, None, object)
                for i in done.nonzero()[0].tolist():
                    infos["final_obs"][i] = obs[i].copy()
                infos["_final_obs"], infos["final_info"], infos["_final_info"] = done.copy(), final, done.copy()
            self._start(done)
            fresh = self._observe()
            obs[done] = fresh[done]
            if self.with_infos:
                _overwrite(infos, self._infos(obs, np.zeros(self.num_envs, bool), None), done)
            self._autoreset = np.zeros(self.num_envs, bool)
        else:
            self._autoreset = done
        return obs, reward.astype(np.float64), terminated, truncated, infos

    # -- informants ---------------------------------------------------------------------------
    def _speak(self, asked: np.ndarray, stepping: np.ndarray, alive: np.ndarray) -> None:
        """The informants' turn and the end of the cycle in every stepped world: scripts speak
        where asked (or always, if they speak unasked); what is said is queued for the robot,
        which hears one utterance per cycle and grounds it."""
        speaking = (stepping if self._proactive else asked > 0).nonzero()[0].tolist()
        spoke = [i for i in self._log]
        for i in spoke:
            del self._log[i]
        for i in speaking:
            for j in range(self.scenario.n_informants):
                is_asked = asked[i] == j + 1
                script = self._script(i, j) if (is_asked or j in self._proactive) else None
                if script is None or (script.speaks_only_when_asked and not is_asked):
                    if script is not None:
                        script.said = []
                    continue
                text = clean_utterance(script.act(InformantView(_Slot(self, i, is_asked), j)))
                if not text:
                    continue
                said = [dict(f) for f in (script.said or [])]
                self._said[i][(j + 1, text)] = said
                self._log.setdefault(i, []).append({"speaker": f"informant_{j}", "text": text, "facts": said,
                                                     "cycle": int(self.cycle[i]) - 1})
                if alive[i]:
                    self._queues.setdefault(i, deque()).append((text, j + 1))
        heard_before = self._utterance.nonzero()[0]
        self._utterance[heard_before] = ""
        self._speaker[heard_before] = 0
        for i in list(self._facts):
            self._facts[i] = []
        for i in list(self._queues):
            text, speaker = self._queues[i].popleft()
            if not self._queues[i]:
                del self._queues[i]
            self._utterance[i], self._speaker[i] = text, speaker
            if self._words is not None:
                self.layout.hear(self._words[i], text, speaker)
            grounder = self._grounder if self._pool is None else self._pool.grounder(int(self._slot[i]))
            if grounder is not None:
                facts = grounder.ground(speaker, text, self._said[i].get((speaker, text)))
                self._facts[i] = facts
                if facts:
                    apply_facts(self._told[i], facts, self.world.cols)
        for i in [i for i, f in self._facts.items() if not f]:
            del self._facts[i]

    # -- observations and infos -------------------------------------------------------------------
    def _observe(self) -> np.ndarray:
        if self._pool is None:
            return self.layout.batch(self.s, self.saved, self._told, words=self._words)
        lm = None if self._words is None else self._pool.landmark_rows[self._slot]
        return self.layout.batch(self._local(), self.saved, self._told, map_rows=self._pool.map_rows[self._slot],
                                 words=self._words, landmark_rows=lm)

    def action_masks(self) -> np.ndarray:
        """(num_envs, 14) bool: every world's current action mask (sb3-contrib's name)."""
        return self._action_mask().astype(bool)

    def _action_mask(self) -> np.ndarray:
        t = self._tables()
        mask = t.mask.reshape(-1, N_ACTIONS)[self.s]  # a new array
        if t.mask_saved_victims:
            mask[:, SAVE] &= (self.saved & t.victim_bit.reshape(-1, N_ACTIONS)[self.s, SAVE]) == 0
        return mask.astype(np.int8, copy=False)

    def _infos(self, obs: np.ndarray, stepped: np.ndarray, asked: Any) -> dict[str, Any]:
        """The single env's infos, batched as Gymnasium's sync vector env batches them."""
        N = self.num_envs
        infos: dict[str, Any] = {
            "event": self._events[self.event],
            "collisions": self.collisions.copy(),
            "hazard_entries": self.hazard_entries.copy(),
            "action_mask": self._action_mask(),
            "utterance": self._utterance.copy(),
            "speaker": self._speaker.copy(),
            "facts": _lists(N),
            "state": self._local().copy(),
            "ground_truth": _lists(N),
            "milestones": self._milestones.batch(self.s % self.world.n_held, self.saved, self.collisions),
        }
        if self._expert is not None:
            infos["expert_action"] = self._expert.batch(self.s, self.saved)
        elif self._pool is not None and self._pool.policy is not None:
            x = self.saved * self.world.n_states + self._local()
            infos["expert_action"] = self._pool.policy[self._slot, x].astype(np.int64)
        for i, facts in self._facts.items():
            infos["facts"][i] = [dict(f) for f in facts]
        for i, log in self._log.items():
            if stepped[i]:
                infos["ground_truth"][i] = list(log)
        for key in list(infos):
            infos[f"_{key}"] = np.ones(N, bool)
        milestones = infos["milestones"]
        for key in list(milestones):
            milestones[f"_{key}"] = np.ones(N, bool)
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        pass


class _Slot:
    """World `i` of a vector env seen as one env by an informant script (`InformantView`)."""

    __slots__ = ("env", "i", "asked")

    def __init__(self, env: SARVectorEnv, i: int, asked: bool) -> None:
        self.env, self.i, self.asked = env, i, asked

    def informant_obs_item(self, j: int, key: str) -> Any:
        env, i, w = self.env, self.i, self.env.world
        if key == "asked":
            return np.array([int(self.asked)], np.int8)
        if key == "time":
            return np.array([min(int(env.cycle[i]) - 1, w.max_cycles)], np.int64)
        if key == "robot_positions":
            local = int(env.s[i]) - (0 if env._pool is None else int(env._pool.offsets[env._slot[i]]))
            return np.array([divmod(local // w.n_held, w.cols)], np.int64)
        knowledge = env._knowledge if env._pool is None else env._pool.knowledge[env._slot[i]]
        return knowledge[j][key]


class _MapPool:
    """The maps a vector env draws from at each reset (a level's split): compiled the first time
    one is drawn, their tables stacked in compact dtypes (world ``i``'s state is offset by its map's
    slot, as `sar_pz.world.stack_worlds` offsets reward modes), with per slot its scenario, start
    state, map block, ``landmarks`` block (``language="tokens"``), informants' knowledge, grounder
    and expert policy. Every map of a pool must
    compile to the same state space and step limit (the maps of one level and size do)."""

    DTYPES = {"next_state": np.int32, "event": np.int8, "reward": np.float32, "entered_hazard": np.int8,
              "collision": np.int8, "asked": np.int8, "victim_bit": np.int8, "mask": np.int8,
              "wrong_reward": np.float32}

    def __init__(self, maps: Any, reward: str, max_cycles: int | None, ditch_reward: str, language: str,
                 extractor: Any, extractor_options: Any, expert: bool) -> None:
        self.maps, self.pool = maps, list(maps.pool)
        self._world_args = (reward, max_cycles, ditch_reward)
        self._language, self._extractor, self._extractor_options = language, extractor, extractor_options
        self._expert = expert
        self._slot_of: dict[int, int] = {}
        self.scenarios: list[Any] = []
        self.knowledge: list[Any] = []
        self._grounders: dict[int, Grounder] = {}
        self.tables: Any = None
        self.policy: np.ndarray | None = None
        self._capacity = 0
        self.slots_for([self.pool[0]])

    def grounder(self, slot: int) -> Grounder | None:
        """The grounder of map `slot` (built the first time it is needed; None without language)."""
        if self._language not in GROUNDED_MODES:
            return None
        if slot not in self._grounders:
            g = Grounder(self.scenarios[slot], self._language, self._extractor, self._extractor_options)
            self._extractor = self._extractor or g.extractor  # one extractor for every map
            self._grounders[slot] = g
        return self._grounders[slot]

    def slots_for(self, map_seeds: list[int]) -> list[int]:
        """The slots of `map_seeds`, compiling the maps not yet in the pool."""
        new = [m for m in dict.fromkeys(map_seeds) if m not in self._slot_of]
        if new:
            reward, max_cycles, ditch_reward = self._world_args
            self._add(new, [World(self.maps.scenario_of(m), reward, max_cycles, ditch_reward=ditch_reward)
                            for m in new])
        return [self._slot_of[m] for m in map_seeds]

    def _add(self, seeds: list[int], worlds: list[World]) -> None:
        first = worlds[0] if self.tables is None else self._first
        n = first.n_states * N_ACTIONS
        for w in worlds:
            if w.n_states != first.n_states or w.max_cycles != first.max_cycles or w.rewards != first.rewards:
                raise ValueError("the maps of a pool must share the state space, step limit and rewards")
        start = len(self.scenarios)
        if self.tables is None or start + len(worlds) > self._capacity:
            self._reserve(first, max(start + len(worlds), 2 * (self._capacity if self.tables else 8)))
        t = self.tables
        for slot, (seed, w) in enumerate(zip(seeds, worlds), start):
            for key in self.DTYPES:
                part = getattr(w.tables, key)
                getattr(t, key)[slot * n:(slot + 1) * n] = part + slot * first.n_states if key == "next_state" else part
            self.offsets[slot] = slot * first.n_states
            self.start[slot] = slot * first.n_states + w.start_states()[0]
            self.map_rows[slot] = map_grid(w.scenario).reshape(-1)
            if self.landmark_rows is not None:
                self.landmark_rows[slot] = landmark_tokens(w.scenario)
            if self.policy is not None:
                from sar_pz.expert import Expert

                self.policy[slot] = Expert(w).policy
            self.scenarios.append(w.scenario)
            self.knowledge.append(informant_knowledge(w.scenario))
            self._slot_of[seed] = slot

    def _reserve(self, first: World, capacity: int) -> None:
        """Room for `capacity` maps (the filled slots copied over)."""
        n, filled = first.n_states * N_ACTIONS, len(self.scenarios)
        arrays = {k: np.zeros(capacity * n, dt) for k, dt in self.DTYPES.items()}
        extra = {"offsets": np.zeros(capacity, np.int64), "start": np.zeros(capacity, np.int64),
                 "map_rows": np.zeros((capacity, map_grid(first.scenario).size), np.float32)}
        if self._language == "tokens":
            extra["landmark_rows"] = np.zeros((capacity, first.n_cells * LANDMARK_TOKENS), np.float32)
        if self.tables is not None:
            for k in self.DTYPES:
                arrays[k][:filled * n] = getattr(self.tables, k)[:filled * n]
            for k, v in extra.items():
                v[:filled] = getattr(self, k)[:filled]
        else:
            self._first = first
        policy = np.zeros((capacity, (first.all_saved + 1) * first.n_states), np.int8) if self._expert else None
        if policy is not None and self.policy is not None:
            policy[:filled] = self.policy[:filled]
        self.tables = SimpleNamespace(**arrays, timeout_reward=first.tables.timeout_reward,
                                      all_saved=first.all_saved, max_cycles=first.max_cycles,
                                      mask_saved_victims=first.tables.mask_saved_victims)
        self.offsets, self.start, self.map_rows, self.policy = extra["offsets"], extra["start"], extra["map_rows"], policy
        self.landmark_rows = extra.get("landmark_rows")
        self._capacity = capacity


def _only(infos: dict, done: np.ndarray) -> dict:
    """The batched `infos` of the worlds `done` alone, as the sync env batches their final infos
    (nested dicts such as ``milestones`` alike)."""
    out: dict = {}
    for k, v in infos.items():
        if isinstance(v, dict):
            out[k] = _only(v, done)
        elif k.startswith("_"):
            out[k] = done.copy()
        else:
            out[k] = np.full(v.shape, None, object) if v.dtype == object else np.zeros_like(v)
            out[k][done] = v[done]
    return out


def _overwrite(infos: dict, fresh: dict, done: np.ndarray) -> None:
    """Put the `fresh` infos of the worlds `done` into `infos` (their masks stay)."""
    for k, v in fresh.items():
        if isinstance(v, dict):
            _overwrite(infos[k], v, done)
        elif not k.startswith("_"):
            infos[k][done] = v[done]


def _lists(n: int) -> np.ndarray:
    """An object array of `n` empty lists: one new list shared by the entries (what makes 4096
    worlds' infos affordable; entries that hold something get their own list)."""
    out = np.empty(n, object)
    out.fill([])
    return out


class SB3VecEnv:
    """`SARVectorEnv` as a Stable-Baselines3 ``VecEnv`` (built lazily: SB3 is an extra)."""

    def __new__(cls, venv: SARVectorEnv | None = None, **kwargs: Any):
        from sar_pz.extras import require

        require("sb3", "stable_baselines3")
        from stable_baselines3.common.vec_env import VecEnv

        class _SB3VecEnv(VecEnv):
            """SB3's conventions: episodes reset in the step that ends them, ``dones``, a list of
            info dicts with ``terminal_observation`` and ``TimeLimit.truncated``."""

            def __init__(self, venv: SARVectorEnv) -> None:
                if venv.autoreset_mode != AutoresetMode.SAME_STEP:
                    raise ValueError("SB3VecEnv needs a SARVectorEnv with autoreset_mode='same_step'")
                self.venv = venv
                super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
                self._actions: np.ndarray | None = None

            def reset(self) -> np.ndarray:
                seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
                obs, _ = self.venv.reset(seed=seed)
                self._reset_seeds()
                return obs

            def step_async(self, actions: np.ndarray) -> None:
                self._actions = np.asarray(actions).reshape(self.num_envs).astype(np.int64)

            def step_wait(self):
                obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
                dones = terminated | truncated
                out = [{} for _ in range(self.num_envs)]
                for i in dones.nonzero()[0].tolist():
                    out[i]["terminal_observation"] = self.venv.final_obs[i]
                    out[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                return obs, rewards.astype(np.float32), dones, out

            def close(self) -> None:
                self.venv.close()

            def get_attr(self, attr_name: str, indices=None) -> list:
                return [getattr(self.venv, attr_name)] * len(self._indices(indices))

            def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
                setattr(self.venv, attr_name, value)

            def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list:
                if method_name == "action_masks":
                    return list(self.venv.action_masks()[self._indices(indices)])
                return [getattr(self.venv, method_name)(*args, **kwargs)] * len(self._indices(indices))

            def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
                return [False] * len(self._indices(indices))

            def _indices(self, indices) -> list[int]:
                if indices is None:
                    return list(range(self.num_envs))
                return [indices] if isinstance(indices, int) else list(indices)

        if venv is None:
            venv = SARVectorEnv(autoreset_mode="same_step", **kwargs)
        return _SB3VecEnv(venv)


from sar_pz.vector_team import make_parallel_vec  # noqa: E402  (the multi-robot vector env; it reuses _MapPool)
