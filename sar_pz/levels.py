"""Levels: a ladder of SAR tasks, each adding one factor to the one below it, up to the paper's map.

>>> import gymnasium as gym, sar_pz
>>> env = gym.make("sar_pz/Ordered-v0", size=10, map_seed="train")
>>> import pettingzoo
>>> team = pettingzoo.make("parallel", "sar_pz/Ditches-v0", n_robots=3)

========  ============================================================================  ===============
level     what it adds (to the level above it)                                          sizes
========  ============================================================================  ===============
Rescue    walk to the victim shown on the map and save it                               7, 10, 14, 20
Collect   one information type (X) to collect first, at a point shown on the map        7, 10, 14, 20
Ordered   three types, X -> Y -> Z, in that order                                       7, 10, 14, 20
Ditches   ditches (15% of the cells off the guaranteed route); a ditch ends the episode 7, 10, 14, 20
Hazards   hazards (8% of the cells, -10 each time the robot enters one), told as facts  7, 10, 14, 20
          by the Z informant (``language="oracle"``)
Words     the same hazards known only from the informants' words, grounded by the       7, 10, 14, 20
          offline extractor (``language="embedded"``, the ``language`` extra)
Paper     the paper's map and rules: no map view, all 14 actions allowed (each wrong    7
          one costs -5), hazards without a penalty, the paper's ditch reward
========  ============================================================================  ===============

Every generated level (all but Paper) shows the robot the map (``map_view``: ditches, information
points, victims; never hazards), masks the actions that would be wrong (``action_mask:
"useful"``), uses the paper's dense reward table with ``ditch_reward="below_limit"``, and one
victim. Its step limit is fixed per size, ``(K + 1) (2 (size - 1) + 1) + 2 size`` for ``K``
information types: the longest Manhattan tour of any of its maps (every generated map has a
ditch-free Manhattan-shortest route) plus ``2 size`` cycles of slack, so every map of a level and
size is solvable in time and returns are comparable across maps.

Maps: ``map_seed`` is an int (that map, `Level.scenario`) or ``"train"`` / ``"test"``: a map drawn
at each reset from that split, by the reset's seed (``reset(seed=s)`` always draws the same map;
unseeded resets continue the sequence). The splits are disjoint: `TRAIN_SEEDS` and `TEST_SEEDS`.
Paper is one fixed map: its train and test splits are both ``[0]``.

Registered ids (``import sar_pz`` registers them): ``sar_pz/<Level>-v0`` with Gymnasium (one
robot: `LevelEnv`, the observation of ``sar_pz/SAR-v0``) and with PettingZoo's ``"aec"`` and
``"parallel"`` registries (robots only, informants scripted; ``n_robots=`` 1-4, Paper 1;
``observation="vector"`` by default); ``gymnasium.make_vec(id, n, vectorization_mode=
"vector_entry_point")`` is the native vector env (`vector_env`), every world drawing its maps
as `LevelEnv` does. Every id takes ``size=`` (default: the smallest),
``map_seed=`` (default ``"train"``) and the keyword arguments of the env it wraps (``reward``,
``language``, ``expert_advice``, ``render_mode``, ...: `sar_pz.env.raw_env`), and two level
options for the informants' wording (`worded`): ``phrasing=`` ``"all"`` (default), ``"train"``
or ``"test"`` (the held-out split of `informants.phrasing`), ``references=`` (the ways the
witnesses name places, e.g. ``["coords"]``) and ``decoys=True`` (the Y seat a ``decoy`` of Z).
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from pettingzoo import AECEnv, ParallelEnv

from sar_pz import scenarios

TRAIN_SEEDS = range(0, 1000)
TEST_SEEDS = range(1_000_000, 1_000_100)
SPLITS = ("train", "test")
MAX_LEVEL_ROBOTS = 4
MAP_CACHE = 32  # compiled maps (inner envs) kept per env object


@dataclass(frozen=True)
class Level:
    """One rung of the ladder: how its maps are made and which env options it sets."""

    name: str
    skills: tuple[str, ...]  # what it adds to the level below
    description: str
    sizes: tuple[int, ...] = (7, 10, 14, 20)
    n_types: int = 3
    ditch_density: float = 0.0
    hazard_density: float = 0.0
    hazard_penalty: float = 0.0
    language: str = "none"
    fixed: str | None = None  # a built-in scenario: one fixed map (the paper)
    ditch_reward: str = "below_limit"

    @property
    def ids(self) -> list[str]:
        """The registered id (the same string in Gymnasium's and PettingZoo's registries)."""
        return [f"sar_pz/{self.name}-v0"]

    @property
    def train_seeds(self) -> list[int]:
        return [0] if self.fixed else list(TRAIN_SEEDS)

    @property
    def test_seeds(self) -> list[int]:
        return [0] if self.fixed else list(TEST_SEEDS)

    @property
    def max_robots(self) -> int:
        return 1 if self.fixed else MAX_LEVEL_ROBOTS

    def max_cycles(self, size: int) -> int:
        """The step limit at `size` (see the module docstring)."""
        return (self.n_types + 1) * (2 * (size - 1) + 1) + 2 * size

    def scenario(self, size: int | None = None, map_seed: int = 0, n_robots: int = 1) -> scenarios.Scenario:
        """The map `map_seed` of this level at `size` (default: the smallest) with `n_robots` robots."""
        size = self.check_size(size)
        if isinstance(map_seed, bool) or not isinstance(map_seed, (int, np.integer)):
            raise ValueError(f"{self.name}: map_seed must be an integer here, got {map_seed!r}")
        if isinstance(n_robots, bool) or not isinstance(n_robots, (int, np.integer)) \
                or not 1 <= n_robots <= self.max_robots:
            raise ValueError(f"{self.name}: n_robots must be in 1..{self.max_robots}, got {n_robots!r}")
        if self.fixed:
            if map_seed != 0:
                raise ValueError(f"{self.name} is one fixed map: map_seed must be 0 (or 'train' / 'test')")
            return scenarios.load(self.fixed)
        sc = scenarios.generate(size, size, seed=int(map_seed), n_victims=1, n_informants=self.n_types,
                                n_robots=int(n_robots), ditch_density=self.ditch_density,
                                hazard_density=self.hazard_density,
                                safe_density=0.03 if self.n_types >= 2 else 0.0,
                                max_cycles=self.max_cycles(size), name=f"{self.name}-{size}-s{int(map_seed)}")
        return dataclasses.replace(sc, hazard_penalty=float(self.hazard_penalty), action_mask="useful", map_view=True)

    def check_size(self, size: Any) -> int:
        if size is None:
            return self.sizes[0]
        if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or int(size) not in self.sizes:
            raise ValueError(f"{self.name}: size must be one of {', '.join(map(str, self.sizes))}, got {size!r}")
        return int(size)

    def seeds(self, split: str) -> list[int]:
        """The map seeds of ``"train"`` or ``"test"``."""
        if split not in SPLITS:
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        return self.train_seeds if split == "train" else self.test_seeds

    def as_dict(self) -> dict[str, Any]:
        """The entry of ``sar-pz levels --format json``."""
        return {"name": self.name, "ids": self.ids, "skills": list(self.skills), "sizes": list(self.sizes),
                "train_seeds": self.train_seeds, "test_seeds": self.test_seeds,
                "description": self.description, "n_robots": [1, self.max_robots],
                "language": self.language, "max_cycles": {str(s): self.max_cycles(s) for s in self.sizes}
                if not self.fixed else {"7": scenarios.load(self.fixed).max_cycles}}


LEVELS: tuple[Level, ...] = (
    Level("Rescue", ("navigate to a victim shown on the map", "save"),
          "Walk to the victim shown on the map and save it.", n_types=0),
    Level("Collect", ("collect one information type first",),
          "Collect information X at its point, then save the victim.", n_types=1),
    Level("Ordered", ("collect three types in the prescribed order",),
          "Collect X, then Y, then Z, then save the victim.", n_types=3),
    Level("Ditches", ("avoid ditches",),
          "Ordered, with ditches off the guaranteed route: entering one ends the episode.",
          n_types=3, ditch_density=0.15),
    Level("Hazards", ("avoid hazards told as facts",),
          "Ditches, with hazards (-10 per entry) that the Z informant tells as facts (language='oracle').",
          n_types=3, ditch_density=0.15, hazard_density=0.08, hazard_penalty=-10.0, language="oracle"),
    Level("Words", ("ground the informants' words",),
          "Hazards known only from what the informants say, grounded by the offline extractor "
          "(language='embedded').",
          n_types=3, ditch_density=0.15, hazard_density=0.08, hazard_penalty=-10.0, language="embedded"),
    Level("Paper", ("one fixed map without a map view", "all 14 actions allowed"),
          "The paper's 7 x 7 map and rules (Panagopoulos et al. 2024): the hardest rung.",
          sizes=(7,), fixed="paper", language="embedded", ditch_reward="scenario"),
)
_BY_NAME = {lv.name: lv for lv in LEVELS}


def get(name: str | Level) -> Level:
    """A level by name (``"Ordered"``) or id (``"sar_pz/Ordered-v0"``)."""
    if isinstance(name, Level):
        return name
    key = str(name).removeprefix("sar_pz/").removesuffix("-v0")
    if key not in _BY_NAME:
        raise ValueError(f"unknown level {name!r}; levels: {', '.join(_BY_NAME)}")
    return _BY_NAME[key]


def names() -> list[str]:
    return [lv.name for lv in LEVELS]


def as_json() -> list[dict[str, Any]]:
    """Every level as ``sar-pz levels --format json`` lists it."""
    return [lv.as_dict() for lv in LEVELS]


def draw_map(pool: list[int], rng: np.random.Generator, seed: int | None) -> tuple[np.random.Generator, int, int]:
    """One reset's map: ``(rng, map seed, seed of the episode)``. A seeded reset starts `rng` anew
    from `seed` (so ``reset(seed=s)`` always draws the same map) and its episode keeps `seed`;
    an unseeded one continues `rng`, which gives the episode's seed, then the map."""
    if seed is not None:
        rng, episode = np.random.default_rng(seed), int(seed)
    else:
        episode = int(rng.integers(2**62))
    return rng, (pool[int(rng.integers(len(pool)))] if len(pool) > 1 else pool[0]), episode


