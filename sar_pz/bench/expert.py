"""``sar-pz bench expert``: the reference rows of every level: the expert (`sar_pz.expert`) and the
random policy on every test map, and the tabular arms on a few of them.

    sar-pz bench expert [--levels Rescue,...] [--sizes 7,10] [--robots 1,2,4] [--random-episodes 10]
                        [--tabular-maps 5] [--quick] [--json FILE] [--no-progress]

* ``expert``: one episode per test map (its greedy plan from ``info["expert_action"]``), for
  each robot count (the Parallel form, one team plan): success, steps, collisions, return,
  milestones (a team reaches one when any robot does; ``no_collision`` when every robot does).
  It must succeed on every map: a failure is listed in ``failures``.
* ``random``: ``--random-episodes`` episodes per test map, one robot, uniform among the actions
  the mask allows (every generated level masks the wrong ones), seeded per map.
* ``flat`` / ``hrl-att``: the paper's tabular arms trained on each of the first ``--tabular-maps``
  test maps of sizes 7 and 10 (one map, one learner: they cannot generalise across maps), with
  the ladder's episode budget (`sar_pz.bench.ladder.budget_rule`), then one greedy episode.
  Levels without information types (Rescue) have no options for ``hrl-att``: flat only.

Each row's ``score`` is the Crafter-style score of its milestones (`sar_pz.metrics`), and
``normalized_return`` puts its mean return on the scale random 0, expert 100 of its level and size.
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Sequence

import numpy as np

from sar_pz import levels, metrics
from sar_pz.expert import play

TABULAR_SIZES = (7, 10)
TABULAR_ARMS = ("flat", "hrl-att")


def _team_episode(env: Any, seed: int) -> tuple[float, int, list[dict]]:
    """One expert episode of the Parallel form: (team return, cycles, the robots' last infos)."""
    _, infos = env.reset(seed=seed)
    last = dict(infos)
    total, cycles = 0.0, 0
    while env.agents:
        actions = {a: int(infos[a]["expert_action"]) for a in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        last.update(infos)
        total += sum(rewards.values())
        cycles += 1
    return total, cycles, list(last.values())


def _row(level: str, size: int, robots: int, policy: str, maps: int, returns: list[float], steps: list[int],
         infos: list[dict], names: Sequence[str], max_cycles: int, **extra: Any) -> dict:
    s = metrics.summary(returns, infos, names)
    return {"level": level, "size": size, "robots": robots, "policy": policy, "maps": maps, **s,
            "steps": float(np.mean(steps)), "steps_max": int(max(steps)), "max_cycles": max_cycles,
            "collisions": float(np.mean([i["collisions"] for i in infos])),
            "hazard_entries": float(np.mean([i["hazard_entries"] for i in infos])), **extra}


def measure(level: levels.Level, size: int, robots: Sequence[int], seeds: Sequence[int], random_episodes: int,
            tabular_maps: int, bar: Any = None) -> tuple[list[dict], list[dict]]:
    """The rows of one level and size, and the maps where the expert failed."""
    from sar_pz.milestones import milestone_names

    rows, failures = [], []
    names = milestone_names(level.scenario(size, seeds[0]))
    limit = level.scenario(size, seeds[0]).max_cycles
    for n in robots:
        if n > level.max_robots:
            continue
        returns, steps, infos = [], [], []
        for seed in seeds:
            if n == 1:
                env = levels.LevelEnv(level.name, size=size, map_seed=seed, expert_advice=True)
                ret, k, info = play(env, 0.0, seed)
                ends = [info]
            else:
                env = levels.LevelParallel(level.name, size=size, map_seed=seed, n_robots=n, expert_advice=True,
                                           observation="box")
                ret, k, ends = _team_episode(env, seed)
                info = metrics.team_info(ends, names)
            env.close()
            returns.append(ret)
            steps.append(k)
            infos.append(info)
            if not metrics.succeeded(info["milestones"]):
                failures.append({"level": level.name, "size": size, "robots": n, "map_seed": seed, "steps": k})
            if bar is not None:
                bar.update(1)
        rows.append(_row(level.name, size, n, "expert", len(seeds), returns, steps, infos, names, limit))
    if random_episodes:
        rows.append(_random_row(level, size, seeds, random_episodes, names, limit, bar))
    if tabular_maps and size in TABULAR_SIZES:
        rows += _tabular_rows(level, size, seeds[:tabular_maps], limit, bar)
    expert = next(r for r in rows if r["policy"] == "expert" and r["robots"] == 1)
    rand = next((r for r in rows if r["policy"] == "random"), None)
    if rand is not None and expert["return"] > rand["return"]:
        for r in rows:
            if r["robots"] == 1:
                r["normalized_return"] = metrics.normalized_return(r["return"], rand["return"], expert["return"])
    return rows, failures


def _random_row(level: levels.Level, size: int, seeds: Sequence[int], episodes: int, names: Sequence[str],
                limit: int, bar: Any) -> dict:
    returns, steps, infos = [], [], []
    for seed in seeds:
        env = levels.LevelEnv(level.name, size=size, map_seed=seed)
        for e in range(episodes):
            ret, k, info = play(env, 1.0, seed * 1000 + e)
            returns.append(ret)
            steps.append(k)
            infos.append(info)
        env.close()
        if bar is not None:
            bar.update(1)
    return _row(level.name, size, 1, "random", len(seeds), returns, steps, infos, names, limit,
                episodes_per_map=episodes)


def _tabular_rows(level: levels.Level, size: int, seeds: Sequence[int], limit: int, bar: Any) -> list[dict]:
    """flat and hrl-att, one learner per map (greedy episode after training)."""
    from sar_pz.bench.ladder import budget_rule, tabular_states
    from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
    from sar_pz.robot.learner import Hyperparameters
    from sar_pz.world import with_ditch_reward

    arms = TABULAR_ARMS if level.n_types else ("flat",)
    out = []
    for arm in arms:
        success, returns, steps, collisions, train_s = [], [], [], [], 0.0
        episodes = 0
        for seed in seeds:
            sc = with_ditch_reward(level.scenario(size, seed), level.ditch_reward)
            episodes = budget_rule(tabular_states(size, 1, level.n_types))
            hp = Hyperparameters.preset("scaled", episodes=episodes)
            t0 = time.perf_counter()
            res = train_batched(sc, [RunSpec(arm, "dense")], hp, seed=seed, facts=heard_facts(sc))
            train_s += time.perf_counter() - t0
            success.append(bool(res.greedy_success[0]))
            returns.append(float(res.greedy_return[0]))
            steps.append(int(res.greedy_steps[0]))
            collisions.append(int(res.greedy_collisions[0]))
            if bar is not None:
                bar.update(1)
        # the trainer reports no milestones of its greedy episode: no score for these rows
        out.append({"level": level.name, "size": size, "robots": 1, "policy": arm, "maps": len(seeds),
                    "episodes": len(seeds), "success": float(np.mean(success)), "return": float(np.mean(returns)),
                    "milestones": None, "score": None, "steps": float(np.mean(steps)), "steps_max": int(max(steps)),
                    "max_cycles": limit, "collisions": float(np.mean(collisions)), "train_episodes": episodes,
                    "train_s": round(train_s, 2)})
    return out


def run(level_names: Sequence[str] | None = None, sizes: Sequence[int] | None = None,
        robots: Sequence[int] = (1, 2, 4), n_seeds: int | None = None, random_episodes: int = 10,
        tabular_maps: int = 5, progress: bool = True) -> dict:
    """Measure the rows of every level and size (test maps); returns the result document."""
    from sar_pz.bench.backend import progress_bar

    chosen = [levels.get(n) for n in (level_names or levels.names())]
    jobs = [(lv, s) for lv in chosen for s in lv.sizes if sizes is None or s in sizes]
    if not jobs:
        raise ValueError("no level has any of the sizes asked for")
    seeds_of = {lv.name: lv.test_seeds[:n_seeds] if n_seeds else lv.test_seeds for lv in chosen}
    total = sum(len(seeds_of[lv.name]) * (sum(n <= lv.max_robots for n in robots) + bool(random_episodes))
                + (min(tabular_maps, len(seeds_of[lv.name])) * (len(TABULAR_ARMS) if lv.n_types else 1)
                   if s in TABULAR_SIZES else 0) for lv, s in jobs)
    bar = progress_bar(total, "bench expert", unit="map") if progress else None
    rows, failures = [], []
    t0 = time.perf_counter()
    for lv, s in jobs:
        r, f = measure(lv, s, robots, seeds_of[lv.name], random_episodes, tabular_maps, bar)
        rows += r
        failures += f
    if bar is not None:
        bar.close()
    return {"title": "Levels: the expert, the random policy and the tabular arms", "rows": rows,
            "failures": failures, "levels": [{k: v for k, v in d.items() if not k.endswith("_seeds")} for d in levels.as_json()], "wall_s": round(time.perf_counter() - t0, 1),
            "settings": {"robots": list(robots), "random_episodes": random_episodes, "tabular_maps": tabular_maps,
                         "test_seeds_per_level": n_seeds or "all"}}


def markdown(doc: dict) -> str:
    """The results page: one card per level (what it adds, its ids, its rows), between the section
    markers that the Levels page of the docs includes."""
    out = ["<!-- --8<-- [start:cards] -->", ""]
    if doc["failures"]:
        out += [f"**The expert failed on {len(doc['failures'])} map(s)**: "
                + ", ".join(f"{f['level']}-{f['size']} seed {f['map_seed']} ({f['robots']} robots)"
                            for f in doc["failures"]), ""]
    else:
        out += ["The expert succeeded on every test map of every level, size and robot count measured.", ""]
    for lv in doc["levels"]:
        rows = [r for r in doc["rows"] if r["level"] == lv["name"]]
        if not rows:
            continue
        out += [f"### {lv['name']}", "", lv["description"], "",
                f"Adds: {'; '.join(lv['skills'])}. Id: `{lv['ids'][0]}`; sizes {', '.join(map(str, lv['sizes']))}; "
                f"robots 1-{lv['n_robots'][1]}; "
                f"language `{lv['language']}`.", "",
                "| size | policy | robots | maps | episodes | success | score | return | normalised | steps (max) "
                "| limit | collisions |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            norm = f"{r['normalized_return']:.0f}" if r.get("normalized_return") is not None else "-"
            score = f"{r['score']:.1f}" if r.get("score") is not None else "-"
            out.append(f"| {r['size']} | {r['policy']} | {r['robots']} | {r['maps']} | {r['episodes']} | "
                       f"{r['success']:.2f} | {score} | {r['return']:.1f} | {norm} | "
                       f"{r['steps']:.1f} ({r['steps_max']}) | {r['max_cycles']} | {r['collisions']:.2f} |")
        out.append("")
    out += ["Columns: success, the share of episodes that saved the victim; score, the Crafter-style score of the "
            "milestones (0-100, `sar_pz.metrics`); return, the mean return (a team's sum with several robots); "
            "normalised, the return on the scale random 0, expert 100 (one robot); steps, cycles per episode "
            "(mean, and the longest); limit, the step limit; collisions, per episode. Tabular arms: one learner "
            "per map, its greedy episode after training (`sar-pz bench expert --help`); the trainer reports no "
            "milestones of that episode, so these rows have no score.", "", "<!-- --8<-- [end:cards] -->"]
    return "\n".join(out)


def _ints(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"expected comma-separated integers, got {text!r}") from None


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench expert", description=__doc__.split("\n\n")[0])
    p.add_argument("--levels", help=f"comma-separated levels (default: all: {','.join(levels.names())})")
    p.add_argument("--sizes", help="comma-separated sizes (default: every size of each level)")
    p.add_argument("--robots", default="1,2,4", help="robot counts of the expert rows (default: 1,2,4)")
    p.add_argument("--seeds", type=int, help="only the first N test maps of each level (default: all)")
    p.add_argument("--random-episodes", type=int, default=10, help="random episodes per test map (default: 10; 0: none)")
    p.add_argument("--tabular-maps", type=int, default=5,
                   help="test maps of sizes 7 and 10 the tabular arms train on (default: 5; 0: none)")
    p.add_argument("--quick", action="store_true", help="5 test maps, sizes 7 and 10, no tabular arms")
    p.add_argument("--json", dest="json_path", help="write the result document to this file")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main_args(args: argparse.Namespace) -> dict:
    from sar_pz.bench.jsonsafe import write_json

    robots = _ints(args.robots)
    if not robots or any(not 1 <= n <= levels.MAX_LEVEL_ROBOTS for n in robots):
        raise ValueError(f"--robots must be counts in 1..{levels.MAX_LEVEL_ROBOTS}")
    if args.random_episodes < 0 or args.tabular_maps < 0 or (args.seeds is not None and args.seeds < 1):
        raise ValueError("--random-episodes and --tabular-maps must be >= 0, --seeds >= 1")
    names = [n.strip() for n in args.levels.split(",")] if args.levels else None
    sizes = _ints(args.sizes) if args.sizes else ([7, 10] if args.quick else None)
    doc = run(names, sizes, robots, 5 if args.quick and args.seeds is None else args.seeds, args.random_episodes,
              0 if args.quick else args.tabular_maps, progress=not args.no_progress)
    print(markdown(doc))
    if args.json_path:
        write_json(args.json_path, doc)
        print(f"wrote {args.json_path}")
    return doc
