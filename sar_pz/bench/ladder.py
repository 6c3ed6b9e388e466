"""The ladder: generated worlds of growing size, every arm, a budget that grows with the world.

    sar-pz bench ladder [--sizes 7,10,14,20,28] [--maps-per-size 3] [--map-seed 0]
                        [--arms flat,flat-att,hrl,hrl-att,hrl-smdp,hrl-smdp-att] [--runs 10]
                        [--reward dense|sparse|both] [--episodes N] [--preset scaled|paper] [--hp K=V,...]
                        [--generator 1|2] [--ditch-reward scenario|below_limit] [--json FILE] [--out DIR]
                        [--quick] [--backend local|ray] [--address ADDR] [--workers N] [--seed S]
                        [--no-progress]

(also ``python -m sar_pz.bench.ladder ...``). For every size n of ``--sizes`` and every map seed
``S, S+1, ..., S+M-1`` (``--map-seed S``, ``--maps-per-size M``) the world is
``scenarios.generate(n, n, seed)`` with the objects growing with the area (`world_rule`):

* victims: one per 400 cells, rounded up (7..20: 1, 28: 2, 40: 4);
* informants (information types, collected in order): 3, plus one per full 1600 cells (40: 4);
* the step limit is the generator's: ``max(50, 2 * (shortest tour + collects + saves))``.

The training budget (`budget_rule`) grows with the tabular state space S of the world (cells x
(types + 1) x 2^victims): ``episodes = 1500 + 200 * log2(S / 392)``, rounded to a multiple of
100; 392 is the paper map's S (7 x 7 x 4 x 2), so the paper map and every 7 x 7 rung keep the
paper's 1500 episodes (10: 1700, 14: 1900, 20: 2100, 28: 2500, 40: 3200). The exploration schedule
follows the budget (epsilon falls by 2 / episodes per episode). Every arm of a rung gets the same
episodes; the environment steps they take differ (a learner that fails runs every episode to the
step limit).

Each run plays one greedy episode at 20 evenly spaced checkpoints of its budget and at the end
(on a copy of its learner, so training is untouched). Per arm, size, map and reward mode a row::

    {arm, size, map_seed, reward, runs, success_rate, success_ci95, collisions, greedy_steps,
     curve_mean, steps_to_90, ...}

``success_rate``: the runs' final greedy success; ``success_ci95``: half-width of its Student-t
95% interval over runs, as in ``bench paper`` (it is 0 when all runs agree, so the rows also
carry ``success_wilson95``, the Wilson score interval); ``collisions`` and ``greedy_steps``: the
final greedy episode's, mean over runs; ``curve_mean``: mean return over the whole learning
curve (``curve_ci95``: its 95% half-width); ``steps_to_90``: mean environment steps per run at
the first checkpoint where at least 90% of the runs succeed greedily (None: never within the
budget). Rows also carry ``tuned``: whether the map seed is one of `TUNING_SEEDS`, the seeds the
``scaled`` preset was developed on (report the others as held out).

``--generator``: the map generator's version (`sar_pz.scenarios.generate`): 2 (default) keeps
every start's neighbours free of ditches; 1 lays out the maps of sar-pz 0.1.0, on which the
results in ``docs/ladder_held.json`` and ``docs/ladder_tuned.json`` were measured.
``--ditch-reward below_limit``: `sar_pz.world`'s option in which a ditch scores below any episode
that runs to the limit (default ``scenario``: the generator's paper tables). Rows with a step
limit carry ``ditch_rate``: the share of runs whose final greedy episode ended in a ditch.

``--preset``: the learner's hyperparameters (`sar_pz.robot.learner.PRESETS`): ``scaled`` (the
default here) or ``paper`` (the paper's code, which breaks beyond the paper's size).

Arm families: an arm is run by the first family in `FAMILIES` that accepts it. A family is a
module-level function ``run(job: LadderJob, report) -> list[dict]`` (a unit of
`sar_pz.bench.backend.map_jobs`, so it must pickle) returning the rows of its arms on one map (every
arm of ``job.arms`` x reward of ``job.rewards``), built with `make_row` (``evals``: greedy success
against environment steps, last entry the final episode); ``report(n)`` advances the progress bar
by n episodes. `register_family` adds one. The tabular family trains all its arms and reward modes
on a map in one batched call; the ``deep`` family hands the deep arms (SB3 and plug-in
factories, `sar_pz.bench.deep`) to `run_deep` (budget: the tabular ``flat``
learner's environment steps over the rung's episodes, or ``job.options["sb3_steps"]``).

Output: a markdown table (one row per size and arm, the maps pooled, plus the worst map's
success), the JSON document ``{"rows": [...], "table", "config", "wall_s", ...}``, and two PNGs:
``ladder_success.png`` (final greedy success against world size, per arm) and
``ladder_steps.png`` (greedy success against environment steps, per arm, one panel per size).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from sar_pz.bench import deep
from sar_pz.bench.backend import check_backend, map_jobs, parse_arms, progress_bar
from sar_pz.bench.jsonsafe import write_json
from sar_pz.bench.options import add_backend_options, add_ditch_reward_option
from sar_pz.bench.stats import mean_ci95, steps_to, wilson95
from sar_pz.extras import require
from sar_pz.scenarios.generate import GENERATOR, GENERATORS
from sar_pz.world import DITCH_REWARDS

SIZES = (7, 10, 14, 20, 28)
TABULAR_ARMS = ("flat", "flat-att", "hrl", "hrl-att", "hrl-smdp", "hrl-smdp-att")
TUNING_SEEDS = (0, 1, 2)  # map seeds the scaled preset was developed on; 3, 4, 5, ... are held out
PAPER_STATES = 7 * 7 * 4 * 2  # the paper map's tabular states: 49 cells x (3 types + 1) x 2 masks
PAPER_EPISODES = 1500
EPISODES_PER_DOUBLING = 200
CHECKPOINTS = 20  # greedy evaluations per budget (plus the final one)
QUICK = {"sizes": (7, 10, 14), "maps_per_size": 1, "runs": 4}


# -- the worlds and the budget ---------------------------------------------------------------

def world_rule(size: int) -> dict:
    """Victims and informants of the size x size rung: they grow with the area."""
    area = size * size
    return {"victims": max(1, math.ceil(area / 400)), "informants": min(6, 3 + area // 1600)}


def tabular_states(size: int, victims: int, informants: int) -> int:
    return size * size * (informants + 1) * (1 << victims)


def budget_rule(states: int) -> int:
    """Training episodes for a world of `states` tabular states: the paper's 1500 on its 392
    states, plus 200 per doubling of the state space, rounded to a multiple of 100."""
    extra = EPISODES_PER_DOUBLING * math.log2(max(states, 1) / PAPER_STATES)
    return int(max(100, round((PAPER_EPISODES + extra) / 100) * 100))


@dataclass(frozen=True)
class Rung:
    """One map of the ladder."""

    size: int
    map_seed: int
    victims: int
    informants: int
    episodes: int
    generator: int = GENERATOR
    ditch_reward: str = "scenario"

    @classmethod
    def of(cls, size: int, map_seed: int, episodes: int | None = None, generator: int = GENERATOR,
           ditch_reward: str = "scenario") -> "Rung":
        """The rung of `size` and `map_seed`; `episodes` overrides the budget rule; `generator`
        is the map generator's version (`sar_pz.scenarios.generate`), `ditch_reward` the reward
        option of `sar_pz.world`."""
        rule = world_rule(size)
        budget = budget_rule(tabular_states(size, rule["victims"], rule["informants"]))
        return cls(size, map_seed, rule["victims"], rule["informants"], int(episodes) if episodes else budget,
                   generator, ditch_reward)

    def scenario(self) -> Any:
        from sar_pz import scenarios
        from sar_pz.world import with_ditch_reward

        return with_ditch_reward(scenarios.generate(self.size, self.size, seed=self.map_seed, n_victims=self.victims,
                                                    n_informants=self.informants, generator=self.generator),
                                 self.ditch_reward)

    @property
    def states(self) -> int:
        return tabular_states(self.size, self.victims, self.informants)


@dataclass(frozen=True)
class LadderJob:
    """What a family runs: its `arms` on one `rung`, for every reward mode, `runs` runs each."""

    family: str
    arms: tuple[str, ...]
    rung: Rung
    rewards: tuple[str, ...]
    runs: int
    seed: int
    preset: str = "scaled"
    checkpoints: int = CHECKPOINTS
    options: dict = field(default_factory=dict)  # family-specific settings (tabular: "hp", overrides)


# -- rows ------------------------------------------------------------------------------------

def make_row(arm: str, rung: Rung, reward: str, success: np.ndarray, collisions: np.ndarray,
             steps: np.ndarray, curves: np.ndarray, evals: list[dict], **extra) -> dict:
    """A ladder row from per-run arrays; `evals`: ``[{"env_steps", "success_rate"}, ...]`` in
    training order, the last one being the final greedy episode. NaN in `curves` (episodes a run
    did not complete) is skipped."""
    success = np.asarray(success, bool)
    per_run = np.array([np.nanmean(c) if np.isfinite(c).any() else math.nan for c in np.asarray(curves, float)])
    curve_mean, curve_ci = mean_ci95(per_run[np.isfinite(per_run)])
    rate, ci = mean_ci95(success.astype(float))
    row = {
        "arm": arm, "size": rung.size, "map_seed": rung.map_seed, "reward": reward, "runs": int(success.size),
        "success_rate": float(rate), "success_ci95": float(ci),
        "success_wilson95": wilson95(int(success.sum()), int(success.size)),
        "collisions": float(np.mean(collisions)), "greedy_steps": float(np.mean(steps)),
        "curve_mean": float(curve_mean), "curve_ci95": float(curve_ci), "steps_to_90": steps_to(evals),
        "tuned": rung.map_seed in TUNING_SEEDS, "episodes": rung.episodes, "victims": rung.victims,
        "informants": rung.informants, "tabular_states": rung.states,
        "evals": [{"env_steps": float(e["env_steps"]), "success_rate": float(e["success_rate"])} for e in evals],
    }
    row.update(extra)
    if "max_cycles" in row:  # a final greedy episode that neither succeeded nor ran to the limit ended in a ditch
        row["ditch_rate"] = float(np.mean(~success & (np.asarray(steps) < row["max_cycles"])))
    return row


# -- the tabular family ----------------------------------------------------------------------

def run_tabular(job: LadderJob, report: Callable[[int], None] | None = None) -> list[dict]:
    """Every tabular arm and reward mode of `job` on its map, in one batched call."""
    from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
    from sar_pz.robot.learner import Hyperparameters

    rung = job.rung
    sc = rung.scenario()
    hp = Hyperparameters.preset(job.preset, **{**job.options.get("hp", {}), "episodes": rung.episodes})
    groups = [(a, r) for a in job.arms for r in job.rewards]
    specs = [RunSpec(a, r) for a, r in groups for _ in range(job.runs)]
    every = rung.episodes / job.checkpoints
    checkpoints = sorted({int(round(every * (i + 1))) for i in range(job.checkpoints - 1)})
    t0 = time.perf_counter()
    res = train_batched(sc, specs, hp, seed=job.seed, facts=heard_facts(sc), progress=report, checkpoints=checkpoints)
    wall = time.perf_counter() - t0
    rows = []
    for g, (arm, reward) in enumerate(groups):
        sl = slice(g * job.runs, (g + 1) * job.runs)
        evals = [{"env_steps": float(e["env_steps"][sl].mean()), "success_rate": float(e["success"][sl].mean())}
                 for e in res.evaluations]
        evals.append({"env_steps": float(res.env_steps[sl].mean()), "success_rate": float(res.greedy_success[sl].mean())})
        rows.append(make_row(arm, rung, reward, res.greedy_success[sl], res.greedy_collisions[sl],
                             res.greedy_steps[sl], res.curves[sl], evals, preset=job.preset,
                             env_steps=float(res.env_steps[sl].mean()), max_cycles=int(sc.max_cycles),
                             train_s=wall))
    return rows


@dataclass(frozen=True)
class Family:
    name: str
    accepts: Callable[[str], bool]
    run: Callable[[LadderJob, Any], list[dict]]


def _is_tabular(arm: str) -> bool:
    from sar_pz.robot.learner import ARMS

    return arm in ARMS


def run_deep(job: LadderJob, report: Callable[[int], None] | None = None) -> list[dict]:
    """The deep family (`register_family`): every deep
    arm and reward mode of `job` on its rung, ``job.runs`` runs each, through `train_run`; the
    budget is ``job.options["sb3_steps"]`` or the tabular ``flat`` learner's steps over the rung's
    episodes (`measure_budget`). Rows are `make_row`'s, with the greedy
    checkpoints as ``evals``."""
    rung = job.rung
    sc = rung.scenario()
    opts = dict(job.options or {})
    rows = []
    for label in job.arms:
        arm = deep.resolve(label, opts.get("language", "oracle"))
        for reward in job.rewards:
            budget = int(opts.get("sb3_steps") or deep.measure_budget(sc, [reward], rung.episodes, seed=job.seed)[reward])
            t0 = time.perf_counter()
            res = [deep.train_run((sc, arm, reward, budget, rung.episodes, deep.run_seed(job.seed, label, reward, i),
                              job.checkpoints), report) for i in range(job.runs)]
            n = min(len(r["checkpoints"]["steps"]) for r in res)
            evals = [{"env_steps": float(np.mean([r["checkpoints"]["steps"][k] for r in res])),
                      "success_rate": float(np.mean([r["checkpoints"]["success"][k] for r in res]))}
                     for k in range(n - 1)]
            evals.append({"env_steps": float(np.mean([r["env_steps"] for r in res])),
                          "success_rate": float(np.mean([r["success"] for r in res]))})
            rows.append(make_row(label, rung, reward, np.array([r["success"] for r in res]),
                                 np.array([r["collisions"] for r in res]), np.array([r["steps"] for r in res]),
                                 np.stack([r["curves"] for r in res]), evals, budget_steps=budget,
                                 env_steps=float(np.mean([r["env_steps"] for r in res])),
                                 max_cycles=int(sc.max_cycles), train_s=time.perf_counter() - t0))
    return rows


FAMILIES: list[Family] = [Family("tabular", _is_tabular, run_tabular), Family("deep", deep.is_deep_arm, run_deep)]


def register_family(name: str, accepts: Callable[[str], bool], run: Callable[[LadderJob, Any], list[dict]]) -> None:
    """Add an arm family (e.g. deep RL arms); families registered later are tried after."""
    FAMILIES[:] = [f for f in FAMILIES if f.name != name] + [Family(name, accepts, run)]


def family_of(arm: str) -> Family:
    for f in FAMILIES:
        if f.accepts(arm):
            return f
    from sar_pz.robot.learner import ARMS

    raise ValueError(f"unknown arm {arm!r}; known: {', '.join(ARMS)}"
                     + "".join(f" (and the {f.name} family's)" for f in FAMILIES[1:]))


def _run_job(job: LadderJob, report: Callable[[int], None] | None = None) -> list[dict]:
    fam = next(f for f in FAMILIES if f.name == job.family)
    return fam.run(job, report)


# -- the benchmark ---------------------------------------------------------------------------

def run(sizes: Sequence[int] = SIZES, maps_per_size: int = 3, map_seed: int = 0, arms: Sequence[str] = TABULAR_ARMS,
        runs: int = 10, reward: str = "dense", preset: str = "scaled", json_path: str | None = None,
        out: str | None = None, workers: int = 2, seed: int = 0, backend: str = "local",
        address: str | None = None, progress: bool = True, log: Callable[[str], None] = print,
        episodes: int | None = None, hp: dict | None = None, generator: int = GENERATOR,
        ditch_reward: str = "scenario") -> dict:
    """Run the ladder and write its outputs; returns the JSON document. `episodes` overrides
    the budget rule for every size (for tests and quick looks; the rows then say so); `hp`
    overrides fields of the preset (ablations: ``{"intra_option": False}``); `generator` is the
    map generator's version (2: no start borders a ditch; 1: the maps of sar-pz 0.1.0);
    `ditch_reward` the reward option of `sar_pz.world` ("below_limit": a ditch scores below any
    episode that runs to the limit)."""
    from sar_pz.robot.learner import PRESETS, Hyperparameters

    t0 = time.perf_counter()
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    check_backend(backend, address)
    rewards = ("dense", "sparse") if reward == "both" else (reward,)
    if any(r not in ("dense", "sparse") for r in rewards):
        raise ValueError(f"--reward must be dense, sparse or both, got {reward!r}")
    by_family: dict[str, list[str]] = {}
    for a in arms:
        by_family.setdefault(family_of(a).name, []).append(a)
    if generator not in GENERATORS:
        raise ValueError(f"--generator must be one of {GENERATORS}, got {generator!r}")
    if ditch_reward not in DITCH_REWARDS:
        raise ValueError(f"--ditch-reward must be one of {', '.join(DITCH_REWARDS)}, got {ditch_reward!r}")
    require("bench", "scipy")  # the rows' intervals and, with `out`, the figures: checked before any training
    if out:
        require("plots", "matplotlib")
    rungs = [Rung.of(n, map_seed + k, episodes, generator, ditch_reward) for n in sizes for k in range(maps_per_size)]
    hp = dict(hp or {})
    Hyperparameters.preset(preset, **hp)  # bad overrides fail here, before any work
    jobs = [LadderJob(fam, tuple(fam_arms), r, rewards, runs, seed * 1_000_003 + r.size * 1009 + r.map_seed, preset,
                      options={"hp": hp})
            for r in rungs for fam, fam_arms in by_family.items()]
    # Largest first, so two workers finish together (each job's result is its own: order-free).
    order = sorted(range(len(jobs)), key=lambda i: -jobs[i].rung.states)
    sizes_ep = [len(jobs[i].arms) * len(rewards) * runs * jobs[i].rung.episodes for i in order]
    for n in sizes:
        r = Rung.of(n, map_seed, episodes)
        log(f"{n} x {n}: {r.victims} victim(s), {r.informants} informants, {r.states} tabular states, "
            f"{r.episodes} episodes per run; map seeds {map_seed}..{map_seed + maps_per_size - 1}")
    log(f"arms {', '.join(arms)}; rewards {', '.join(rewards)}; {runs} runs per arm and map; preset {preset}; "
        f"backend {backend}")
    bar = progress_bar(sum(sizes_ep), "ladder") if progress else None
    try:
        done = map_jobs(_run_job, [jobs[i] for i in order], backend=backend, workers=workers, address=address,
                        bar=bar, sizes=sizes_ep)
    finally:
        if bar is not None:
            bar.close()
    results: list[list[dict]] = [[] for _ in jobs]
    for i, rows in zip(order, done):
        results[i] = rows
    rank = {a: i for i, a in enumerate(arms)}
    rows = sorted((row for rs in results for row in rs),
                  key=lambda r: (r["size"], r["reward"], rank[r["arm"]], r["map_seed"]))
    table = markdown_table(rows)
    checked = claims(rows)
    doc: dict[str, Any] = {
        "wall_s": 0.0, "rows": rows, "table": table, "claims": checked,
        "config": {"sizes": list(sizes), "maps_per_size": maps_per_size, "map_seed": map_seed, "arms": list(arms),
                   "runs": runs, "rewards": list(rewards), "preset": preset,
                   "hyperparameters": {**PRESETS[preset], **hp},
                   "seed": seed, "backend": backend, "workers": workers, "tuning_seeds": list(TUNING_SEEDS),
                   "budget_rule": (f"--episodes {episodes} (overriding the rule)" if episodes else
                                   "episodes = 1500 + 200 * log2(tabular states / 392), to a multiple of 100"),
                   "world_rule": "victims = ceil(cells / 400); informants = 3 + cells // 1600",
                   "generator": generator, "ditch_reward": ditch_reward,
                   "episodes": {n: Rung.of(n, 0, episodes).episodes for n in sizes}},
    }
    doc["wall_s"] = time.perf_counter() - t0
    if json_path:  # the rows first: nothing after the training may lose them
        write_json(json_path, doc)
    if out:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "table.md").write_text(table)
        doc["files"] = [str(out_dir / "table.md")] + [str(p) for p in plot(rows, out_dir)]
        doc["wall_s"] = time.perf_counter() - t0
        if json_path:
            write_json(json_path, doc)
    log("\n" + table)
    if checked:
        failed = [c for c in checked if not c["holds"]]
        log(f"the hierarchy's claims hold on {len(checked) - len(failed)} of {len(checked)} maps"
            + "".join(f"; not on {c['size']}x{c['size']} seed {c['map_seed']} ({c['reward']}): "
                      + ", ".join(k for k, v in c.items() if v is False) for c in failed))
    log(f"ladder: {doc['wall_s']:.1f} s" + (f"; outputs in {out}" if out else ""))
    return doc


def pooled(rows: Sequence[dict]) -> list[dict]:
    """Rows of one (size, reward, arm) over its maps: runs pooled."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["size"], r["reward"], r["arm"]), []).append(r)
    out = []
    for (size, reward, arm), rs in groups.items():
        n = sum(r["runs"] for r in rs)
        wins = sum(round(r["success_rate"] * r["runs"]) for r in rs)
        w = np.array([r["runs"] for r in rs], float)
        mean = lambda key: float(np.average([r[key] for r in rs], weights=w))  # noqa: E731
        s90 = [r["steps_to_90"] for r in rs]
        out.append({"size": size, "reward": reward, "arm": arm, "maps": len(rs), "runs": n,
                    "success_rate": wins / n, "success_wilson95": wilson95(wins, n),
                    "worst_map_success": min(r["success_rate"] for r in rs),
                    "collisions": mean("collisions"), "greedy_steps": mean("greedy_steps"),
                    "curve_mean": mean("curve_mean"), "maps_to_90": sum(s is not None for s in s90),
                    "steps_to_90": float(np.mean(s90)) if all(s is not None for s in s90) else None,
                    "episodes": rs[0]["episodes"], "victims": rs[0]["victims"], "informants": rs[0]["informants"],
                    "map_seeds": [r["map_seed"] for r in rs], "tuned": all(r["tuned"] for r in rs),
                    "held_out": not any(r["tuned"] for r in rs)})
    return out


