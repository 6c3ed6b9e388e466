"""The trust benchmark: attention arms against truthful, unreliable and lying informants.

    sar-pz bench trust [--runs 20] [--episodes 1500] [--arms ...] [--conditions ...] [--maps paper,generated]
                       [--sweep] [--json FILE] [--out DIR] [--workers 2] [--seed S] [--quick]
                       [--language oracle|embedded]

(also ``python -m sar_pz.bench.trust ...``). Every (map, condition) cell is a block of runs of
the batched trainer (`sar_pz.robot.batched.train_batched`): ``--runs`` runs of every arm, dense
rewards, the paper's budget of 1500 episodes, each run hearing the condition's informant scripts
through `sar_pz.robot.hearing` (the same scripts, grounding, trust model and shaping as the env
trainer, which it reproduces step for step: `tests/test_trust.py`), then playing its greedy
policy once. The runs of a cell hear the same seeded scripts (as if each run's env were reset
with the cell's seed) and differ in their own exploration. The cells of a map (sweep points
included) train in ``--workers`` batches, each cell with its own seed, exploration stream,
informant scripts and world tables (``mix`` counts collisions differently), so each cell's
results are those it gets in a batch of its own (`train_batched`'s ``streams``,
`RunSpec.scenario`). Batches go to ``--workers`` processes (`sar_pz.bench.backend`); results do
not depend on the number of workers.

Maps (both with ``sensing_radius`` 1: the robot senses its cell and the eight around it)
    ``paper``: the paper's world; ``generated``: ``scenarios.generate(7, 7, seed=1,
    n_informants=3, hazard_density=0.12)`` (six hazards; X knows the victim, Y the safe places,
    Z the hazards).

Conditions (the informant seats of the map, rewritten)
    ``none``: every seat silent. ``truthful``: every seat that knows something is a witness (the
    paper's Z says the paper's text). ``unreliable``: those seats are `unreliable` with
    ``p_wrong`` 0.3. ``liar``: the seat(s) that know hazards lie (`liar`), the others are
    witnesses. ``mix``: the first seat (X) becomes a liar that also knows everything the hazard
    seat knows, and the hazard seat stays a truthful witness: two contradicting reports of the
    same cells, the lie told first. (Collisions count once the robot holds the type of an
    informant who knows the hazard, so in ``mix`` they count from X on.)

Sweep (``--sweep``)
    The ``liar`` condition with the liar lying about a share 0, 0.25, 0.5, 0.75, 1 of its facts
    (`liar`'s ``share``), and the ``unreliable`` condition with ``p_wrong`` 0, 0.25, 0.5, 0.75, 1;
    success and collisions of every arm against both, in one plot (``trust_sweep.png``).

Arms
    ``flat-att``, ``hrl-att``: the paper's attention arms (no trust, Q shaped on hearing).
    ``hrl-att-trust``: the trust model (`sar_pz.robot.trust`): claims verified or refuted by
    sensing, Beta reliability per informant, shaping scaled by reliability and re-applied as it
    changes, refuted or distrusted facts removed. ``hrl-att-pbrs``: potential-based shaping
    (``AttentionSpace(mode="potential")``) from the plain context, no trust: a wrong fact cannot
    change the optimal policy. ``hrl-att-pbrs-trust``, ``flat-att-trust``: optional.

Output: JSON ``{"wall_s", "rows": [{"arm", "condition", "runs", "success_rate", "collisions",
"greedy_steps", "curve_mean", "map", "hazard_entries", "episodes", ...}], "trust": [...],
"sweep": [...]}`` where ``collisions``, ``greedy_steps`` and ``hazard_entries`` are means over
runs of the greedy episode and ``curve_mean`` the mean return over all training episodes; for
the trust arm under a liar the row also has ``trust_in_liar`` (mean over runs of the liars'
reliability at the end of every ``curve_stride``-th episode; 0.5, the prior, before the liar
first spoke), ``liar_reliability_final``, ``episodes_to_distrust`` (mean first episode, 0-based,
at whose end the liar's reliability is below 0.5; ``distrusted_runs`` how many runs got there),
``first_heard_liar`` (mean episode the liar was first heard: the robot must reach its point
first) and ``episodes_heard_to_distrust`` (mean episodes from first hearing the liar to
distrusting it). ``sweep`` rows: ``{"map", "arm", "sweep": "liar_share"|"p_wrong", "value",
"success_rate", "collisions", "runs"}``. ``goals`` checks, per map and arm: liar (and mix)
collisions and success no worse than ``none``; truthful strictly fewer collisions than ``none``;
each with the differences from ``none`` and their standard errors (``collisions_se``,
``success_se`` in the rows).
``batches``: ``{"map", "cells", "runs", "cpu_s"}`` per batch, in the order the workers took
them (``cpu_s``: the worker's CPU time for it, a measure of its cost that a busy machine does
not inflate much).
``--out`` gets ``trust.md`` (the tables), ``trust_curve.png`` (trust in the liar vs episode) and,
with ``--sweep``, ``trust_sweep.png``.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from sar_pz.bench.jsonsafe import write_json
from sar_pz.extras import require

ARMS = ("flat-att", "hrl-att", "hrl-att-trust", "hrl-att-pbrs")
OPTIONAL_ARMS = ("hrl-att-pbrs-trust", "flat-att-trust")
CONDITIONS = ("none", "truthful", "unreliable", "liar", "mix")
LIAR_CONDITIONS = ("liar", "mix")
MAPS = ("paper", "generated")
# generator 1: the map of the recorded trust sweep (docs/trust_sweep.png)
GENERATED = dict(rows=7, cols=7, seed=1, n_informants=3, hazard_density=0.12, generator=1)
SENSING_RADIUS = 1
P_WRONG = 0.3
DEFAULT_RUNS, DEFAULT_EPISODES = 20, 1500
QUICK_RUNS, QUICK_EPISODES = 2, 300
LIAR_SHARES = (0.0, 0.25, 0.5, 0.75, 1.0)
P_WRONGS = (0.0, 0.25, 0.5, 0.75, 1.0)
QUICK_ARMS = ("hrl-att", "hrl-att-trust")
QUICK_CONDITIONS = ("none", "truthful", "liar")
CURVE_STRIDE = 10
COST = {"none": 1.0, "truthful": 2.0, "liar": 2.5, "unreliable": 3.0, "mix": 3.0}  # relative cost of a cell, rough


# -- arms and conditions -----------------------------------------------------------------------

def arm_setup(name: str) -> tuple[str, Any, bool]:
    """(learner arm, attention space, uses trust) of a trust-bench arm."""
    from sar_pz.robot.attention import AttentionSpace

    table = {
        "flat-att": ("flat-att", AttentionSpace(), False),
        "hrl-att": ("hrl-att", AttentionSpace(), False),
        "flat-att-trust": ("flat-att", AttentionSpace(use_reliability=True), True),
        "hrl-att-trust": ("hrl-att", AttentionSpace(use_reliability=True), True),
        "hrl-att-pbrs": ("hrl-att", AttentionSpace(mode="potential"), False),
        "hrl-att-pbrs-trust": ("hrl-att", AttentionSpace(mode="potential", use_reliability=True), True),
    }
    if name not in table:
        raise ValueError(f"unknown trust-bench arm {name!r}; arms are {', '.join(ARMS + OPTIONAL_ARMS)}")
    return table[name]


def base_map(name: str) -> dict:
    """The map's scenario as a dict, with sensing."""
    from sar_pz import scenarios

    if name == "paper":
        d = scenarios.load("paper").to_dict()
        d["name"] = "paper-sensing"
    elif name == "generated":
        d = scenarios.generate(**GENERATED).to_dict()
        d["name"] += "-sensing"
    else:
        raise ValueError(f"unknown map {name!r}; maps are {', '.join(MAPS)}")
    d["sensing_radius"] = SENSING_RADIUS
    return d


