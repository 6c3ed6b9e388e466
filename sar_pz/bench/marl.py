"""``sar-pz bench marl``: cooperative MARL on the multi-robot levels, through BenchMARL (the
``benchmarl`` extra, in a venv of its own: see the installation page).

    sar-pz bench marl [--quick] [--tasks RESCUE_2,COLLECT_2,ORDERED_2] [--algorithms mappo,ippo,qmix,vdn]
                      [--seeds 5] [--frames 20000] [--episodes 100] [--json FILE] [--out DIR] [--resume]
                      [--no-progress]

For each task (`sar_pz.benchmarl.SARTask`: a level at R robots, team reward, its train maps),
algorithm and seed, BenchMARL's own `Experiment` trains with BenchMARL's own algorithm config
(``get_from_yaml()``, unchanged) and MLP models for ``--frames`` environment frames (one frame is
one team step of one world); the experiment's settings changed from BenchMARL's defaults are those
a budget needs (`experiment_config`). Each trained policy then plays ``--episodes`` episodes on the
level's *test* maps (world ``k`` reset with seed ``TEST_SEED + k``, deterministic actions), as do
the team expert (`sar_pz.expert`, one run) and the uniform-random policy over the allowed actions
(one run per seed). Per run: team success rate, victims saved, collisions and steps per episode,
the team's return and the Crafter-style milestone score (`sar_pz.metrics`; a team reaches a
milestone when any robot does, ``no_collision`` when every robot does), and who did what
(`sar_pz.teamwork`: the share of episodes in which more than one robot worked, the entropy of the
work shares, the overlap of the information types collected, idle robots, and per robot the
victims saved and types held). Across seeds: the
interquartile mean with a 95% stratified bootstrap interval (rliable, 2000 resamples; with one
seed the interval is that run's value). BenchMARL's marl-eval JSON of every run is merged into
``marl_eval.json`` in ``--out`` (``benchmarks/results/marl/`` for the stored result).

The result is written to ``--json`` after every run (``not_run`` lists the training runs still to
come) and a line per training run reports its frames/s and the time left; ``--resume`` keeps the
runs already in ``--json`` (same frames, episodes and test seed; the grid may grow) and runs the
rest, so a long grid can be stopped and started again losing at most the run in progress.

``--quick``: one task (RESCUE_2), MAPPO, one seed, two iterations of 1,000 frames, 8 episodes.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sar_pz.extras import require
from sar_pz.teamwork import DIVISION, evaluate

ALGORITHMS = ("mappo", "ippo", "qmix", "vdn")
TASKS = ("RESCUE_2", "COLLECT_2", "ORDERED_2")
METRICS = ("success", "victims_saved", "collisions", "steps", "return", "score")
TEST_SEED = 1_000_000_000
QUICK = {"tasks": ("RESCUE_2",), "algorithms": ("mappo",), "seeds": 1, "frames": 2000, "episodes": 8}


def experiment_config(frames: int, quick: bool, folder: str) -> Any:
    """BenchMARL's default `ExperimentConfig` with the budget's settings: `frames` in batches of
    1,000 frames (100 worlds x 10 steps) for on- and off-policy algorithms alike, 4 minibatch passes
    over minibatches of 250 (on-policy) or 20 optimiser steps of 128 (off-policy) per batch, exploration annealed over
    the first half, CSV logs and the marl-eval JSON in `folder` (BenchMARL's own evaluation, 10 episodes
    on the task's train maps at the end of training: the benchmark's rows come from its own episodes on
    the test maps), no rendering."""
    from benchmarl.experiment import ExperimentConfig

    c = ExperimentConfig.get_from_yaml()
    c.max_n_frames = int(frames)
    c.on_policy_collected_frames_per_batch = c.off_policy_collected_frames_per_batch = 1000
    c.on_policy_n_envs_per_worker = c.off_policy_n_envs_per_worker = 100
    c.on_policy_n_minibatch_iters, c.on_policy_minibatch_size = (2, 500) if quick else (4, 250)
    c.off_policy_n_optimizer_steps, c.off_policy_train_batch_size = (5, 128) if quick else (20, 128)
    c.exploration_anneal_frames = max(1, int(frames) // 2)
    c.lr = 3e-4
    c.evaluation, c.evaluation_interval, c.evaluation_episodes = True, int(frames), 10  # marl-eval's JSON
    c.render = False
    c.loggers = ["csv"]
    c.create_json = True
    c.checkpoint_at_end = False
    c.save_folder = folder
    return c


def _algorithm(name: str) -> Any:
    from benchmarl import algorithms

    return {"mappo": algorithms.MappoConfig, "ippo": algorithms.IppoConfig, "qmix": algorithms.QmixConfig,
            "vdn": algorithms.VdnConfig}[name].get_from_yaml()


def _policy(experiment: Any) -> Any:
    """The trained policy of `experiment` as ``act(obs) -> (N, R) actions`` (deterministic)."""
    import torch
    from tensordict import TensorDict
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    policy = experiment.policy

    def act(obs: dict) -> np.ndarray:
        n, r = obs["action_mask"].shape[:2]
        td = TensorDict({"agents": TensorDict({
            "observation": torch.from_numpy(obs["observation"]),
            "action_mask": torch.from_numpy(obs["action_mask"].astype(bool))}, batch_size=(n, r))}, batch_size=(n,))
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return policy(td).get(("agents", "action")).numpy()
    return act


def _merge(into: dict, new: dict) -> None:
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def iqm_ci(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """The IQM of `scores` ``(runs, tasks)`` and its 95% stratified bootstrap interval (rliable)."""
    scores = np.asarray(scores, float)
    key = (scores.shape, scores.tobytes(), reps, seed)
    if key not in _IQM:  # the document is rewritten after every run: unchanged groups are not resampled
        _IQM[key] = _iqm_ci(scores, reps, seed)
    return _IQM[key]


_IQM: dict = {}


def _iqm_ci(scores: np.ndarray, reps: int, seed: int) -> tuple[float, float, float]:
    require("benchmarl", "rliable")
    from rliable import library as rly
    from rliable import metrics as rmetrics

    scores = np.asarray(scores, float)
    if scores.shape[0] < 2:
        value = float(rmetrics.aggregate_iqm(scores))
        return value, value, value
    point, ci = rly.get_interval_estimates({"x": scores}, lambda x: np.array([rmetrics.aggregate_iqm(x)]),
                                           reps=reps, random_state=np.random.RandomState(seed))
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def jobs(tasks: Sequence[str], algorithms: Sequence[str], seeds: int) -> list[tuple[str, str, int]]:
    """Every run of a grid, in the order they run: the expert (one per task), the random team (one
    per task and seed), then the training runs seed by seed (a budget cut short still covers every
    task and algorithm)."""
    return ([(t, "expert", 0) for t in tasks] + [(t, "random", k) for t in tasks for k in range(seeds)]
            + [(t, a, k) for k in range(seeds) for t in tasks for a in algorithms])


def resumed_rows(json_path: str | Path, config: dict) -> list[dict]:
    """The rows of the result at `json_path` to keep for `config` (`--resume`): it must have been
    run at the same budget (frames, episodes, test seed, quick) and every stored run must lie in
    `config`'s grid (which may add tasks, algorithms or seeds)."""
    stored = json.loads(Path(json_path).read_text())
    for key in ("frames", "episodes", "test_seed", "quick"):
        if stored["config"].get(key) != config[key]:
            raise ValueError(f"--resume: {json_path} was run with {key}={stored['config'].get(key)!r}, "
                             f"not {config[key]!r}; resume it with the same budget or write another --json")
    grid = set(jobs(config["tasks"], config["algorithms"], config["seeds"]))
    outside = [f"{r['task']} {r['algorithm']} seed {r['seed']}" for r in stored["rows"]
               if (r["task"], r["algorithm"], r["seed"]) not in grid]
    if outside:
        raise ValueError(f"--resume: {json_path} holds runs outside this grid ({', '.join(outside)}); "
                         "give --tasks, --algorithms and --seeds that include them")
    return list(stored["rows"])


