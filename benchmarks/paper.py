"""The paper benchmark: Table I and the learning curves of Fig. 2, reproduced.

    sar-pz bench paper [--arms flat,flat-att,hrl,hrl-att] [--reward dense|sparse|both] [--runs 50]
                       [--episodes 1500] [--scenario paper] [--json FILE] [--out DIR]
                       [--workers N] [--seed S] [--language oracle|embedded|none] [--quick]

(also ``python -m benchmarks.paper ...``). Every (arm, reward) pair is trained for ``--runs``
independent runs of ``--episodes`` episodes with the batched trainer (`sar_pz.robot.batched`),
then each run's greedy policy plays one episode. Runs are split into a fixed number of shards
(``--shards``, default 2), each with its own seed, so the results depend on the seed and the
shards, never on how many workers run them.

Output: JSON ``{"wall_s", "rows": [{"arm", "reward", "runs", "episodes", "success_rate",
"greedy_steps", "collisions", "curve_mean", "curve_ci95", "last100_mean", ...}], ...}``; a
markdown table in the form of the paper's Table I (with success and confidence intervals);
learning-curve PNGs in the form of Fig. 2; a PNG of the map.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

DEFAULT_ARMS = ("flat", "flat-att", "hrl", "hrl-att")
PAPER_TABLE = {  # the paper's Table I, for the report: collisions, steps, avg. reward
    ("flat", "dense"): (3, 24, -19.8), ("flat-att", "dense"): (0, 26, 26.5),
    ("hrl", "sparse"): (3, 24, 14.12), ("hrl-att", "sparse"): (0, 26, 22.8),
}
REPRODUCTION = {  # the authors' newest code rerun (shared/paper-scenario.md): curve mean, steps, collisions, success
    ("flat", "dense"): 6.81, ("flat-att", "dense"): 40.87, ("hrl", "dense"): 24.94, ("hrl-att", "dense"): 45.12,
    ("flat", "sparse"): -53.18, ("flat-att", "sparse"): -53.19, ("hrl", "sparse"): 6.50, ("hrl-att", "sparse"): 23.93,
}


def mean_ci95(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of a 95% confidence interval (Student's t) over runs."""
    v = np.asarray(values, float)
    if v.size < 2:
        return float(v.mean()) if v.size else math.nan, 0.0
    from scipy import stats

    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)


def _train_shard(args: tuple) -> dict:
    """Worker: train one shard; returns plain arrays (picklable)."""
    from sar_pz.robot.batched import RunSpec, train_batched
    from sar_pz.robot.learner import Hyperparameters

    scenario, specs, hp_dict, seed, facts, queue = args
    report = _Throttled(queue.put) if queue is not None else None
    res = train_batched(scenario, [RunSpec(*s) for s in specs], Hyperparameters(**hp_dict), seed=seed,
                        facts=facts, progress=report)
    if report is not None:
        report.flush()
    return {"curves": res.curves, "steps": res.greedy_steps, "collisions": res.greedy_collisions,
            "success": res.greedy_success, "greedy_return": res.greedy_return}


class _Throttled:
    """Progress reports batched to a few per second (each one crosses processes)."""

    def __init__(self, send: Callable[[int], None], every: float = 0.25) -> None:
        self.send, self.every, self.pending, self.last = send, every, 0, time.perf_counter()

    def __call__(self, n: int) -> None:
        self.pending += n
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.flush()
            self.last = now

    def flush(self) -> None:
        if self.pending:
            self.send(self.pending)
            self.pending = 0


