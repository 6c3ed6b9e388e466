"""Your own agent on the benchmark's protocol: tabular Q-learning over observations.

    sar-pz bench paper --arms flat,ppo,examples.own_agent:make --sb3-runs 5

The benchmark calls ``make(env, seed)`` with the training env (``sar_pz/SAR-v0`` on the map,
seeded), then ``learn(total_timesteps=budget)``, then plays greedy episodes with
``predict(observation, deterministic=True, action_masks=...)``. Anything with those two methods
plugs in; it gets the same maps, seeds, budgets, evaluation, rows and plots as the built-in arms.

This one keys a Q-table by the observation's bytes (SAR-v0's observations are discrete), starts
it at zero (optimistic, as every step costs -1), and explores epsilon-greedily with epsilon
falling linearly from 1 to 0.01 over the first half of the budget.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np


class ObservationQLearner:
    def __init__(self, env: Any, seed: int, alpha: float = 0.1, gamma: float = 0.98, explore_fraction: float = 0.5):
        self.env, self.alpha, self.gamma, self.explore_fraction = env, alpha, gamma, explore_fraction
        self.n_actions = env.action_space.n
        self.q: defaultdict[bytes, np.ndarray] = defaultdict(lambda: np.zeros(self.n_actions))
        self.rng = np.random.default_rng(seed)
        self.num_timesteps = 0

    def learn(self, total_timesteps: int) -> "ObservationQLearner":
        obs, _ = self.env.reset()
        for t in range(int(total_timesteps)):
            eps = max(0.01, 1.0 - t / max(1.0, self.explore_fraction * total_timesteps))
            q = self.q[obs.tobytes()]
            a = int(self.rng.integers(self.n_actions)) if self.rng.random() < eps else int(np.argmax(q))
            obs2, r, terminated, truncated, _ = self.env.step(a)
            target = r if terminated else r + self.gamma * self.q[obs2.tobytes()].max()
            q[a] += self.alpha * (target - q[a])
            obs = obs2
            if terminated or truncated:
                obs, _ = self.env.reset()
        self.num_timesteps += int(total_timesteps)
        return self

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True, action_masks: np.ndarray | None = None):
        q = self.q[np.asarray(observation).tobytes()].copy()
        if action_masks is not None:
            q[~np.asarray(action_masks, bool)] = -np.inf
        return int(np.argmax(q)), state


def make(env: Any, seed: int) -> ObservationQLearner:
    return ObservationQLearner(env, seed)
