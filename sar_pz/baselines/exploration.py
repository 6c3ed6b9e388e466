"""Count-based exploration for any arm: an intrinsic reward ``beta / sqrt(N(obs))``.

`CountBonus`, a VecEnv wrapper, counts every observation its envs reach (exactly: SAR-v0's
observations are discrete, so a count over their bytes is the count that Strehl and Littman's
MBIE-EB bonus and Bellemare et al.'s pseudo-counts approximate, with no density model needed)
and adds ``beta / sqrt(N)`` for the observation reached to the reward the learner sees. It sits
outside the envs' `Monitor`, so reported returns are the task's own. Use it as a Zoo
``vec_env_wrapper`` in ``hyperparams.yml``, or through the factories here as plug-in arms:

    sar-pz bench paper --arms ppo,sar_pz.baselines.exploration:ppo_count
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

__all__ = ["CountBonus", "ppo_count", "maskable_ppo_count"]


class CountBonus(VecEnvWrapper):
    """Adds ``beta / sqrt(N(obs'))`` to each step's reward (N counts visits, this one included;
    at an episode's end obs' is its last observation, not the next episode's first)."""

    def __init__(self, venv: Any, beta: float = 1.0) -> None:
        super().__init__(venv)
        if beta < 0:
            raise ValueError("beta must be >= 0")
        self.beta = float(beta)
        self.counts: dict[bytes, int] = {}

    def reset(self) -> np.ndarray:
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        rewards = np.asarray(rewards, np.float64).copy()
        for i in range(len(rewards)):
            reached = infos[i].get("terminal_observation") if dones[i] else None
            key = np.asarray(obs[i] if reached is None else reached).tobytes()
            n = self.counts.get(key, 0) + 1
            self.counts[key] = n
            rewards[i] += self.beta / np.sqrt(n)
        return obs, rewards.astype(np.float32), dones, infos


def _with_bonus(arm: str, env: gym.Env, seed: int, beta: float | None) -> Any:
    from sar_pz.baselines.sb3 import hyperparams, make_sb3

    settings = hyperparams(arm, env.unwrapped.scenario)
    bonus = {"sar_pz.baselines.exploration.CountBonus": {"beta": beta if beta is not None else 1.0}}
    wrappers = settings.get("vec_env_wrapper") or []
    wrappers = (wrappers if isinstance(wrappers, list) else [wrappers]) + [bonus]
    return make_sb3(arm, env, seed, {"vec_env_wrapper": wrappers})


def ppo_count(env: gym.Env, seed: int, beta: float | None = None) -> Any:
    """``ppo`` (its shipped settings) with `CountBonus` (a plug-in factory ``make(env, seed)``)."""
    return _with_bonus("ppo", env, seed, beta)


def maskable_ppo_count(env: gym.Env, seed: int, beta: float | None = None) -> Any:
    """``maskable-ppo`` with `CountBonus`."""
    return _with_bonus("maskable-ppo", env, seed, beta)
