"""Any Stable-Baselines3 / sb3-contrib algorithm as a plug-in arm: QR-DQN here.

    sar-pz bench paper --arms dqn,examples.sb3_qrdqn:make --sb3-runs 5

An SB3 model already has ``learn(total_timesteps)`` and ``predict(observation,
deterministic=True)``, so the factory only builds it on the env it is given.
"""

from __future__ import annotations

from typing import Any


def make(env: Any, seed: int) -> Any:
    from sb3_contrib import QRDQN

    return QRDQN("MlpPolicy", env, seed=seed, device="cpu", gamma=0.98, exploration_fraction=0.5, verbose=0)
