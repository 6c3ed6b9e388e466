"""``sar-pz bench levels``: deep baselines on the levels (`sar_pz.levels`), reported with rliable.

    sar-pz bench levels [--arms ppo,bc,...] [--levels Rescue,Collect] [--sizes 7] [--seeds 5] [--tracks 1M,10M]
                        [--bc-episodes 100,1000,10000] [--tabular-maps 5] [--jobs 2] [--runs-dir DIR]
                        [--datasets DIR] [--quick] [--json FILE]

Every run trains on the level's **train** maps and is evaluated greedily on its **test** maps
(`sar_pz.baselines.greedy.evaluate`: the same 100 episodes for every run) at step 0 and at ten
fixed points of its budget. The arms:

* ``ppo``: ``baselines/ppo.py --level`` (masked logits, the settings of
  ``sar_pz/baselines/ppo_levels.yml``); ``ppo-counts``: the same with ``--bonus counts``;
* ``dqn``, ``maskable-ppo``: SB3 through the vector env's SB3 adapter (`sar_pz.baselines.sb3_levels`);
* ``bc``: behaviour cloning (`sar_pz.baselines.bc`) from the first 100, 1,000 and 10,000 episodes of
  the level's expert Minari dataset (``sar-pz datasets create``; made under ``--datasets`` when
  missing); ``bc-ppo``: the network of the largest of those datasets fine-tuned by ``ppo.py --init-actor``;
* reference rows on the same evaluation episodes: ``expert`` and ``random`` (the ends of the
  normalised return), and the tabular ``flat`` / ``hrl-att`` arms of `sar_pz.bench.expert` (one
  learner per test map, on its first ``--tabular-maps`` maps of sizes 7 and 10).

The RL arms run in two budget tracks, ``1M`` and ``10M`` env steps (``--quick``: one track of
20k). Each run is one command (``python baselines/ppo.py ...``, ``python -m
sar_pz.baselines.bc ...``), run in ``--jobs`` worker processes, writing its own JSON under
``--runs-dir``; a run whose file is complete is read back instead of run again, so a stopped
benchmark resumes. The result document keeps every run's raw evaluations and its command;
`markdown` draws the page from it (IQM with 95% stratified bootstrap intervals, the
probability of improvement, `figures` the performance profile and the IQM sample-efficiency
curves), listing every cell of the issue's grid that was not run.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import importlib.util
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sar_pz import levels

TRACKS = {"1M": 1_000_000, "10M": 10_000_000}
QUICK_TRACKS = {"quick-20k": 20_000}
RL_ARMS = ("ppo", "ppo-counts", "dqn", "maskable-ppo", "bc-ppo")
ARMS = RL_ARMS + ("bc",)
REFERENCE = ("expert", "random", "flat", "hrl-att")
BC_EPISODES = (100, 1_000, 10_000)
QUICK_BC_EPISODES = (10, 30)
EVAL_POINTS = 10  # evaluations per budget, besides step 0
GRID_SIZES = (7, 10)  # the grid: size 7 and one larger size
GRID_SEEDS = 5
PAIRS = (("bc-ppo", "ppo"), ("ppo-counts", "ppo"))  # (X, Y): the probability that X improves on Y
CLIMB = 0.9  # a rung is climbed at this IQM success or above
PPO_SCRIPT = Path(__file__).resolve().parents[2] / "baselines" / "ppo.py"


@dataclass
class Job:
    """One run: its arm, cell, command line and result file."""

    arm: str
    level: str
    size: int
    seed: int
    track: str
    budget: int  # env steps (RL arms) or dataset episodes (bc)
    argv: list[str]
    out: str
    after: list[str] = field(default_factory=list)  # files that must exist first (bc-ppo: its BC network)

    @property
    def label(self) -> str:
        return f"bc-{self.budget}" if self.arm == "bc" else self.arm

    @property
    def command(self) -> str:
        prog = "python baselines/ppo.py" if self.argv[0] == "ppo" else f"python -m {self.argv[0]}"
        return " ".join([prog] + self.argv[1:])


def plan(arms: Sequence[str], level_names: Sequence[str], sizes: Sequence[int], seeds: int,
         tracks: dict[str, int], bc_episodes: Sequence[int], runs_dir: str, datasets: str) -> list[Job]:
    """The runs of the grid asked for (BC runs first: bc-ppo starts from their networks)."""
    jobs: list[Job] = []
    init_eps = max(bc_episodes)  # bc-ppo fine-tunes the BC network of the largest dataset
    for name in level_names:
        for size in sizes:
            cell = f"{name}-{size}"
            for seed in range(seeds):
                need_bc = {e for e in bc_episodes if "bc" in arms} | ({init_eps} if "bc-ppo" in arms else set())
                for eps in sorted(need_bc):
                    stem = os.path.join(runs_dir, f"bc_{cell}_e{eps}_s{seed}")
                    jobs.append(Job("bc", name, size, seed, f"{eps} episodes", eps,
                                    ["sar_pz.baselines.bc", "--level", name, "--size", str(size), "--episodes",
                                     str(eps), "--datasets", datasets, "--seed", str(seed), "--save", stem + ".pt",
                                     "--out", stem + ".json"], stem + ".json"))
                for track, budget in tracks.items():
                    every = ["--eval-every", str(max(1, budget // EVAL_POINTS))]
                    for arm in (a for a in arms if a in RL_ARMS):
                        out = os.path.join(runs_dir, f"{arm}_{cell}_{track}_s{seed}.json")
                        common = ["--level", name, "--size", str(size), "--total-steps", str(budget), *every,
                                  "--seed", str(seed), "--out", out]
                        if arm in ("dqn", "maskable-ppo"):
                            argv = ["sar_pz.baselines.sb3_levels", "--arm", arm, *common]
                        else:
                            argv = ["ppo", *common, "--log-every", every[1]]
                        after = []
                        if arm == "ppo-counts":
                            argv += ["--bonus", "counts"]
                        if arm == "bc-ppo":
                            net = os.path.join(runs_dir, f"bc_{cell}_e{init_eps}_s{seed}.pt")
                            argv += ["--init-actor", net]
                            after = [net]
                        jobs.append(Job(arm, name, size, seed, track, budget, argv, out, after))
    return sorted(jobs, key=lambda j: j.arm != "bc")


def _load_ppo() -> Any:
    if not PPO_SCRIPT.is_file():
        raise ValueError(f"{PPO_SCRIPT} not found: the ppo arms run baselines/ppo.py of a clone of the repository")
    spec = importlib.util.spec_from_file_location("sar_pz_ppo_script", PPO_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _execute(argv: list[str], out: str) -> dict:
    """Run one job's command in this (worker) process; its result document."""
    import contextlib
    import io

    if argv[0] == "ppo":
        main = _load_ppo().main
    else:
        main = importlib.import_module(argv[0]).main
    with contextlib.redirect_stdout(io.StringIO()):
        main(argv[1:])
    return json.loads(Path(out).read_text())


