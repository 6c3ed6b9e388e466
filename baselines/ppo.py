"""PPO on the native vector env, in one file (in the style of CleanRL's ``ppo.py``).

    python baselines/ppo.py --total-steps 20000000 --seed 0 [--bonus counts] --out benchmarks/results/ppo_paper_dense_none_s0.json

Reads top to bottom: settings, the vector env (`sar_pz.vector.SARVectorEnv`: ``num_envs`` worlds
stepped in NumPy), the actor-critic network, then the loop (collect a rollout, compute GAE
advantages, a few epochs of clipped-surrogate minibatch updates). torch on the CPU.

Exploration bonus (``--bonus counts``): every step's reward gets ``beta / sqrt(n)`` for the n-th
visit, counted over the whole run, of the world state the step reached (robot cell, information
held and victims saved: the state the tabular learners index their Q-tables by). The default
``beta`` 3 is the count bonus that `hrl-ppo`'s ablation in the README needed to search the last
leg at all (beta 1 did not); it was not tuned here.

Output (``--out``): JSON with the settings, the speed (env steps/s end to end), the learning curve
(per interval of ``--log-every`` env steps: training episodes ended, the share that saved every
victim, the mean extrinsic return) and, every ``--eval-every`` steps and at the end, the greedy
policy's success over ``--eval-envs`` episodes (one per world, argmax actions). The file is
rewritten at every log point, so a run that is stopped keeps what it reached.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper")
    p.add_argument("--reward", default="dense", choices=("dense", "sparse"))
    p.add_argument("--ditch-reward", default="scenario", choices=("scenario", "below_limit"),
                   help="below_limit: a ditch scores below any episode that runs to the step limit")
    p.add_argument("--language", default="oracle", choices=("none", "oracle"),
                   help="observation: with 'oracle' the told channels hold what the informants said")
    p.add_argument("--total-steps", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--num-steps", type=int, default=64, help="rollout length per world")
    p.add_argument("--lr", type=float, default=2.5e-4)
    p.add_argument("--gamma", type=float, default=0.98)
    p.add_argument("--gae-lambda", type=float, default=0.95)
    p.add_argument("--minibatches", type=int, default=4)
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--ent-coef", type=float, default=0.01)
    p.add_argument("--vf-coef", type=float, default=0.5)
    p.add_argument("--max-grad-norm", type=float, default=0.5)
    p.add_argument("--reward-scale", type=float, default=0.1, help="rewards are multiplied by this for learning")
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--bonus", default="none", choices=("none", "counts"))
    p.add_argument("--bonus-beta", type=float, default=3.0)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--log-every", type=int, default=100_000)
    p.add_argument("--eval-every", type=int, default=1_000_000)
    p.add_argument("--eval-envs", type=int, default=64)
    p.add_argument("--out", help="JSON results file")
    args = p.parse_args(argv)
    if min(args.total_steps, args.num_envs, args.num_steps, args.minibatches, args.epochs) < 1:
        p.error("--total-steps, --num-envs, --num-steps, --minibatches and --epochs must be >= 1")
    if (args.num_envs * args.num_steps) % args.minibatches:
        p.error("--minibatches must divide --num-envs x --num-steps")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    import torch
    from torch import nn

    from sar_pz.bench.record import meta
    from sar_pz.vector import SARVectorEnv

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    # -- the vector env ------------------------------------------------------------------------
    envs = SARVectorEnv(num_envs=args.num_envs, scenario=args.scenario, reward=args.reward,
                        language=args.language, ditch_reward=args.ditch_reward, autoreset_mode="next_step",
                        infos=False)
    world = envs.world
    n_obs, n_actions, N, T = envs.single_observation_space.shape[0], envs.single_action_space.n, args.num_envs, args.num_steps
    counts = np.zeros((1 << world.n_victims) * world.n_states, np.int64)  # visits per (saved mask, state)

    # -- the actor-critic ------------------------------------------------------------------------
    def layer(i: int, o: int, std: float = np.sqrt(2)) -> nn.Linear:
        lin = nn.Linear(i, o)
        nn.init.orthogonal_(lin.weight, std)
        nn.init.constant_(lin.bias, 0.0)
        return lin

    H = args.hidden
    actor = nn.Sequential(layer(n_obs, H), nn.Tanh(), layer(H, H), nn.Tanh(), layer(H, n_actions, 0.01))
    critic = nn.Sequential(layer(n_obs, H), nn.Tanh(), layer(H, H), nn.Tanh(), layer(H, 1, 1.0))
    params = list(actor.parameters()) + list(critic.parameters())
    optimizer = torch.optim.Adam(params, lr=args.lr, eps=1e-5)

    # -- rollout storage -------------------------------------------------------------------------
    obs_buf = torch.zeros((T, N, n_obs))
    act_buf = torch.zeros((T, N), dtype=torch.long)
    logp_buf = torch.zeros((T, N))
    rew_buf = torch.zeros((T, N))
    done_buf = torch.zeros((T, N))  # 1: the step before ended the world's episode, so this one only resets it
    val_buf = torch.zeros((T, N))

    obs_np, _ = envs.reset(seed=args.seed)
    obs = torch.from_numpy(obs_np)
    next_done = torch.zeros(N)
    ep_return = np.zeros(N)
    curve: list[dict] = []
    evaluations: list[dict] = []
    interval = {"episodes": 0, "successes": 0, "returns": 0.0}
    steps, next_log, next_eval = 0, args.log_every, args.eval_every
    run_meta = meta("ppo", argv, program="python baselines/ppo.py")
    start, cpu_start = time.perf_counter(), time.process_time()
    batch = N * T
    mb = batch // args.minibatches

    def record() -> dict:
        cpu = time.process_time() - cpu_start
        doc = {"config": vars(args), "env_steps": steps, "wall_s": time.perf_counter() - start, "cpu_s": cpu,
               "steps_per_s": steps / max(time.perf_counter() - start, 1e-9),
               "steps_per_cpu_s": steps / max(cpu, 1e-9), "curve": curve,
               "evaluations": evaluations, "final_greedy_success": evaluations[-1]["success"] if evaluations else None,
               "done": steps >= args.total_steps, "meta": run_meta}
        if args.out:
            os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
            with open(args.out + ".tmp", "w", encoding="utf-8") as f:
                json.dump(doc, f, indent=1)
            os.replace(args.out + ".tmp", args.out)
        return doc

    def greedy_success() -> float:
        """One greedy episode in each of `eval_envs` fresh worlds: the share that saved every victim."""
        ev = SARVectorEnv(num_envs=args.eval_envs, scenario=args.scenario, reward=args.reward,
                          language=args.language, ditch_reward=args.ditch_reward, infos=False)
        o, _ = ev.reset(seed=10_000 + args.seed)
        running = np.ones(args.eval_envs, bool)
        saved = np.zeros(args.eval_envs, bool)
        while running.any():
            with torch.no_grad():
                a = actor(torch.from_numpy(o)).argmax(dim=1).numpy()
            o, _, term, trunc, _ = ev.step(a)
            saved |= running & term & (ev.saved == world.all_saved)
            running &= ~(term | trunc)
        return float(saved.mean())

    # -- the loop ------------------------------------------------------------------------------------
    while steps < args.total_steps:
        for t in range(T):  # collect a rollout of T steps in every world
            obs_buf[t] = obs
            done_buf[t] = next_done
            with torch.no_grad():
                logits = actor(obs)
                val_buf[t] = critic(obs).squeeze(1)
            dist = torch.distributions.Categorical(logits=logits, validate_args=False)
            action = dist.sample()
            act_buf[t] = action
            logp_buf[t] = dist.log_prob(action)
            was_reset = next_done.numpy() > 0  # next_step autoreset: these worlds reset in this step (reward 0, no signal)
            obs_np, reward, term, trunc, _ = envs.step(action.numpy())
            steps += int((~was_reset).sum())
            ended = term | trunc
            ep_return += reward
            if ended.any():
                interval["episodes"] += int(ended.sum())
                interval["successes"] += int((term & (envs.saved == world.all_saved)).sum())
                interval["returns"] += float(ep_return[ended].sum())
                ep_return[ended] = 0.0
            learn_reward = reward * args.reward_scale
            if args.bonus == "counts":
                x = envs.saved * world.n_states + envs.s  # the state each world reached
                x = x[~was_reset]
                np.add.at(counts, x, 1)
                bonus = np.zeros(N)
                bonus[~was_reset] = args.bonus_beta / np.sqrt(counts[x])
                learn_reward = learn_reward + bonus * args.reward_scale
            rew_buf[t] = torch.from_numpy(learn_reward.astype(np.float32))
            obs = torch.from_numpy(obs_np)
            next_done = torch.from_numpy(ended.astype(np.float32))

        # GAE over the rollout
        with torch.no_grad():
            next_value = critic(obs).squeeze(1)
        ends = torch.zeros((T, N))  # 1 where the transition at t ended its episode
        ends[:-1] = done_buf[1:]
        ends[-1] = next_done
        valid = 1.0 - done_buf  # 0 where the step at t only reset its world
        advantages = torch.zeros((T, N))
        last = torch.zeros(N)
        for t in reversed(range(T)):
            nv = next_value if t == T - 1 else val_buf[t + 1]
            delta = rew_buf[t] + args.gamma * nv * (1.0 - ends[t]) - val_buf[t]
            last = delta + args.gamma * args.gae_lambda * (1.0 - ends[t]) * last
            last = last * valid[t]
            advantages[t] = last
        returns = advantages + val_buf

        # clipped-surrogate updates over shuffled minibatches (reset steps carry no weight)
        b_obs, b_act, b_logp = obs_buf.reshape(batch, n_obs), act_buf.reshape(batch), logp_buf.reshape(batch)
        b_adv, b_ret, b_valid = advantages.reshape(batch), returns.reshape(batch), valid.reshape(batch)
        for _ in range(args.epochs):
            order = torch.from_numpy(rng.permutation(batch))
            for k in range(0, batch, mb):
                i = order[k:k + mb]
                w = b_valid[i]
                logits = actor(b_obs[i])
                dist = torch.distributions.Categorical(logits=logits, validate_args=False)
                ratio = (dist.log_prob(b_act[i]) - b_logp[i]).exp()
                adv = b_adv[i]
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                pg = -torch.min(ratio * adv, ratio.clamp(1 - args.clip, 1 + args.clip) * adv)
                v_loss = 0.5 * (critic(b_obs[i]).squeeze(1) - b_ret[i]) ** 2
                loss = ((pg + args.vf_coef * v_loss - args.ent_coef * dist.entropy()) * w).sum() / w.sum().clamp(min=1)
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(params, args.max_grad_norm)
                optimizer.step()

        if steps >= next_log or steps >= args.total_steps:
            n_ep = interval["episodes"]
            curve.append({"env_steps": steps, "episodes": n_ep,
                          "success": interval["successes"] / n_ep if n_ep else None,
                          "mean_return": interval["returns"] / n_ep if n_ep else None})
            interval = {"episodes": 0, "successes": 0, "returns": 0.0}
            next_log += args.log_every
            if steps >= next_eval or steps >= args.total_steps:
                evaluations.append({"env_steps": steps, "success": greedy_success()})
                next_eval += args.eval_every
            doc = record()
            last_point = curve[-1]
            print(f"steps {steps:>10,}  {doc['steps_per_s']:>8,.0f}/s ({doc['steps_per_cpu_s']:,.0f}/cpu s)  episodes {n_ep:>6}  "
                  f"success {last_point['success'] if n_ep else float('nan'):.3f}  "
                  f"return {last_point['mean_return'] if n_ep else float('nan'):8.2f}"
                  + (f"  greedy {evaluations[-1]['success']:.2f}" if evaluations else ""), file=sys.stderr, flush=True)
    return record()


if __name__ == "__main__":
    main()
