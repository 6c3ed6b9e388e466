"""``sar-pz bench reading``: an agent that reads the informants' words, against agents handed facts.

    sar-pz bench reading [--sizes 7] [--seeds 5] [--episodes 1000] [--min-updates 1000] [--quick] [--json FILE]

On the Words level (hazards known only from what the informants say), four agents, each the
same deep network (`sar_pz.baselines.ego.network`, 256 units) trained by behaviour cloning from
the expert (`sar_pz.baselines.bc.record`: expert episodes from the native vector env on the
**train** maps with ``phrasing="train"``, then `sar_pz.baselines.bc.train`):

* ``reader``: ``language="tokens"`` through `sar_pz.baselines.reader.Reader` (the words and the
  landmark names as token ids, attention from the cells to the words);
* ``oracle``: the egocentric view given the informants' own facts (``language="oracle"``, the
  upper bound);
* ``embedded``: the same given the offline extractor's facts (``language="embedded"``);
* ``none``: the same given no language (a lower bound: the map only).

Each is evaluated greedily (`sar_pz.baselines.greedy.evaluate`) on the level's **test** maps
under each condition: ``train`` (the training wording), ``test`` (held-out wording,
``phrasing="test"``) and ``decoys`` (held-out wording, and the Y seat a ``decoy`` of Z:
`sar_pz.levels.worded`; no agent saw decoys in training), and, to show which ways of naming a
place it reads, ``test/<kind>``: held-out wording with every place named only by its landmark's
``name``, an ``alias``, its ``coords`` or a ``direction`` from a landmark (a cell without the
kind falls back to coordinates). Metrics per run: success, hazard
entries per episode (-10 each), collisions per episode (entries into a hazard once the robot
holds the information type whose informant knows it: a hazard it was told of, the issue's
measure) and the milestone score; the page shows the IQM over seeds with a 95% stratified
bootstrap interval (`sar_pz.bench.rl_stats`) and checks the issue's goal on ``test``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any, Sequence

import numpy as np

ARMS = {"reader": ("tokens", "reader"), "oracle": ("oracle", "ego"), "embedded": ("embedded", "ego"),
        "none": ("none", "ego")}
CONDITIONS = {"train": {"phrasing": "train"}, "test": {"phrasing": "test"},
              "decoys": {"phrasing": "test", "decoys": True},
              # where it fails: held-out wording with every place named one way
              **{f"test/{kind}": {"phrasing": "test", "references": [kind]}
                 for kind in ("name", "alias", "coords", "direction")}}
METRICS = ("success", "hazard_entries", "collisions", "score")
LEVEL = "Words"
HIDDEN = 256
NOT_RUN = {"transcripts": "no human transcript of a Words map is in the repository (tests/data/"
                          "paper_z_transcript.jsonl is of the paper's fixed map, whose places the Words maps "
                          "do not have), so the replay condition was not run"}
GOAL = {"success_ratio": 0.9, "extra_collisions": 0.2}
QUICK = {"sizes": [7], "seeds": 1, "episodes": 20, "eval_episodes": 10, "min_updates": 20, "epochs": 1}


def run(sizes: Sequence[int] = (7,), seeds: int = 5, episodes: int = 1000, eval_episodes: int = 100,
        min_updates: int = 1000, epochs: int = 10, arms: Sequence[str] = tuple(ARMS),
        log: Any = print, partial: str | None = None) -> dict[str, Any]:
    """Train every arm for every size and seed, evaluate it under every condition; the result
    document (``runs``: one per arm, size and seed, with its training record and each
    condition's evaluation; ``summary``: `summarise`). With `partial`, the runs so far are
    written to that JSON file after each run."""
    import torch

    from sar_pz import levels
    from sar_pz.baselines import bc
    from sar_pz.baselines.ego import spec_of

    bad = [a for a in arms if a not in ARMS]
    if bad or not arms:
        raise ValueError(f"unknown arm(s) {', '.join(bad) or '(none)'}; arms: {', '.join(ARMS)}")
    if seeds < 1 or episodes < 1 or eval_episodes < 1 or min_updates < 1 or epochs < 1:
        raise ValueError("seeds, episodes, eval episodes, min updates and epochs must be >= 1")
    sizes = [levels.get(LEVEL).check_size(s) for s in sizes]
    torch.set_num_threads(1)
    runs = []
    for size in sizes:
        for arm in arms:
            language, view = ARMS[arm]
            t0 = time.perf_counter()
            data = bc.record(LEVEL, size, episodes, language=language, **CONDITIONS["train"])
            record_s = time.perf_counter() - t0
            spec = spec_of(levels.vector_env(LEVEL, 1, size=size, language=language))
            for seed in range(seeds):
                net, train = bc.train(data, spec, view, HIDDEN, epochs=epochs, seed=seed, min_updates=min_updates,
                                     augment=False)  # the words do not turn with the map (sar_pz.baselines.symmetry)
                evals = {}
                for cond, opts in CONDITIONS.items():
                    t1 = time.perf_counter()
                    ev = bc.evaluate(net, LEVEL, size, eval_episodes, language=language, **opts)
                    evals[cond] = {**ev, "eval_s": time.perf_counter() - t1}
                runs.append({"arm": arm, "language": language, "view": view, "size": size, "seed": seed,
                             "record_s": record_s, "train": train, "eval": evals})
                if partial:
                    from sar_pz.bench.jsonsafe import write_json

                    write_json(partial, {"runs": runs})
                log(f"{arm} size {size} seed {seed}: " + ", ".join(
                    f"{c} success {e['success']:.2f} hazards {e['hazard_entries']:.2f}" for c, e in evals.items()))
    doc = {"level": LEVEL, "settings": {"sizes": sizes, "seeds": seeds, "episodes": episodes,
                                        "eval_episodes": eval_episodes, "min_updates": min_updates,
                                        "epochs": epochs, "hidden": HIDDEN, "arms": list(arms),
                                        "conditions": CONDITIONS, "train_condition": "train"},
           "runs": runs, "not_run": NOT_RUN}
    doc["summary"] = summarise(doc)
    return doc


def summarise(doc: dict) -> dict[str, Any]:
    """``{"iqm": {size: {condition: {arm: {metric: [IQM, low, high]}}}}, "goal": ...}``: the IQM
    over seeds of each metric with its 95% stratified bootstrap interval, and the issue's goal on
    ``test`` (the reader keeps >= 90% of the oracle's success with <= 0.2 extra collisions per
    episode)."""
    from sar_pz.bench import rl_stats

    out: dict[str, Any] = {}
    for size in sorted({r["size"] for r in doc["runs"]}):
        out[str(size)] = {}
        for cond in CONDITIONS:
            out[str(size)][cond] = {}
            by_arm = {a: [r for r in doc["runs"] if r["arm"] == a and r["size"] == size] for a in ARMS}
            by_arm = {a: rs for a, rs in by_arm.items() if rs}
            for metric in METRICS:
                scores = {a: np.array([[r["eval"][cond][metric]] for r in rs], float) for a, rs in by_arm.items()}
                for a, t in rl_stats.iqm(scores).items():
                    out[str(size)][cond].setdefault(a, {})[metric] = list(t)
    goal = {}
    for size, conds in out.items():
        test = conds["test"]
        if "reader" in test and "oracle" in test:
            s_r, s_o = test["reader"]["success"][0], test["oracle"]["success"][0]
            extra = test["reader"]["collisions"][0] - test["oracle"]["collisions"][0]
            ratio = s_r / s_o if s_o > 0 else None
            goal[size] = {"success_ratio": ratio, "extra_collisions": extra,
                          "met": bool(ratio is not None and ratio >= GOAL["success_ratio"]
                                      and extra <= GOAL["extra_collisions"])}
    return {"iqm": out, "goal": goal}


def markdown(doc: dict) -> str:
    """The page's tables: per size and condition, each arm's IQM [95% CI] of every metric; the goal."""
    s = doc["settings"]
    lines = [f"Level {doc['level']}; {s['seeds']} seeds per arm; behaviour cloning from {s['episodes']} expert "
             f"episodes on the train maps with `phrasing=\"train\"` (at least {s['min_updates']} updates, "
             f"{s['hidden']} units); greedy evaluation on {s['eval_episodes']} test-map episodes per condition. "
             "IQM over seeds [95% stratified bootstrap interval]. Hazard entries: every entry into a "
             "hazard (-10 each); collisions: entries into a hazard the robot had been told of (it holds the "
             "information type whose informant knows it).", ""]
    for size, conds in doc["summary"]["iqm"].items():
        for cond, arms in conds.items():
            lines += [f"## Words-{size}, condition `{cond}` ({CONDITIONS[cond]})", "",
                      "| agent | language | success | hazard entries / ep | collisions / ep | milestone score |",
                      "|---|---|---|---|---|---|"]
            for arm, m in arms.items():
                cells = [f"{m[k][0]:.2f} [{m[k][1]:.2f}, {m[k][2]:.2f}]" for k in METRICS[:3]]
                cells.append(f"{m['score'][0]:.0f} [{m['score'][1]:.0f}, {m['score'][2]:.0f}]")
                lines.append(f"| {arm} | `{ARMS[arm][0]}` | " + " | ".join(cells) + " |")
            lines.append("")
    lines += ["## The goal on held-out wording (`phrasing=\"test\"`)", "",
              "| size | reader / oracle success | reader - oracle collisions / ep | met (>= 0.9, <= 0.2) |",
              "|---|---|---|---|"]
    for size, g in doc["summary"]["goal"].items():
        ratio = "n/a (oracle 0)" if g["success_ratio"] is None else f"{g['success_ratio']:.2f}"
        lines.append(f"| {size} | {ratio} | {g['extra_collisions']:+.2f} | {'yes' if g['met'] else 'no'} |")
    lines += ["", "## Not run", ""] + [f"- {k}: {v}" for k, v in doc.get("not_run", {}).items()]
    return "\n".join(lines) + "\n"


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench reading", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", default="7", help="comma-separated sizes of Words (default: 7)")
    p.add_argument("--seeds", type=int, default=5, help="training seeds per arm (default: 5)")
    p.add_argument("--episodes", type=int, default=1000, help="expert episodes to clone (default: 1000)")
    p.add_argument("--eval-episodes", type=int, default=100, help="test-map episodes per condition (default: 100)")
    p.add_argument("--min-updates", type=int, default=1000, help="minibatch updates at least (default: 1000)")
    p.add_argument("--epochs", type=int, default=10, help="epochs at least (default: 10)")
    p.add_argument("--arms", default=",".join(ARMS), help=f"comma-separated arms (default: {','.join(ARMS)})")
    p.add_argument("--quick", action="store_true", help="size 7, 1 seed, 20 episodes, 10 evaluation episodes: a smoke run")
    p.add_argument("--json", dest="json_path", help="write the result document to this file")
    return p


def main_args(args: argparse.Namespace) -> dict:
    """Run (see the module docstring), print the page's tables, write the JSON."""
    from sar_pz.bench.jsonsafe import write_json
    from sar_pz.bench.record import meta

    try:
        sizes = [int(v) for v in args.sizes.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--sizes must be a comma-separated list of sizes, got {args.sizes!r}") from None
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    if args.quick:
        kw = dict(QUICK)
    else:
        kw = {"sizes": sizes, "seeds": args.seeds, "episodes": args.episodes, "eval_episodes": args.eval_episodes,
              "min_updates": args.min_updates, "epochs": args.epochs}
    partial = f"{args.json_path}.partial" if args.json_path else None
    doc = run(arms=arms, log=lambda m: print(m, file=sys.stderr, flush=True), partial=partial, **kw)
    if partial and os.path.exists(partial):
        os.remove(partial)
    doc["meta"] = meta("reading", getattr(args, "argv", sys.argv[1:]))
    print(markdown(doc))
    if args.json_path:
        write_json(args.json_path, doc)
        print(f"wrote {args.json_path}")
    return doc