def run(tasks: Sequence[str] = TASKS, algorithms: Sequence[str] = ALGORITHMS, seeds: int = 5, frames: int = 20000,
        episodes: int = 100, quick: bool = False, out: str | None = None, progress: bool = True,
        json_path: str | None = None, resume: bool = False) -> dict:
    """Train and evaluate every (task, algorithm, seed); returns the result document (also written to
    `json_path` after every run, with ``not_run`` listing the runs still to come). With `resume`,
    the runs already in `json_path` (`resumed_rows`) are kept and not run again, and the
    marl-eval JSON already in `out` is extended."""
    require("benchmarl", "benchmarl", "rliable")
    from benchmarl.experiment import Experiment
    from benchmarl.models.mlp import MlpConfig

    from sar_pz.bench.jsonsafe import write_json
    from sar_pz.benchmarl import SARTask

    bad = [a for a in algorithms if a not in ALGORITHMS]
    if bad:
        raise ValueError(f"unknown algorithm(s) {bad}; choose from {', '.join(ALGORITHMS)}")
    unknown = [t for t in tasks if t not in SARTask.__members__]
    if unknown:
        raise ValueError(f"unknown task(s) {unknown}; tasks are {', '.join(SARTask.__members__)}")
    if seeds < 1 or frames < 1000 or episodes < 1:
        raise ValueError("--seeds and --episodes must be at least 1, --frames at least 1000")
    if resume and not json_path:
        raise ValueError("--resume continues the result of --json: give --json FILE (and the same --out)")
    config = {"tasks": list(tasks), "algorithms": list(algorithms), "seeds": seeds, "frames": frames,
              "episodes": episodes, "quick": quick, "test_seed": TEST_SEED}
    rows = resumed_rows(json_path, config) if resume and Path(json_path).exists() else []
    folder = Path(out) if out else Path(tempfile.mkdtemp(prefix="sar-pz-marl-"))
    folder.mkdir(parents=True, exist_ok=True)
    runs_dir = folder / "runs"
    runs_dir.mkdir(exist_ok=True)
    marl_eval: dict = {}
    if resume and (folder / "marl_eval.json").exists():
        marl_eval = json.loads((folder / "marl_eval.json").read_text())
    doc = {"title": "Cooperative MARL on the multi-robot levels (BenchMARL)", "config": config, "rows": rows,
           "marl_eval": "marl_eval.json"}

    def save() -> None:  # after every run, so a run cut short keeps what it measured
        done = {(r["task"], r["algorithm"], r["seed"]) for r in doc["rows"]}
        doc["not_run"] = [f"{t} {a} seed {k}" for t, a, k in jobs(tasks, algorithms, seeds)
                          if a in algorithms and (t, a, k) not in done]
        doc["summary"] = aggregate(doc["rows"])
        (folder / "marl_eval.json").write_text(json.dumps(marl_eval, indent=1))
        if json_path:
            write_json(json_path, doc)

    done = {(r["task"], r["algorithm"], r["seed"]) for r in rows}
    todo = [j for j in jobs(tasks, algorithms, seeds) if j not in done]
    training = [j for j in todo if j[1] in algorithms]
    if progress and done:
        print(f"resuming {json_path}: {len(done)} runs kept, {len(todo)} to run ({len(training)} training)", flush=True)
    spent: list[float] = []
    for task_name, algo, seed in todo:
        task = SARTask[task_name].get_task()
        test_maps = dict(task.config, map_seed="test")  # trained on the train maps, played on the test maps
        if algo in ("expert", "random"):
            row = {"task": task_name, "algorithm": algo, "seed": seed, "frames": 0, "seconds": 0.0,
                   **evaluate(test_maps, algo, episodes, seed, TEST_SEED)}
        else:
            start = time.perf_counter()
            exp = Experiment(task=task, algorithm_config=_algorithm(algo), model_config=MlpConfig.get_from_yaml(),
                             critic_model_config=MlpConfig.get_from_yaml(), seed=seed,
                             config=experiment_config(frames, quick, str(runs_dir)))
            exp.run()
            seconds = time.perf_counter() - start
            spent.append(seconds)
            row = {"task": task_name, "algorithm": algo, "seed": seed, "frames": int(exp.total_frames),
                   "seconds": round(seconds, 1), **evaluate(test_maps, _policy(exp), episodes, 0, TEST_SEED)}
            for f in Path(exp.folder_name).glob("*.json"):
                _merge(marl_eval, json.loads(f.read_text()))
        doc["rows"].append(row)
        save()
        if progress and algo not in ("expert", "random"):
            n = len(spent)
            left = (len(training) - n) * float(np.mean(spent))
            print(f"[{n}/{len(training)}] {task_name} {algo} seed {seed}: success {row['success']:.2f} "
                  f"score {row['score']:.1f} split {row['split']:.2f} ({row['seconds']} s, "
                  f"{row['frames'] / max(seconds, 1e-9):.0f} frames/s; about {left / 60:.0f} min left)", flush=True)
    if not todo:
        save()
    return doc


