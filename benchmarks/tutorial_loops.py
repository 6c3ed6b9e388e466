"""The four routes users take from the MARL ecosystem's tutorials, in short versions of our own:

* ``maskable-ppo``: sb3-contrib's MaskablePPO on the AEC form through a single-agent action-mask
  wrapper, as in PettingZoo's SB3 action-mask tutorial (one policy acts for every robot in turn);
* ``supersuit-ppo``: SuperSuit (``black_death_v3``, vector env) + SB3 PPO on the Parallel form;
* ``tianshou-dqn``: Tianshou's DQN, one per robot, through Tianshou's ``PettingZooEnv``;
* ``cleanrl-ppo``: a CleanRL-style PPO loop (one shared actor-critic, GAE) on the Parallel form.

    python benchmarks/tutorial_loops.py [--steps 20000] [--seeds 3] [--routes ...] [--json FILE]

runs every route on the paper map and on a generated 9 x 9 world with 3 robots, with the paper's
rewards (``ditch_reward="scenario"``) and with ``ditch_reward="below_limit"``, and reports what
the robots did while they learned: episodes, mean episode length (cycles), the share of episodes
that ended in a ditch (and in the first cycle), the share that saved every victim. The suite runs
each route a few thousand steps (``tests/test_tutorial_loops.py``).

Robots only: the scenario's scripted informants speak (``sar_v0.scripted_env`` /
``scripted_parallel_env``), since one policy cannot act for both robots and informants. The
single-policy AEC routes use ``episode_end="any"``, so a robot that falls into a ditch ends the
episode for all and the loop never has to pass ``None`` for a dead robot.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Callable

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import gymnasium
import numpy as np
import pettingzoo.utils
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from sar_pz import scenarios
from sar_pz.env import raw_env
from sar_pz.parallel import ParallelSAR
from sar_pz.wrappers import ScriptedInformants

ROUTES = ("maskable-ppo", "supersuit-ppo", "tianshou-dqn", "cleanrl-ppo")


def worlds() -> dict[str, Any]:
    return {"paper": scenarios.load("paper"), "9x9-3robots": scenarios.generate(9, 9, seed=1, n_robots=3, n_victims=2)}


class RecordedEnv(raw_env):
    """The AEC env, noting how each episode ended when the next one starts, in ``LOGS[log]``
    (shared by the copies libraries make of the env: SuperSuit's vector env pickles it)."""

    LOGS: dict[str, list[dict]] = {}

    def __init__(self, log: str, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.log = log

    def reset(self, seed: int | None = None, options: dict | None = None) -> None:
        if getattr(self, "cycle", 0) > 0:
            RecordedEnv.LOGS.setdefault(self.log, []).append(
                {"cycles": self.cycle, "ditch": not all(self.alive), "success": self.saved == self.world.all_saved})
        super().reset(seed=seed, options=options)


def recorded(log: str, **kwargs: Any) -> ScriptedInformants:
    """A robots-only env (scripted informants) that records its episodes under `log`."""
    RecordedEnv.LOGS[log] = []
    return ScriptedInformants(RecordedEnv(log, **kwargs))


def summary(log: str, env_steps: int, wall: float) -> dict:
    eps = RecordedEnv.LOGS.pop(log, [])
    n = len(eps)
    mean = lambda key: float(np.mean([e[key] for e in eps])) if n else None  # noqa: E731
    return {"env_steps": int(env_steps), "episodes": n, "mean_cycles": mean("cycles"), "ditch_share": mean("ditch"),
            "first_cycle_ditch_share": float(np.mean([e["ditch"] and e["cycles"] == 1 for e in eps])) if n else None,
            "success_share": mean("success"), "wall_s": round(wall, 2)}


# -- (a) MaskablePPO on the AEC form, PettingZoo's action-mask wrapper ------------------------------

class ActionMaskEnv(pettingzoo.utils.BaseWrapper, gymnasium.Env):
    """The AEC env as one Gymnasium env whose observation is the acting robot's (the route of
    PettingZoo's SB3 action-mask tutorial): `step` returns the next robot's observation and the
    reward and ends of the robot that acted."""

    def reset(self, seed: int | None = None, options: dict | None = None):
        super().reset(seed, options)
        self.observation_space = super().observation_space(self.possible_agents[0])["observation"]
        self.action_space = super().action_space(self.possible_agents[0])
        return self.observe(self.agent_selection), {}

    def step(self, action):
        acting = self.agent_selection
        super().step(action)
        return (self.observe(self.agent_selection), self._cumulative_rewards[acting], self.terminations[acting],
                self.truncations[acting], self.infos[acting])

    def observe(self, agent):
        return super().observe(agent)["observation"]

    def action_mask(self):
        return super().observe(self.agent_selection)["action_mask"]


def maskable_ppo(sc, steps: int, seed: int = 0, **env_kw: Any) -> dict:
    from sb3_contrib import MaskablePPO
    from sb3_contrib.common.maskable.policies import MaskableActorCriticPolicy
    from sb3_contrib.common.wrappers import ActionMasker

    t0 = time.perf_counter()
    env = ActionMaskEnv(OrderEnforcingWrapper(recorded("maskable-ppo", scenario=sc, observation="vector",
                                                       episode_end="any", **env_kw)))
    env.reset(seed=seed)
    env = ActionMasker(env, lambda e: e.action_mask())
    model = MaskablePPO(MaskableActorCriticPolicy, env, n_steps=256, batch_size=64, n_epochs=4, seed=seed,
                        device="cpu", verbose=0)
    model.learn(total_timesteps=steps)
    return summary("maskable-ppo", model.num_timesteps, time.perf_counter() - t0)


# -- (b) SuperSuit + SB3 PPO on the Parallel form ---------------------------------------------------

def supersuit_ppo(sc, steps: int, seed: int = 0, **env_kw: Any) -> dict:
    import supersuit as ss
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    t0 = time.perf_counter()
    set_random_seed(seed)  # SuperSuit's vector env cannot be seeded through SB3 (no seed())
    env = ss.black_death_v3(ParallelSAR(recorded("supersuit-ppo", scenario=sc, observation="box", **env_kw)))
    vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), 1, num_cpus=0, base_class="stable_baselines3")
    model = PPO("MlpPolicy", vec, n_steps=64 * max(1, round(4 / sc.n_robots)), batch_size=64, n_epochs=4, device="cpu",
                verbose=0)
    model.learn(total_timesteps=steps)
    vec.close()
    return summary("supersuit-ppo", model.num_timesteps, time.perf_counter() - t0)


