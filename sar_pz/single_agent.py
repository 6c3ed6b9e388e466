"""``sar_pz/SAR-v0``: the world as a single-agent Gymnasium env (the robot learns; the informants
are scripted inside), with numeric observations that Stable-Baselines3 accepts.

>>> import gymnasium as gym, sar_pz
>>> env = gym.make("sar_pz/SAR-v0", scenario="paper", reward="dense", language="oracle")

Observation: ``Box(0, 1, float32)``, the concatenation of
    * the robot's cell, one-hot (``rows * cols``),
    * the information types held (``K``) and the victims saved (``V``),
    * with ``language != "none"``: three ``rows * cols`` channels, what the robot has been told
      of each cell: hazard, point of interest, victim (the fact's confidence, 1 for ``oracle``;
      a ``clear`` fact wipes its cell).
Action: ``Discrete(14)``; ``info["action_mask"]`` (int8) lists the allowed ones.
``language``: ``"none"`` (utterances are ignored), ``"oracle"`` (the facts are taken from the
informant's `said`, so language errors are isolated away), ``"embedded"`` (the offline
extractor grounds the text) or ``"ollama"`` (an Ollama model grounds it, falling back to
``embedded``). Pass ``extractor=`` to share one extractor between envs (it is built once per
process and knowledge base anyway), and ``extractor_options=`` for the backend's options.
``info["facts"]`` holds what the robot grounded from the utterance it heard this step.
Rewards and episode end: those of `sar_pz.world`, for the scenario's single robot.
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from informants.base import Informant
from sar_pz import scenarios
from sar_pz.env import raw_env
from sar_pz.wrappers import ScriptedInformants

LANGUAGE_MODES = ("none", "oracle", "embedded", "ollama")
CHANNELS = ("hazard", "poi", "victim")


class SAREnv(gym.Env):
    """The robot's view of one scenario, with scripted informants speaking."""

    metadata = {"render_modes": ["ansi", "rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: scenarios.ScenarioLike = "paper", reward: str = "dense",
                 language: str = "none", max_cycles: int | None = None, render_mode: str | None = None,
                 informants: Mapping[Any, Informant] | None = None, extractor: Any = None,
                 extractor_options: Mapping[str, Any] | None = None) -> None:
        if language not in LANGUAGE_MODES:
            raise ValueError(f"language must be one of {', '.join(LANGUAGE_MODES)}, got {language!r}")
        self.multi = ScriptedInformants(raw_env(scenario=scenario, reward=reward, max_cycles=max_cycles,
                                                render_mode=render_mode), informants=informants)
        self.world_env = self.multi.unwrapped
        if self.world_env.n_robots != 1:
            raise ValueError(f"SAR-v0 drives one robot; scenario {self.world_env.scenario.name!r} has "
                             f"{self.world_env.n_robots}. Use sar_pz.sar_v0 for several robots.")
        self.scenario = self.world_env.scenario
        self.language = language
        self._grounded: dict[tuple[int, str], list[dict]] = {}
        self._extractor = extractor
        if language in ("embedded", "ollama") and extractor is None:
            from sar_pz.language import make_extractor

            self._extractor = make_extractor(language, knowledge=self.scenario, **dict(extractor_options or {}))
        self._knowledge = None
        self.render_mode = render_mode
        w = self.world_env.world
        self._world = w
        self._cells = w.n_cells
        self._K = w.n_held - 1
        self._V = w.n_victims
        self._head = self._cells + self._K + self._V
        n = self._head + (len(CHANNELS) * self._cells if language != "none" else 0)
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n,), np.float32)
        self.action_space = gym.spaces.Discrete(14)
        self._done = True

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.multi.reset(seed=seed, options=options)
        self._told = np.zeros((len(CHANNELS), self._cells), np.float32)
        self._done = False
        return self._observe()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self._done:
            raise RuntimeError("the episode is over: call reset() before step()")
        reward = float(self.multi.step_cycle(action))
        env = self.world_env
        terminated = bool(env.terminations["robot_0"])
        truncated = bool(env.truncations["robot_0"])
        self._done = terminated or truncated
        obs, info = self._observe()
        return obs, reward, terminated, truncated, info

    def _observe(self) -> tuple[np.ndarray, dict]:
        env = self.world_env
        s = env.states[0]
        cell, held = divmod(s, self._world.n_held)
        text, speaker = env.heard[0]
        facts = self._ground(speaker, text) if text else []
        if facts:
            self._apply(facts)
        obs = np.zeros(self.observation_space.shape, np.float32)
        obs[cell] = 1.0
        obs[self._cells:self._cells + held] = 1.0
        base = self._cells + self._K
        for v in range(self._V):
            obs[base + v] = (env.saved >> v) & 1
        if self.language != "none":
            obs[self._head:] = self._told.reshape(-1)
        info = dict(env.infos["robot_0"])
        info.update(utterance=text, speaker=speaker, facts=[dict(f) for f in facts], state=s,
                    ground_truth=list(self.multi._last_log))
        return obs, info

    def _ground(self, speaker: int, text: str) -> list[dict]:
        """The facts the robot takes from an utterance (cached per speaker and text)."""
        if self.language == "none":
            return []
        key = (speaker, text)
        if key not in self._grounded:
            if self.language == "oracle":
                from sar_pz.language import load_knowledge, oracle_facts

                if self._knowledge is None:
                    self._knowledge = load_knowledge(self.scenario)
                facts = oracle_facts(self.multi.facts_of(speaker, text), self._knowledge)
            else:
                facts = self._extractor.extract(text)
            self._grounded[key] = facts
        return self._grounded[key]

    def _apply(self, facts: list[dict]) -> None:
        cols = self._world.cols
        for fact in facts:
            r, c = fact["cell"]
            i = r * cols + c
            if fact["category"] == "clear":
                self._told[:, i] = 0.0
            elif fact["category"] in CHANNELS:
                self._told[CHANNELS.index(fact["category"]), i] = float(fact.get("confidence", 1.0))

    def action_masks(self) -> np.ndarray:
        """The current action mask (the name sb3-contrib's MaskablePPO looks for)."""
        env = self.world_env
        return env.world.action_mask(env.states[0], env.saved).astype(bool)

    def render(self) -> Any:
        return self.world_env.render()