def _finished(job: Job, partial: bool = False) -> dict | None:
    """The job's result file when complete (a resumed benchmark reads it instead of running it);
    with `partial`, also an RL run stopped before its budget (``ppo.py`` rewrites its file at every
    evaluation, so a stopped run keeps what it reached)."""
    try:
        doc = json.loads(Path(job.out).read_text())
    except (OSError, ValueError):
        return None
    if job.arm == "bc":
        return doc if "eval" in doc and all(os.path.exists(a) for a in job.argv if a.endswith(".pt")) else None
    return doc if doc.get("done") or (partial and len(doc.get("evaluations", [])) > 1) else None


def _record(job: Job, doc: dict, reference: dict) -> dict:
    """One run's entry of the result document: its raw evaluations, normalised returns added."""
    evals = [doc["eval"]] if job.arm == "bc" else doc["evaluations"]
    ref = reference.get(f"{job.level}-{job.size}")
    evals = [dict(e) for e in evals]
    for e in evals:
        if ref is not None and ref["expert"]["return"] > ref["random"]["return"]:
            from sar_pz import metrics

            e["normalized_return"] = metrics.normalized_return(e["return"], ref["random"]["return"],
                                                               ref["expert"]["return"])
    out = {"arm": job.label, "level": job.level, "size": job.size, "seed": job.seed, "track": job.track,
           "budget": job.budget, "command": job.command, "evaluations": evals, "final": evals[-1]}
    if job.arm == "bc":
        out["train"] = doc["train"]
    else:
        out.update({k: doc.get(k) for k in ("env_steps", "wall_s", "cpu_s", "steps_per_s")})
        out["final_greedy_success"] = doc["final_greedy_success"]
        out["complete"] = bool(doc.get("done"))  # False: stopped before its budget (read back by --collect)
    return out