class MapSource:
    """Where a level env's maps come from: one map (an int `map_seed`) or a split drawn at each
    reset from the reset's seed. `env_for` builds (and caches) the inner env of a map."""

    def __init__(self, level: Level, size: int | None, map_seed: Any, n_robots: int,
                 make: Callable[[scenarios.Scenario], Any], phrasing: str = "all", decoys: bool = False,
                 references: Any = None) -> None:
        self.level, self.size, self.n_robots, self._make = level, level.check_size(size), n_robots, make
        self.phrasing, self.decoys = check_wording(phrasing, decoys)
        self.references = None if references is None else list(references)
        if isinstance(map_seed, str) and map_seed in SPLITS:
            self.pool = level.seeds(map_seed)
        elif isinstance(map_seed, (int, np.integer)) and not isinstance(map_seed, bool) and map_seed >= 0:
            self.pool = [int(map_seed)]
        else:
            raise ValueError(f"map_seed must be a non-negative integer, 'train' or 'test', got {map_seed!r}")
        self.map_seed_option = map_seed
        self._envs: OrderedDict[int, Any] = OrderedDict()
        self._rng = np.random.default_rng()

    def draw(self, seed: int | None) -> tuple[int, int]:
        """``(map seed, seed for the inner env's reset)`` of a reset with `seed` (`draw_map`)."""
        self._rng, map_seed, inner = draw_map(self.pool, self._rng, seed)
        return map_seed, inner

    def scenario_of(self, map_seed: int) -> scenarios.Scenario:
        return worded(self.level.scenario(self.size, map_seed, self.n_robots), self.phrasing, self.decoys,
                      self.references)

    def env_for(self, map_seed: int) -> Any:
        env = self._envs.pop(map_seed, None)
        if env is None:
            env = self._make(self.scenario_of(map_seed))
            while len(self._envs) >= MAP_CACHE:
                self._envs.popitem(last=False)[1].close()
        self._envs[map_seed] = env
        return env

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


