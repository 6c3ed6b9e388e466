"""SB3 trains on SAR-v0 (the README's example, at a tiny budget)."""

import numpy as np
from stable_baselines3 import PPO

from sar_pz.baselines import make_env


def test_ppo_learns_a_few_steps_and_predicts_valid_actions():
    env = make_env(language="oracle", seed=0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu").learn(128)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))
    assert len(env.get_episode_rewards()) >= 1 and all(np.isfinite(env.get_episode_rewards()))