def condition_scenario(base: dict, condition: str, share: float | None = None,
                       p_wrong: float | None = None) -> tuple[dict, list[str]]:
    """The scenario dict of `condition` and the agent names of its lying seats; `share` (the
    liars' share of lies, ``liar``) and `p_wrong` (``unreliable``) override the defaults."""
    import copy

    d = copy.deepcopy(base)
    seats = d["informants"]
    knowing = [j for j, s in enumerate(seats) if s.get("knows")]
    hazard_seats = [j for j, s in enumerate(seats) if any(k["category"] == "hazard" for k in s.get("knows", []))]
    liars: list[int] = []

    def be(j: int, kind: str, **params: Any) -> None:
        seats[j]["kind"], seats[j]["params"] = kind, params

    if condition == "none":
        for j in range(len(seats)):
            be(j, "silent")
    elif condition == "truthful":
        for j in knowing:
            be(j, "witness")
    elif condition == "unreliable":
        for j in knowing:
            be(j, "unreliable", p_wrong=P_WRONG if p_wrong is None else float(p_wrong))
    elif condition == "liar":
        for j in knowing:
            be(j, "witness")
        for j in hazard_seats:
            be(j, "liar", **({} if share is None else {"share": float(share)}))
        liars = list(hazard_seats)
    elif condition == "mix":
        if not hazard_seats:
            raise ValueError("mix needs a seat that knows hazards")
        truthful = hazard_seats[-1]
        liar = 0 if truthful != 0 else 1
        for j in knowing:
            be(j, "witness")
        known = {(k["category"], tuple(k["cell"])) for k in seats[liar].get("knows", [])}
        extra = [dict(k) for k in seats[truthful]["knows"] if (k["category"], tuple(k["cell"])) not in known]
        for k in extra:
            k.pop("report", None)  # the liar words its lies itself
        seats[liar]["knows"] = list(seats[liar].get("knows", [])) + extra
        be(liar, "liar")
        liars = [liar]
    else:
        raise ValueError(f"unknown condition {condition!r}; conditions are {', '.join(CONDITIONS)}")
    d["name"] = f"{d['name']}-{condition}" + (f"-share{share:g}" if share is not None else "") \
        + (f"-p{p_wrong:g}" if p_wrong is not None else "")
    return d, [f"informant_{j}" for j in liars]