DECOY_SEAT, DECOY_OF = "Y", "Z"  # with decoys=True the seat at Y becomes a decoy of the one at Z


def check_wording(phrasing: Any, decoys: Any) -> tuple[str, bool]:
    """``(phrasing, decoys)`` checked: one of `informants.phrasing.PHRASINGS` and a bool."""
    from informants import check_phrasing

    if not isinstance(decoys, bool):
        raise ValueError(f"decoys must be True or False, got {decoys!r}")
    return check_phrasing(phrasing), decoys


def worded(scenario: scenarios.Scenario, phrasing: str = "all", decoys: bool = False,
           references: Any = None) -> scenarios.Scenario:
    """`scenario` with its scripted wording chosen: every ``witness`` seat phrasing from
    `phrasing` (``"all"``: unchanged), naming places only in the ways `references` lists (a
    list of `informants.phrasing.REFERENCE_KINDS`; None: every way), and with `decoys` the seat
    at point ``Y`` a ``decoy`` of the seat at ``Z`` (same wording; Messenger's stage 3: false
    statements about Z's places, told only apart by who speaks). A scenario without both points
    cannot take decoys."""
    phrasing, decoys = check_wording(phrasing, decoys)
    if phrasing == "all" and not decoys and references is None:
        return scenario
    if references is not None:
        from informants import check_references  # the witness's own check of the kinds

        references = check_references(references)
    extra = {**({"phrasing": phrasing} if phrasing != "all" else {}),
             **({"references": list(references)} if references is not None else {})}
    data = scenario.to_dict()
    seats = data["informants"]
    for seat in seats:
        if seat["kind"] == "witness":
            seat["params"] = {**seat["params"], **extra}
    if decoys:
        points = [seat.get("point") for seat in seats]
        if DECOY_SEAT not in points or DECOY_OF not in points:
            raise ValueError(f"decoys=True needs informant seats at {DECOY_SEAT} and {DECOY_OF}; "
                             f"{scenario.name!r} has {points}")
        seat = seats[points.index(DECOY_SEAT)]
        seat.update(kind="decoy", params={"of": DECOY_OF, **extra})
        z = seats[points.index(DECOY_OF)]
        if phrasing == "all":
            z["params"] = {**z["params"], "verbatim": False}
    return scenarios.load(data)


