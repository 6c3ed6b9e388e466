"""RLlib: PPO on the new API stack, one RLModule shared by every robot, through RLlib's own
`ParallelPettingZooEnv`.

    python examples/rllib_ppo_shared_policy.py [--iterations 5] [--robots 3] [--size 9] [--batch 1000]
                                               [--observation box|vector]

The env is ``sar_v0.scripted_parallel_env(observation="box", language="oracle",
reward_sharing="team")`` on a generated world, unmodified: RLlib's default PPO module takes the
flat ``Box`` observation (every robot's is identical, so one module serves all). RLlib's default
encoders take no Dict observations; with ``--observation vector`` RLlib's own
``FlattenObservations`` connector flattens PettingZoo's ``{"observation", "action_mask"}`` Dict,
so the mask becomes an input, not a mask (the action-masking module of RLlib's examples expects
the keys ``"observations"`` and ``"action_mask"``). The built-in scenarios allow every action
anyway (wrong ones are penalised).
"""

from __future__ import annotations

import argparse
import os
import sys

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import ray
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.connectors.env_to_module import FlattenObservations
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from sar_pz import sar_v0, scenarios

ENV_NAME = "sar_pz_robots"


def make_env(config: dict) -> ParallelPettingZooEnv:
    """RLlib's env creator: `config` holds ``rows``, ``cols``, ``robots``, ``map_seed`` and
    ``observation``."""
    world = scenarios.generate(config.get("rows", 9), config.get("cols", 9), seed=config.get("map_seed", 1),
                               n_robots=config.get("robots", 3), n_victims=2)
    return ParallelPettingZooEnv(sar_v0.scripted_parallel_env(
        scenario=world, observation=config.get("observation", "box"), language="oracle", reward_sharing="team"))


def flatten(env=None, spaces=None, device=None) -> FlattenObservations:
    return FlattenObservations(multi_agent=True)


def config(robots: int = 3, size: int = 9, batch: int = 1000, seed: int = 0, observation: str = "box") -> PPOConfig:
    """PPO with one module, ``"shared"``, that every robot maps to; sampling in the driver."""
    register_env(ENV_NAME, make_env)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"rows": size, "cols": size, "robots": robots, "observation": observation})
        .env_runners(num_env_runners=0, rollout_fragment_length=batch // 2,
                     env_to_module_connector=flatten if observation == "vector" else None)
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent_id, episode, **kw: "shared")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={"shared": RLModuleSpec()}))
        .training(train_batch_size_per_learner=batch, minibatch_size=max(32, batch // 4), num_epochs=2, lr=3e-4)
        .debugging(seed=seed)
    )


def train(iterations: int = 5, robots: int = 3, size: int = 9, batch: int = 1000, seed: int = 0,
          observation: str = "box", log=print) -> list[dict]:
    """Build and train; one dict per iteration: env steps so far, mean episode return (team
    return summed over robots, as RLlib reports it), and the shared module's losses."""
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    algo = config(robots, size, batch, seed, observation).build_algo()
    history = []
    try:
        for _ in range(iterations):
            result = algo.train()
            runners = result["env_runners"]
            learner = result["learners"]["shared"]
            row = {"env_steps": runners["num_env_steps_sampled_lifetime"],
                   "agent_steps": dict(runners.get("num_agent_steps_sampled_lifetime", {})),
                   "episode_return_mean": runners.get("episode_return_mean"),
                   "policy_loss": learner.get("policy_loss"), "vf_loss": learner.get("vf_loss")}
            history.append(row)
            log(f"env steps {row['env_steps']:>6}  episode return mean {row['episode_return_mean']}  "
                f"policy loss {row['policy_loss']:.3f}")
    finally:
        algo.stop()
        if started:
            ray.shutdown()
    return history


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--size", type=int, default=9, help="rows and columns of the generated world")
    p.add_argument("--batch", type=int, default=1000, help="env steps per training iteration")
    p.add_argument("--observation", choices=("box", "vector"), default="box")
    args = p.parse_args(argv)
    train(args.iterations, args.robots, args.size, args.batch, observation=args.observation)
    return 0


if __name__ == "__main__":
    sys.exit(main())