# -- one batch of cells ---------------------------------------------------------------------------

def _one_cell(job: tuple, report: Any = None) -> list[list[dict]]:
    """Train every arm `runs` times on each scenario of a group of cells that share one world
    (they differ only in their informants), all in one batch (a unit of
    `sar_pz.bench.backend.map_jobs`): each cell is a block of runs with its own seed and its own
    informant scripts (`train_batched`'s ``streams``, `VoiceBlocks`), so it trains exactly as it
    would in a batch of its own. Per cell, per arm, the per-run results."""
    from sar_pz import scenarios
    from sar_pz.robot.batched import RunSpec, train_batched
    from sar_pz.robot.hearing import VoiceBlocks, Voices
    from sar_pz.robot.learner import Hyperparameters

    cells, arms, runs, episodes, language = job
    cpu0 = time.process_time()
    specs, blocks, first = [], [], None
    for scenario_dict, _, seed in cells:
        sc = scenarios.Scenario.from_dict(scenario_dict)
        first = first or sc
        for a in arms:
            arm, attention, uses_trust = arm_setup(a)
            specs += [RunSpec(arm, "dense", attention=attention, trust=uses_trust, scenario=sc)] * runs
        extractor = None
        if language == "embedded":
            from sar_pz.language import make_extractor

            extractor = make_extractor("embedded", knowledge=sc)
        blocks.append(Voices(sc, [seed] * len(arms) * runs, language=language, extractor=extractor))
    per_cell = len(arms) * runs
    res = train_batched(first, specs, Hyperparameters(episodes=episodes), seed=cells[0][2],
                        voices=VoiceBlocks(blocks), progress=report, streams=[(seed, per_cell) for _, _, seed in cells])
    out = []
    for c, (_, liars, _) in enumerate(cells):
        per_arm = []
        for k, a in enumerate(arms):
            per_run = []
            for r in range(c * per_cell + k * runs, c * per_cell + (k + 1) * runs):
                liar_curve, first_heard = None, None
                if specs[r].trust and liars:
                    rel = res.hearing.reliability[r]
                    curves = [rel.get(src, np.full(episodes, np.nan)) for src in liars]
                    heard = [int(np.argmax(~np.isnan(c_))) for c_ in curves if (~np.isnan(c_)).any()]
                    first_heard = min(heard) if heard else None
                    liar_curve = np.vstack([np.where(np.isnan(c_), 0.5, c_) for c_ in curves]).mean(axis=0)
                per_run.append({"success": bool(res.greedy_success[r]), "collisions": int(res.greedy_collisions[r]),
                                "steps": int(res.greedy_steps[r]), "hazard_entries": int(res.greedy_hazard_entries[r]),
                                "curve": res.curves[r], "liar_curve": liar_curve, "first_heard": first_heard})
            per_arm.append(per_run)
        out.append(per_arm)
    return {"cells": out, "cpu_s": time.process_time() - cpu0}


