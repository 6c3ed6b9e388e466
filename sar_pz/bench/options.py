"""Command-line options shared by the benchmarks' parsers."""

from __future__ import annotations

import argparse


def add_sb3_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--sb3-steps", type=int, metavar="N",
                   help="environment steps per SB3 run (default: the mean steps of the flat arm's runs)")
    p.add_argument("--sb3-runs", type=int, metavar="N", help="runs of each SB3 arm (default: --runs; 1 with --quick)")


def add_backend_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="run the independent runs as local processes or as Ray tasks (default: local)")
    p.add_argument("--address", help="with --backend ray: the Ray cluster to join (default: start a local Ray)")


def add_ditch_reward_option(p: argparse.ArgumentParser) -> None:
    from sar_pz.world import DITCH_REWARDS

    p.add_argument("--ditch-reward", choices=DITCH_REWARDS, default="scenario",
                   help="scenario: the scenario's tables (default, the paper's); below_limit: a ditch scores below "
                        "any episode that runs to the step limit (sar_pz.world)")
