"""Command-line options shared by the benchmarks' parsers."""

from __future__ import annotations

import argparse

from sar_pz.bench.backend import BACKENDS


def add_sb3_options(p: argparse.ArgumentParser, runs_default: str = "--runs") -> None:
    p.add_argument("--sb3-steps", type=int, metavar="N",
                   help="environment steps per SB3 run (default: the mean steps of the flat arm's runs)")
    p.add_argument("--sb3-runs", type=int, metavar="N",
                   help=f"runs of each SB3 arm (default: {runs_default}; 1 with --quick)")


def resolve_sb3_runs(args: argparse.Namespace, default: int, quick_default: int) -> int:
    """The runs of each SB3 arm: ``--sb3-runs`` when given, else `default` (`quick_default` with
    ``--quick``); a ValueError when it, or ``--sb3-steps``, is below 1."""
    runs = args.sb3_runs if args.sb3_runs is not None else (quick_default if args.quick else default)
    if runs < 1:
        raise ValueError("--sb3-runs must be at least 1")
    if args.sb3_steps is not None and args.sb3_steps < 1:
        raise ValueError("--sb3-steps must be at least 1")
    return runs


def add_backend_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="run the independent runs as local processes or as Ray tasks (default: local)")
    p.add_argument("--address", help="with --backend ray: the Ray cluster to join (default: start a local Ray)")


def add_ditch_reward_option(p: argparse.ArgumentParser) -> None:
    from sar_pz.world import DITCH_REWARDS

    p.add_argument("--ditch-reward", choices=DITCH_REWARDS, default="scenario",
                   help="scenario: the scenario's tables (default, the paper's); below_limit: a ditch scores below "
                        "any episode that runs to the step limit (sar_pz.world)")