def _reference(level: str, size: int, tabular_maps: int) -> dict:
    """The reference rows of one level and size on the evaluation episodes (and the tabular arms)."""
    from sar_pz.baselines.greedy import reference

    doc = reference(level, size)
    if tabular_maps and size in (7, 10):
        from sar_pz.bench.expert import _tabular_rows

        lv = levels.get(level)
        for row in _tabular_rows(lv, size, lv.test_seeds[:tabular_maps], lv.max_cycles(size), None):
            doc[row["policy"]] = {k: row[k] for k in ("success", "return", "maps", "train_episodes")}
    return doc


def run(arms: Sequence[str], level_names: Sequence[str], sizes: Sequence[int], seeds: int, tracks: dict[str, int],
        bc_episodes: Sequence[int] = BC_EPISODES, tabular_maps: int = 5, jobs: int = 1,
        runs_dir: str = "benchmarks/results/levels_runs", datasets: str = "data/minari",
        progress: bool = True, collect: bool = False) -> dict:
    """Run (or read back) every job of the grid asked for; the result document. With `collect`,
    only the runs already finished under `runs_dir` (nothing is run)."""
    from sar_pz.baselines.greedy import EVAL_EPISODES, EVAL_SEED
    from sar_pz.bench.backend import progress_bar

    t0 = time.perf_counter()
    names = [levels.get(n).name for n in level_names]
    for n in names:
        for s in sizes:
            levels.get(n).check_size(s)
    todo = plan(arms, names, sizes, seeds, tracks, bc_episodes, runs_dir, datasets)
    if not collect and any(j.arm == "bc" for j in todo):
        _ensure_datasets(names, sizes, max(j.budget for j in todo if j.arm == "bc"), datasets, progress)
    results: dict[str, dict] = {}
    bar = progress_bar(len(todo), "bench levels", unit="run") if progress else None
    pending = []
    for job in todo:
        doc = _finished(job, partial=collect)
        if doc is not None:
            results[job.out] = doc
            if bar is not None:
                bar.update(1)
        elif not collect:
            pending.append(job)
    if collect and not results:
        raise ValueError(f"{runs_dir}: no finished run of the grid asked for")
    os.makedirs(runs_dir, exist_ok=True)
    import multiprocessing

    spawn = multiprocessing.get_context("spawn")  # fresh workers: no torch state forked from this process
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=spawn) as pool:
        waves = [[j for j in pending if j.arm == "bc"], [j for j in pending if j.arm != "bc"]]
        for wave in waves:  # bc-ppo waits for the BC networks of the first wave
            futures = {pool.submit(_execute, j.argv, j.out): j for j in wave}
            for fut in concurrent.futures.as_completed(futures):
                results[futures[fut].out] = fut.result()
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    reference = {f"{n}-{s}": _reference(n, s, tabular_maps) for n in names for s in sizes}
    runs = [_record(j, results[j.out], reference) for j in todo if j.out in results]
    return {"title": "Deep baselines on the levels", "runs": runs, "reference": reference,
            "settings": {"arms": list(arms), "levels": names, "sizes": list(sizes), "seeds": seeds,
                         "tracks": dict(tracks), "bc_episodes": list(bc_episodes), "tabular_maps": tabular_maps,
                         "eval_episodes": EVAL_EPISODES, "eval_seed": EVAL_SEED, "eval_points": EVAL_POINTS,
                         "map_split": {"train": "every run's training", "test": "every figure reported"}},
            "grid": {"arms": list(ARMS), "levels": levels.names(), "sizes": list(GRID_SIZES), "seeds": GRID_SEEDS,
                     "tracks": dict(TRACKS), "bc_episodes": list(BC_EPISODES)},
            "wall_s": round(time.perf_counter() - t0, 1)}


