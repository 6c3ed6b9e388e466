"""Why the deep arms fail on the paper map: how far undirected exploration gets.

    sar-pz bench explore [--episodes 100000] [--seed 0] [--out DIR] [--json FILE]

(also ``python -m sar_pz.bench.exploration ...``). Random policies play many episodes on the
compiled world tables (`sar_pz.world.transition`, the env's own dynamics), on the paper map and
on the paper map without the ditch beside the start (`no_start_ditch`, (5,1), written to
``DIR/paper_no_start_ditch.json`` for ``sar-pz bench paper --scenario``):

* ``uniform``: every one of the 14 actions alike (what a fresh PPO / A2C policy or DQN's
  epsilon = 1 does);
* ``useful``: uniform over the `useful` mask (what a fresh MaskablePPO does);
* ``moves``: uniform over the 4 moves, and the right collect / save where it is due (the
  hierarchy's EXPLORE worker under the rule manager, with perfect COLLECT and OPERATE workers).

For each: success, ditch deaths, the share of episodes that collected at least 1, 2, 3
information types, and the mean return and length.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sar_pz.bench.jsonsafe import write_json

POLICIES = ("uniform", "useful", "moves")
START_DITCH = (5, 1)


def no_start_ditch() -> Any:
    """The paper map without the ditch at (5,1), directly below the robot's start (4,1)."""
    from sar_pz import scenarios

    d = scenarios.load("paper").to_dict()
    d["ditches"] = [c for c in d["ditches"] if tuple(c) != START_DITCH]
    d["name"] = "paper-no-start-ditch"
    d["description"] = "The paper map without the ditch at (5,1) beside the robot's start."
    return scenarios.Scenario.from_dict(d)


def random_policy(sc: Any, policy: str, episodes: int, seed: int = 0, reward: str = "dense") -> dict:
    """`episodes` episodes of a random `policy` (see the module), all at once."""
    from sar_pz import scenarios
    from sar_pz.world import World, episode_end, transition

    if policy not in POLICIES:
        raise ValueError(f"policy must be one of {', '.join(POLICIES)}")
    useful = World(scenarios.Scenario.from_dict({**sc.to_dict(), "action_mask": "useful"}), reward)
    w = World(sc, reward)
    t = w.tables
    mask = useful.tables.mask.reshape(-1, 14).astype(bool)
    rng = np.random.default_rng(seed)
    n = int(episodes)
    s = np.full(n, w.start_states()[0])
    m = np.zeros(n, np.int64)
    cycle = np.zeros(n, np.int64)
    alive = np.ones(n, bool)
    ret, steps = np.zeros(n), np.zeros(n, np.int64)
    success, ditch = np.zeros(n, bool), np.zeros(n, bool)
    while alive.any():
        if policy == "uniform":
            a = rng.integers(0, 14, n)
        else:
            allowed = mask[s].copy()
            if policy == "moves":  # the right non-move where it is due, else a random move
                due = allowed[:, 4:].any(axis=1)
                allowed[due, :4] = False
            a = (allowed * rng.random((n, 14))).argmax(axis=1)
        s2, ev, r, m2, _, _, _ = transition(t, s, a, m)
        cycle += 1
        term, trunc = episode_end(t, ev, m2, cycle)
        r = r + trunc * t.timeout_reward
        ret += np.where(alive, r, 0.0)
        steps += alive
        fin = alive & (term | trunc)
        success |= fin & term & (m2 == t.all_saved)
        ditch |= fin & term & (m2 != t.all_saved)
        alive &= ~fin
        s, m = np.where(alive, s2, s), np.where(alive, m2, m)
    held = s % w.n_held
    return {"policy": policy, "episodes": n, "success": float(success.mean()), "ditch": float(ditch.mean()),
            "held_at_least": [float((held >= k).mean()) for k in range(1, w.n_held)],
            "mean_return": float(ret.mean()), "mean_length": float(steps.mean())}


def run(episodes: int = 100_000, seed: int = 0, out: str | None = None, json_path: str | None = None,
        log=print) -> dict:
    from sar_pz import scenarios

    maps = {"paper": scenarios.load("paper"), "paper-no-start-ditch": no_start_ditch()}
    rows = [{"map": name, **random_policy(sc, p, episodes, seed)} for name, sc in maps.items() for p in POLICIES]
    lines = ["| map | policy | success | ditch | >= X | >= X,Y | X,Y,Z | mean return | mean length |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        h = r["held_at_least"]
        lines.append(f"| {r['map']} | {r['policy']} | {100 * r['success']:.3f}% | {100 * r['ditch']:.1f}% | "
                     f"{100 * h[0]:.2f}% | {100 * h[1]:.3f}% | {100 * h[2]:.4f}% | {r['mean_return']:.1f} | "
                     f"{r['mean_length']:.1f} |")
    doc = {"episodes": episodes, "seed": seed, "rows": rows, "table": "\n".join(lines) + "\n"}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "paper_no_start_ditch.json").write_text(scenarios.as_json(maps["paper-no-start-ditch"]))
        (Path(out) / "random_policies.md").write_text(doc["table"])
    if json_path:
        write_json(json_path, doc)
    log(doc["table"])
    return doc


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench explore", description=__doc__.split("\n\n")[0])
    p.add_argument("--episodes", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", help="directory for random_policies.md and paper_no_start_ditch.json")
    p.add_argument("--json", dest="json_path")
    return p


def main_args(args: argparse.Namespace) -> dict:
    if args.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    return run(args.episodes, args.seed, args.out, args.json_path)


if __name__ == "__main__":
    main_args(build_parser().parse_args(sys.argv[1:]))