def aggregate(rows: list[dict]) -> list[dict]:
    """Per (task, algorithm) and over all tasks per algorithm: each metric's IQM over seeds and its
    95% stratified bootstrap interval (the `DIVISION` measures where every run has them), and per
    task the mean over seeds of ``saves_by_robot`` and ``types_by_robot``."""
    out = []
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    for algo in dict.fromkeys(r["algorithm"] for r in rows):
        for task in [*tasks, "all"]:
            chosen = [t for t in tasks if task in ("all", t)]
            per = {t: [r for r in rows if r["algorithm"] == algo and r["task"] == t] for t in chosen}
            n = min(len(v) for v in per.values())
            if n == 0 or (task == "all" and len(tasks) < 2):
                continue
            entry: dict[str, Any] = {"task": task, "algorithm": algo, "seeds": n}
            runs = [per[t][k] for t in chosen for k in range(n)]
            for m in (*METRICS, *DIVISION):
                if all(m in r for r in runs):
                    scores = np.array([[per[t][k][m] for t in chosen] for k in range(n)])
                    entry[m] = dict(zip(("iqm", "low", "high"), iqm_ci(scores)))
            if task != "all":
                for m in ("saves_by_robot", "types_by_robot"):
                    if all(m in r for r in runs):
                        entry[m] = np.mean([r[m] for r in runs], 0).tolist()
            out.append(entry)
    return out