# -- the benchmark -------------------------------------------------------------------------------

def _cell_seed(seed: int, name: str) -> int:
    """A cell's seed: from `seed` and the cell's scenario name, so it does not depend on which
    other cells run (a sweep, fewer conditions)."""
    import zlib

    return seed * 100_003 + zlib.crc32(name.encode()) % 1_000_003 + 17


def run(arms: Sequence[str] = ARMS, conditions: Sequence[str] = CONDITIONS, maps: Sequence[str] = MAPS,
        runs: int = DEFAULT_RUNS, episodes: int = DEFAULT_EPISODES, json_path: str | None = None,
        out: str | None = None, workers: int = 2, seed: int = 0, language: str = "oracle",
        progress: bool = True, sweep: bool = False) -> dict:
    """Train every (map, condition, arm) `runs` times (and, with `sweep`, every sweep point);
    returns the JSON document."""
    from sar_pz.bench.backend import map_jobs, progress_bar

    for a in arms:
        arm_setup(a)
    t0 = time.perf_counter()
    cells, jobs = [], []
    for m in maps:
        base = base_map(m)
        points = [(cond, None, None) for cond in conditions]
        if sweep:
            points += [("liar", s, None) for s in LIAR_SHARES] + [("unreliable", None, p) for p in P_WRONGS]
        for cond, share, p_wrong in points:
            scen, liars = condition_scenario(base, cond, share=share, p_wrong=p_wrong)
            cells.append((m, cond, share, p_wrong, liars))
            jobs.append((scen, liars, _cell_seed(seed, scen["name"])))
    # The cells of a map train in `workers` batches (each cell with its own seed, informants and
    # world copy, so its results are those of a batch of its own), paying the per-step overhead
    # once per batch while every worker gets a share of every map. Cells are dealt to a map's
    # batches costliest first (informants that vary what they say make the most work), and the
    # costliest batches run first, so the workers finish together; results come back in order.
    cost = lambda k: COST.get(cells[k][1], 1.0) * (1.5 if cells[k][0] != "paper" else 1)  # noqa: E731
    batches = []
    for m in maps:
        mine = sorted((k for k, cell in enumerate(cells) if cell[0] == m), key=lambda k: -cost(k))
        share = [[] for _ in range(min(workers, len(mine)))]
        for k in mine:
            min(share, key=lambda b: sum(cost(i) for i in b)).append(k)
        batches += [sorted(b) for b in share]
    bar = progress_bar(len(jobs) * len(arms) * runs * episodes, "trust") if progress else None
    batches.sort(key=lambda b: -sum(cost(k) for k in b))
    try:
        done = map_jobs(_one_cell, [(tuple(jobs[k] for k in b), tuple(arms), runs, episodes, language) for b in batches],
                        workers=workers, bar=bar)
    finally:
        if bar is not None:
            bar.close()
    results = [None] * len(jobs)
    batch_rows = []
    for b, res in zip(batches, done):
        for k, per_arm in zip(b, res["cells"]):
            results[k] = per_arm
        batch_rows.append({"map": cells[b[0]][0], "cells": [jobs[k][0]["name"] for k in b],
                           "runs": len(b) * len(arms) * runs, "cpu_s": round(res["cpu_s"], 2)})
    rows, trust_rows, sweep_rows = [], [], []
    for (m, cond, share, p_wrong, liars), per_arm in zip(cells, results):
        for a, res in zip(arms, per_arm):
            if share is not None or p_wrong is not None:
                sweep_rows.append({"map": m, "arm": a, "sweep": "liar_share" if share is not None else "p_wrong",
                                   "value": share if share is not None else p_wrong, "runs": runs,
                                   "success_rate": float(np.mean([r["success"] for r in res])),
                                   "collisions": float(np.mean([r["collisions"] for r in res]))})
                continue
            row, trust = _row(m, cond, a, liars, res, runs, episodes)
            rows.append(row)
            if trust is not None:
                trust_rows.append(trust)
    doc = {"wall_s": round(time.perf_counter() - t0, 2), "runs": runs, "episodes": episodes, "language": language,
           "workers": workers, "seed": seed, "maps": list(maps), "rows": rows,
           "trust": [{k: v for k, v in t.items() if k != "curve"} for t in trust_rows],
           "sweep": sweep_rows, "goals": check_goals(rows), "batches": batch_rows}
    table = markdown(doc)
    if json_path:
        write_json(json_path, doc)
    if out:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        (d / "trust.md").write_text(table + "\n")
        if trust_rows:
            plot_trust(trust_rows, d / "trust_curve.png")
        if sweep_rows:
            plot_sweep(sweep_rows, d / "trust_sweep.png", runs, episodes)
    print(table)
    n_runs = len(jobs) * len(arms) * runs
    print(f"trust bench: {n_runs} runs x {episodes} episodes in {doc['wall_s']:.1f} s"
          + (f"; outputs in {out}" if out else ""))
    return doc