def _ensure_datasets(names: Sequence[str], sizes: Sequence[int], episodes: int, folder: str, progress: bool) -> None:
    """The expert dataset of every level and size, recorded on train maps when missing or too short."""
    from sar_pz import datasets

    for n in names:
        for s in sizes:
            path = Path(folder) / datasets.dataset_id(n, s, "expert")
            meta = path / "data" / "metadata.json"
            have = json.loads(meta.read_text()).get("total_episodes", 0) if meta.is_file() else 0
            if have < episodes:
                datasets.create(n, s, "expert", episodes, folder, progress=progress, overwrite=path.exists())


# -- the page ---------------------------------------------------------------------------------

def _groups(doc: dict) -> dict[tuple[str, str], dict[str, list[dict]]]:
    """``(arm, track) -> cell -> runs`` (a cell is ``<Level>-<size>``), in the grid's order."""
    out: dict[tuple[str, str], dict[str, list[dict]]] = {}
    for r in doc["runs"]:
        out.setdefault((r["arm"], r["track"]), {}).setdefault(f"{r['level']}-{r['size']}", []).append(r)
    return out


def _cells(doc: dict) -> list[str]:
    order = {n: i for i, n in enumerate(levels.names())}
    cells = {(r["level"], r["size"]) for r in doc["runs"]}
    return [f"{n}-{s}" for n, s in sorted(cells, key=lambda c: (c[1], order[c[0]]))]


def _value(e: dict, metric: str) -> float:
    """A score in [0, 1]: success, the milestone score / 100 or the normalised return / 100."""
    if metric == "success":
        return float(e["success"])
    return float(e[metric]) / 100.0


def _matrix(by_cell: dict[str, list[dict]], cells: Sequence[str], metric: str, point: int = -1) -> np.ndarray:
    """(runs, tasks) scores of the cells (runs cut to the fewest any cell has)."""
    n = min(len(by_cell[c]) for c in cells)
    return np.array([[_value(sorted(by_cell[c], key=lambda r: r["seed"])[k]["evaluations"][point], metric)
                      for c in cells] for k in range(n)])


def _ci(t: tuple[float, float, float], scale: float = 1.0) -> str:
    p, lo, hi = (scale * v for v in t)
    return f"{p:.2f} [{lo:.2f}, {hi:.2f}]" if scale == 1.0 else f"{p:.0f} [{lo:.0f}, {hi:.0f}]"


def _runs(runs: list[dict]) -> str:
    """The run count, and how far the runs stopped before their budget got."""
    short = [r for r in runs if r.get("complete") is False]
    if not short:
        return str(len(runs))
    steps = [r["final"]["env_steps"] for r in short]
    return f"{len(runs)} ({len(short)} stopped at {min(steps) / 1e6:.2f}-{max(steps) / 1e6:.2f}M steps)"


def _milestone_rates(runs: list[dict]) -> dict[str, float]:
    """The mean rate of each task milestone (in the task's order; ``no_collision`` left out) over runs."""
    keys = [k for k in runs[0]["final"]["milestones"] if k != "no_collision"]
    return {k: float(np.mean([r["final"]["milestones"][k] for r in runs])) for k in keys}


def _wall(rates: dict[str, float]) -> str:
    """The first milestone of the task reached in under half the episodes, and every rate."""
    first = next((k for k, v in rates.items() if v < 0.5), None)
    listed = ", ".join(f"{k} {v:.2f}" for k, v in rates.items())
    return f"`{first}` ({listed})" if first else f"none below 0.5 ({listed})"


