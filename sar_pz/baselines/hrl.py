"""``hrl-ppo``: the paper's manager over three PPO workers, one per option.

The manager is the paper's rule (`sar_pz.robot.manager.rule_options`): COLLECT on the next
information point, OPERATE on an unsaved victim once every type is held, EXPLORE elsewhere. Each
option has its own PPO worker over its slice of the 14 actions (EXPLORE the 4 moves, COLLECT the
6 collects, OPERATE the 4 operations), seeing the whole observation.

Training follows the tabular hierarchical learner's semantics: every world step goes to the
worker of the running option, with the world's reward for that step; an option's run ends when
the manager hands control to another option, when the episode ends, or (bootstrapped with the
worker's value, as SB3 does) at the step limit. At a hand-over, ``option_credit`` says what the
ending worker's trajectory is worth from there: ``"none"`` (the paper preset's semantics: value 0,
as the tabular worker's Q at a state its option never acts in stays 0) or ``"next"`` (the next
option's worker's value of the new state, discounted: the credit across options of the tabular
``scaled`` preset, so EXPLORE sees what reaching a point leads to, the victim's +100 included).
``explore_bonus`` beta > 0 adds a count bonus to EXPLORE's learning reward, ``beta / sqrt(n)`` for
the n-th visit of a (cell, types held, victims saved) state, in place of the tabular learners'
optimistic start (the reported return is the world's). Each worker collects
its own rollout buffer and runs PPO's update when the buffer is full (``n_steps`` for EXPLORE,
``worker_n_steps`` for each option). SB3's PPO does the learning; this module only routes the
steps, so ``learn(total_timesteps)`` counts environment steps, shared by the three workers.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sar_pz.baselines.layout import ObsLayout

__all__ = ["HierarchicalPPO", "make"]


class _Spaces(gym.Env):
    """A stand-in env with a worker's spaces (SB3 builds a model from an env; the world is
    stepped by `HierarchicalPPO`, never through this)."""

    def __init__(self, observation_space: gym.Space, n_actions: int) -> None:
        self.observation_space = observation_space
        self.action_space = gym.spaces.Discrete(n_actions)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        return np.zeros(self.observation_space.shape, self.observation_space.dtype), {}

    def step(self, action: Any):
        raise RuntimeError("a hierarchical worker's stand-in env is never stepped")


class HierarchicalPPO:
    """Rule-based manager + one SB3 PPO worker per option, with SB3's `learn` / `predict`."""

    def __init__(self, env: gym.Env, seed: int, settings: dict) -> None:
        from stable_baselines3 import PPO

        from sar_pz.baselines.sb3 import algo_kwargs
        from sar_pz.robot.manager import OPTION_ACTIONS, rule_options

        self.env = env
        u = env.unwrapped
        self.layout = ObsLayout.of(env)
        self.options = rule_options(u.world_env.world)
        self.slices = OPTION_ACTIONS
        settings = dict(settings)
        worker_n_steps = list(settings.pop("worker_n_steps", [settings.get("n_steps", 2048), 64, 64]))
        self.option_credit = str(settings.pop("option_credit", "none"))
        if self.option_credit not in ("none", "next"):
            raise ValueError(f"option_credit must be 'none' or 'next', got {self.option_credit!r}")
        self.explore_bonus = float(settings.pop("explore_bonus", 0.0))
        if not self.explore_bonus >= 0.0:
            raise ValueError(f"explore_bonus must be >= 0, got {self.explore_bonus!r}")
        self.visits: dict[int, int] = {}
        kw = algo_kwargs({k: v for k, v in settings.items() if k not in ("n_steps", "batch_size")})
        batch = int(settings.get("batch_size", 64))
        self.workers = []
        for o, (lo, hi) in enumerate(self.slices):
            n = int(worker_n_steps[o])
            self.workers.append(PPO(settings.get("policy", "MlpPolicy"), _Spaces(env.observation_space, hi - lo),
                                    n_steps=n, batch_size=min(batch, n), seed=seed + o, device="cpu", verbose=0,
                                    **kw))
        self.num_timesteps = 0

    def option_of(self, obs: np.ndarray) -> int:
        return int(self.options[self.layout.learner_state(obs)])

    def learn(self, total_timesteps: int, **_: Any) -> "HierarchicalPPO":
        import torch
        from stable_baselines3.common.utils import obs_as_tensor

        total = int(total_timesteps)
        for w in self.workers:
            w._setup_learn(total, callback=None, reset_num_timesteps=True)
            w.policy.set_training_mode(False)
            w.rollout_buffer.reset()
        starts = [True, True, True]  # the next transition of each worker begins a trajectory
        obs, _ = self.env.reset()
        o = self.option_of(obs)
        done_steps = 0
        while done_steps < total:
            w = self.workers[o]
            with torch.no_grad():
                action, value, log_prob = w.policy(obs_as_tensor(obs[None], w.device))
            a = int(action.cpu().numpy().reshape(-1)[0])
            obs2, reward, terminated, truncated, _ = self.env.step(self.slices[o][0] + a)
            done_steps += 1
            w.num_timesteps += 1
            state2 = self.layout.learner_state(obs2)
            o2 = int(self.options[state2])
            ended = terminated or truncated or o2 != o
            reward += self.tail_value(o, o2, obs2, terminated, truncated)
            if o == 0 and self.explore_bonus:
                reward += self.bonus(state2)
            w.rollout_buffer.add(obs[None], np.array([[a]]), np.array([reward], np.float32), np.array([starts[o]]),
                                 value, log_prob)
            starts[o] = ended
            if w.rollout_buffer.full:
                self._update(w, obs2, ended, total)
            obs, o = obs2, o2
            if terminated or truncated:
                obs, _ = self.env.reset()
                o = self.option_of(obs)
        self.num_timesteps += done_steps
        return self

    def bonus(self, state: int) -> float:
        """EXPLORE's count bonus for reaching learner state `state` (counts the visit)."""
        n = self.visits[state] = self.visits.get(state, 0) + 1
        return self.explore_bonus / float(np.sqrt(n))

    def tail_value(self, o: int, o2: int, obs2: np.ndarray, terminated: bool, truncated: bool) -> float:
        """What option `o`'s trajectory is worth after a step to `obs2` (where option `o2` runs),
        added to that step's reward: the discounted value at the step limit (SB3's bootstrap), the
        next option's value at a hand-over with ``option_credit="next"``, else 0."""
        if terminated or (o2 != o and self.option_credit == "none"):
            return 0.0
        if o2 == o and not truncated:
            return 0.0  # the trajectory goes on: PPO's own returns take it from here
        import torch
        from stable_baselines3.common.utils import obs_as_tensor

        judge = self.workers[o2]  # o2 == o at the step limit: the worker's own value
        with torch.no_grad():
            value = float(judge.policy.predict_values(obs_as_tensor(obs2[None], judge.device))[0, 0])
        return self.workers[o].gamma * value

    @staticmethod
    def _update(w: Any, next_obs: np.ndarray, done: bool, total: int) -> None:
        import torch
        from stable_baselines3.common.utils import obs_as_tensor

        with torch.no_grad():
            last = w.policy.predict_values(obs_as_tensor(next_obs[None], w.device))
        w.rollout_buffer.compute_returns_and_advantage(last_values=last, dones=np.array([done]))
        w._update_current_progress_remaining(w.num_timesteps, total)
        w.train()
        w.policy.set_training_mode(False)
        w.rollout_buffer.reset()

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True, action_masks: np.ndarray | None = None):
        obs = np.asarray(observation)
        o = self.option_of(obs)
        a, _ = self.workers[o].predict(obs, deterministic=deterministic)
        return np.int64(self.slices[o][0] + int(a)), state


def make(env: gym.Env, seed: int, overrides: dict | None = None) -> HierarchicalPPO:
    """``hrl-ppo`` on `env` with its shipped settings (`sar_pz.baselines.sb3.hyperparams`)."""
    from sar_pz.baselines.sb3 import hyperparams

    return HierarchicalPPO(env, seed, {**hyperparams("hrl-ppo", env.unwrapped.scenario), **(overrides or {})})