def _row(m: str, cond: str, a: str, liars: list[str], res: list[dict], runs: int, episodes: int):
    curves = np.vstack([r["curve"] for r in res])
    row = {
        "arm": a, "condition": cond, "runs": runs,
        "success_rate": float(np.mean([r["success"] for r in res])),
        "collisions": float(np.mean([r["collisions"] for r in res])),
        "collisions_se": _se([r["collisions"] for r in res]),
        "success_se": _se([float(r["success"]) for r in res]),
        "greedy_steps": float(np.mean([r["steps"] for r in res])),
        "curve_mean": float(curves.mean()),
        "map": m, "episodes": episodes,
        "hazard_entries": float(np.mean([r["hazard_entries"] for r in res])),
        "last100_mean": float(curves[:, -min(100, episodes):].mean()),
    }
    lc = [r["liar_curve"] for r in res if r["liar_curve"] is not None]
    if not lc:
        return row, None
    mean_curve = np.vstack(lc).mean(axis=0)
    firsts = [int(np.argmax(c < 0.5)) for c in lc if (c < 0.5).any()]
    delays = [int(np.argmax(r["liar_curve"] < 0.5)) - r["first_heard"] for r in res
              if r["liar_curve"] is not None and r["first_heard"] is not None and (r["liar_curve"] < 0.5).any()]
    row["first_heard_liar"] = float(np.mean([r["first_heard"] for r in res if r.get("first_heard") is not None] or [math.nan]))
    row["episodes_heard_to_distrust"] = float(np.mean(delays)) if delays else None
    row["trust_in_liar"] = [round(float(v), 4) for v in mean_curve[::CURVE_STRIDE]]
    row["curve_stride"] = CURVE_STRIDE
    row["liar_reliability_final"] = float(mean_curve[-1])
    row["episodes_to_distrust"] = float(np.mean(firsts)) if firsts else None
    row["distrusted_runs"] = len(firsts)
    return row, {"map": m, "condition": cond, "arm": a, "liars": liars, "curve": [float(v) for v in mean_curve]}


def _se(values: list[float]) -> float:
    """The standard error of the mean of `values` (0 for a single value)."""
    return float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else 0.0