def markdown_table(rows: Sequence[dict]) -> str:
    """One line per size, reward and arm, the maps pooled."""
    lines = ["| size | victims / types | episodes | arm | reward | success (95% Wilson) | worst map | collisions | "
             "greedy steps | curve mean | env steps to 90% | maps (seeds) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for p in pooled(rows):
        lo, hi = p["success_wilson95"]
        s90 = f"{p['steps_to_90']:,.0f}" if p["steps_to_90"] is not None else f"never on {p['maps'] - p['maps_to_90']}/{p['maps']} maps"
        kind = "tuned" if p["tuned"] else ("held out" if p["held_out"] else "mixed")
        seeds = ",".join(str(s) for s in p["map_seeds"])
        lines.append(f"| {p['size']}x{p['size']} | {p['victims']} / {p['informants']} | {p['episodes']} | {p['arm']} | "
                     f"{p['reward']} | {100 * p['success_rate']:.0f}% ({100 * lo:.0f}-{100 * hi:.0f}) | "
                     f"{100 * p['worst_map_success']:.0f}% | {p['collisions']:.2f} | {p['greedy_steps']:.1f} | "
                     f"{p['curve_mean']:.1f} | {s90} | {p['maps']} ({kind}: {seeds}) |")
    return "\n".join(lines) + "\n"


def claims(rows: Sequence[dict]) -> list[dict]:
    """Per size, map and reward mode: does the hierarchy hold up? ``hrl-att`` at least 90% greedy
    success and at least as good as ``flat`` and ``flat-att`` in success and curve mean; ``hrl``
    at least as good as ``flat`` (in both). Only where those arms ran."""
    by = {(r["size"], r["map_seed"], r["reward"], r["arm"]): r for r in rows}
    out = []
    for size, seed, reward in sorted({k[:3] for k in by}):
        get = lambda arm: by.get((size, seed, reward, arm))  # noqa: E731
        att, hrl, flat, flat_att = get("hrl-att"), get("hrl"), get("flat"), get("flat-att")
        if att is None or hrl is None or flat is None or flat_att is None:
            continue
        beats = lambda a, b: a["success_rate"] >= b["success_rate"] and a["curve_mean"] >= b["curve_mean"]  # noqa: E731
        checks = {"hrl-att >= 90%": att["success_rate"] >= 0.9, "hrl-att >= flat": beats(att, flat),
                  "hrl-att >= flat-att": beats(att, flat_att), "hrl >= flat": beats(hrl, flat)}
        out.append({"size": size, "map_seed": seed, "reward": reward, "tuned": att["tuned"], **checks,
                    "holds": all(checks.values())})
    return out


COLORS = {"flat": "tab:blue", "flat-att": "tab:orange", "hrl": "tab:green", "hrl-att": "tab:red",
          "hrl-smdp": "tab:olive", "hrl-smdp-att": "tab:cyan", "ppo": "tab:purple", "a2c": "tab:brown",
          "dqn": "tab:pink", "maskable-ppo": "tab:gray"}


def plot(rows: Sequence[dict], out: Path) -> list[Path]:
    """``ladder_success.png`` and ``ladder_steps.png``; returns the files written."""
    require("plots", "matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pools = pooled(rows)
    rewards = sorted({p["reward"] for p in pools})
    arms = list(dict.fromkeys(r["arm"] for r in rows))
    sizes = sorted({p["size"] for p in pools})
    written = []

    fig, axes = plt.subplots(1, len(rewards), figsize=(6.4 * len(rewards) + 1.6, 4.2), dpi=110, squeeze=False)
    for ax, reward in zip(axes[0], rewards):
        for k, arm in enumerate(arms):
            ps = sorted((p for p in pools if p["arm"] == arm and p["reward"] == reward), key=lambda p: p["size"])
            if not ps:
                continue
            x = np.array([p["size"] for p in ps], float) * (1 + 0.012 * (k - len(arms) / 2))  # dodge
            y = np.array([p["success_rate"] for p in ps])
            lo = np.clip(y - np.array([p["success_wilson95"][0] for p in ps]), 0, None)  # rounding: never < 0
            hi = np.clip(np.array([p["success_wilson95"][1] for p in ps]) - y, 0, None)
            ax.errorbar(x, 100 * y, yerr=100 * np.vstack([lo, hi]), marker="o", ms=4, capsize=2, lw=1.4,
                        color=COLORS.get(arm), label=arm)
        ax.set_xscale("log")
        ax.set_xticks(sizes, [f"{n}x{n}" for n in sizes])
        ax.minorticks_off()
        ax.set_ylim(-3, 103)
        ax.set_xlabel("world")
        ax.set_ylabel("greedy success (%), runs of all maps pooled")
        ax.set_title(f"Success against world size ({reward} reward)")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    fig.tight_layout()
    path = out / "ladder_success.png"
    fig.savefig(path)
    plt.close(fig)
    written.append(path)

    panels = [(n, r) for r in rewards for n in sizes]
    cols = min(len(panels), 3)
    nrows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.3 * cols + 1.6, 3.3 * nrows), dpi=110, squeeze=False)
    for ax, (n, reward) in zip(axes.flat, panels):
        for arm in arms:
            rs = [r for r in rows if r["arm"] == arm and r["size"] == n and r["reward"] == reward and r["evals"]]
            if not rs:
                continue
            k = min(len(r["evals"]) for r in rs)  # maps pooled checkpoint by checkpoint
            x = np.mean([[e["env_steps"] for e in r["evals"][:k]] for r in rs], axis=0)
            y = np.mean([[e["success_rate"] for e in r["evals"][:k]] for r in rs], axis=0)
            ax.plot(x, 100 * y, marker=".", ms=3, lw=1.3, color=COLORS.get(arm), label=arm)
        ax.axhline(90, color="k", lw=0.6, ls=":")
        ax.set_ylim(-3, 103)
        ax.set_title(f"{n}x{n}" + (f" ({reward})" if len(rewards) > 1 else ""), fontsize=10)
        ax.set_xlabel("environment steps per run")
        ax.set_ylabel("greedy success (%)")
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="center right", fontsize=8)
    fig.suptitle("Greedy success against training steps (maps pooled; dotted: 90%)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1 - 1.4 / (4.3 * cols + 1.6), 1))
    path = out / "ladder_steps.png"
    fig.savefig(path)
    plt.close(fig)
    written.append(path)
    return written




# -- command line ----------------------------------------------------------------------------

def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError("expected at least one size")
    return values


def _overrides(text: str) -> dict:
    """``KEY=VALUE,...`` -> a dict of `Hyperparameters` fields (numbers, true/false, strings)."""
    from dataclasses import fields

    from sar_pz.robot.learner import Hyperparameters

    known = {f.name: f.type for f in fields(Hyperparameters)}
    out: dict[str, Any] = {}
    for item in (t.strip() for t in text.split(",") if t.strip()):
        key, sep, value = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or key not in known or key == "episodes":
            raise argparse.ArgumentTypeError(f"{item!r}: expected KEY=VALUE with KEY one of "
                                             f"{', '.join(k for k in known if k != 'episodes')}")
        value = value.strip()
        kind = str(known[key])
        try:
            if "bool" in kind:
                if value.lower() not in ("true", "false", "1", "0"):
                    raise ValueError
                out[key] = value.lower() in ("true", "1")
            elif "int" in kind:
                out[key] = int(value)
            elif "float" in kind:
                out[key] = float(value)
            else:
                out[key] = value
        except ValueError:
            raise argparse.ArgumentTypeError(f"{item!r}: {value!r} is not a valid {kind}") from None
    return out


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:

    p = parser or argparse.ArgumentParser(prog="sar-pz bench ladder", description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=_int_list, default=list(SIZES),
                   help="comma-separated world sides (default: %(default)s; 40 and up: use --backend ray)")
    p.add_argument("--maps-per-size", type=int, default=3, help="maps per size (default: 3)")
    p.add_argument("--map-seed", type=int, default=0, help="seed of the first map of each size (default: 0)")
    p.add_argument("--arms", default=",".join(TABULAR_ARMS), help="comma-separated arms (default: %(default)s)")
    p.add_argument("--runs", type=int, default=10, help="runs per arm and map (default: 10)")
    p.add_argument("--reward", choices=("dense", "sparse", "both"), default="dense")
    p.add_argument("--episodes", type=int, help="episodes per run for every size, overriding the budget rule")
    p.add_argument("--preset", default="scaled", help="learner hyperparameters: scaled (default) or paper")
    p.add_argument("--hp", type=_overrides, default={}, metavar="KEY=VALUE[,KEY=VALUE]",
                   help="override fields of the preset, e.g. intra_option=false,alpha=0.1 (ablations)")
    p.add_argument("--json", dest="json_path", help="write the results as JSON here")
    p.add_argument("--out", help="directory for table.md and the two PNGs")
    p.add_argument("--generator", type=int, choices=GENERATORS, default=GENERATOR,
                   help="map generator version (default %(default)s; 1: the maps of sar-pz 0.1.0)")
    add_ditch_reward_option(p)
    p.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--quick", action="store_true",
                   help=f"sizes {','.join(map(str, QUICK['sizes']))}, {QUICK['maps_per_size']} maps per size, "
                        f"{QUICK['runs']} runs (CI)")
    add_backend_options(p)
    p.add_argument("--no-progress", action="store_true")
    return p


def main_args(args: argparse.Namespace) -> dict:
    sizes, maps, runs = list(args.sizes), args.maps_per_size, args.runs
    if args.quick:
        sizes = [n for n in sizes if n in QUICK["sizes"]] or list(QUICK["sizes"])
        maps, runs = min(maps, QUICK["maps_per_size"]), min(runs, QUICK["runs"])
    if min(sizes) < 3 or max(sizes) > 100:
        raise ValueError("--sizes must be in 3..100")
    if maps < 1 or runs < 1 or args.workers < 1 or (args.episodes is not None and args.episodes < 1):
        raise ValueError("--maps-per-size, --runs, --episodes and --workers must be at least 1")
    if args.map_seed < 0:
        raise ValueError("--map-seed must be non-negative")
    check_backend(args.backend, args.address)
    arms = parse_arms(args.arms)
    return run(sizes, maps, args.map_seed, arms, runs, args.reward, args.preset, args.json_path, args.out,
               args.workers, args.seed, args.backend, args.address, progress=not args.no_progress,
               episodes=args.episodes, hp=args.hp, generator=args.generator,
               ditch_reward=args.ditch_reward)


if __name__ == "__main__":
    main_args(build_parser().parse_args(sys.argv[1:]))
