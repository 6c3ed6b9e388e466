"""Stable-Baselines3 baselines on ``sar_pz/SAR-v0``.

`make_env` builds the single-agent env the way SB3 expects it (wrapped in `Monitor`, so episode
returns are logged). `SB3_ARMS` (``ppo``, ``a2c``, ``dqn``, ``maskable-ppo``) are the flat
deep-RL arms of ``sar-pz bench paper``, trained by `run_sb3_arms` (see `baselines.sb3`).
stable-baselines3, sb3-contrib and torch are imported only when an arm trains or `make_env` is
called.
"""

from __future__ import annotations

from typing import Any

from baselines.sb3 import SB3_ARMS, is_sb3_arm, measure_budget, parse_arm, run_sb3_arms, run_seed, train_sb3_run

__all__ = ["SB3_ARMS", "is_sb3_arm", "make_env", "measure_budget", "parse_arm", "run_sb3_arms", "run_seed",
           "train_sb3_run"]


def make_env(scenario: Any = "paper", reward: str = "dense", language: str = "none", seed: int | None = None,
             **kwargs: Any):
    """``sar_pz/SAR-v0`` in SB3's `Monitor`, reset with `seed` when given."""
    import gymnasium as gym
    from stable_baselines3.common.monitor import Monitor

    import sar_pz  # noqa: F401  (registers the env id)

    env = Monitor(gym.make("sar_pz/SAR-v0", scenario=scenario, reward=reward, language=language, **kwargs))
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env
