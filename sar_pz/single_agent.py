"""``sar_pz/SAR-v0``: the world as a single-agent Gymnasium env (the robot learns; the informants
are scripted inside), with numeric observations that Stable-Baselines3 accepts.

>>> import gymnasium as gym, sar_pz
>>> env = gym.make("sar_pz/SAR-v0", scenario="paper", reward="dense", language="oracle")

Observation: ``Box(0, 1, float32)`` (``high`` per element with ``"tokens"``), robot_0's vector of ``observation="box"`` in the PettingZoo
env (one builder, `sar_pz.observation`): the concatenation of
    * the robot's cell, one-hot (``rows * cols``),
    * the information types held (``K``) and the victims saved (``V``),
    * with ``language != "none"``: three ``rows * cols`` channels, what the robot has been told
      of each cell: hazard, point of interest, victim (the fact's confidence, 1 for ``oracle``;
      a ``clear`` fact wipes its cell),
    * with ``language="tokens"`` instead: the words of the last utterance heard as MiniLM token
      ids, their count and the speaker, and each cell's landmark-name ids (the blocks of
      `sar_pz.env`; the Box's ``high`` is per element, the vocabulary's last id for the ids),
    * when the scenario has sensing: three ``rows * cols`` channels of what it senses.
Action: ``Discrete(14)``; ``info["action_mask"]`` (int8) lists the allowed ones.
``language``: ``"none"`` (utterances are ignored), ``"tokens"`` (the words, ungrounded), ``"oracle"`` (the facts are taken from the
informant's `said`, so language errors are isolated away), ``"embedded"`` (the offline
extractor grounds the text) or ``"ollama"`` (an Ollama model grounds it, falling back to
``embedded``). Pass ``extractor=`` to share one extractor between envs (it is built once per
process and knowledge base anyway), and ``extractor_options=`` for the backend's options.
``info["facts"]`` holds what the robot grounded from the utterance it heard this step,
``info["milestones"]`` what it has reached so far (`sar_pz.milestones`) and, with
``expert_advice=True``, ``info["expert_action"]`` the expert's action (`sar_pz.expert`).
Rewards and episode end: those of `sar_pz.world`, for the scenario's single robot;
``ditch_reward="below_limit"`` makes a ditch score below any episode that runs to the limit,
and ``episode_end`` ("all" or "any") is accepted as on every form (with one robot they agree). This env is a
thin view of ``sar_v0.scripted_env(observation="box", language=...)``: the same world, scripts,
grounding and observation builder, stepped a whole cycle at a time.
"""

from __future__ import annotations

from typing import Any, Mapping

import gymnasium as gym
import numpy as np

from informants import Informant
from sar_pz import scenarios
from sar_pz.env import raw_env
from sar_pz.observation import CHANNELS, LANGUAGE_MODES, check_mode
from sar_pz.wrappers import ScriptedInformants

__all__ = ["SAREnv", "CHANNELS", "LANGUAGE_MODES"]


class SAREnv(gym.Env):
    """The robot's view of one scenario, with scripted informants speaking."""

    metadata = {"render_modes": ["ansi", "rgb_array", "human"], "render_fps": 4}

    def __init__(self, scenario: scenarios.ScenarioLike = "paper", reward: str = "dense",
                 language: str = "none", max_cycles: int | None = None, render_mode: str | None = None,
                 informants: Mapping[Any, Informant] | None = None, extractor: Any = None,
                 extractor_options: Mapping[str, Any] | None = None, episode_end: str = "all",
                 ditch_reward: str = "scenario", expert_advice: bool = False) -> None:
        check_mode("language", language, LANGUAGE_MODES)
        self.multi = ScriptedInformants(raw_env(scenario=scenario, reward=reward, max_cycles=max_cycles,
                                                render_mode=render_mode, observation="box", language=language,
                                                extractor=extractor, extractor_options=extractor_options,
                                                episode_end=episode_end, ditch_reward=ditch_reward,
                                                expert_advice=expert_advice),
                                        informants=informants)
        self.world_env = self.multi.unwrapped
        if self.world_env.n_robots != 1:
            raise ValueError(f"SAR-v0 drives one robot; scenario {self.world_env.scenario.name!r} has "
                             f"{self.world_env.n_robots}. Use sar_pz.sar_v0 for several robots.")
        self.scenario = self.world_env.scenario
        self.language = language
        self.render_mode = render_mode
        self._cells = self.world_env.world.n_cells
        self.observation_space = self.world_env.observation_space("robot_0")
        self.action_space = self.world_env.action_space("robot_0")
        self._done = True

    @property
    def layout(self):
        """Where each block of the observation lies (`sar_pz.observation.VectorLayout`)."""
        return self.world_env.layout

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.multi.reset(seed=seed, options=options)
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
        text, speaker = env.heard[0]
        info = dict(env.infos["robot_0"])
        info.update(event=env.events[0], milestones=env.milestones(0), utterance=text, speaker=speaker,
                    facts=[dict(f) for f in env.heard_facts[0]], state=env.states[0],
                    ground_truth=self.multi.ground_truth)
        return env.observe("robot_0"), info

    def action_masks(self) -> np.ndarray:
        """The current action mask (the name sb3-contrib's MaskablePPO looks for)."""
        env = self.world_env
        return env.world.action_mask(env.states[0], env.saved).astype(bool)

    def render(self) -> Any:
        return self.world_env.render()
