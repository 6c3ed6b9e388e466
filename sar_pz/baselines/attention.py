"""``ppo-att``: the paper's attention space carried over to PPO.

The grounded facts reach the network as SAR-v0's fact channels; here they also shape learning,
in the two forms that keep the optimal policy (both read the facts from the observation, so they
see exactly what the robot has been told, when it has been told it):

* `FactShaping`: potential-based reward shaping (Ng, Harada and Russell 1999),
  ``F = gamma * Phi(s') - Phi(s)`` with ``Phi(s') = 0`` at a terminal s', added to the reward the
  learner sees (never to the reported return: it sits outside the `Monitor`). ``Phi`` is the
  paper's attention values on the robot's cell: ``hazard`` (-100) on a cell told to be a hazard,
  ``poi`` (+2) on a point of interest or the victim, once every information type is held
  (the paper's ``(row, col, X, Y, Z)`` states), each times the fact's confidence.
* `HazardMasks` (``mask_hazards``, on by default): moves into a cell told to be a hazard are
  masked (MaskablePPO), the hard form of the paper's ``Q = -100`` on those moves.

`make` builds the agent; its ``predict`` computes the hazard mask from the observation itself, so
it plays the same way whatever mask an evaluator offers.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sar_pz.baselines.layout import ObsLayout

__all__ = ["FactShaping", "HazardMasks", "make"]


class FactShaping(gym.Wrapper):
    """Adds ``gamma * Phi(obs') - Phi(obs)`` to the reward (Phi of the told facts, see module)."""

    def __init__(self, env: gym.Env, gamma: float = 0.98, hazard: float = -100.0, poi: float = 2.0,
                 held: str = "all") -> None:
        super().__init__(env)
        self.layout = ObsLayout.of(env)
        if not self.layout.channels:
            raise ValueError("ppo-att shapes with the grounded facts: use a language mode other than 'none'")
        if held not in ("all", "any"):
            raise ValueError("held must be 'all' or 'any'")
        self.gamma, self.hazard, self.poi, self.all_held = float(gamma), float(hazard), float(poi), held == "all"
        self._phi = 0.0

    def potential(self, obs: np.ndarray) -> float:
        lay = self.layout
        if self.all_held and lay.held(obs) < lay.n_types:
            return 0.0
        cell = lay.cell(obs)
        hz = float(lay.told(obs, 0)[cell])
        if hz > 0:
            return self.hazard * hz
        good = max(float(lay.told(obs, 1)[cell]), float(lay.told(obs, 2)[cell]))
        return self.poi * good

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._phi = self.potential(obs)
        return obs, info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi2 = 0.0 if terminated else self.potential(obs)
        shaped = reward + self.gamma * phi2 - self._phi
        self._phi = phi2
        return obs, shaped, terminated, truncated, info


def hazard_mask(layout: ObsLayout, obs: np.ndarray) -> np.ndarray:
    """All 14 actions allowed except the moves into a cell told to be a hazard."""
    mask = np.ones(14, bool)
    cell = layout.cell(obs)
    hazards = layout.told(obs, 0)
    for a, target in enumerate(layout.move_targets(cell)):
        if target != cell and hazards[target] > 0:
            mask[a] = False
    return mask


class HazardMasks(gym.Wrapper):
    """``action_masks()`` = `hazard_mask` of the last observation (for MaskablePPO)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.layout = ObsLayout.of(env)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any):
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action: Any):
        out = self.env.step(action)
        self._obs = out[0]
        return out

    def action_masks(self) -> np.ndarray:
        return hazard_mask(self.layout, self._obs) if self._obs is not None else np.ones(14, bool)


class AttentionPPO:
    """PPO (or MaskablePPO with `mask_hazards`) trained with `FactShaping`; SB3's interface."""

    def __init__(self, env: gym.Env, seed: int, settings: dict) -> None:
        from sar_pz.baselines.sb3 import sb3_model

        settings = dict(settings)
        self.mask_hazards = bool(settings.pop("mask_hazards", True))
        shaping = dict(settings.pop("shaping", {}) or {})
        shaping.setdefault("gamma", settings.get("gamma", 0.99))
        self.layout = ObsLayout.of(env)
        wrapped: gym.Env = FactShaping(env, **shaping)
        cls = "stable_baselines3:PPO"
        if self.mask_hazards:
            wrapped, cls = HazardMasks(wrapped), "sb3_contrib:MaskablePPO"
        self.model = sb3_model(cls, wrapped, seed, settings)

    @property
    def num_timesteps(self) -> int:
        return self.model.num_timesteps

    def learn(self, total_timesteps: int, **kwargs: Any) -> "AttentionPPO":
        self.model.learn(total_timesteps=total_timesteps, **kwargs)
        return self

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True, action_masks: np.ndarray | None = None):
        if not self.mask_hazards:
            return self.model.predict(observation, state, episode_start, deterministic)
        return self.model.predict(observation, state, episode_start, deterministic,
                                  action_masks=hazard_mask(self.layout, np.asarray(observation)))


def make(env: gym.Env, seed: int, overrides: dict | None = None) -> AttentionPPO:
    """``ppo-att`` on `env` with its shipped settings (`sar_pz.baselines.sb3.hyperparams`)."""
    from sar_pz.baselines.sb3 import hyperparams

    return AttentionPPO(env, seed, {**hyperparams("ppo-att", env.unwrapped.scenario), **(overrides or {})})
