"""`ScriptedInformants`: drive every informant seat with its script, leaving a robots-only
PettingZoo AEC env.

Each seat's script comes from the scenario (``kind`` and ``params`` of the seat, built with
`informants.create`) unless you pass your own ``informants={seat: Informant}``. The scripts are
seeded from the env's seed, so a seeded run repeats exactly.

Every robot's ``infos`` gains ``"ground_truth"`` (in the env's ``"dict"`` observation mode; in
the numeric modes, whose infos hold numbers only, read `ScriptedInformants.ground_truth`): the
utterances of the last cycle as ``{"speaker", "text", "facts"}``, where ``facts`` is what the
utterance literally expresses (the script's `said`). It is there to score extraction and trust;
no agent is meant to read it. The same `said` is what ``language="oracle"`` grounds.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from pettingzoo import AECEnv

import informants as informant_kinds
from informants import MAX_UTTERANCE, Informant
from sar_pz.env import CHARSET, INFORMANT_OBS_KEYS, raw_env

_PRINTABLE = frozenset(CHARSET)
GROUND_TRUTH_KEY = "ground_truth"


def clean_utterance(text: Any) -> str:
    """Make a script's output a valid utterance: a string of printable characters (others
    become spaces), at most `MAX_UTTERANCE` long. ``None`` is silence."""
    if text is None or (isinstance(text, str) and not text):
        return ""
    if not isinstance(text, str):
        text = str(text)
    if not _PRINTABLE.issuperset(text):
        text = "".join(c if c in _PRINTABLE else " " for c in text)
    return text[:MAX_UTTERANCE]


class InformantView(Mapping):
    """Informant `j`'s observation as a read-on-demand mapping: the same values as
    ``env.observe("informant_j")``, but a script that reads only ``asked`` pays only for it."""

    __slots__ = ("_env", "_j", "_cache")

    def __init__(self, env: raw_env, j: int) -> None:
        self._env, self._j, self._cache = env, j, {}

    def __getitem__(self, key: str) -> Any:
        if key not in self._cache:
            if key not in INFORMANT_OBS_KEYS:
                raise KeyError(key)
            self._cache[key] = self._env.informant_obs_item(self._j, key)
        return self._cache[key]

    def __iter__(self):
        return iter(INFORMANT_OBS_KEYS)

    def __len__(self) -> int:
        return len(INFORMANT_OBS_KEYS)


EPISODE_STRIDE = 104_729  # episode k after a reset with seed b is reset as if with b + k * EPISODE_STRIDE


class AskedEnv:
    """`env` as an informant script sees it when every robot asks it in cycle `cycle` (0-based): for
    trainers that ask a script outside an episode. Only ``asked`` and ``time`` differ from the
    env's own observation; the env is not changed."""

    __slots__ = ("env", "cycle")

    def __init__(self, env: raw_env, cycle: int) -> None:
        self.env, self.cycle = env, int(cycle)

    def informant_obs_item(self, j: int, key: str) -> Any:
        if key == "asked":
            return np.ones(self.env.n_robots, np.int8)
        if key == "time":
            return np.array([min(self.cycle, self.env.max_cycles)], np.int64)
        return self.env.informant_obs_item(j, key)


def script_seed(seed: int, seat: int) -> int:
    """The seed of seat `seat`'s script in an episode reset with `seed` (distinct per seat)."""
    return (int(seed) * 1_000_003 + seat * 7_919 + 1) % 2**63


def episode_script_seed(base: int, episode: int, seat: int) -> int:
    """The seed of seat `seat`'s script in episode `episode` (0, 1, ...) after a reset with seed
    `base` followed by unseeded resets (as `ScriptedInformants` runs them)."""
    return script_seed(base + episode * EPISODE_STRIDE, seat)


def make_script(scenario: Any, seat: int) -> Informant:
    """A new script of seat `seat`'s kind and params in `scenario` (a ValueError for an unknown
    kind), attached to its seat."""
    spec = scenario.informants[seat]
    try:
        script = informant_kinds.create(spec.kind, **spec.params)
    except KeyError as err:
        raise ValueError(f"informants[{seat}].kind: {err.args[0]}") from None
    script.attach(scenario, seat)
    return script


def build_scripts(env: raw_env, overrides: Mapping[Any, Informant] | None = None) -> list[Informant]:
    """One script per informant seat: the scenario's kind and params unless overridden by seat
    index or agent name (``{2: my_script}`` or ``{"informant_2": my_script}``)."""
    if overrides is not None and not isinstance(overrides, Mapping):
        raise TypeError(f"informants= takes a mapping {{seat index or 'informant_j': Informant}}, "
                        f"got {type(overrides).__name__}")
    overrides = dict(overrides or {})
    scripts = []
    for j, seat in enumerate(env.scenario.informants):
        script = overrides.pop(j, None) or overrides.pop(f"informant_{j}", None)
        if script is None:
            scripts.append(make_script(env.scenario, j))
            continue
        if not isinstance(script, Informant):
            raise TypeError(f"informant_{j}: a script must be an informants.Informant, got {type(script).__name__}")
        script.attach(env.scenario, j)
        scripts.append(script)
    if overrides:
        raise KeyError(f"no informant seat {sorted(map(str, overrides))}; seats are 0..{len(scripts) - 1}")
    return scripts


