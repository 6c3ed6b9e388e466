"""Stable-Baselines3 baselines on ``sar_pz/SAR-v0``.

`make_env` builds the single-agent env the way SB3 expects it (wrapped in `Monitor`, so episode
returns are logged). stable-baselines3 and torch are imported only when you call it.
"""

from __future__ import annotations

from typing import Any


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
