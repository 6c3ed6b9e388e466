"""Deep-RL arms on ``sar_pz/SAR-v0``, each a factory ``make(env, seed)`` that returns an agent with
Stable-Baselines3's interface (``learn(total_timesteps)``, ``predict(observation,
deterministic=True, action_masks=None) -> (action, state)``).

* ``ppo``, ``a2c``, ``dqn``, ``maskable-ppo``: SB3 / sb3-contrib with the settings of
  ``baselines/hyperparams.yml`` (`sar_pz.baselines.sb3`);
* ``ppo-att``: PPO with the grounded facts as potential-based shaping and masked moves into
  known hazards (`sar_pz.baselines.attention`);
* ``hrl-ppo``: the paper's rule-based manager over one PPO worker per option (`sar_pz.baselines.hrl`).

`make_env` builds the env they train on (`sar_pz.baselines.envs`). A user's own agent plugs in the same
way, by a factory of the same signature (``--arms package.module:make`` of ``sar-pz bench``).
This package imports nothing of `sar_pz.bench`; stable-baselines3, sb3-contrib and torch are
imported only when an arm is built.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

from sar_pz.baselines.envs import make_env, sar_env
from sar_pz.extras import require

__all__ = ["DEEP_ARMS", "SB3_ARMS", "factory", "make_agent", "make_env", "require_arm", "sar_env"]

SB3_ARMS = ("ppo", "a2c", "dqn", "maskable-ppo")
DEEP_ARMS = SB3_ARMS + ("ppo-att", "hrl-ppo")


def require_arm(arm: str) -> None:
    """Raise `sar_pz.extras.MissingExtra` when built-in arm `arm` cannot run here (torch and the
    sb3 extra), without importing them."""
    if arm in DEEP_ARMS:
        require("sb3", "torch", "stable_baselines3", "sb3_contrib", "yaml")


def factory(arm: str) -> Callable[[Any, int], Any]:
    """The ``make(env, seed)`` of built-in arm `arm`."""
    require_arm(arm)
    if arm in SB3_ARMS:
        from sar_pz.baselines.sb3 import factory as sb3_factory

        return sb3_factory(arm)
    if arm == "ppo-att":
        from sar_pz.baselines.attention import make
    elif arm == "hrl-ppo":
        from sar_pz.baselines.hrl import make
    else:
        raise ValueError(f"unknown deep arm {arm!r}; known: {', '.join(DEEP_ARMS)}")
    return functools.partial(make)


def make_agent(arm: str, env: Any, seed: int, overrides: dict | None = None) -> Any:
    """Built-in arm `arm` on `env`, untrained (`overrides` change its shipped settings)."""
    return factory(arm)(env, seed, overrides) if overrides else factory(arm)(env, seed)