def _cell(e: dict, m: str) -> str:
    return f"{e[m]['iqm']:.2f} [{e[m]['low']:.2f}, {e[m]['high']:.2f}]"


def markdown(doc: dict) -> str:
    """The results page's tables: the team's outcome and its division of labour, IQM [95% interval]
    per task and algorithm, then what they show."""
    head = "| task | algorithm | seeds | success | victims saved | collisions | steps | return | score |"
    lines = [head, "|" + "---|" * 9]
    for e in doc["summary"]:
        lines.append(f"| {e['task']} | {e['algorithm']} | {e['seeds']} | " + " | ".join(_cell(e, m) for m in METRICS)
                     + " |")
    lines += ["", "Division of labour (`sar_pz.teamwork`): *split*, the share of episodes in which more than one "
                  "robot did some work (collected an information type or saved a victim); *work entropy*, the "
                  "entropy of the robots' shares of that work over ln R (0: one robot did it all, 1: equal shares); "
                  "*overlap*, the share of the collected types that two or more robots collected (each robot must "
                  "collect a type itself to use it); *idle*, the share of robots that did nothing; per robot, the "
                  "victims it saved and the types it held per episode (means over seeds)."]
    recorded = [e for e in doc["summary"] if all(m in e for m in DIVISION)]
    if recorded:
        lines += ["", "| task | algorithm | seeds | split | work entropy | overlap | idle | saves by robot | "
                      "types by robot |", "|" + "---|" * 9]
        for e in recorded:
            per_robot = [" / ".join(f"{v:.2f}" for v in e.get(m, ())) for m in ("saves_by_robot", "types_by_robot")]
            lines.append(f"| {e['task']} | {e['algorithm']} | {e['seeds']} | "
                         + " | ".join([*(_cell(e, m) for m in DIVISION), *per_robot]) + " |")
    missing = [f"{e['task']} {e['algorithm']}" for e in doc["summary"] if e not in recorded and e["task"] != "all"]
    before = "this result was measured before `bench marl` kept who did what; a new run records it."
    if missing:
        lines += ["", f"Not recorded for {', '.join(missing)}: {before}" if recorded else f"Not recorded: {before}"]
    lines += ["", "What the numbers show of cooperation:", "", *findings(doc["summary"])]
    c = doc["config"]
    missing = doc.get("not_run")
    lines += ["", f"Budget: {c['frames']:,} frames per run; {c['episodes']} test-map episodes per run."]
    if missing:
        whole = len(c["tasks"]) * len(c["algorithms"])
        parts = []
        for k in range(c["seeds"]):
            of_seed = [m.removesuffix(f" seed {k}") for m in missing if m.endswith(f" seed {k}")]
            if len(of_seed) == whole:
                parts.append(f"seed {k} of every task and algorithm")
            elif of_seed:
                parts.append(f"seed {k} of " + ", ".join(of_seed))
        lines += ["", f"Not run ({len(missing)} of the {whole * c['seeds']} training runs asked; the budget of the day "
                      "ran out): " + "; ".join(parts) + "."]
    return "\n".join(lines)