# -- (c) Tianshou DQN through its PettingZooEnv -------------------------------------------------------

def tianshou_dqn(sc, steps: int, seed: int = 0, **env_kw: Any) -> dict:
    import torch
    from tianshou.data import Collector, VectorReplayBuffer
    from tianshou.env import DummyVectorEnv, PettingZooEnv
    from tianshou.policy import DQNPolicy, MultiAgentPolicyManager
    from tianshou.utils.net.common import Net

    t0 = time.perf_counter()
    torch.manual_seed(seed)
    def make(log: str = "tianshou-dqn") -> PettingZooEnv:
        return PettingZooEnv(OrderEnforcingWrapper(recorded(log, scenario=sc, observation="vector", episode_end="any",
                                                            **env_kw)))

    env = make("tianshou-dqn-spaces")
    obs_shape = env.observation_space["observation"].shape
    policies = []
    for _ in env.agents:
        net = Net(obs_shape, env.action_space.n, hidden_sizes=[64, 64])
        policy = DQNPolicy(net, torch.optim.Adam(net.parameters(), lr=1e-3), discount_factor=0.95,
                           estimation_step=1, target_update_freq=200)
        policy.set_eps(0.2)
        policies.append(policy)
    manager = MultiAgentPolicyManager(policies, env)
    train_envs = DummyVectorEnv([make])
    train_envs.seed(seed)
    collector = Collector(manager, train_envs, VectorReplayBuffer(10_000, 1), exploration_noise=True)
    done = 0
    while done < steps:
        done += collector.collect(n_step=min(100, steps - done))["n/st"]
        manager.update(64, collector.buffer)
    RecordedEnv.LOGS.pop("tianshou-dqn-spaces", None)
    return summary("tianshou-dqn", done, time.perf_counter() - t0)