def check_goals(rows: list[dict]) -> list[dict]:
    """Per (map, arm): liar and mix no worse than none (collisions, success); truthful strictly
    fewer collisions than none. Each goal also reports the differences from ``none`` and their
    standard errors (runs independent), so a miss within noise can be told from a real one."""
    by = {(r["map"], r["arm"], r["condition"]): r for r in rows}
    out = []
    for (m, a, c), r in by.items():
        none = by.get((m, a, "none"))
        if none is None or c == "none":
            continue
        if c in LIAR_CONDITIONS:
            ok = r["collisions"] <= none["collisions"] + 1e-9 and r["success_rate"] >= none["success_rate"] - 1e-9
            goal = "collisions and success no worse than none"
        elif c == "truthful":
            ok = r["collisions"] < none["collisions"]
            goal = "strictly fewer collisions than none"
        else:
            continue
        out.append({"map": m, "arm": a, "condition": c, "goal": goal, "met": bool(ok),
                    "collisions_diff": r["collisions"] - none["collisions"],
                    "collisions_diff_se": math.hypot(r.get("collisions_se", 0.0), none.get("collisions_se", 0.0)),
                    "success_diff": r["success_rate"] - none["success_rate"],
                    "success_diff_se": math.hypot(r.get("success_se", 0.0), none.get("success_se", 0.0))})
    return out