class ScriptedInformants(AECEnv):
    """A robots-only AEC env over `raw_env`, with the informants played by scripts."""

    def __init__(self, env: raw_env, informants: Mapping[Any, Informant] | None = None) -> None:
        super().__init__()
        self.env = env.unwrapped if hasattr(env, "unwrapped") else env
        self.metadata = dict(self.env.metadata, is_parallelizable=True)
        self.render_mode = self.env.render_mode
        self.scripts = build_scripts(self.env, informants)
        self.possible_agents = list(self.env.robots)
        self._robots = frozenset(self.possible_agents)
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        self.facts_by_utterance: dict[tuple[int, str], list[dict]] = {}
        self._infos_carry_log = self.env.observation_mode == "dict"
        self.agents: list[str] = []

    @property
    def unwrapped(self) -> raw_env:
        return self.env

    @property
    def ground_truth(self) -> list[dict]:
        """Who said what in the last cycle, and the facts it literally expressed."""
        return list(self._last_log)

    @property
    def scenario(self):
        return self.env.scenario

    def observation_space(self, agent: str):
        return self.env.observation_space(agent)

    def action_space(self, agent: str):
        return self.env.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        self.env.reset(seed=seed, options=options)
        # Scripts are seeded from the episode seed; unseeded resets continue the sequence of the
        # last seeded one (or of a random base), so runs repeat exactly.
        if seed is not None or not hasattr(self, "_episode"):
            self._seed_base = seed if seed is not None else int(self.env.np_random.integers(2**62))
            self._episode = 0
        else:
            self._episode += 1
        for j, script in enumerate(self.scripts):
            script.reset(seed=episode_script_seed(self._seed_base, self._episode, j))
        self.facts_by_utterance = {}
        self._log: list[dict] = []
        self._last_log: list[dict] = []
        self._log_cycle = 0
        self._cumulative_rewards = {a: 0.0 for a in self.possible_agents}
        self._sync(self._run_informants())

    def observe(self, agent: str) -> Any:
        return self.env.observe(agent)

    def step(self, action: Any) -> None:
        agent = self.env.agent_selection
        if agent in self._cumulative_rewards and not (self.env.terminations[agent] or self.env.truncations[agent]):
            self._cumulative_rewards[agent] = 0.0
        self.env.step(action)
        gained: dict[str, float] = {}
        self._add(gained)
        for a, r in self._run_informants().items():
            gained[a] = gained.get(a, 0.0) + r
        self._sync(gained)

    def facts_of(self, speaker: int, text: str) -> list[dict]:
        """What the utterance `text` of ``informant_{speaker - 1}`` literally expressed."""
        return self.facts_by_utterance.get((speaker, text), [])

    def _run_informants(self) -> dict[str, float]:
        """Let the scripts speak until a robot is to act; returns what the robots earned."""
        env = self.env
        gained: dict[str, float] = {}
        while env.agents and env.agent_selection not in self._robots:
            agent = env.agent_selection
            if env.terminations[agent] or env.truncations[agent]:
                env.step(None)
                self._add(gained)
                continue
            self._speak(env._index[agent] - env.n_robots)
            self._add(gained)
        return gained

    def _speak(self, j: int) -> None:
        """Informant `j`'s script speaks (one env step); what it said is recorded."""
        env = self.env
        agent = env.informant_agents[j]
        script = self.scripts[j]
        if script.speaks_only_when_asked and 1 not in env._asked[j]:
            script.said = []
            text = ""
        else:
            text = clean_utterance(script.act(InformantView(env, j)))
        if text:  # recorded before the step, which may end the cycle and so be heard
            said = [dict(f) for f in (script.said or [])]
            env.record_facts(j, said, text)
            self.facts_by_utterance[(j + 1, text)] = said
            self._log.append({"speaker": agent, "text": text, "facts": said, "cycle": env.cycle})
        if env.agent_selection == agent:
            env.step(text)
        else:  # the whole-cycle fast path
            env._informant_step(j, text)

    def step_cycle(self, action: Any) -> float:
        """One whole cycle for a single-robot world, without the AEC bookkeeping: the robot acts,
        every live informant speaks, the cycle ends. Returns the robot's reward. The same
        `raw_env` methods as `step`, so the same rules; `SAR-v0` steps this way for speed."""
        env = self.env
        robot = env.robots[0]
        env.rewards[robot] = 0.0
        env._robot_step(0, action)
        self.speak_and_end_cycle()
        return env.rewards[robot]

    def speak_and_end_cycle(self) -> None:
        """The rest of a whole cycle once the robots have acted: every live informant's script
        speaks, then the cycle ends (the native parallel form and `step_cycle`)."""
        env = self.env
        for j, agent in enumerate(env.informant_agents):
            if not (env.terminations[agent] or env.truncations[agent]):
                self._speak(j)
        env._end_cycle()
        self._last_log, self._log, self._log_cycle = self._log, [], env.cycle

    def _add(self, gained: dict[str, float]) -> None:
        for a, r in self.env.rewards.items():
            if a in self._robots and r:
                gained[a] = gained.get(a, 0.0) + r

    def _sync(self, gained: dict[str, float]) -> None:
        env = self.env
        if env.cycle != self._log_cycle:
            self._last_log, self._log, self._log_cycle = self._log, [], env.cycle
        robots = self._robots
        self.agents = [a for a in env.agents if a in robots]
        self.rewards = {a: float(gained.get(a, 0.0)) for a in self.agents}
        self._cumulative_rewards = {a: self._cumulative_rewards.get(a, 0.0) + self.rewards[a] for a in self.agents}
        self.terminations = {a: env.terminations[a] for a in self.agents}
        self.truncations = {a: env.truncations[a] for a in self.agents}
        if self._infos_carry_log:
            self.infos = {a: dict(env.infos[a], **{GROUND_TRUTH_KEY: list(self._last_log)}) for a in self.agents}
        else:
            self.infos = {a: dict(env.infos[a]) for a in self.agents}
        self.agent_selection = env.agent_selection

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