def _wording(options: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(wording, the other options)``: the level options ``phrasing``, ``decoys`` and
    ``references`` taken out."""
    rest = dict(options)
    return {k: rest.pop(k) for k in ("phrasing", "decoys", "references") if k in rest}, rest


def _env_options(level: Level, options: dict[str, Any]) -> dict[str, Any]:
    opts = {"language": level.language, "ditch_reward": level.ditch_reward, **options}
    for bad in ("scenario", "max_cycles"):
        if bad in opts:
            raise ValueError(f"{level.name}: a level sets its own {bad}; use sar_pz.sar_v0 for other scenarios")
    return opts


class LevelEnv(gym.Env):
    """A level as a single-robot Gymnasium env (``gymnasium.make("sar_pz/<Level>-v0")``): the
    observation, actions, rewards and infos of ``sar_pz/SAR-v0`` on the level's maps."""

    metadata = {"render_modes": ["ansi", "rgb_array", "human"], "render_fps": 4}

    def __init__(self, level: str = "Rescue", size: int | None = None, map_seed: int | str = "train",
                 render_mode: str | None = None, **options: Any) -> None:
        from sar_pz.single_agent import SAREnv

        self.level = get(level)
        wording, options = _wording(options)
        opts = _env_options(self.level, options)
        self.maps = MapSource(self.level, size, map_seed, 1,
                              lambda sc: SAREnv(scenario=sc, render_mode=render_mode, **opts), **wording)
        self.map_seed = self.maps.pool[0]
        self.env = self.maps.env_for(self.map_seed)
        self.observation_space = self.env.observation_space
        self.action_space = self.env.action_space
        self.render_mode = render_mode

    @property
    def scenario(self) -> scenarios.Scenario:
        return self.env.scenario

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.map_seed, inner = self.maps.draw(seed)
        self.env = self.maps.env_for(self.map_seed)
        return self.env.reset(seed=inner, options=options)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.env.step(action)

    def action_masks(self) -> np.ndarray:
        return self.env.action_masks()

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.maps.close()


def _robots_only(level: Level, size: int | None, map_seed: Any, n_robots: int, options: dict[str, Any],
                 parallel: bool) -> MapSource:
    from sar_pz import sar_v0

    wording, options = _wording(options)
    opts = _env_options(level, {"observation": "vector", **options})
    make = sar_v0.scripted_parallel_env if parallel else _scripted_aec
    return MapSource(level, size, map_seed, n_robots, lambda sc: make(scenario=sc, **opts), **wording)


def _scripted_aec(**kwargs: Any) -> Any:
    from sar_pz import sar_v0

    return sar_v0._scripted(kwargs)


_AEC_STATE = frozenset(("agents", "rewards", "_cumulative_rewards", "terminations", "truncations", "infos",
                        "agent_selection"))


class _LevelTeam:
    """What the PettingZoo forms of a level share: the maps (one robots-only env per map, built
    by `_robots_only`), the current map's env and its spaces, switching maps at reset."""

    def _setup(self, level: str, size: int | None, map_seed: Any, n_robots: int, options: dict[str, Any],
               parallel: bool) -> None:
        self.level = get(level)
        self.maps = _robots_only(self.level, size, map_seed, n_robots, options, parallel=parallel)
        self.map_seed = self.maps.pool[0]
        self.env = self.maps.env_for(self.map_seed)
        self.metadata = dict(self.env.metadata, name=f"sar_pz_{self.level.name.lower()}_v0")
        self.render_mode = self.env.render_mode
        self.possible_agents = list(self.env.possible_agents)
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}

    @property
    def scenario(self) -> scenarios.Scenario:
        return self.env.scenario

    @property
    def world_env(self) -> Any:
        """The `sar_pz.env.raw_env` of the current map."""
        return self.env.unwrapped

    def observation_space(self, agent: str) -> gym.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gym.Space:
        return self.action_spaces[agent]

    def _next_map(self, seed: int | None) -> int:
        """Switch to the map of a reset with `seed`; returns the seed its episode starts from."""
        self.map_seed, inner = self.maps.draw(seed)
        self.env = self.maps.env_for(self.map_seed)
        return inner

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.maps.close()