# -- (d) a CleanRL-style PPO loop on the Parallel form ------------------------------------------------

def cleanrl_ppo(sc, steps: int, seed: int = 0, rollout: int = 128, **env_kw: Any) -> dict:
    """One actor-critic shared by every robot: rollouts of `rollout` cycles, GAE per robot, the
    clipped PPO update. Robots leave when they are done; the episode restarts when none is left.
    As in CleanRL's ``ppo.py``, a truncated episode counts as done (no bootstrap); a trajectory the
    rollout cuts is bootstrapped from the value of the observation after its last step."""
    import torch
    from torch import nn

    t0 = time.perf_counter()
    torch.manual_seed(seed)
    env = ParallelSAR(recorded("cleanrl-ppo", scenario=sc, observation="vector", **env_kw))
    obs, _ = env.reset(seed=seed)
    n_obs = env.observation_space(env.possible_agents[0])["observation"].shape[0]
    n_act = env.action_space(env.possible_agents[0]).n
    actor = nn.Sequential(nn.Linear(n_obs, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, n_act))
    critic = nn.Sequential(nn.Linear(n_obs, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, 1))
    optim = torch.optim.Adam([*actor.parameters(), *critic.parameters()], lr=2.5e-4, eps=1e-5)
    gamma, lam, clip = 0.99, 0.95, 0.2
    done_steps = 0
    while done_steps < steps:
        trajectories: dict[str, list[tuple]] = {a: [] for a in env.possible_agents}
        finished: list[list[tuple]] = []
        for _ in range(rollout):
            if not env.agents:
                obs, _ = env.reset()
            agents = list(env.agents)
            x = torch.as_tensor(np.stack([obs[a]["observation"] for a in agents]))
            mask = torch.as_tensor(np.stack([obs[a]["action_mask"] for a in agents]), dtype=torch.bool)
            with torch.no_grad():
                dist = torch.distributions.Categorical(logits=actor(x).masked_fill(~mask, -1e9))
                act = dist.sample()
                logp, value = dist.log_prob(act), critic(x).squeeze(-1)
            obs, rewards, terms, truncs, _ = env.step({a: int(u) for a, u in zip(agents, act)})
            done_steps += len(agents)
            for k, a in enumerate(agents):
                trajectories[a].append((x[k], mask[k], act[k], logp[k], value[k], rewards[a], terms[a], truncs[a]))
                if terms[a] or truncs[a]:
                    finished.append(trajectories[a])
                    trajectories[a] = []
        batch = []
        cut = [(t, obs[a]["observation"]) for a, t in trajectories.items() if t]  # robots still on the map
        for traj, after in [(t, None) for t in finished] + cut:
            with torch.no_grad():  # CleanRL's next_value: V of the observation after the last step, 0 when done
                next_value = critic(torch.as_tensor(after)).item() if after is not None else 0.0
            gae = 0.0
            for x_t, m_t, a_t, lp_t, v_t, r_t, term, trunc in reversed(traj):
                delta = r_t + gamma * next_value - v_t.item()
                gae = delta + gamma * lam * gae
                batch.append((x_t, m_t, a_t, lp_t, gae + v_t.item(), gae))
                next_value = v_t.item()
        xs, ms, acts, logps, rets, advs = (torch.stack([torch.as_tensor(b[i]) for b in batch]) for i in range(6))
        advs = (advs - advs.mean()) / (advs.std() + 1e-8)
        for _ in range(4):
            for idx in torch.randperm(len(batch)).split(64):
                dist = torch.distributions.Categorical(logits=actor(xs[idx]).masked_fill(~ms[idx], -1e9))
                ratio = (dist.log_prob(acts[idx]) - logps[idx]).exp()
                pg_loss = torch.max(-advs[idx] * ratio, -advs[idx] * ratio.clamp(1 - clip, 1 + clip)).mean()
                v_loss = 0.5 * (critic(xs[idx]).squeeze(-1) - rets[idx].float()).pow(2).mean()
                loss = pg_loss + 0.5 * v_loss - 0.01 * dist.entropy().mean()
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_([*actor.parameters(), *critic.parameters()], 0.5)
                optim.step()
    return summary("cleanrl-ppo", done_steps, time.perf_counter() - t0)


