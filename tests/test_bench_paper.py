"""``sar-pz bench paper`` with SB3 arms, and the bench command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sar_pz import scenarios
from sar_pz.bench.paper import run_tabular, summarize
from sar_pz.cli import main


def test_unknown_arm_is_a_one_line_error(capsys) -> None:
    assert main(["bench", "paper", "--arms", "flat,sac", "--runs", "1", "--episodes", "5", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("sar-pz: error: unknown arm(s) sac")


def test_address_needs_ray_backend(capsys) -> None:
    assert main(["bench", "paper", "--arms", "flat", "--address", "x:1", "--no-progress"]) == 2
    assert "--backend ray" in capsys.readouterr().err


def test_tabular_rows_count_their_steps() -> None:
    sc = scenarios.load("paper")
    data = run_tabular(sc, ["flat"], ["dense"], 2, 30, workers=1, progress=False)
    d = data[("flat", "dense")]
    assert d["env_steps"].shape == (2,) and (d["env_steps"] >= 30).all()
    row = summarize("flat", "dense", d, 30)
    assert row["curve_mean"] == pytest.approx(float(d["curves"].mean()))  # no NaN: the plain means
    assert row["last100_mean"] == pytest.approx(float(d["curves"].mean()))
    assert "episodes_done" not in row and row["env_steps"] == float(d["env_steps"].mean())


def test_steps_are_counted_without_changing_the_learning() -> None:
    from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
    from sar_pz.robot.learner import Hyperparameters

    sc = scenarios.load("paper")
    specs = [RunSpec(a, r) for a in ("flat", "hrl-att") for r in ("dense", "sparse")]  # run_tabular's one shard
    plain = train_batched(sc, specs, Hyperparameters(episodes=40), seed=7 * 1009, facts=heard_facts(sc))
    counted = run_tabular(sc, ["flat", "hrl-att"], ["dense", "sparse"], 1, 40, seed=7, shards=1, workers=1,
                          facts=heard_facts(sc), progress=False)
    for i, spec in enumerate(specs):
        got = counted[(spec.arm, spec.reward)]
        np.testing.assert_array_equal(got["curves"][0], plain.curves[i])
        assert got["success"][0] == plain.greedy_success[i] and got["steps"][0] == plain.greedy_steps[i]


def test_cli_smoke_with_an_sb3_arm(tmp_path) -> None:
    out, js = tmp_path / "out", tmp_path / "paper.json"
    rc = main(["bench", "paper", "--arms", "flat,ppo", "--reward", "dense", "--runs", "1", "--episodes", "20",
               "--quick", "--out", str(out), "--json", str(js), "--no-progress", "--workers", "1"])
    assert rc == 0
    doc = json.loads(js.read_text())
    rows = {r["arm"]: r for r in doc["rows"]}
    assert set(rows) == {"flat", "ppo"}
    budget = doc["config"]["sb3_budget"]["dense"]
    assert budget == round(rows["flat"]["env_steps"])  # the budget is the flat arm's steps
    assert rows["ppo"]["budget_steps"] == budget and rows["ppo"]["env_steps"] >= budget
    assert (out / "table.md").read_text().count("| ppo | dense |") == 1
    assert (out / "curves_dense.png").exists()