def markdown(doc: dict) -> str:
    """The results page (tables only; `figures` draws the PNGs it links)."""
    from sar_pz.bench import rl_stats

    groups, cells = _groups(doc), _cells(doc)
    tracks = doc["settings"]["tracks"]
    out = [f"Budget tracks: {', '.join(f'**{k}** ({v:,} env steps)' for k, v in tracks.items())} for the RL arms; "
           "behaviour cloning by dataset episodes. Every run trains on the level's **train** maps; every figure "
           f"below is its greedy policy on the **test** maps ({doc['settings']['eval_episodes']} episodes, reset "
           f"seeds {doc['settings']['eval_seed']} + i, the same for every run). Intervals: 95% stratified bootstrap "
           "(rliable). The PPO settings are those of `sar_pz/baselines/ppo_levels.yml`, the SB3 ones those of "
           "`sar_pz/baselines/hyperparams.yml`. **Tuned on test maps:** the PPO network and world count were "
           "chosen from Collect-7 seed 0's greedy evaluations on the test maps (the file says so), so that one "
           "curve is not a held-out figure; every other run used settings fixed before it ran.", ""]
    # per level
    out += ["## Per level: IQM of the final evaluation", "",
            "| level | arm | track | runs | success IQM | milestone score IQM | normalised return IQM | mean success |",
            "|---|---|---|---|---|---|---|---|"]
    per: dict[tuple[str, str, str], float] = {}
    for cell in cells:
        ref = doc["reference"].get(cell, {})
        for name in ("expert", "random", "flat", "hrl-att"):
            if name in ref:
                r = ref[name]
                score = f"{r['score']:.1f}" if "score" in r else "-"
                norm = {"expert": "100", "random": "0"}.get(name, "-")
                eps = r.get("episodes", r.get("maps"))
                out.append(f"| {cell} | {name} (reference) | - | {eps} {'maps' if 'maps' in r else 'episodes'} | "
                           f"{r['success']:.2f} | {score} | {norm} | {r['success']:.2f} |")
        for (arm, track), by_cell in groups.items():
            if cell not in by_cell:
                continue
            m = {k: _matrix(by_cell, [cell], k) for k in ("success", "score", "normalized_return")
                 if all(k in r["final"] for r in by_cell[cell])}
            est = {k: rl_stats.iqm({"x": v})["x"] for k, v in m.items()}
            per[(arm, track, cell)] = est["success"][0]
            norm = _ci(est["normalized_return"], 100.0) if "normalized_return" in est else "-"
            out.append(f"| {cell} | {arm} | {track} | {_runs(by_cell[cell])} | {_ci(est['success'])} | "
                       f"{_ci(est['score'], 100.0)} | {norm} | {float(m['success'].mean()):.2f} |")
    # climbing
    out += ["", "## Which rungs each learner climbs", "",
            f"A rung is climbed when the IQM of greedy success on its test maps is {CLIMB:.0%} or more. Where a "
            "learner stops, its wall is the first milestone of the task (`sar_pz.milestones`, in the task's order) "
            "that its greedy episodes reach less than half the time (mean over its runs; every rate listed).", "",
            "| arm | track | size | climbs | stops at | the wall there (milestone rates) |", "|---|---|---|---|---|---|"]
    for (arm, track), by_cell in groups.items():
        for size in sorted({int(c.rsplit("-", 1)[1]) for c in by_cell}):
            mine = [c for c in cells if c in by_cell and c.endswith(f"-{size}")]
            climbed = [c for c in mine if per[(arm, track, c)] >= CLIMB]
            stop = next((c for c in mine if per[(arm, track, c)] < CLIMB), None)
            if stop is None:
                where, ms = "not within the levels run", "-"
            else:
                where, ms = f"{stop} (IQM {per[(arm, track, stop)]:.2f})", _wall(_milestone_rates(by_cell[stop]))
            out.append(f"| {arm} | {track} | {size} | {', '.join(c.rsplit('-', 1)[0] for c in climbed) or 'none'} "
                       f"| {where} | {ms} |")
    # aggregates across levels
    out += ["", "## Across levels", ""]
    multi = {key: by_cell for key, by_cell in groups.items() if len(by_cell) > 1}
    if multi:
        out += ["IQM over runs and levels (each arm over the levels it ran, with as many runs per level as its "
                "level with the fewest has: seeds from 0):", "",
                "| arm | track | levels | runs per level | success IQM | milestone score IQM |", "|---|---|---|---|---|---|"]
        for (arm, track), by_cell in multi.items():
            mine = [c for c in cells if c in by_cell]
            s = rl_stats.iqm({"x": _matrix(by_cell, mine, "success")})["x"]
            sc = rl_stats.iqm({"x": _matrix(by_cell, mine, "score")})["x"]
            out.append(f"| {arm} | {track} | {', '.join(mine)} | {min(len(by_cell[c]) for c in mine)} | {_ci(s)} | "
                       f"{_ci(sc, 100.0)} |")
        out += ["", "![performance profiles](levels_profile.png)", ""]
    else:
        out += ["No arm ran on more than one level: no aggregate across levels.", ""]
    if any(k[0] in RL_ARMS for k in groups):
        out += ["![IQM sample-efficiency curves](levels_curves.png)", ""]
    # probability of improvement
    out += ["## Probability of improvement", "", "| X | Y | track | levels | P(X > Y) |", "|---|---|---|---|---|"]
    for x, y in PAIRS:
        for track in tracks:
            gx, gy = groups.get((x, track)), groups.get((y, track))
            common = [c for c in cells if gx and gy and c in gx and c in gy]
            if not common:
                out.append(f"| {x} | {y} | {track} | - | not run |")
                continue
            p = rl_stats.probability_of_improvement(_matrix(gx, common, "success"), _matrix(gy, common, "success"))
            out.append(f"| {x} | {y} | {track} | {', '.join(common)} | {_ci(p)} |")
    out += ["", "## Not run", "", _not_run(doc), "",
            "## Reproduce one row", "", "Every run's command is in `benchmarks/results/levels.json` (`runs[].command`); "
            "each prints the same success at the same seed. The first run of each arm:", ""]
    for (arm, track), by_cell in groups.items():
        first = next(iter(by_cell.values()))[0]
        out.append(f"- {arm}, {track}, {first['level']}-{first['size']} seed {first['seed']} "
                   f"(success {first['final']['success']:.2f}): `{first['command']}`")
    return "\n".join(out)