_AEC_STATE = frozenset(("agents", "rewards", "_cumulative_rewards", "terminations", "truncations", "infos",
                        "agent_selection"))


class LevelAEC(_LevelTeam, AECEnv):
    """A level as a robots-only PettingZoo AEC env (informants scripted), switching maps at reset."""

    def __init__(self, level: str = "Rescue", size: int | None = None, map_seed: int | str = "train",
                 n_robots: int = 1, **options: Any) -> None:
        AECEnv.__init__(self)
        self._setup(level, size, map_seed, n_robots, options, parallel=False)

    @property
    def unwrapped(self) -> "LevelAEC":
        return self

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        inner = self._next_map(seed)  # first: it switches self.env
        self.env.reset(seed=inner, options=options)

    def observe(self, agent: str) -> Any:
        return self.env.observe(agent)

    def step(self, action: Any) -> None:
        self.env.step(action)

    def __getattr__(self, name: str) -> Any:
        # the AEC state (agents, rewards, terminations, truncations, infos, agent_selection) is the
        # current map's env's
        env = self.__dict__.get("env")
        if env is not None and name in _AEC_STATE:
            return getattr(env, name)
        raise AttributeError(name)

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _AEC_STATE and "env" in self.__dict__:
            setattr(self.env, name, value)
        else:
            object.__setattr__(self, name, value)