def markdown(doc: dict) -> str:
    lines = [f"Trust benchmark: {doc['runs']} runs x {doc['episodes']} episodes per cell, dense rewards, "
             f"language {doc['language']}, sensing radius {SENSING_RADIUS}; greedy episode after training "
             f"(collisions, hazard entries and steps are means over runs; curve = mean training return).", ""]
    for m in doc["maps"]:
        lines += [f"### map: {m}", "",
                  "| arm | condition | success | collisions | hazard entries | steps | curve mean | liar trust (final) | episodes to distrust | after first hearing |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in doc["rows"]:
            if r["map"] != m:
                continue
            lt = f"{r['liar_reliability_final']:.2f}" if "liar_reliability_final" in r else ""
            ed = r.get("episodes_to_distrust")
            ed = "" if "distrusted_runs" not in r else (f"{ed:.1f} ({r['distrusted_runs']}/{r['runs']})" if ed is not None else "never")
            dh = r.get("episodes_heard_to_distrust")
            dh = "" if "distrusted_runs" not in r else (f"{dh:.1f}" if dh is not None else "never")
            lines.append(f"| {r['arm']} | {r['condition']} | {r['success_rate']:.0%} | {r['collisions']:.2f} | "
                         f"{r['hazard_entries']:.2f} | {r['greedy_steps']:.1f} | {r['curve_mean']:.1f} | {lt} | {ed} | {dh} |")
        lines.append("")
    goals = doc.get("goals", [])
    if goals:
        lines += ["### goals", "", "| map | arm | condition | goal | met | collisions vs none (SE) | success vs none (SE) |",
                  "|---|---|---|---|---|---|---|"]
        for g in goals:
            diffs = ""
            if "collisions_diff" in g:
                diffs = (f" {g['collisions_diff']:+.2f} ({g['collisions_diff_se']:.2f}) |"
                         f" {g['success_diff']:+.0%} ({g['success_diff_se']:.0%}) |")
            lines.append(f"| {g['map']} | {g['arm']} | {g['condition']} | {g['goal']} | {'yes' if g['met'] else 'NO'} |"
                         + (diffs or " | |"))
    return "\n".join(lines)


def plot_trust(trust_rows: list[dict], path: Path) -> None:
    require("plots", "matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for t in trust_rows:
        ax.plot(np.arange(len(t["curve"])), t["curve"], label=f"{t['map']} / {t['condition']} / {t['arm']}")
    ax.axhline(0.5, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("episode")
    ax.set_ylabel("reliability of the liar (posterior mean)")
    ax.set_ylim(0, 1)
    ax.set_xscale("symlog", linthresh=10)
    ax.legend(fontsize=8)
    ax.set_title("How fast trust in a liar collapses")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def plot_sweep(sweep_rows: list[dict], path: Path, runs: int, episodes: int) -> None:
    """Success and collisions of every arm against the liar's share of lies and `p_wrong`."""
    require("plots", "matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 6.5), sharex=True)
    arms = list(dict.fromkeys(r["arm"] for r in sweep_rows))
    maps = list(dict.fromkeys(r["map"] for r in sweep_rows))
    styles = ["-", "--", ":", "-."]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for col, (kind, label) in enumerate((("liar_share", "share of the liar's facts that are lies"),
                                         ("p_wrong", "p_wrong of the unreliable informants"))):
        for row, (metric, ylabel) in enumerate((("success_rate", "greedy success"), ("collisions", "greedy collisions"))):
            ax = axes[row, col]
            for ai, a in enumerate(arms):
                for mi, m in enumerate(maps):
                    pts = sorted((r["value"], r[metric]) for r in sweep_rows
                                 if r["arm"] == a and r["map"] == m and r["sweep"] == kind)
                    if pts:
                        xs, ys = zip(*pts)
                        ax.plot(xs, ys, styles[mi % len(styles)], marker="o", ms=3, color=colors[ai % len(colors)],
                                label=f"{a} / {m}" if row == 0 and col == 0 else None)
            ax.set_ylabel(ylabel)
            if row == 1:
                ax.set_xlabel(label)
            if metric == "success_rate":
                ax.set_ylim(-0.05, 1.05)
    fig.legend(loc="center right", fontsize=8)
    fig.suptitle(f"Trust sweep: {runs} runs x {episodes} episodes per point, sensing radius {SENSING_RADIUS}")
    fig.tight_layout(rect=(0, 0, 0.8, 0.96))
    fig.savefig(path)
    plt.close(fig)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench trust", description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=DEFAULT_RUNS)
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    p.add_argument("--arms", default=",".join(ARMS), help="comma-separated arms (default: %(default)s)")
    p.add_argument("--conditions", default=",".join(CONDITIONS), help="comma-separated (default: %(default)s)")
    p.add_argument("--maps", default=",".join(MAPS), help="comma-separated (default: %(default)s)")
    p.add_argument("--json", dest="json_path", help="write the results as JSON here")
    p.add_argument("--out", help="directory for trust.md and trust_curve.png")
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--language", choices=("oracle", "embedded"), default="oracle",
                   help="how the robot grounds what it hears (default: oracle)")
    p.add_argument("--quick", action="store_true",
                   help=f"{QUICK_RUNS} runs x {QUICK_EPISODES} episodes, the paper map, arms {','.join(QUICK_ARMS)}, "
                        f"conditions {','.join(QUICK_CONDITIONS)}")
    p.add_argument("--sweep", action="store_true",
                   help="also sweep the liar's share of lies and the unreliable informants' p_wrong "
                        f"({', '.join(f'{v:g}' for v in LIAR_SHARES)}) and plot trust_sweep.png")
    p.add_argument("--no-progress", action="store_true")
    return p


def main_args(args: argparse.Namespace) -> dict:
    split = lambda s: [x.strip() for x in s.split(",") if x.strip()]  # noqa: E731
    arms, conditions, maps = split(args.arms), split(args.conditions), split(args.maps)
    runs, episodes = args.runs, args.episodes
    if args.quick:
        runs, episodes = min(runs, QUICK_RUNS), min(episodes, QUICK_EPISODES)
        maps = ["paper"]
        if args.arms == ",".join(ARMS):
            arms = list(QUICK_ARMS)
        if args.conditions == ",".join(CONDITIONS):
            conditions = list(QUICK_CONDITIONS)
    if runs < 1 or episodes < 1 or args.workers < 1:
        raise ValueError("--runs, --episodes and --workers must be at least 1")
    if not arms or not conditions or not maps:
        raise ValueError("--arms, --conditions and --maps need at least one entry each")
    for c in conditions:
        if c not in CONDITIONS:
            raise ValueError(f"unknown condition {c!r}; conditions are {', '.join(CONDITIONS)}")
    for m in maps:
        if m not in MAPS:
            raise ValueError(f"unknown map {m!r}; maps are {', '.join(MAPS)}")
    return run(arms, conditions, maps, runs, episodes, args.json_path, args.out, args.workers, args.seed,
               args.language, progress=not args.no_progress, sweep=args.sweep)


if __name__ == "__main__":
    main_args(build_parser().parse_args())