def run_tabular(scenario: Any, arms: Sequence[str], rewards: Sequence[str], runs: int, episodes: int, seed: int = 0,
                workers: int = 2, shards: int = 2, facts: list | None = None, progress: bool = True,
                hp_overrides: dict | None = None) -> dict[tuple[str, str], dict]:
    """Train and evaluate the tabular arms; returns per (arm, reward) the runs' arrays."""
    import multiprocessing as mp

    from sar_pz.robot.learner import Hyperparameters

    hp = Hyperparameters(episodes=episodes, **(hp_overrides or {}))
    groups = [(a, r) for a in arms for r in rewards]
    # Shard k gets every shards-th run of every group: balanced, and fixed by (runs, shards).
    shard_specs: list[list[tuple[str, str]]] = [[] for _ in range(shards)]
    owner: dict[tuple[str, str], list[tuple[int, int]]] = {g: [] for g in groups}
    for g in groups:
        for i in range(runs):
            k = i % shards
            owner[g].append((k, len(shard_specs[k])))
            shard_specs[k].append(g)
    total = runs * len(groups) * episodes
    bar = _progress_bar(total, "training") if progress else None
    jobs = [(scenario, shard_specs[k], hp.as_dict(), seed * 1009 + k, facts) for k in range(shards) if shard_specs[k]]
    if workers <= 1 or len(jobs) == 1:
        results = []
        for job in jobs:
            results.append(_run_inline(job, bar))
    else:
        ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()
        with ctx.Manager() as manager:
            queue = manager.Queue()
            with ctx.Pool(min(workers, len(jobs))) as pool:
                pending = pool.map_async(_train_shard, [job + (queue,) for job in jobs])
                while not pending.ready():
                    _drain(queue, bar, timeout=0.1)
                _drain(queue, bar, timeout=0)
                results = pending.get()
    if bar is not None:
        bar.close()
    out = {}
    for g in groups:
        pick = owner[g]
        out[g] = {key: np.stack([results[k][key][j] for k, j in pick]) for key in results[0]}
    return out


def _run_inline(job: tuple, bar: Any) -> dict:
    from sar_pz.robot.batched import RunSpec, train_batched
    from sar_pz.robot.learner import Hyperparameters

    scenario, specs, hp_dict, seed, facts = job
    res = train_batched(scenario, [RunSpec(*s) for s in specs], Hyperparameters(**hp_dict), seed=seed, facts=facts,
                        progress=(lambda n: bar.update(n)) if bar is not None else None)
    return {"curves": res.curves, "steps": res.greedy_steps, "collisions": res.greedy_collisions,
            "success": res.greedy_success, "greedy_return": res.greedy_return}


def _drain(queue: Any, bar: Any, timeout: float) -> None:
    import queue as queue_mod

    try:
        n = queue.get(timeout=timeout) if timeout else queue.get_nowait()
        while True:
            if bar is not None:
                bar.update(n)
            n = queue.get_nowait()
    except queue_mod.Empty:
        return


def _progress_bar(total: int, desc: str) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="ep", unit_scale=True, file=sys.stderr, mininterval=0.5,
                disable=None)  # None: shown on a terminal, silent in logs


def summarize(arm: str, reward: str, data: dict, episodes: int) -> dict:
    """One JSON row from the runs' arrays."""
    curves = data["curves"]
    per_run_mean = curves.mean(axis=1)
    curve_mean, curve_ci = mean_ci95(per_run_mean)
    last = curves[:, -min(100, episodes):].mean(axis=1)
    last_mean, last_ci = mean_ci95(last)
    success = data["success"].astype(float)
    succ_mean, succ_ci = mean_ci95(success)
    ok = data["success"]
    return {
        "arm": arm, "reward": reward, "runs": int(curves.shape[0]), "episodes": int(episodes),
        "success_rate": float(success.mean()), "success_ci95": succ_ci,
        "greedy_steps": float(data["steps"].mean()), "collisions": float(data["collisions"].mean()),
        "greedy_steps_success": float(data["steps"][ok].mean()) if ok.any() else None,
        "collisions_success": float(data["collisions"][ok].mean()) if ok.any() else None,
        "greedy_return": float(data["greedy_return"].mean()),
        "curve_mean": curve_mean, "curve_ci95": curve_ci,
        "last100_mean": last_mean, "last100_ci95": last_ci,
        "reproduction_curve_mean": REPRODUCTION.get((arm, reward)),
    }


