"""The deep-RL budget runs of issue 22 next to the tabular arms: a table and a figure.

    python benchmarks/deep_budget.py [--results benchmarks/results] [--out docs/success_steps_ppo_budget.png]

Reads the runs of ``baselines/ppo.py`` (``ppo_paper_dense_{none,counts}_s{seed}.json``, finished
or stopped: each file holds what its run reached) and the tabular rows of
``benchmarks/results/paper.json`` (``sar-pz bench paper``), and prints, per PPO run, the steps it
reached, its speed, the share of training episodes that saved the victim (overall and at its last
log point) and its greedy evaluations; the figure draws training success against environment
steps (log scale), every PPO run beside the tabular arms' dense-reward curves.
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


def summary(runs: list[dict]) -> str:
    lines = ["| run | env steps reached | of | steps/s (wall) | steps per CPU-s | training episodes | "
             "saved the victim | last log point: success / mean return | greedy evaluations (success) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        episodes = sum(p["episodes"] for p in r["curve"])
        wins = sum((p["success"] or 0) * p["episodes"] for p in r["curve"])
        last = r["curve"][-1] if r["curve"] else {}
        evals = ", ".join(f"{e['env_steps'] / 1e6:.0f}M: {e['success']:.2f}" for e in r["evaluations"])
        lines.append(f"| ppo, bonus {r['bonus']}, seed {r['seed']} | {r['env_steps']:,} | "
                     f"{r['config']['total_steps']:,} | {r['steps_per_s']:,.0f} | {r['steps_per_cpu_s']:,.0f} | "
                     f"{episodes:,} | {int(round(wins)):,} | {last.get('success', 0) or 0:.3f} / "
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
    p.add_argument("--results", default="benchmarks/results")
    p.add_argument("--paper", default="benchmarks/results/paper.json", help="a sar-pz bench paper JSON")
    p.add_argument("--out", default="docs/success_steps_ppo_budget.png")
    args = p.parse_args(argv)
    runs = load_runs(args.results)
    if not runs:
        print(f"no ppo_paper_dense_*_s*.json in {args.results}", file=sys.stderr)
        return 1
    with open(args.paper, encoding="utf-8") as f:
        tabular = json.load(f)["rows"]
    print(summary(runs))
    plot(runs, tabular, args.out)
    print(f"\nfigure: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