def _division_text(name: str, e: dict) -> str:
    text = (f"{name}: more than one robot worked in {e['split']['iqm']:.0%} of episodes, work entropy "
            f"{e['work_entropy']['iqm']:.2f}, overlap {e['overlap']['iqm']:.0%}")
    if "saves_by_robot" in e:
        text += ", victims saved per episode by robot " + " / ".join(f"{v:.2f}" for v in e["saves_by_robot"])
    return text


def findings(summary: list[dict]) -> list[str]:
    """Lines per task, read off the tables: the best learner by success IQM against the random
    and expert rows, whether its interval clears the random row's, and who did what in the expert,
    best learner and random teams."""
    out = []
    for task in dict.fromkeys(e["task"] for e in summary if e["task"] != "all"):
        rows = {e["algorithm"]: e for e in summary if e["task"] == task}
        learners = [a for a in rows if a not in ("expert", "random")]
        if not learners or "random" not in rows:
            continue
        best = max(learners, key=lambda a: rows[a]["success"]["iqm"])
        b, r = rows[best]["success"], rows["random"]["success"]
        e = rows.get("expert", {}).get("success", {"iqm": float("nan")})
        n = rows[best]["seeds"]
        own = "its interval" if n > 1 else "one seed, no interval of its own, and its value"
        verdict = ("above" if b["low"] > r["high"] else "below" if b["high"] < r["low"] else "overlapping")
        out.append(f"- {task}: the best learner, {best}, saves the victim in {b['iqm']:.0%} of test episodes "
                   f"(IQM over {n} seed{'s' if n > 1 else ''}; {own} {verdict} the random team's interval, "
                   f"[{r['low']:.0%}, {r['high']:.0%}]); the expert team {e['iqm']:.0%}.")
        teams = [(f"the {a} team" if a in ("expert", "random") else a, rows[a])
                 for a in ("expert", best, "random") if a in rows and all(m in rows[a] for m in DIVISION)]
        if teams:
            out.append(f"- {task}, who did what: " + "; ".join(_division_text(*t) for t in teams) + ".")
    return out


def build_parser(p: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = p or argparse.ArgumentParser(prog="sar-pz bench marl", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="one task, MAPPO, one seed, two iterations (CI)")
    p.add_argument("--tasks", default=",".join(TASKS), help=f"comma-separated SARTask names (default {','.join(TASKS)})")
    p.add_argument("--algorithms", default=",".join(ALGORITHMS), help="comma-separated: mappo, ippo, qmix, vdn")
    p.add_argument("--seeds", type=int, default=5, help="seeds per (task, algorithm) (default 5)")
    p.add_argument("--frames", type=int, default=20000, help="training frames per run (default 20000)")
    p.add_argument("--episodes", type=int, default=100, help="test-map episodes per run (default 100)")
    p.add_argument("--out", default=None, help="folder of BenchMARL's runs and marl_eval.json (default: a temp dir)")
    p.add_argument("--json", dest="json_path", default=None, help="write the result document here")
    p.add_argument("--resume", action="store_true",
                   help="keep the runs already in --json (same budget) and run only the rest")
    p.add_argument("--no-progress", action="store_true", help="no line per run")
    return p


def main_args(args: argparse.Namespace) -> int:
    opts: dict[str, Any] = {"tasks": tuple(args.tasks.split(",")), "algorithms": tuple(args.algorithms.split(",")),
                            "seeds": args.seeds, "frames": args.frames, "episodes": args.episodes}
    if args.quick:
        opts.update(QUICK)
    doc = run(**opts, quick=args.quick, out=args.out, progress=not args.no_progress, json_path=args.json_path,
              resume=args.resume)
    print(markdown(doc))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.argv = argv
    return main_args(args)


if __name__ == "__main__":
    raise SystemExit(main())
