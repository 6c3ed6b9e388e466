"""Every arm on a larger generated world, where tabular learners strain.

    sar-pz bench scale [--rows 24] [--cols 24] [--victims 3] [--informants 4] [--map-seed 0] [--generator 1|2]
                       [--arms flat,hrl,hrl-att,ppo,a2c,dqn,maskable-ppo] [--reward dense|sparse|both]
                       [--runs 10] [--episodes 1500] [--sb3-runs 3] [--sb3-steps N]
                       [--out DIR] [--json FILE] [--workers N] [--backend local|ray] [--quick]
                       [--ditch-reward scenario|below_limit]

(also ``python -m sar_pz.bench.scale ...``). The world is ``scenarios.generate(rows, cols,
seed=map_seed, n_victims=victims, n_informants=informants, generator=generator)`` (generator 2, the
default, keeps the starts clear of ditches; 1 lays out the maps of sar-pz 0.1.0); the benchmark is
`sar_pz.bench.paper.run` on it (same rows, table and plots), plus the size of the tabular state
space and the observation size the networks see.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any, Callable

from sar_pz.bench.backend import check_backend, parse_arms
from sar_pz.bench.jsonsafe import write_json
from sar_pz.bench.options import add_backend_options, add_ditch_reward_option, add_sb3_options, resolve_sb3_runs

DEFAULT_ARMS = ("flat", "hrl", "hrl-att", "ppo", "a2c", "dqn", "maskable-ppo")
SB3_RUNS = 3  # runs of each SB3 arm unless --sb3-runs says otherwise
QUICK = {"runs": 4, "episodes": 300, "sb3_runs": 1, "sb3_max_steps": 2000}


def world(rows: int = 24, cols: int = 24, seed: int = 0, victims: int = 3, informants: int = 4,
          generator: int = 2) -> Any:
    from sar_pz import scenarios

    return scenarios.generate(rows, cols, seed=seed, n_victims=victims, n_informants=informants, generator=generator)


def sizes(sc: Any) -> dict:
    """The tabular learner's states and the networks' observation size on `sc` (robot_0's
    ``"box"`` vector, without and with a language: `sar_pz.observation.VectorLayout`)."""
    from sar_pz.observation import VectorLayout
    from sar_pz.world import World

    w = World(sc, next(iter(sc.rewards)))
    return {"cells": sc.rows * sc.cols, "victims": len(sc.victims), "informants": sc.n_informants,
            "world_states": int(w.n_states), "tabular_states": int((1 << w.n_victims) * w.n_states),
            "obs_none": VectorLayout(w, sc.n_robots, told=False).size,
            "obs_language": VectorLayout(w, sc.n_robots, told=True).size,
            "max_cycles": int(sc.max_cycles)}


def run(rows: int = 24, cols: int = 24, victims: int = 3, informants: int = 4, map_seed: int = 0,
        arms=DEFAULT_ARMS, reward: str = "dense", runs: int = 10, episodes: int = 1500, sb3_runs: int | None = 3,
        sb3_steps: int | None = None, sb3_max_steps: int | None = None, out: str | None = None,
        json_path: str | None = None, workers: int = 2, seed: int = 0, language: str = "oracle",
        backend: str = "local", address: str | None = None, progress: bool = True,
        log: Callable[[str], None] = print, generator: int = 2, ditch_reward: str = "scenario") -> dict:
    from sar_pz.bench import paper

    sc = world(rows, cols, map_seed, victims, informants, generator)
    info = sizes(sc)
    log(f"{sc.name}: {info['tabular_states']} tabular states x 14 actions; observation {info['obs_language']} "
        f"floats with facts ({info['obs_none']} without); episodes end after {info['max_cycles']} steps")
    doc = paper.run(list(arms), reward, runs, episodes, sc, None, out, workers, 2, seed, language, progress=progress,
                    log=log, backend=backend, address=address, sb3_steps=sb3_steps, sb3_runs=sb3_runs,
                    sb3_max_steps=sb3_max_steps, ditch_reward=ditch_reward)
    doc["world"] = info
    if json_path:
        write_json(json_path, doc)
    return doc


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench scale", description=__doc__.split("\n\n")[0])
    p.add_argument("--rows", type=int, default=24)
    p.add_argument("--cols", type=int, default=24)
    p.add_argument("--victims", type=int, default=3)
    p.add_argument("--informants", type=int, default=4)
    p.add_argument("--map-seed", type=int, default=0)
    p.add_argument("--generator", type=int, choices=(1, 2), default=2,
                   help="map generator version (default 2; 1: the maps of sar-pz 0.1.0)")
    p.add_argument("--arms", default=",".join(DEFAULT_ARMS))
    p.add_argument("--reward", choices=("dense", "sparse", "both"), default="dense")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--episodes", type=int, default=1500)
    p.add_argument("--out")
    p.add_argument("--json", dest="json_path")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--language", choices=("oracle", "embedded", "ollama", "none"), default="oracle")
    p.add_argument("--quick", action="store_true", help="4 runs x 300 episodes; SB3: 1 run of at most 2000 steps")
    add_sb3_options(p, runs_default=str(SB3_RUNS))
    add_backend_options(p)
    add_ditch_reward_option(p)
    p.add_argument("--no-progress", action="store_true")
    return p


def main_args(args: argparse.Namespace) -> dict:
    arms = parse_arms(args.arms)
    runs, episodes, cap = args.runs, args.episodes, None
    if args.quick:
        runs, episodes, cap = min(runs, QUICK["runs"]), min(episodes, QUICK["episodes"]), QUICK["sb3_max_steps"]
    if min(runs, episodes, args.workers) < 1:
        raise ValueError("--runs, --episodes and --workers must be at least 1")
    n_sb3 = resolve_sb3_runs(args, SB3_RUNS, QUICK["sb3_runs"])
    check_backend(args.backend, args.address)
    return run(args.rows, args.cols, args.victims, args.informants, args.map_seed, arms, args.reward, runs, episodes,
               n_sb3, args.sb3_steps, cap, args.out, args.json_path, args.workers, args.seed, args.language,
               args.backend, args.address, progress=not args.no_progress, generator=args.generator,
               ditch_reward=args.ditch_reward)


if __name__ == "__main__":
    main_args(build_parser().parse_args(sys.argv[1:]))
