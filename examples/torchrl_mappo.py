"""TorchRL: sar-pz through TorchRL's own `PettingZooWrapper`, action mask included, and a short
MAPPO loop (``--ippo``: IPPO) in the manner of TorchRL's multi-agent PPO tutorial.

    python examples/torchrl_mappo.py [--iterations 5] [--frames 1200] [--robots 3] [--size 9] [--ippo]

The env is ``sar_v0.scripted_parallel_env(observation="vector", language="oracle",
reward_sharing="team")`` on a generated world, unmodified. TorchRL groups the robots into one
group ``"robot"`` (their spaces are identical), reads ``action_mask`` from the observation Dict,
and with ``use_mask=True`` marks robots that left the episode (a ditch) in ``("robot", "mask")``.
One policy network is shared by every robot (``share_params=True``); the critic sees every
robot's observation (``centralized=True``: MAPPO) or only its own (IPPO). The losses are averaged
over the robots still in their episode only (the mask), so a robot that fell into a ditch adds
nothing until the episode ends.
"""

from __future__ import annotations

import argparse
import os
import sys

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import PettingZooWrapper
from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from sar_pz import sar_v0, scenarios

GROUP = "robot"
OBS = (GROUP, "observation", "observation")  # the group, then the Dict key "observation"


def make_env(rows: int = 9, cols: int = 9, robots: int = 3, seed: int = 0) -> PettingZooWrapper:
    """The robots-only Parallel env of a generated world, as TorchRL wraps a PettingZoo env."""
    world = scenarios.generate(rows, cols, seed=1, n_robots=robots, n_victims=2)
    env = sar_v0.scripted_parallel_env(scenario=world, observation="vector", language="oracle",
                                       reward_sharing="team")
    # done_on_any=False: a robot that falls into a ditch is masked out, the others go on
    return PettingZooWrapper(env=env, use_mask=True, categorical_actions=True, done_on_any=False, seed=seed)


def build(env: PettingZooWrapper, mappo: bool = True) -> tuple[ProbabilisticActor, TensorDictModule]:
    """A masked categorical policy shared by every robot, and the critic."""
    n_agents = len(env.group_map[GROUP])
    n_obs = env.observation_spec[OBS].shape[-1]
    n_actions = env.full_action_spec[GROUP, "action"].space.n
    net = MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=n_actions, n_agents=n_agents,
                        centralized=False, share_params=True, depth=2, num_cells=64, activation_class=torch.nn.Tanh)
    policy = ProbabilisticActor(
        TensorDictModule(net, in_keys=[OBS], out_keys=[(GROUP, "logits")]),
        spec=env.full_action_spec[GROUP, "action"],
        in_keys={"logits": (GROUP, "logits"), "mask": (GROUP, "action_mask")},
        out_keys=[(GROUP, "action")],
        distribution_class=MaskedCategorical,
        return_log_prob=True,
        log_prob_key=(GROUP, "action_log_prob"),
    )
    value = MultiAgentMLP(n_agent_inputs=n_obs, n_agent_outputs=1, n_agents=n_agents, centralized=mappo,
                          share_params=True, depth=2, num_cells=64, activation_class=torch.nn.Tanh)
    critic = TensorDictModule(value, in_keys=[OBS], out_keys=[(GROUP, "state_value")])
    return policy, critic


def train(iterations: int = 5, frames: int = 1200, robots: int = 3, size: int = 9, mappo: bool = True,
          epochs: int = 4, minibatch: int = 300, seed: int = 0, log=print) -> list[dict]:
    """Run the loop; one dict per iteration: frames so far, mean robot reward per step, losses."""
    torch.manual_seed(seed)
    env = make_env(size, size, robots, seed)
    policy, critic = build(env, mappo)
    collector = Collector(env, policy, frames_per_batch=frames, total_frames=frames * iterations,
                          auto_register_policy_transforms=False)  # a feed-forward policy needs no InitTracker
    # per-robot losses (reduction="none"), averaged over the robots still in their episode
    loss = ClipPPOLoss(actor_network=policy, critic_network=critic, clip_epsilon=0.2, entropy_coeff=0.01,
                       normalize_advantage=False, reduction="none")
    loss.set_keys(reward=(GROUP, "reward"), action=(GROUP, "action"), sample_log_prob=(GROUP, "action_log_prob"),
                  value=(GROUP, "state_value"), done=(GROUP, "done"), terminated=(GROUP, "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optimiser = torch.optim.Adam(loss.parameters(), lr=3e-4)
    buffer = ReplayBuffer(storage=LazyTensorStorage(frames), sampler=SamplerWithoutReplacement(),
                          batch_size=minibatch)
    history, seen = [], 0
    for data in collector:
        with torch.no_grad():
            loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
        buffer.extend(data.reshape(-1))
        for _ in range(epochs):
            for _ in range(frames // minibatch):
                batch = buffer.sample()
                live = batch[GROUP, "mask"].float()  # robots that left the episode (a ditch) do not count
                parts = {k: (loss_part * live).sum() / live.sum().clamp(min=1.0)
                         for k, loss_part in loss(batch).items() if k.startswith("loss_")}
                total = parts["loss_objective"] + parts["loss_critic"] + parts["loss_entropy"]
                optimiser.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optimiser.step()
        collector.update_policy_weights_()
        seen += data.numel()
        live = data[GROUP, "mask"]  # robots still in their episode at each step
        reward = data["next", GROUP, "reward"].squeeze(-1)[live].mean().item()
        row = {"frames": seen, "mean_reward": reward, "loss_objective": parts["loss_objective"].item(),
               "loss_critic": parts["loss_critic"].item(), "episodes": int(data["next", "done"].sum().item())}
        history.append(row)
        log(f"frames {seen:>6}  mean robot reward/step {reward:8.3f}  episodes ended {row['episodes']:>3}  "
            f"critic loss {row['loss_critic']:.3f}")
    collector.shutdown()
    return history


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--frames", type=int, default=1200, help="environment steps per iteration")
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--size", type=int, default=9, help="rows and columns of the generated world")
    p.add_argument("--ippo", action="store_true", help="a decentralised critic (IPPO) instead of MAPPO's")
    args = p.parse_args(argv)
    train(args.iterations, args.frames, args.robots, args.size, mappo=not args.ippo)
    return 0


if __name__ == "__main__":
    sys.exit(main())