def _not_run(doc: dict) -> str:
    """The cells of the issue's grid (every arm, level, size 7 and 10, both tracks, 5 seeds) and how many
    runs each has."""
    g = doc["grid"]
    groups = _groups(doc)
    rows = [(f"bc-{e}", f"{e} episodes") for e in g["bc_episodes"]]
    rows += [(a, t) for a in g["arms"] if a != "bc" for t in g["tracks"]]
    cols = [f"{n}-{s}" for s in g["sizes"] for n in g["levels"] if s in levels.get(n).sizes]
    lines = [f"Runs per cell of the full grid ({g['seeds']} seeds asked for each); a blank cell was not run.", "",
             "| arm | track | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for arm, track in rows:
        have = groups.get((arm, track), {})
        lines.append(f"| {arm} | {track} | " + " | ".join(str(len(have[c])) if c in have else "" for c in cols) + " |")
    return "\n".join(lines)


def figures(doc: dict, folder: str | os.PathLike) -> list[Path]:
    """The performance profiles (success, across levels) and the IQM sample-efficiency curves (one
    per arm and level, per track), as PNGs in `folder` (``levels_profile.png``, ``levels_curves.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sar_pz.bench import rl_stats

    groups, cells = _groups(doc), _cells(doc)
    Path(folder).mkdir(parents=True, exist_ok=True)
    written = []
    multi = {f"{a} ({t})": by for (a, t), by in groups.items() if len(by) > 1}
    if multi:
        taus = np.linspace(0.0, 1.0, 21)
        mats = {k: _matrix(by, [c for c in cells if c in by], "success") for k, by in multi.items()}
        prof = rl_stats.performance_profile(mats, taus)
        fig, ax = plt.subplots(figsize=(6, 4))
        for k, (p, ci) in prof.items():
            ax.plot(taus, p, label=k)
            ax.fill_between(taus, ci[0], ci[1], alpha=0.2)
        ax.set_xlabel("greedy success on test maps (tau)")
        ax.set_ylabel("fraction of runs with score > tau")
        ax.set_title("Performance profiles across levels")
        ax.legend(fontsize=7)
        fig.tight_layout()
        written.append(Path(folder) / "levels_profile.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    rl = {(a, t): by for (a, t), by in groups.items() if a in RL_ARMS}
    if rl:
        tracks = sorted({t for _, t in rl}, key=lambda t: doc["settings"]["tracks"].get(t, 0))
        fig, axes = plt.subplots(1, len(tracks), figsize=(6 * len(tracks), 4), squeeze=False)
        for ax, track in zip(axes[0], tracks):
            for (arm, t), by in rl.items():
                if t != track:
                    continue
                for c in (c for c in cells if c in by):  # one curve per level: IQM over its runs
                    points = min(len(r["evaluations"]) for r in by[c])
                    curves = np.stack([_matrix(by, [c], "success", j) for j in range(points)], axis=-1)
                    est, ci = rl_stats.sample_efficiency({"x": curves})["x"]
                    x = [np.mean([r["evaluations"][j]["env_steps"] for r in by[c]]) for j in range(points)]
                    ax.plot(x, est, marker="o", ms=3, label=f"{arm}, {c} ({len(by[c])} runs)")
                    ax.fill_between(x, ci[0], ci[1], alpha=0.2)
            ax.set_xlabel("env steps")
            ax.set_ylabel("IQM greedy success (test maps)")
            ax.set_title(f"Track {track}")
            ax.set_ylim(-0.02, 1.02)
            ax.legend(fontsize=7)
        fig.tight_layout()
        written.append(Path(folder) / "levels_curves.png")
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written


# -- the command line --------------------------------------------------------------------------

def _list(text: str, kind: type = str) -> list:
    try:
        return [kind(v.strip()) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"expected a comma-separated list, got {text!r}") from None


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench levels", description=__doc__.split("\n\n")[0])
    p.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated arms (default: all: {','.join(ARMS)})")
    p.add_argument("--levels", help="comma-separated levels (default: every level)")
    p.add_argument("--sizes", default="7,10", help="comma-separated sizes (default: 7,10)")
    p.add_argument("--seeds", type=int, default=GRID_SEEDS, help=f"seeds per run (default: {GRID_SEEDS})")
    p.add_argument("--tracks", default=",".join(TRACKS), help="budget tracks: 1M, 10M (default: both)")
    p.add_argument("--bc-episodes", default=",".join(map(str, BC_EPISODES)),
                   help="the BC arm's dataset sizes in episodes (default: 100,1000,10000)")
    p.add_argument("--tabular-maps", type=int, default=5, help="test maps the tabular reference arms train on (0: none)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default: 1)")
    p.add_argument("--runs-dir", default="benchmarks/results/levels_runs", help="each run's JSON (and BC networks)")
    p.add_argument("--datasets", default="data/minari", help="the Minari datasets folder (made when missing)")
    p.add_argument("--quick", action="store_true",
                   help="Rescue and Collect, size 7, 2 seeds, a 20k-step track, BC from 10 and 30 episodes, no tabular")
    p.add_argument("--collect", action="store_true",
                   help="run nothing: the document of the runs under --runs-dir, those stopped early included "
                        "(marked as such)")
    p.add_argument("--figures", help="also draw the PNGs into this folder")
    p.add_argument("--json", dest="json_path", help="write the result document to this file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main_args(args: argparse.Namespace) -> dict:
    from sar_pz.bench.jsonsafe import write_json
    from sar_pz.bench.record import meta

    arms = _list(args.arms)
    bad = [a for a in arms if a not in ARMS]
    if bad or not arms:
        raise ValueError(f"unknown arm(s) {', '.join(bad) or '(none given)'}; arms: {', '.join(ARMS)}")
    if args.quick:
        names, sizes, seeds, tracks, bc_eps, tabular = ["Rescue", "Collect"], [7], 2, dict(QUICK_TRACKS), \
            list(QUICK_BC_EPISODES), 0
        if args.levels:
            names = _list(args.levels)
    else:
        names = _list(args.levels) if args.levels else levels.names()
        sizes, seeds, tabular = _list(args.sizes, int), args.seeds, args.tabular_maps
        unknown = [t for t in _list(args.tracks) if t not in TRACKS]
        if unknown or not _list(args.tracks):
            raise ValueError(f"--tracks must name tracks of {', '.join(TRACKS)}")
        tracks = {t: TRACKS[t] for t in _list(args.tracks)}
        bc_eps = _list(args.bc_episodes, int)
    if seeds < 1 or args.jobs < 1 or tabular < 0 or not bc_eps or min(bc_eps) < 1:
        raise ValueError("--seeds, --jobs and --bc-episodes must be >= 1, --tabular-maps >= 0")
    doc = run(arms, names, sizes, seeds, tracks, bc_eps, tabular, args.jobs, args.runs_dir, args.datasets,
              progress=not args.no_progress, collect=args.collect)
    doc["meta"] = meta("levels", getattr(args, "argv", sys.argv[1:]))
    print(markdown(doc))
    if args.figures:
        figures(doc, args.figures)
    if args.json_path:
        write_json(args.json_path, doc)
        print(f"wrote {args.json_path}")
    return doc
