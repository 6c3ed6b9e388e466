"""The AEC environment: who the agents are, the turn order, what each observes and hears.

The rules themselves (moves, collects, rewards, episode end) live in `sar_pz.world`; this module
only schedules them among several parties.

Agents
    ``robot_0 .. robot_{n-1}`` then ``informant_0 .. informant_{m-1}``; every cycle each live
    agent acts once in that order, so informants answer in the cycle they were asked.

Robot spaces
    Action ``Discrete(14)`` (see `sar_pz.world.ACTIONS`). Observation ``Dict``:
    ``position`` (``MultiDiscrete([rows, cols])``), ``information`` (``MultiBinary(K)``, the
    types held, in the scenario's order), ``victims_saved`` (``MultiBinary(V)``),
    ``action_mask`` (int8, 14), ``utterance`` (``Text``: what an informant said last cycle,
    ``""`` when nobody spoke) and ``speaker`` (``Discrete(m + 1)``: 0 nobody, ``j + 1`` for
    ``informant_j``). Utterances are broadcast to every robot still running (one that entered a
    ditch this cycle hears no more); when several informants speak in one cycle, a robot hears
    them one per cycle, in order. Only when the scenario has sensing
    (``sensing_radius``, see `sar_pz.world`): ``sensed`` (``Box(-1, 3, (rows, cols), int8)``),
    the ground truth of the cells the robot senses from its current cell: -1 not sensed this
    step, 0 nothing, 1 hazard, 2 victim, 3 safe place. Only when the scenario has ``map_view``:
    ``map`` (``Box(0, 1, (2 + K, rows, cols), int8)``), the map in channels ditch, victim (saved
    or not) and one per information point, in the scenario's order (`sar_pz.observation.MAP_CHANNELS`).
    A scenario without information types (``K = 0``) has no ``information`` entry.

Informant spaces
    Action ``Text(0..2048 printable characters)``; ``""`` is silence. Observation ``Dict`` of
    arrays: ``hazards``, ``victims``, ``safe_places`` (``MultiBinary([rows, cols])``: its share
    of the ground truth), ``asked`` (``MultiBinary(n)``: which robots asked it this cycle),
    ``time`` (cycles elapsed), ``position`` and ``robot_positions``.

Numeric observations (``observation=``)
    ``"dict"`` (default): the robot observation above. ``"vector"``: ``Dict({"observation":
    Box(0, high, (n,), float32), "action_mask": Box(0, 1, (14,), int8)})``, PettingZoo's convention
    for masked actions. ``"box"``: the ``observation`` Box alone; the mask stays in
    ``infos["action_mask"]``. Every robot's spaces are equal, so one policy can serve them all.
    Informants observe the same in every mode. In the numeric modes every robot info is a number
    or a fixed-shape array (``event`` is its index in `sar_pz.world.EVENTS`), so libraries that
    stack infos into tensors (TorchRL) take them; ``"vector"`` leaves ``action_mask`` out of the
    infos, since it is in the observation. The vector is the concatenation of these blocks, in
    this order (``C = rows * cols`` cells in row-major order, ``K`` information types, ``V``
    victims; `sar_pz.observation.VectorLayout.blocks` gives the offsets):

    =================  ======  ======================================================================
    block              size    value
    =================  ======  ======================================================================
    ``cell``           C       1 at the robot's own cell (one-hot)
    ``held``           K       1 for each information type held, in the scenario's order (the first
                               ``k``)
    ``saved``          V       1 for each victim saved (by any robot)
    ``told``           3 C     only with ``language`` ``"oracle"``, ``"embedded"`` or ``"ollama"``:
                               what the robot has been told of each cell, in channels hazard, point
                               of interest, victim: the grounded fact's confidence (1 for
                               ``oracle``); a later fact on the same cell and channel replaces it,
                               a ``clear`` fact wipes the cell in all three channels
    ``utterance``      L       only with ``language="tokens"``: the last utterance the robot heard
                               (the text of ``"dict"``'s ``utterance``, kept until the next one; 0s
                               before any) as MiniLM WordPiece ids, lower-cased, without ``[CLS]``
                               and ``[SEP]``: its first ``L = 32`` ids, padded with 0 (``[PAD]``)
    ``utterance_len``  1       only with ``"tokens"``: how many ids ``utterance`` holds (0..L)
    ``speaker``        m       only with ``"tokens"``: who said it, one-hot over ``informant_0 ..
                               informant_{m-1}`` (0s before any utterance)
    ``landmarks``      M C     only with ``"tokens"``: per cell, the first ``M = 4`` ids of the names
                               of its landmarks (aliases left out), 0-padded; 0s where none stands
    ``others``         C       only with several robots: 1 where another robot still in the episode
                               stands
    ``sensed``         3 C     only when the scenario has sensing (``sensing_radius``): the ground
                               truth sensed this step, in channels hazard, victim, safe place (0
                               outside the sensing window); the same as the ``sensed`` grid of
                               ``"dict"``
    ``map``            (2+K)C  only when the scenario has ``map_view``: the ``map`` grid of
                               ``"dict"``, channel by channel (ditch, victim, the information points
                               in order)
    =================  ======  ======================================================================

    Every value is in [0, 1] but the token ids (0 .. vocabulary size - 1, 30521) and
    ``utterance_len`` (0 .. L): the Box's ``high`` says so per element.

    With one robot, no sensing and no language that is ``C + K + V`` numbers; ``SAR-v0``'s
    observation is exactly robot_0's ``"box"`` vector.

Language (``language=``)
    ``"none"`` (default), ``"oracle"``, ``"embedded"`` or ``"ollama"`` (see
    `sar_pz.observation.Grounder`): at the end of every cycle each robot's heard utterance is
    grounded into facts (by an extractor once per speaker and text) and written into its ``told``
    channels of the vector; in ``"dict"`` mode the facts go to ``infos["facts"]`` instead.
    ``"oracle"`` reads what the informant literally said, which only scripted informants tell
    (`record_facts`): use it with `sar_pz.sar_v0.scripted_env` and its parallel form.
    ``"tokens"`` (numeric modes only, the ``language`` extra) grounds nothing: the robot gets no
    facts and no ``told`` block, only the words, as the token ids of the ``utterance`` blocks,
    and the landmarks' names per cell, for agents that learn to read (`sar_pz.observation.WordTokens`).

Several robots
    Each robot collects the information types itself (the ordered space is per robot) and asks
    the informants itself; every informant's utterance is heard by every robot still running,
    whichever robot asked. Victims are shared: a victim saved by one robot is saved for all
    (``victims_saved``), and a later ``save`` there is wrong. ``episode_end="all"`` (default): a
    robot that enters a ditch leaves the episode; the others go on until every victim is saved, no
    robot is left or the step limit. ``"any"``: the first robot that enters a ditch ends every
    agent's episode at the end of that cycle, as a team failure (every agent *terminated*), so a
    single-policy loop that resets when its agent is done never meets a dead robot mid-episode.
    ``reward_sharing="individual"`` (default): each robot earns its own rewards. ``"team"``:
    every robot still running in a cycle receives the sum of what all robots earned in that
    cycle (timeouts included), the cooperative setting.

Infos
    Robots: ``event`` (move, collect, wrong, ditch, save), ``collisions`` and ``hazard_entries``
    (episode totals), ``action_mask``, ``milestones`` (`sar_pz.milestones`: name -> bool, reached
    so far in the episode; in the numeric modes the same values as an int8 array in the order of
    `sar_pz.milestones.milestone_names`, since TorchRL stacks infos into tensors); with a language in ``"dict"`` mode, ``facts``; with
    ``expert_advice=True``, ``expert_action`` (`sar_pz.expert`). With several robots, the
    milestones, masks and expert actions of every robot are brought up to date at the end of each
    cycle (what a later robot did in the cycle counts). The
    robots-only forms (scripted informants) add ``ground_truth`` in ``"dict"`` mode: who said
    what in the cycle and the facts it literally expressed (`sar_pz.wrappers`).
    Informants: ``{}``.

PettingZoo's ``max_cycles_test``
    It plays ``max_cycles=4`` cycles of unseeded random actions and expects the episode to last
    all 4. Here a robot entering a ditch ends its episode and, once no robot is left, everyone's
    (informants have nobody to talk to), so the test passes on every run only on maps where no
    robot can die or finish within 4 cycles. The paper map is not one: its start (4, 1) is beside
    the ditch (5, 1): 23 of 60 unseeded runs failed there when measured. The suite runs it on
    maps where no robot can die in 4 cycles (`tests/test_env_api.py`).
"""