TITLE = "The tutorial loops, with and without ditch_reward=\"below_limit\""


def meta(argv: list[str]) -> dict:
    """The result file's ``meta`` block, as `sar_pz.bench.record` writes it for ``sar-pz bench``."""
    from sar_pz.bench.record import meta as bench_meta

    return bench_meta("tutorial_loops", argv, program="python benchmarks/tutorial_loops.py")


def markdown_table(rows: list[dict]) -> str:
    """One line per route, world and reward option: what the robots did while they learned."""
    fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
    lines = ["| route | world | ditch_reward | episodes | mean cycles | ended in a ditch | in the first cycle | "
             "saved every victim |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['route']} | {r['world']} | {r['ditch_reward']} | {fmt(r['episodes'], '.0f')} | "
                     f"{fmt(r['mean_cycles'], '.1f')} | {fmt(r['ditch_share'], '.0%')} | "
                     f"{fmt(r['first_cycle_ditch_share'], '.0%')} | {fmt(r['success_share'], '.0%')} |")
    return "\n".join(lines) + "\n"


LOOPS: dict[str, Callable[..., dict]] = {"maskable-ppo": maskable_ppo, "supersuit-ppo": supersuit_ppo,
                                         "tianshou-dqn": tianshou_dqn, "cleanrl-ppo": cleanrl_ppo}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20_000, help="environment steps (robot actions) per run")
    p.add_argument("--seeds", type=int, default=3, help="runs per route, world and reward option")
    p.add_argument("--routes", default=",".join(ROUTES))
    p.add_argument("--json", help="write the results here")
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    routes = [r for r in args.routes.split(",") if r]
    rows = []
    t0 = time.perf_counter()
    for route in routes:
        for name, sc in worlds().items():
            for option in ("scenario", "below_limit"):
                runs = [LOOPS[route](sc, args.steps, seed, ditch_reward=option) for seed in range(args.seeds)]
                row = {"route": route, "world": name, "ditch_reward": option, "runs": runs}
                for key in ("episodes", "mean_cycles", "ditch_share", "first_cycle_ditch_share", "success_share"):
                    vals = [r[key] for r in runs if r[key] is not None]
                    row[key] = float(np.mean(vals)) if vals else None
                rows.append(row)
                print(f"{route:14s} {name:12s} {option:12s} episodes {row['episodes']:.0f}  mean cycles "
                      f"{row['mean_cycles']:.1f}  ditch {row['ditch_share']:.2f} (first cycle "
                      f"{row['first_cycle_ditch_share']:.2f})  success {row['success_share']:.2f}", flush=True)
    if args.json:
        doc = {"meta": meta(argv if argv is not None else sys.argv[1:]), "title": TITLE, "steps": args.steps,
               "seeds": args.seeds, "wall_s": round(time.perf_counter() - t0, 1), "rows": rows}
        doc["table"] = markdown_table(rows)
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(doc, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
