"""The env every deep arm trains on, and the wrappers that make it: ``sar_pz/SAR-v0`` with each
episode's success in its info and the `useful` action mask offered, in SB3's `Monitor`.

* `EpisodeSuccess`: ``info["is_success"]`` at the end of an episode (every victim saved), the key
  SB3's and the Zoo's callbacks read.
* `UsefulMasks`: ``action_masks()`` gives the actions that are not wrong (the scenario's
  ``"action_mask": "useful"``), whatever mask the scenario itself declares. Dynamics and rewards
  are untouched: a wrong action stays allowed and penalised, so an arm that ignores the mask
  (PPO, A2C, DQN) sees the task as it is, and one that takes it (MaskablePPO) is spared the wrong
  actions. The paper map allows all 14 actions, so its own mask is all ones and would change
  nothing.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["EpisodeLog", "EpisodeSuccess", "Recorder", "UsefulMasks", "make_env", "sar_env"]


class EpisodeSuccess(gym.Wrapper):
    """``info["is_success"]`` on the last step of an episode: True when every victim is saved."""

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            world_env = self.env.unwrapped.world_env
            info["is_success"] = bool(terminated and world_env.saved == world_env.world.all_saved)
        return obs, reward, terminated, truncated, info


class UsefulMasks(gym.Wrapper):
    """``action_masks()``: the `useful` mask of the robot's state (bool, 14), for masked learners."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        from sar_pz import scenarios
        from sar_pz.world import World

        sc = env.unwrapped.scenario
        if sc.action_mask != "useful":
            sc = scenarios.Scenario.from_dict({**sc.to_dict(), "action_mask": "useful"})
        self._useful = World(sc, next(iter(sc.rewards)))

    def action_masks(self) -> np.ndarray:
        world_env = self.env.unwrapped.world_env
        return self._useful.action_mask(world_env.states[0], world_env.saved).astype(bool)


class EpisodeLog:
    """Every episode a training run finished, in order (over all copies of its env): return,
    length, success, information types held at its end, and the run's environment steps when it
    ended; `on_step` / `on_episode` are
    hooks a benchmark sets (progress, evaluations during training)."""

    def __init__(self) -> None:
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.success: list[bool] = []
        self.ends: list[int] = []
        self.held: list[int] = []  # information types held at the episode's end (how far it got)
        self.steps = 0
        self.on_step: Any = None
        self.on_episode: Any = None


class Recorder(gym.Wrapper):
    """Writes every step and finished episode to an `EpisodeLog`; ``clone()`` makes another env
    of the same kind that writes to the same log (what a vectorised learner uses for its extra
    copies, so every step it takes is counted)."""

    def __init__(self, env: gym.Env, log: EpisodeLog | None = None, spawn: Any = None) -> None:
        super().__init__(env)
        self.log = log if log is not None else EpisodeLog()
        self._spawn = spawn
        self._ret, self._len = 0.0, 0

    def reset(self, **kwargs: Any):
        self._ret, self._len = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        log = self.log
        log.steps += 1
        self._ret += float(reward)
        self._len += 1
        if log.on_step is not None:
            log.on_step(1)
        if terminated or truncated:
            log.returns.append(self._ret)
            log.lengths.append(self._len)
            log.success.append(bool(info.get("is_success", False)))
            log.ends.append(log.steps)
            world_env = self.env.unwrapped.world_env
            log.held.append(int(world_env.states[0]) % world_env.world.n_held)
            if log.on_episode is not None:
                log.on_episode(log)
        return obs, reward, terminated, truncated, info

    def clone(self) -> gym.Env:
        """A fresh env like this one (reset with its own seed), recording into the same log."""
        if self._spawn is None:
            raise RuntimeError("this env was not built by baselines.make_env, so it cannot be cloned")
        return self._spawn(self.log)


def sar_env(scenario: Any = "paper", reward: str = "dense", language: str = "none", **kwargs: Any) -> gym.Env:
    """``UsefulMasks(EpisodeSuccess(SAR-v0))`` (no `Monitor`)."""
    import sar_pz  # noqa: F401  (registers the env id)

    return UsefulMasks(EpisodeSuccess(gym.make("sar_pz/SAR-v0", scenario=scenario, reward=reward,
                                               language=language, **kwargs)))


def make_env(scenario: Any = "paper", reward: str = "dense", language: str = "none", seed: int | None = None,
             log: EpisodeLog | None = None, **kwargs: Any) -> gym.Env:
    """`sar_env` with a `Recorder` (into `log`, or a new one) in SB3's `Monitor`, reset with
    `seed` when given. ``env.get_wrapper_attr("clone")()`` gives further copies (seeded
    ``seed + 7919 * k``) that record into the same log."""
    from stable_baselines3.common.monitor import Monitor

    copies = [0]

    def spawn(shared: EpisodeLog) -> gym.Env:
        copies[0] += 1
        return _build(seed + 7919 * copies[0] if seed is not None else None, shared)

    def _build(s: int | None, shared: EpisodeLog | None) -> gym.Env:
        env = Monitor(Recorder(sar_env(scenario, reward, language, **kwargs), shared, spawn),
                      info_keywords=("is_success",))
        if s is not None:
            env.reset(seed=s)
            env.action_space.seed(s)
        return env

    return _build(seed, log)
