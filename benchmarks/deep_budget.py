"""The deep-RL budget runs of issue 22 next to the tabular arms: tables, a figure, a result file.

    python benchmarks/deep_budget.py [--results benchmarks/results/ppo] [--out docs/success_steps_ppo_budget.png]
                                     [--json benchmarks/results/ppo_budget.json]

Reads the runs of ``baselines/ppo.py`` (``ppo_paper_dense_{none,counts}_s{seed}.json``, finished
or stopped: each file holds what its run reached) and the tabular rows of
``benchmarks/results/paper.json`` (``sar-pz bench paper``), and prints two tables: per bonus
setting, the seeds, the steps they reached and how many of their training episodes and greedy
evaluations saved the victim, beside the tabular arms' dense rows; then per PPO run, its speed,
the share of training episodes that saved the victim (overall and at its last log point) and its
greedy evaluations. The figure draws training success against environment steps (log scale),
every PPO run beside the tabular arms' dense-reward curves. ``--json`` writes both tables with a
``meta`` block, for ``sar-pz report`` (the results page ``docs/results/ppo_budget.md``).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys


def load_runs(folder: str) -> list[dict]:
    runs = []
    for path in sorted(glob.glob(os.path.join(folder, "ppo_paper_dense_*_s*.json"))):
        match = re.search(r"ppo_paper_dense_(\w+)_s(\d+)\.json$", path)
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        runs.append({"bonus": match.group(1), "seed": int(match.group(2)), "path": path, **doc})
    return runs


def totals(run: dict) -> tuple[int, int]:
    """(training episodes, of them saved the victim) over a run's learning curve."""
    episodes = sum(p["episodes"] for p in run["curve"])
    wins = sum((p["success"] or 0) * p["episodes"] for p in run["curve"])
    return episodes, int(round(wins))


def overview(runs: list[dict], tabular: list[dict]) -> str:
    """Per bonus setting (all its seeds) and per tabular arm: the budget and what it saved."""
    lines = ["| learner | runs (seeds) | env steps per run | training episodes | saved the victim | "
             "greedy evaluations that saved it | greedy success at the end |", "|---|---|---|---|---|---|---|"]
    for bonus in sorted({r["bonus"] for r in runs}, key=("none", "counts").index):
        mine = [r for r in runs if r["bonus"] == bonus]
        eps, wins = (sum(t) for t in zip(*(totals(r) for r in mine)))
        evals = [e for r in mine for e in r["evaluations"]]
        finals = [r["final_greedy_success"] for r in mine if r.get("final_greedy_success") is not None]
        steps = sorted(r["env_steps"] for r in mine)
        lines.append(f"| ppo.py, bonus {bonus} | {len(mine)} ({', '.join(str(r['seed']) for r in mine)}) | "
                     f"{steps[0]:,}-{steps[-1]:,} | {eps:,} | {wins:,} | "
                     f"{sum(e['success'] > 0 for e in evals)} of {len(evals)} | "
                     f"{(sum(finals) / len(finals)) if finals else float('nan'):.2f} |")
    for row in tabular:
        if row["reward"] == "dense" and row.get("env_steps"):
            lines.append(f"| {row['arm']} (tabular, `sar-pz bench paper`) | {row['runs']} | {row['env_steps']:,.0f} (mean) | "
                         f"{row['runs'] * row['episodes']:,} | - | - | {row['success_rate']:.2f} |")
    return "\n".join(lines)


def summary(runs: list[dict]) -> str:
    lines = ["| run | env steps reached | of | steps/s (wall) | steps per CPU-s | training episodes | "
             "saved the victim | last log point: success / mean return | greedy evaluations (success) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        episodes, wins = totals(r)
        last = r["curve"][-1] if r["curve"] else {}
        evals = ", ".join(f"{e['env_steps'] / 1e6:.0f}M: {e['success']:.2f}" for e in r["evaluations"])
        lines.append(f"| ppo, bonus {r['bonus']}, seed {r['seed']} | {r['env_steps']:,} | "
                     f"{r['config']['total_steps']:,} | {r['steps_per_s']:,.0f} | {r['steps_per_cpu_s']:,.0f} | "
                     f"{episodes:,} | {wins:,} | {last.get('success', 0) or 0:.3f} / "
                     f"{last.get('mean_return') or float('nan'):.1f} | {evals or '-'} |")
    return "\n".join(lines)


def plot(runs: list[dict], tabular: list[dict], out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for row in tabular:
        sv = row.get("success_vs_steps")
        if row["reward"] == "dense" and sv:
            ax.plot(sv["steps"], sv["training_success"], lw=2, label=f"{row['arm']} (tabular, {row['runs']} runs)")
    colors = {"none": "tab:gray", "counts": "tab:red"}
    for bonus in ("none", "counts"):
        mine = [r for r in runs if r["bonus"] == bonus]
        for k, r in enumerate(mine):
            xs = [p["env_steps"] for p in r["curve"] if p["episodes"]]
            ys = [p["success"] for p in r["curve"] if p["episodes"]]
            ax.plot(xs, ys, color=colors[bonus], lw=1, alpha=0.8,
                    label=f"ppo.py, bonus {bonus} ({len(mine)} run{'s' * (len(mine) != 1)})" if k == 0 else None)
    ax.set_xscale("log")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("training episodes that saved the victim")
    ax.set_title("Paper map, dense reward: tabular arms and PPO at up to 20M steps")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--results", default="benchmarks/results/ppo", help="the folder of the ppo.py result files")
    p.add_argument("--paper", default="benchmarks/results/paper.json", help="a sar-pz bench paper JSON")
    p.add_argument("--out", default="docs/success_steps_ppo_budget.png")
    p.add_argument("--json", help="write the tables to this result file (with a meta block)")
    args = p.parse_args(argv)
    runs = load_runs(args.results)
    if not runs:
        print(f"no ppo_paper_dense_*_s*.json in {args.results}", file=sys.stderr)
        return 1
    with open(args.paper, encoding="utf-8") as f:
        tabular = json.load(f)["rows"]
    table = overview(runs, tabular) + "\n\nPer run:\n\n" + summary(runs)
    print(table)
    plot(runs, tabular, args.out)
    print(f"\nfigure: {args.out}")
    if args.json:
        from sar_pz.bench.record import meta

        doc = {"meta": meta("ppo_budget", sys.argv[1:] if argv is None else list(argv),
                            program="python benchmarks/deep_budget.py"),
               "title": "PPO at 20M steps on the paper map (dense reward), beside the tabular arms",
               "notes": ("Each PPO run: `python baselines/ppo.py --total-steps 20000000 --num-envs 512 --seed S "
                         "--bonus none|counts --log-every 250000 --eval-every 1000000 --out "
                         f"{args.results}/ppo_paper_dense_<bonus>_s<S>.json`; each run's file has its own meta block. "
                         "Greedy evaluations: every 1M steps, 64 worlds each. Write-up: "
                         "`docs/reports/2026-12-19-deep-rl-budget.md`."),
               "table": table, "runs": [{k: r[k] for k in ("bonus", "seed", "env_steps", "steps_per_s", "steps_per_cpu_s",
                                                            "final_greedy_success", "done")} for r in runs]}
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
        print(f"result file: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
