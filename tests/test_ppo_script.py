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