from __future__ import annotations

import string
from collections import deque
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import AECEnv

from informants import MAX_UTTERANCE
from sar_pz import scenarios
from sar_pz.milestones import Milestones
from sar_pz.scenarios.model import FACT_CATEGORIES
from sar_pz.observation import (
    GROUNDED_MODES,
    LANGUAGE_MODES,
    OBSERVATION_MODES,
    Grounder,
    VectorLayout,
    apply_facts,
    check_mode,
    informant_knowledge,
    map_grid,
)
from sar_pz.world import EV_DITCH, EVENTS, N_ACTIONS, SENSE_SAFE, SENSE_UNSEEN, World, episode_end, transition

CHARSET = string.printable
_CHARSET_SET = frozenset(CHARSET)
_SILENCE = ("", 0)
INFORMANT_OBS_KEYS = ("hazards", "victims", "safe_places", "asked", "time", "position", "robot_positions")
REWARD_SHARING = ("individual", "team")
EPISODE_ENDS = ("all", "any")


def text_space() -> spaces.Text:
    """The space of utterances: 0..MAX_UTTERANCE printable characters."""
    return spaces.Text(max_length=MAX_UTTERANCE, min_length=0, charset=CHARSET)


class raw_env(AECEnv):
    """A SAR robot (or several) and civilian informants in one world. See the module docstring
    and `sar_pz.world` for the rules. Keyword arguments: `scenario` (a built-in name, a JSON path
    or a `Scenario`), `reward` ("dense" or "sparse"), `max_cycles` (default: the scenario's),
    `render_mode` ("ansi", "rgb_array", "human": drawn after reset and every completed cycle,
    in a window where a display exists, else in the terminal; see `sar_pz.human`),
    `observation` ("dict", "vector", "box"),
    `language` ("none", "oracle", "embedded", "ollama", "tokens"; `extractor` shares a built extractor,
    `extractor_options` configures a new one), `reward_sharing` ("individual", "team"),
    `episode_end` ("all", "any": one robot's ditch ends everyone's episode), `ditch_reward`
    ("scenario", "below_limit": see `sar_pz.world`) and `expert_advice` (True: every robot's infos
    carry ``expert_action``, `sar_pz.expert`'s action for it)."""

    metadata = {
        "name": "sar_v0",
        "render_modes": ["ansi", "rgb_array", "human"],
        "is_parallelizable": True,
        "render_fps": 4,
    }

    def __init__(self, scenario: scenarios.ScenarioLike = "paper", reward: str = "dense",
                 max_cycles: int | None = None, render_mode: str | None = None, observation: str = "dict",
                 language: str = "none", reward_sharing: str = "individual", extractor: Any = None,
                 extractor_options: dict | None = None, episode_end: str = "all",
                 ditch_reward: str = "scenario", expert_advice: bool = False) -> None:
        super().__init__()
        if not isinstance(expert_advice, bool):
            raise ValueError(f"expert_advice must be True or False, got {expert_advice!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.observation_mode = check_mode("observation", observation, OBSERVATION_MODES)
        self.language = check_mode("language", language, LANGUAGE_MODES)
        self.reward_sharing = check_mode("reward_sharing", reward_sharing, REWARD_SHARING)
        self._team = reward_sharing == "team"
        self.episode_end_mode = check_mode("episode_end", episode_end, EPISODE_ENDS)
        self._any_ends = episode_end == "any"
        self.scenario = scenarios.load(scenario)
        self.world = World(self.scenario, reward, max_cycles, ditch_reward=ditch_reward)
        self.reward_mode = reward
        self.max_cycles = self.world.max_cycles
        self.render_mode = render_mode
        self._human: Any = None  # the render_mode="human" view, made at the first frame
        sc = self.scenario
        self.n_robots, self.n_informants = sc.n_robots, sc.n_informants
        self.robots = [f"robot_{i}" for i in range(self.n_robots)]
        self.informant_agents = [f"informant_{j}" for j in range(self.n_informants)]
        self.possible_agents = self.robots + self.informant_agents
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        if language == "tokens" and observation == "dict":
            raise ValueError("language='tokens' gives the words as token ids in a numeric observation: use "
                             "observation='vector' or 'box' (the 'dict' form has the text itself, 'utterance')")
        self._grounder = (Grounder(self.scenario, language, extractor, extractor_options)
                          if language in GROUNDED_MODES else None)
        self.layout = (VectorLayout(self.world, self.n_robots, told=language in GROUNDED_MODES,
                                    words=language == "tokens")
                       if observation != "dict" else None)
        self._build_spaces()
        self._knowledge = informant_knowledge(sc)
        self._milestones = Milestones(sc)
        self._expert = None
        if expert_advice:
            from sar_pz.expert import Expert

            self._expert = Expert(self.world)
        self._nobody_asked = np.zeros(self.n_robots, np.int8)
        self._nobody_asked.flags.writeable = False
        self._clock = [np.array([c], np.int64) for c in range(self.max_cycles + 1)]  # informants' "time"
        for clock in self._clock:
            clock.flags.writeable = False
        self._positions: tuple = ((), None)
        # the robots' "information" for each count of pieces held, and "victims_saved" per saved mask
        self._information_obs = [np.array([1] * held + [0] * (self.world.n_held - 1 - held), np.int8)
                                 for held in range(self.world.n_held)]
        self._saved_obs: dict[int, np.ndarray] = {}
        self.agents: list[str] = []

    # -- spaces -----------------------------------------------------------------------------
    def _build_spaces(self) -> None:
        sc = self.scenario
        self._map_grid = map_grid(sc)
        K, V = len(sc.info_order), len(sc.victims)
        grid = [sc.rows, sc.cols]
        mask_space = spaces.Box(0, 1, (N_ACTIONS,), np.int8)
        robot_obs: spaces.Space = spaces.Dict({
            "position": spaces.MultiDiscrete(grid),
            **({"information": spaces.MultiBinary(K)} if K else {}),
            "victims_saved": spaces.MultiBinary(V),
            "action_mask": spaces.Box(0, 1, (N_ACTIONS,), np.int8),
            "utterance": text_space(),
            "speaker": spaces.Discrete(self.n_informants + 1),
            **({"sensed": spaces.Box(SENSE_UNSEEN, SENSE_SAFE, (sc.rows, sc.cols), np.int8)}
               if sc.sensing_radius is not None else {}),
            **({"map": spaces.Box(0, 1, self._map_grid.shape, np.int8)} if sc.map_view else {}),
        })
        if self.observation_mode == "vector":
            robot_obs = spaces.Dict({"observation": self.layout.space(), "action_mask": mask_space})
        elif self.observation_mode == "box":
            robot_obs = self.layout.space()
        self._sensed_cache: dict[int, np.ndarray] = {}
        informant_obs = spaces.Dict({
            "hazards": spaces.MultiBinary(grid),
            "victims": spaces.MultiBinary(grid),
            "safe_places": spaces.MultiBinary(grid),
            "asked": spaces.MultiBinary(self.n_robots),
            "time": spaces.Box(0, self.max_cycles, (1,), np.int64),
            "position": spaces.MultiDiscrete(grid),
            "robot_positions": spaces.MultiDiscrete(np.array([grid] * self.n_robots)),
        })
        self.observation_spaces = {}
        self.action_spaces = {}
        for agent in self.robots:
            self.observation_spaces[agent] = robot_obs if agent == self.robots[0] else _copy_space(robot_obs)
            self.action_spaces[agent] = spaces.Discrete(N_ACTIONS)
        for agent in self.informant_agents:
            self.observation_spaces[agent] = _copy_space(informant_obs)
            self.action_spaces[agent] = text_space()

    def observation_space(self, agent: str) -> spaces.Space:
        try:
            return self.observation_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    def action_space(self, agent: str) -> spaces.Space:
        try:
            return self.action_spaces[agent]
        except KeyError:
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}") from None

    # -- episode ----------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        if seed is not None or not hasattr(self, "np_random_seed"):
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        self.agents = self.possible_agents[:]
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        self.states = self.world.start_states()
        self.saved = 0
        self.cycle = 0
        self.alive = [True] * self.n_robots
        self._ending: set[str] = set()
        self._saved_before = 0
        self.collisions = [0] * self.n_robots
        self.hazard_entries = [0] * self.n_robots
        self.events = ["move"] * self.n_robots
        self._event_codes = [0] * self.n_robots
        self.heard_facts: list[list[dict]] = [[] for _ in range(self.n_robots)]
        self._said: dict[tuple[int, str], list[dict]] = {}
        self.told = (np.zeros((self.n_robots, self.layout.blocks["told"][1] - self.layout.blocks["told"][0]),
                              np.float32) if self.layout is not None and "told" in self.layout.blocks else None)
        self.words = (np.zeros((self.n_robots, self.layout.words_size), np.float32)
                      if self.layout is not None and self.layout.tokens is not None else None)
        self._queues: list[deque] = [deque() for _ in range(self.n_robots)]
        self.heard: list[tuple[str, int]] = [_SILENCE] * self.n_robots
        self._asked = [[0] * self.n_robots for _ in range(self.n_informants)]
        self.spoken: list[str] = [""] * self.n_informants
        self.revealed: dict[str, set] = {c: set() for c in FACT_CATEGORIES}
        for i, agent in enumerate(self.robots):
            self.infos[agent] = self._robot_info(i)
        self._turn = 0
        self._deaths = False  # set once any agent is terminated or truncated
        self.agent_selection = self.possible_agents[0]
        self._skip_agent_selection = None
        if self.render_mode == "human":
            self.render()

    def observe(self, agent: str) -> dict[str, Any]:
        i = self._index[agent]
        if i < self.n_robots:
            return self._observe_robot(i)
        return self._observe_informant(i - self.n_robots)

    def _observe_robot(self, i: int) -> Any:
        if self.layout is not None:
            vec = self.layout.vector(i, self.states, self.saved, self.alive, self.told, self.words)
            if self.observation_mode == "box":
                return vec
            return {"observation": vec, "action_mask": self.world.action_mask(self.states[i], self.saved).copy()}
        w = self.world
        cell, held = divmod(self.states[i], w.n_held)
        saved = self._saved_obs.get(self.saved)
        if saved is None:
            saved = self._saved_obs[self.saved] = np.array([(self.saved >> v) & 1 for v in range(w.n_victims)],
                                                           np.int8)
        text, speaker = self.heard[i]
        obs = {
            "position": np.array(divmod(cell, w.cols), np.int64),
            "information": self._information_obs[held].copy(),
            "victims_saved": saved.copy(),
            "action_mask": w.action_mask(self.states[i], self.saved).copy(),
            "utterance": text,
            "speaker": speaker,
        }
        if w.n_held == 1:  # no information types: no "information" entry
            del obs["information"]
        if w.sensing_radius is not None:
            obs["sensed"] = self.sensed_grid(cell).copy()
        if self.scenario.map_view:
            obs["map"] = self._map_grid.copy()
        return obs

    def sensed_grid(self, cell: int) -> np.ndarray:
        """The ``sensed`` grid of a robot on flat cell `cell` (shared, read-only: copy to change)."""
        grid = self._sensed_cache.get(cell)
        if grid is None:
            w = self.world
            idx, codes = w.sensed(cell)
            grid = np.full(w.n_cells, SENSE_UNSEEN, np.int8)
            grid[idx] = codes
            grid = grid.reshape(w.rows, w.cols)
            grid.flags.writeable = False
            self._sensed_cache[cell] = grid
        return grid

    def _observe_informant(self, j: int) -> dict[str, Any]:
        known = self._knowledge[j]
        return {"hazards": known["hazards"], "victims": known["victims"], "safe_places": known["safe_places"],
                "asked": self._asked_obs(j), "time": self._clock[min(self.cycle, self.max_cycles)],
                "position": known["position"], "robot_positions": self._robot_positions()}

    def informant_obs_item(self, j: int, key: str) -> Any:
        """One entry of informant `j`'s observation (scripts read them lazily)."""
        if key == "asked":
            return self._asked_obs(j)
        if key == "time":
            return self._clock[min(self.cycle, self.max_cycles)]
        if key == "robot_positions":
            return self._robot_positions()
        return self._knowledge[j][key]

    def _asked_obs(self, j: int) -> np.ndarray:
        """Which robots asked informant `j` this cycle (a shared read-only zero array when none did)."""
        asked = self._asked[j]
        return np.array(asked, np.int8) if 1 in asked else self._nobody_asked

    def _robot_positions(self) -> np.ndarray:
        """The robots' cells, (n_robots, 2): one read-only array shared until a robot moves."""
        states = tuple(self.states)
        if states != self._positions[0]:
            w = self.world
            grid = np.array([divmod(s // w.n_held, w.cols) for s in states], np.int64)
            grid.flags.writeable = False
            self._positions = (states, grid)
        return self._positions[1]

    def robot_position(self, i: int) -> tuple[int, int]:
        """The cell of robot `i`."""
        return divmod(self.states[i] // self.world.n_held, self.world.cols)

    def _robot_info(self, i: int) -> dict[str, Any]:
        mode = self.observation_mode
        milestones = self._milestones.of(self.states[i] % self.world.n_held, self.saved, self.collisions[i] > 0,
                                         as_array=mode != "dict")
        if mode == "dict" and self._grounder is None and self._expert is None:  # the common case, kept lean
            return {"event": self.events[i], "collisions": self.collisions[i],
                    "hazard_entries": self.hazard_entries[i],
                    "action_mask": self.world.action_mask(self.states[i], self.saved).copy(),
                    "milestones": milestones}
        info: dict[str, Any] = {
            "event": self.events[i] if mode == "dict" else self._event_codes[i],
            "collisions": self.collisions[i],
            "hazard_entries": self.hazard_entries[i],
            "milestones": milestones,
        }
        if mode != "vector":
            info["action_mask"] = self.world.action_mask(self.states[i], self.saved).copy()
        if mode == "dict" and self._grounder is not None:
            info["facts"] = self.heard_facts[i]
        if self._expert is not None:
            info["expert_action"] = self.expert_action(i)
        return info

    def milestones(self, i: int) -> dict[str, bool]:
        """Robot `i`'s milestones now, as a dict (whatever the observation mode)."""
        return self._milestones.of(self.states[i] % self.world.n_held, self.saved, self.collisions[i] > 0)

    def expert_action(self, i: int) -> int:
        """The expert's action for robot `i` in the current state (`sar_pz.expert`; with several
        robots, the team plan's). Needs ``expert_advice=True``."""
        if self._expert is None:
            raise RuntimeError("expert_action needs the env made with expert_advice=True")
        if self.n_robots == 1:
            return self._expert.action(self.states[0], self.saved)
        return self._expert.actions(self.states, self.saved, self.alive)[i]

    def step(self, action: Any) -> None:
        if not self.agents:  # never reset, or every agent done (the order-enforcing wrapper warns)
            raise RuntimeError("step() called with no agents left: the episode is over (or reset() was never "
                               "called); call reset() first")
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self._cumulative_rewards[agent] = 0.0
        rewards = self.rewards
        for a in rewards:  # AECEnv._clear_rewards, inline
            rewards[a] = 0
        i = self._index[agent]
        if i < self.n_robots:
            self._robot_step(i, action)
        else:
            self._informant_step(i - self.n_robots, action)
        self._advance()
        cumulative = self._cumulative_rewards
        for a, r in rewards.items():  # AECEnv._accumulate_rewards (adding 0 changes nothing)
            if r:
                cumulative[a] += r
        if self._deaths:  # someone is done since the last reset: select the dead first
            self._deads_step_first()

    def _robot_step(self, i: int, action: Any) -> None:
        a = _robot_action(self.robots[i], action)
        t = self.world.lists
        s, ev, r, saved, entered, collided, asked = transition(t, self.states[i], a, self.saved)
        self.states[i], self.saved = s, saved
        self.events[i] = EVENTS[ev]
        self._event_codes[i] = ev
        self.collisions[i] += collided
        self.hazard_entries[i] += entered
        if asked:
            self._asked[asked - 1][i] = 1
        if self._team:
            for robot in self.robots:
                if robot in self.rewards and not (self.terminations[robot] or self.truncations[robot]):
                    self.rewards[robot] += r
        else:
            self.rewards[self.robots[i]] += r
        terminated, _ = episode_end(t, ev, saved, self.cycle + 1)
        if terminated:
            self.alive[i] = ev != EV_DITCH
            self._ending.add(self.robots[i])
        self.infos[self.robots[i]] = self._robot_info(i)

    def _informant_step(self, j: int, action: Any) -> None:
        text = "" if isinstance(action, str) and not action else _utterance(self.informant_agents[j], action)
        self.spoken[j] = text
        if 1 in self._asked[j]:
            self._asked[j] = [0] * self.n_robots
        if text:
            for i in range(self.n_robots):
                if self.alive[i]:
                    self._queues[i].append((text, j + 1))

    def _advance(self) -> None:
        """Select the next live agent; at the end of a cycle deliver utterances and apply the
        step limit."""
        order = self.possible_agents
        terms, truncs = self.terminations, self.truncations
        for k in range(self._turn + 1, len(order)):
            agent = order[k]
            if agent in terms and not (terms[agent] or truncs[agent]):
                self._turn = k
                self.agent_selection = agent
                return
        self._end_cycle()
        for k, agent in enumerate(order):
            if agent in terms:
                self._turn = k
                self.agent_selection = agent
                if not (terms[agent] or truncs[agent]):
                    return
        # Nobody is live: keep the selection on a remaining agent for its dead step.
        for k, agent in enumerate(order):
            if agent in self.terminations:
                self._turn, self.agent_selection = k, agent
                return

    def _end_cycle(self) -> None:
        """Deaths happen here, at the end of a cycle (as PettingZoo's parallel form requires):
        robots that entered a ditch, everyone once every victim is saved or no robot is left (or,
        with ``episode_end="any"``, once any robot entered a ditch), everyone still running at
        the step limit (robots also earn the timeout reward)."""
        self.cycle += 1
        for i, queue in enumerate(self._queues):
            self.heard[i] = queue.popleft() if queue else _SILENCE
        if self._grounder is not None:
            self._ground_heard()
        if self.words is not None:
            for i, (text, speaker) in enumerate(self.heard):
                if text:
                    self.layout.hear(self.words[i], text, speaker)
        if self.render_mode == "human":  # drawn once per completed cycle, as PettingZoo's envs do
            self.render()
        t = self.world.lists
        if self.n_robots > 1 and (self.saved != self._saved_before or self._expert is not None):
            # what robots later in the cycle did changes the infos of those that acted before them: the
            # saved victims of "useful" masks and milestones, and the expert's team plan
            self._refresh_robot_infos()
        self._saved_before = self.saved
        lost = not all(self.alive) if self._any_ends else not any(self.alive)
        everyone = self.saved == t.all_saved or lost
        _, truncated = episode_end(t, 0, self.saved, self.cycle)
        if not (everyone or truncated or self._ending):
            return
        self._deaths = True
        running = [a for a in self.robots if a in self.terminations
                   and not (self.terminations[a] or self.truncations[a])] if self._team else []
        timeouts = 0
        for agent in self.agents:
            if self.terminations[agent] or self.truncations[agent]:
                continue
            if everyone or agent in self._ending:
                self.terminations[agent] = True
                continue
            if truncated:
                self.truncations[agent] = True
                if self._index[agent] < self.n_robots:
                    timeouts += 1
                    if not self._team:
                        self.rewards[agent] += t.timeout_reward
        if self._team and timeouts:
            for robot in running:  # every robot that ran this cycle shares the timeouts
                self.rewards[robot] += timeouts * t.timeout_reward
        self._ending.clear()

    def _refresh_robot_infos(self) -> None:
        """Rebuild the infos of every robot still in the episode from the state at the end of the
        cycle (keeping what only its own step knows: event, facts)."""
        for i, robot in enumerate(self.robots):
            info = self.infos.get(robot)
            if not info:
                continue
            if "action_mask" in info:
                info["action_mask"] = self.world.action_mask(self.states[i], self.saved).copy()
            info["milestones"] = self._milestones.of(self.states[i] % self.world.n_held, self.saved,
                                                     self.collisions[i] > 0, as_array=self.observation_mode != "dict")
            if self._expert is not None:
                info["expert_action"] = self.expert_action(i)

    def _ground_heard(self) -> None:
        """Ground what each robot heard this cycle; write it into its ``told`` channels (numeric
        modes) or its ``infos["facts"]`` (dict mode)."""
        cols = self.world.cols
        for i, (text, speaker) in enumerate(self.heard):
            facts = self._grounder.ground(speaker, text, self._said.get((speaker, text))) if text else []
            self.heard_facts[i] = facts
            if facts and self.told is not None:
                apply_facts(self.told[i], facts, cols)
            robot = self.robots[i]
            if self.observation_mode == "dict" and self.infos.get(robot):
                self.infos[robot]["facts"] = facts

    def record_facts(self, speaker: int, facts: list[dict], text: str | None = None) -> None:
        """Note the facts informant `speaker` literally expressed (ground truth of what was said,
        shown by `render`; with `text`, also what ``language="oracle"`` grounds that utterance
        into). Called by wrappers that know them, such as the scripted-informant wrapper, before
        the utterance is heard."""
        if text:
            self._said[(speaker + 1, text)] = facts
        for fact in facts:
            if fact.get("category") in self.revealed:
                self.revealed[fact["category"]].add(tuple(fact["cell"]))

    # -- rendering --------------------------------------------------------------------------
    def frame(self, show_truth: bool = False) -> Any:
        """The current state as a `sar_pz.render.Frame`."""
        from sar_pz.render import Frame

        text, speaker = next(((t, s) for t, s in self.heard if t), ("", 0))
        return Frame(
            scenario=self.scenario,
            robots=[self.robot_position(i) for i in range(self.n_robots)],
            robots_alive=list(self.alive),
            held=[s % self.world.n_held for s in self.states],
            saved=[bool((self.saved >> v) & 1) for v in range(self.world.n_victims)],
            revealed_hazards=set(self.revealed["hazard"]),
            revealed_pois=set(self.revealed["poi"]),
            revealed_victims=set(self.revealed["victim"]),
            cycle=self.cycle,
            utterance=text,
            speaker=f"informant_{speaker - 1}" if speaker else "",
            show_truth=show_truth,
        )

    def render(self) -> Any:
        if self.render_mode is None:
            import gymnasium

            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='ansi' or 'rgb_array'.")
            return None
        if not hasattr(self, "states"):
            raise RuntimeError("call reset() before render()")
        from sar_pz import render

        if self.render_mode == "rgb_array":
            return render.render_rgb(self.frame())
        if self.render_mode == "human":
            if self._human is None:
                from sar_pz.human import HumanView

                self._human = HumanView(self.metadata["render_fps"])
            self._human.draw(self.frame())
            return None
        return render.render_ansi(self.frame())

    def close(self) -> None:
        """Close the ``render_mode="human"`` window, if one is open."""
        if self._human is not None:
            self._human.close()
            self._human = None


def _copy_space(space: spaces.Dict) -> spaces.Dict:
    """An equal but distinct Dict space (each agent owns its space object)."""
    import copy

    return copy.deepcopy(space)


def _robot_action(agent: str, action: Any) -> int:
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        a = int(action)
    elif isinstance(action, np.ndarray) and action.shape in ((), (1,)) and np.issubdtype(action.dtype, np.integer):
        a = int(action.reshape(-1)[0])
    else:
        raise TypeError(f"{agent}: action must be an integer in 0..{N_ACTIONS - 1}, got {action!r}")
    if not 0 <= a < N_ACTIONS:
        raise ValueError(f"{agent}: action {a} is outside Discrete({N_ACTIONS})")
    return a


def _utterance(agent: str, action: Any) -> str:
    if not isinstance(action, str):
        raise TypeError(f"{agent}: an informant's action is a string (its utterance, '' for silence), got {type(action).__name__}")
    if len(action) > MAX_UTTERANCE:
        raise ValueError(f"{agent}: utterance of {len(action)} characters is longer than {MAX_UTTERANCE}")
    if not _CHARSET_SET.issuperset(action):
        bad = next(c for c in action if c not in _CHARSET_SET)
        raise ValueError(f"{agent}: utterance contains {bad!r}, outside the printable characters of the Text space")
    return action
