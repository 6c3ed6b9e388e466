"""SuperSuit + Stable-Baselines3: PPO with parameter sharing, the route of PettingZoo's own SB3
tutorial. Every robot is one slot of an SB3 vector env, all served by one policy.

    python examples/supersuit_sb3_ppo.py [--steps 20000] [--robots 3] [--size 9] [--copies 2]

The env is ``sar_v0.scripted_parallel_env(observation="box", language="oracle",
reward_sharing="team")`` on a generated world, unmodified: SuperSuit needs identical ``Box``
spaces (the mask stays in ``infos["action_mask"]``) and a fixed set of agents, so
``black_death_v3`` keeps a robot that fell into a ditch in its slot with a zero observation and
zero reward until the episode ends. (SuperSuit 3.11's ``black_death_v3`` reports the end of an
episode one step late, a known bug fixed upstream after that release: each episode then gains
one all-zero step with reward 0; the env answers that empty step without a warning.)
"""

from __future__ import annotations

import argparse
import os
import sys

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO

from sar_pz import sar_v0, scenarios


def make_vec_env(robots: int = 3, size: int = 9, copies: int = 2):
    """`copies` copies of the robots-only world as one SB3 VecEnv of ``robots * copies`` slots."""
    world = scenarios.generate(size, size, seed=1, n_robots=robots, n_victims=2)
    env = sar_v0.scripted_parallel_env(scenario=world, observation="box", language="oracle", reward_sharing="team")
    env = ss.black_death_v3(env)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def train(steps: int = 20_000, robots: int = 3, size: int = 9, copies: int = 2, log=print) -> tuple[PPO, dict]:
    """Train one shared PPO policy; returns it and a summary (timesteps, slots, mean reward per
    slot-step over the last rollout)."""
    vec = make_vec_env(robots, size, copies)
    model = PPO("MlpPolicy", vec, n_steps=128, batch_size=256, n_epochs=4, learning_rate=3e-4, verbose=0)
    model.learn(total_timesteps=steps)
    rewards = model.rollout_buffer.rewards
    summary = {"timesteps": int(model.num_timesteps), "slots": int(vec.num_envs),
               "mean_reward_last_rollout": float(np.mean(rewards))}
    log(f"trained {summary['timesteps']} steps over {summary['slots']} robot slots; "
        f"mean reward per step in the last rollout {summary['mean_reward_last_rollout']:.3f}")
    vec.close()
    return model, summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--size", type=int, default=9, help="rows and columns of the generated world")
    p.add_argument("--copies", type=int, default=2, help="copies of the world in the vector env")
    args = p.parse_args(argv)
    train(args.steps, args.robots, args.size, args.copies)
    return 0


if __name__ == "__main__":
    sys.exit(main())
