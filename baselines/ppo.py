"""PPO on the native vector env, in one file (in the style of CleanRL's ``ppo.py``).

    python baselines/ppo.py --total-steps 20000000 --seed 0 [--bonus counts] --out benchmarks/results/ppo_paper_dense_none_s0.json
    python baselines/ppo.py --level Rescue --size 7 --total-steps 1000000 --seed 0 --out rescue7_s0.json

Reads top to bottom: settings, the vector env (`sar_pz.vector.SARVectorEnv`: ``num_envs`` worlds
stepped in NumPy), the actor-critic network, then the loop (collect a rollout, compute GAE
advantages, a few epochs of clipped-surrogate minibatch updates). torch on the CPU.

Levels (``--level NAME --size N``, `sar_pz.levels`): trains on the level's **train** maps (its
native vector env, each world drawing a map per reset) and evaluates greedily on its **test** maps
(`sar_pz.baselines.greedy.evaluate`: 100 episodes by default, the same for every run), at step 0,
every ``--eval-every`` steps and at the end; each evaluation has the success, return, milestone
rates and Crafter-style score. The settings then come from ``sar_pz/baselines/ppo_levels.yml``
(RL Baselines3 Zoo style, per level and size; ``--hparams`` another file), and a flag given on the
command line overrides them. ``--mask`` masks the logits with the env's action mask (sampling and
greedy); ``--init-actor`` starts the actor from a behaviour-cloning network
(`sar_pz.baselines.bc`, BC -> PPO fine-tuning; its view and width then set the critic's).
``--view ego`` gives both networks the robot-centred view of `sar_pz.baselines.ego`. Without ``--level`` the defaults are the
throughput settings (512 worlds x 64 steps, 4 epochs, reward scale 0.1) on ``--scenario``.

Exploration bonus (``--bonus counts``): every step's reward gets ``beta / sqrt(n)`` for the n-th
visit, counted over the whole run, of the world state the step reached (robot cell, information
held and victims saved: the state the tabular learners index their Q-tables by; on a level, the
state of the world's map). The default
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


LEVEL_HPARAMS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "sar_pz", "baselines",
                             "ppo_levels.yml")


def level_settings(level: str, size: int, path: str = LEVEL_HPARAMS) -> dict:
    """The settings of `level` at `size` from a Zoo-style file: "default", then "<Level>", then
    "<Level>-<size>", merged (the most specific wins)."""
    import yaml

    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    out: dict = {}
    for key in ("default", level, f"{level}-{size}"):
        out.update(doc.get(key) or {})
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from sar_pz.baselines.ego import VIEWS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--level", help="a level of sar_pz.levels: train on its train maps, evaluate on its test maps")
    p.add_argument("--size", type=int, help="the level's size (default: its smallest)")
    p.add_argument("--hparams", default=LEVEL_HPARAMS, help="the per-level settings file (with --level)")
    p.add_argument("--scenario", default="paper")
    p.add_argument("--reward", default="dense", choices=("dense", "sparse"))
    p.add_argument("--ditch-reward", default="scenario", choices=("scenario", "below_limit"),
                   help="below_limit: a ditch scores below any episode that runs to the step limit")
    p.add_argument("--language", default=None, choices=("none", "oracle", "embedded", "tokens"),
                   help="observation: with 'oracle' the told channels hold what the informants said; "
                        "'tokens' the words (for --view reader); default: oracle, on a level the level's own")
    p.add_argument("--phrasing", default="all", choices=("all", "train", "test"),
                   help="with --level: the informants' wording (train it on 'train', sar_pz.levels.worded)")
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
    p.add_argument("--view", default="flat", choices=VIEWS,
                   help="the networks' input: the flat vector, re-centred on the robot (ego), or read (reader, with --language tokens): sar_pz.baselines.ego")
    p.add_argument("--mask", action=argparse.BooleanOptionalAction, default=False,
                   help="mask the logits with the env's action mask")
    p.add_argument("--init-actor", help="start the actor from this behaviour-cloning network (sar_pz.baselines.bc)")
    p.add_argument("--bonus", default="none", choices=("none", "counts"))
    p.add_argument("--bonus-beta", type=float, default=3.0)
    p.add_argument("--threads", type=int, default=1, help="torch threads")
    p.add_argument("--log-every", type=int, default=100_000)
    p.add_argument("--eval-every", type=int, default=1_000_000)
    p.add_argument("--eval-envs", type=int, default=64, help="greedy episodes per evaluation (levels: 100 by default)")
    p.add_argument("--out", help="JSON results file")
    first, _ = p.parse_known_args(argv)
    if first.level is not None:
        from sar_pz import levels

        try:
            first.size = levels.get(first.level).check_size(first.size)
            settings = level_settings(levels.get(first.level).name, first.size, first.hparams)
        except (ValueError, OSError) as err:
            p.error(str(err))
        unknown = sorted(set(settings) - set(vars(first)))
        if unknown:
            p.error(f"{first.hparams}: unknown settings {', '.join(unknown)}")
        p.set_defaults(eval_envs=100, **settings)
    elif first.size is not None:
        p.error("--size needs --level")
    args = p.parse_args(argv)
    if args.level is not None:
        args.level, args.size = levels.get(args.level).name, first.size
    if min(args.total_steps, args.num_envs, args.num_steps, args.minibatches, args.epochs, args.eval_envs) < 1:
        p.error("--total-steps, --num-envs, --num-steps, --minibatches, --epochs and --eval-envs must be >= 1")
    if (args.num_envs * args.num_steps) % args.minibatches:
        p.error("--minibatches must divide --num-envs x --num-steps")
    if args.init_actor and not os.path.isfile(args.init_actor):
        p.error(f"--init-actor {args.init_actor}: no such file")
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    argv = sys.argv[1:] if argv is None else list(argv)
    import torch
    from torch import nn

    from sar_pz.bench.record import meta
    from sar_pz.vector import SARVectorEnv
    from sar_pz.baselines.bc import load_network
    from sar_pz.baselines.ego import network, spec_of
    from sar_pz.baselines.greedy import evaluate, level_envs

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)

    # -- the vector env ------------------------------------------------------------------------
    level_options = {**({"language": args.language} if args.language else {}),
                     **({"phrasing": args.phrasing} if args.phrasing != "all" else {})}
    args.language = args.language or "oracle"
    if args.level:  # the level's train maps, a map drawn per world at each reset
        envs = level_envs(args.level, args.num_envs, args.size, "train", **level_options)
    else:
        envs = SARVectorEnv(num_envs=args.num_envs, scenario=args.scenario, reward=args.reward,
                            language=args.language, ditch_reward=args.ditch_reward, autoreset_mode="next_step",
                            infos=False)
    world = envs.world
    n_obs, n_actions, N, T = envs.single_observation_space.shape[0], envs.single_action_space.n, args.num_envs, args.num_steps
    n_saved = world.all_saved + 1
    counts = np.zeros(n_saved * world.n_states, np.int64)  # visits per (state, saved mask); grows with a level's maps

    # -- the actor-critic (the networks of behaviour cloning, sar_pz.baselines.ego) --------------
    spec = spec_of(envs)
    if args.init_actor:  # the BC network's view and width are the critic's too
        actor = load_network(args.init_actor, spec, n_actions)
        args.view, args.hidden = actor.spec["view"], actor.spec["hidden"]
    else:
        actor = network(args.view, spec, n_actions, args.hidden)
    critic = network(args.view, spec, 1, args.hidden, out_std=1.0)
    params = list(actor.parameters()) + list(critic.parameters())
    optimizer = torch.optim.Adam(params, lr=args.lr, eps=1e-5)

    # -- rollout storage -------------------------------------------------------------------------
    obs_buf = torch.zeros((T, N, n_obs))
    act_buf = torch.zeros((T, N), dtype=torch.long)
    logp_buf = torch.zeros((T, N))
    rew_buf = torch.zeros((T, N))
    done_buf = torch.zeros((T, N))  # 1: the step before ended the world's episode, so this one only resets it
    val_buf = torch.zeros((T, N))
    mask_buf = torch.ones((T, N, n_actions), dtype=torch.bool)

    def policy_logits(o: torch.Tensor, m: torch.Tensor | None) -> torch.Tensor:
        logits = actor(o)
        return logits if m is None else logits.masked_fill(~m, -1e9)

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

    def greedy() -> dict:
        """The greedy policy's scores: on a level's test maps (`sar_pz.baselines.greedy.evaluate`), or
        one episode in each of `eval_envs` fresh worlds of the scenario (the share that saved every victim)."""
        if args.level:
            def act(o: np.ndarray, infos: dict) -> np.ndarray:
                m = torch.from_numpy(infos["action_mask"].astype(bool)) if args.mask else None
                with torch.no_grad():
                    return policy_logits(torch.from_numpy(o), m).argmax(1).numpy()
            return evaluate(act, args.level, args.size, args.eval_envs, **level_options)
        ev = SARVectorEnv(num_envs=args.eval_envs, scenario=args.scenario, reward=args.reward,
                          language=args.language, ditch_reward=args.ditch_reward, infos=False)
        o, _ = ev.reset(seed=10_000 + args.seed)
        running = np.ones(args.eval_envs, bool)
        saved = np.zeros(args.eval_envs, bool)
        while running.any():
            with torch.no_grad():
                m = torch.from_numpy(ev.action_masks()) if args.mask else None
                a = policy_logits(torch.from_numpy(o), m).argmax(dim=1).numpy()
            o, _, term, trunc, _ = ev.step(a)
            saved |= running & term & (ev.saved == world.all_saved)
            running &= ~(term | trunc)
        return {"success": float(saved.mean())}

    if args.level:  # the untrained (or behaviour-cloned) policy, the curve's first point
        evaluations.append({"env_steps": 0, **greedy()})

    # -- the loop ------------------------------------------------------------------------------------
    while steps < args.total_steps:
        for t in range(T):  # collect a rollout of T steps in every world
            obs_buf[t] = obs
            done_buf[t] = next_done
            mask = torch.from_numpy(envs.action_masks()) if args.mask else None
            if mask is not None:
                mask_buf[t] = mask
            with torch.no_grad():
                logits = policy_logits(obs, mask)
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
                x = envs.s * n_saved + envs.saved  # the state each world reached
                x = x[~was_reset]
                if x.size and x.max() >= counts.size:  # a level's newly drawn map
                    counts = np.concatenate([counts, np.zeros(2 * int(x.max()) + 2 - counts.size, np.int64)])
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
        b_mask = mask_buf.reshape(batch, n_actions) if args.mask else None
        for _ in range(args.epochs):
            order = torch.from_numpy(rng.permutation(batch))
            for k in range(0, batch, mb):
                i = order[k:k + mb]
                w = b_valid[i]
                logits = policy_logits(b_obs[i], None if b_mask is None else b_mask[i])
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
                evaluations.append({"env_steps": steps, **greedy()})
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