class LevelParallel(_LevelTeam, ParallelEnv):
    """A level as a robots-only PettingZoo Parallel env (informants scripted), switching maps at reset."""

    def __init__(self, level: str = "Rescue", size: int | None = None, map_seed: int | str = "train",
                 n_robots: int = 1, **options: Any) -> None:
        self._setup(level, size, map_seed, n_robots, options, parallel=True)
        self.agents: list[str] = []

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        inner = self._next_map(seed)  # first: it switches self.env
        out = self.env.reset(seed=inner, options=options)
        self.agents = list(self.env.agents)
        return out

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        out = self.env.step(actions)
        self.agents = list(self.env.agents)
        return out

    def state(self) -> np.ndarray:
        raise NotImplementedError("sar-pz levels have no global state array")


def vector_env(level: str = "Rescue", num_envs: int = 1, size: int | None = None, map_seed: int | str = "train",
               **options: Any) -> Any:
    """``gymnasium.make_vec("sar_pz/<Level>-v0", num_envs, vectorization_mode="vector_entry_point")``:
    the native vector env (`sar_pz.vector.SARVectorEnv`) on the level's maps, each world drawing
    its map at each reset as `LevelEnv` does (a split) or keeping one (an int `map_seed`): it
    returns what ``vectorization_mode="sync"`` returns for the same seeds and actions."""
    from sar_pz.vector import SARVectorEnv

    lv = get(level)
    wording, options = _wording(options)
    maps = MapSource(lv, size, map_seed, 1, lambda sc: None, **wording)
    return SARVectorEnv(num_envs, maps=maps, **_env_options(lv, options))


def aec_env(level: str = "Rescue", **kwargs: Any) -> AECEnv:
    """``pettingzoo.make("aec", "sar_pz/<Level>-v0", ...)``: `LevelAEC`, order enforcing."""
    from pettingzoo.utils import wrappers

    return wrappers.OrderEnforcingWrapper(LevelAEC(level, **kwargs))


def parallel_env(level: str = "Rescue", **kwargs: Any) -> LevelParallel:
    """``pettingzoo.make("parallel", "sar_pz/<Level>-v0", ...)``: `LevelParallel`."""
    return LevelParallel(level, **kwargs)


def register() -> None:
    """Register every level's id with Gymnasium and, where it has registries, PettingZoo."""
    for lv in LEVELS:
        env_id = lv.ids[0]
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="sar_pz.levels:LevelEnv", vector_entry_point="sar_pz.levels:vector_env",
                         kwargs={"level": lv.name})
    try:
        from pettingzoo import aec_registry, parallel_registry
        from pettingzoo import register as pz_register
    except ImportError:  # PettingZoo without a registry (before 1.28)
        return
    for lv in LEVELS:
        env_id = lv.ids[0]
        if env_id not in aec_registry:
            pz_register("aec", env_id, "sar_pz.levels:aec_env", kwargs={"level": lv.name})
        if env_id not in parallel_registry:
            pz_register("parallel", env_id, "sar_pz.levels:parallel_env", kwargs={"level": lv.name})