def markdown_table(rows: list[dict]) -> str:
    """The paper's Table I (collisions, steps, average reward over the learning curve), with
    success and 95% confidence intervals, next to the paper's and the authors' rerun numbers."""
    lines = [
        "| model | reward | collisions | steps | avg. reward (95% CI) | last 100 | success | paper (coll/steps/avg) | authors' rerun avg |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = PAPER_TABLE.get((r["arm"], r["reward"]))
        paper_s = f"{paper[0]} / {paper[1]} / {paper[2]}" if paper else "-"
        repro = r.get("reproduction_curve_mean")
        lines.append(
            f"| {r['arm']} | {r['reward']} | {r['collisions']:.2f} | {r['greedy_steps']:.1f} | "
            f"{r['curve_mean']:.2f} ± {r['curve_ci95']:.2f} | {r['last100_mean']:.1f} | "
            f"{100 * r['success_rate']:.0f}% ± {100 * r['success_ci95']:.0f} | {paper_s} | "
            f"{repro if repro is not None else '-'} |")
    return "\n".join(lines) + "\n"


def plot_curves(curves: dict[tuple[str, str], np.ndarray], out: Path, window: int = 10) -> list[Path]:
    """Learning curves as in the paper's Fig. 2: mean return per episode over runs with a 95%
    band, smoothed by a moving average of `window` episodes. Returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"flat": "tab:blue", "flat-att": "tab:orange", "hrl": "tab:green", "hrl-att": "tab:red"}
    figures = {
        "fig2_dense_flat.png": ("Flat agents, dense reward", [(a, "dense") for a in ("flat", "flat-att")]),
        "fig2_sparse.png": ("Sparse reward: hierarchical vs flat", [(a, "sparse") for a in ("hrl", "hrl-att", "flat", "flat-att")]),
        "curves_dense.png": ("All arms, dense reward", [g for g in curves if g[1] == "dense"]),
        "curves_sparse.png": ("All arms, sparse reward", [g for g in curves if g[1] == "sparse"]),
    }
    written = []
    for name, (title, groups) in figures.items():
        groups = [g for g in groups if g in curves]
        if not groups:
            continue
        fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
        for arm, reward in groups:
            c = curves[(arm, reward)]
            mean = _smooth(c.mean(axis=0), window)
            if c.shape[0] > 1:
                half = 1.96 * c.std(axis=0, ddof=1) / math.sqrt(c.shape[0])
            else:
                half = np.zeros(c.shape[1])
            half = _smooth(half, window)
            x = np.arange(1, mean.size + 1)
            color = colors.get(arm)
            ax.plot(x, mean, label=f"{arm} ({reward})", color=color, lw=1.4)
            ax.fill_between(x, mean - half, mean + half, color=color, alpha=0.2, lw=0)
        ax.set_xlabel("episode")
        ax.set_ylabel(f"return (moving average of {window})")
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        path = out / name
        fig.savefig(path)
        plt.close(fig)
        written.append(path)
    return written


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    if window <= 1 or x.size < window:
        return x
    kernel = np.ones(window) / window
    head = np.cumsum(x[: window - 1]) / np.arange(1, window)
    return np.concatenate([head, np.convolve(x, kernel, mode="valid")])


def save_map(scenario: Any, out: Path) -> Path:
    from PIL import Image

    from sar_pz.render import render_rgb, scenario_frame

    path = out / "map.png"
    Image.fromarray(render_rgb(scenario_frame(scenario, show_truth=True))).save(path)
    return path


def run(arms: Sequence[str] = DEFAULT_ARMS, reward: str = "both", runs: int = 50, episodes: int = 1500,
        scenario: Any = "paper", json_path: str | None = None, out: str | None = None, workers: int = 2,
        shards: int = 2, seed: int = 0, language: str = "oracle", progress: bool = True,
        log: Callable[[str], None] = print) -> dict:
    """Run the benchmark and write its outputs; returns the JSON document."""
    from sar_pz import scenarios
    from sar_pz.robot.batched import heard_facts
    from sar_pz.robot.learner import ARMS

    t0 = time.perf_counter()
    sc = scenarios.load(scenario)
    rewards = ("dense", "sparse") if reward == "both" else (reward,)
    for r in rewards:
        if r not in sc.rewards:
            raise ValueError(f"--reward {r}: scenario {sc.name!r} has reward tables {sorted(sc.rewards)}")
    tabular = [a for a in arms if a in ARMS]
    others = [a for a in arms if a not in ARMS]
    known = list(ARMS) + _sb3_arm_names()
    unknown = [a for a in others if a not in known]
    if unknown:
        raise ValueError(f"unknown arm(s) {', '.join(unknown)}; known: {', '.join(known)}")
    extractor = None
    if language not in ("oracle", "none"):
        from sar_pz.language import make_extractor

        extractor = make_extractor(language, knowledge=sc)
    facts = heard_facts(sc, language=language, extractor=extractor, seed=seed)
    log(f"scenario {sc.name}: arms {', '.join(arms)}; rewards {', '.join(rewards)}; {runs} runs x {episodes} episodes; "
        f"language {language}: {sum(len(f) for f in facts)} facts heard")
    t_train = time.perf_counter()
    data = run_tabular(sc, tabular, rewards, runs, episodes, seed=seed, workers=workers, shards=shards,
                       facts=facts, progress=progress) if tabular else {}
    train_s = time.perf_counter() - t_train
    if others:
        data.update(_run_sb3(sc, others, rewards, runs, episodes, seed, language, progress))
    rows = [summarize(a, r, data[(a, r)], episodes) for a in arms for r in rewards if (a, r) in data]
    doc = {
        "wall_s": 0.0, "train_s": train_s, "rows": rows,
        "config": {"arms": list(arms), "rewards": list(rewards), "runs": runs, "episodes": episodes,
                   "scenario": sc.name, "scenario_fingerprint": sc.fingerprint(), "seed": seed, "shards": shards,
                   "workers": workers, "language": language},
    }
    table = markdown_table(rows)
    if out:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "table.md").write_text(table)
        pngs = plot_curves({k: v["curves"] for k, v in data.items()}, out_dir)
        pngs.append(save_map(sc, out_dir))
        doc["files"] = [str(p) for p in [out_dir / "table.md", *pngs]]
    doc["wall_s"] = time.perf_counter() - t0
    if json_path:
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(doc, indent=2))
    log("\n" + table)
    log(f"training {train_s:.2f} s; total {doc['wall_s']:.2f} s" + (f"; outputs in {out}" if out else ""))
    return doc


def _sb3_arm_names() -> list[str]:
    try:
        from baselines import SB3_ARMS
    except ImportError:
        return []
    return list(SB3_ARMS)


def _run_sb3(scenario, arms, rewards, runs, episodes, seed, language, progress):
    from baselines import run_sb3_arms

    return run_sb3_arms(scenario, arms, rewards, runs, episodes, seed=seed, language=language, progress=progress)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench paper", description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", default=",".join(DEFAULT_ARMS), help="comma-separated arms (default: %(default)s)")
    p.add_argument("--reward", choices=("dense", "sparse", "both"), default="both")
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--episodes", type=int, default=1500)
    p.add_argument("--scenario", default="paper")
    p.add_argument("--json", dest="json_path", help="write the results as JSON here")
    p.add_argument("--out", help="directory for table.md and the PNGs")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--shards", type=int, default=2, help="independent seeded shards (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--language", choices=("oracle", "embedded", "ollama", "none"), default="oracle",
                   help="how the robot grounds what it hears (default: oracle, the informant's own facts)")
    p.add_argument("--quick", action="store_true", help="a reduced budget: 10 runs x 300 episodes")
    p.add_argument("--no-progress", action="store_true")
    return p


def main_args(args: argparse.Namespace) -> dict:
    runs, episodes = (min(args.runs, 10), min(args.episodes, 300)) if args.quick else (args.runs, args.episodes)
    if runs < 1 or episodes < 1 or args.workers < 1 or args.shards < 1:
        raise ValueError("--runs, --episodes, --workers and --shards must be at least 1")
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    if not arms:
        raise ValueError("--arms needs at least one arm")
    return run(arms, args.reward, runs, episodes, args.scenario, args.json_path, args.out, args.workers,
               args.shards, args.seed, args.language, progress=not args.no_progress)


if __name__ == "__main__":
    main_args(build_parser().parse_args())
