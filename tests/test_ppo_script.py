"""`baselines/ppo.py`, the one-file PPO on the native vector env: a short run trains, writes its
JSON results (curve, greedy evaluations, speed), and the count bonus runs."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("torch")

PPO_SCRIPT = Path(__file__).resolve().parents[1] / "baselines" / "ppo.py"
_spec = importlib.util.spec_from_file_location("ppo_script", PPO_SCRIPT)
ppo = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ppo)


def test_short_run_writes_results(tmp_path) -> None:
    out = tmp_path / "ppo.json"
    bonus = "counts"  # the plain run is the same loop without the bonus line
    doc = ppo.main(["--total-steps", "2000", "--num-envs", "16", "--num-steps", "32", "--log-every", "1000",
                    "--eval-every", "1500", "--eval-envs", "4", "--bonus", bonus, "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved["done"] and saved["env_steps"] >= 2000 and saved["config"]["bonus"] == bonus
    assert saved["steps_per_s"] > 0 and len(saved["curve"]) >= 2
    assert all(p["episodes"] >= 0 for p in saved["curve"])
    assert [e["env_steps"] for e in saved["evaluations"]] == sorted(e["env_steps"] for e in saved["evaluations"])
    assert 0.0 <= saved["final_greedy_success"] <= 1.0
    assert doc["env_steps"] == saved["env_steps"]


def test_bad_arguments() -> None:
    with pytest.raises(SystemExit):
        ppo.parse_args(["--num-envs", "0"])
    with pytest.raises(SystemExit):
        ppo.parse_args(["--num-envs", "3", "--num-steps", "3", "--minibatches", "4"])


def test_level_run_reproduces_at_a_fixed_seed(tmp_path) -> None:
    """One row of ``sar-pz bench levels``: ``ppo.py --level Rescue --size 7`` prints the same success
    at the same seed (each run in its own process: the script sets torch's seed and threads)."""
    import subprocess
    import sys

    docs = []
    for k in range(2):
        out = tmp_path / f"r{k}.json"
        subprocess.run([sys.executable, str(PPO_SCRIPT), "--level", "Rescue", "--size", "7", "--total-steps", "4096",
                        "--eval-every", "2048", "--log-every", "2048", "--seed", "3", "--out", str(out)],
                       check=True, capture_output=True)
        docs.append(json.loads(out.read_text()))
    a, b = docs
    assert a["config"]["num_envs"] == 128 and a["config"]["view"] == "ego" and a["config"]["mask"] is True
    assert a["config"]["reward_scale"] == 1.0
    assert a["evaluations"][0]["env_steps"] == 0 and a["evaluations"][-1]["env_steps"] >= 4096
    assert a["evaluations"] == b["evaluations"] and a["final_greedy_success"] == b["final_greedy_success"]
    assert set(a["evaluations"][-1]) >= {"success", "return", "score", "milestones", "episodes"}


def test_level_arguments() -> None:
    args = ppo.parse_args(["--level", "Collect", "--size", "10", "--num-envs", "16"])
    assert args.level == "Collect" and args.size == 10 and args.num_envs == 16 and args.epochs == 10 and args.mask
    with pytest.raises(SystemExit):
        ppo.parse_args(["--level", "Nope"])
    with pytest.raises(SystemExit):
        ppo.parse_args(["--level", "Rescue", "--size", "8"])
    with pytest.raises(SystemExit):
        ppo.parse_args(["--size", "7"])
