"""Smoke test of the throughput benchmark (`sar_pz.bench.throughput`): structure only, no speed
thresholds."""

from __future__ import annotations

import json
import math

import pytest

from sar_pz.bench import throughput
from sar_pz.bench.throughput import GOALS, run

NAMES = {"taxi", "minimal_aec", "rps_parallel", "aec_paper", "parallel_paper", "single_paper",
         "aec_32x32", "parallel_32x32", "single_32x32", "robots_parallel_paper", "robots_parallel_32x32_4r",
         "vector_paper", "sync_paper", "tabular_paper", "numpy_loop", "vector_team_3r", "parallel_team_3r",
         "mentions_one", "minilm_one", "mentions_batch", "minilm_batch", "minilm_padded", "ppo_paper", "bc_ordered7"}


@pytest.fixture(scope="module")
def report() -> dict:
    return run(quick=True, seconds=0.02, vector_envs=4, tabular_episodes=3)


def test_structure(report: dict) -> None:
    assert report["quick"] is True
    assert report["seconds"] == pytest.approx(0.02)
    assert report["repeats"] == 1
    assert {r["name"] for r in report["results"]} == NAMES
    for r in report["results"]:
        assert {"name", "kind", "scenario", "unit", "rate", "rates", "counts", "seconds"} <= set(r)
        assert r["unit"] in ("turns/s", "cycles/s", "steps/s", "agent-steps/s", "calls/s", "tweets/s", "samples/s")
        assert len(r["rates"]) == len(r["counts"]) == len(r["seconds"]) == 1
    assert set(report["ratios"]) == set(GOALS)
    for key, ratio in report["ratios"].items():
        num, den, goal = GOALS[key]
        assert (ratio["numerator"], ratio["denominator"], ratio["goal"]) == (num, den, goal)
        assert ratio["pass"] == (ratio["value"] >= goal)
        assert len(ratio["per_round"]) == report["repeats"] and ratio["value"] == ratio["per_round"][0]
    json.dumps(report)  # the report is JSON-serialisable


def test_rates_positive(report: dict) -> None:
    for r in report["results"]:
        assert r["rate"] > 0 and math.isfinite(r["rate"]), r["name"]
        assert all(c > 0 for c in r["counts"]), r["name"]
    for ratio in report["ratios"].values():
        assert ratio["value"] > 0


def test_table_and_cli(tmp_path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert throughput.main(["--quick", "--seconds", "0.01", "--vector-envs", "4", "--tabular-episodes", "3",
                            "--json", str(out)]) == 0
    table = capsys.readouterr().out
    for name in NAMES:
        assert name in table
    data = json.loads(out.read_text())
    assert data["quick"] is True and {r["name"] for r in data["results"]} == NAMES


@pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros")
def test_minimal_game_passes_pettingzoo_api_test() -> None:
    from pettingzoo.test import api_test

    api_test(throughput.minimal_env(), num_cycles=50)


def test_check_floor(report: dict) -> None:
    assert throughput.check(report, floor=1e-9) == []
    assert set(throughput.check(report, floor=1e9)) == set(GOALS)
    low = {**report, "ratios": {k: {**v, "value": 0.69 * v["goal"]} for k, v in report["ratios"].items()}}
    assert set(throughput.check(low)) == set(GOALS)  # the default floor is 0.7 x the goal
    high = {**report, "ratios": {k: {**v, "value": 0.71 * v["goal"]} for k, v in report["ratios"].items()}}
    assert throughput.check(high) == []


def test_cli_check_exit_status(capsys) -> None:
    quick = ["--quick", "--seconds", "0.01", "--vector-envs", "4", "--tabular-episodes", "3"]
    assert throughput.main(quick + ["--check", "--floor", "1e-9"]) == 0
    assert throughput.main(quick + ["--check", "--floor", "1e9"]) == 1
    assert "under its floor" in capsys.readouterr().err
    assert throughput.main(["--floor", "0"]) == 2


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        run(seconds=0)
    with pytest.raises(ValueError):
        run(seconds=0.01, repeats=0)


def test_a_figure_and_its_reference_are_measured_in_the_same_rounds() -> None:
    names = sorted(NAMES)
    cases = [(name, "", "", "steps/s", None, None) for name in names]
    groups = throughput._groups(cases)
    assert sorted(c[0] for group in groups for c in group) == names  # every case once
    where = {c[0]: k for k, group in enumerate(groups) for c in group}
    for num, den, _ in GOALS.values():
        assert where[num] == where[den], (num, den)
    assert where["parallel_paper"] != where["minimal_aec"]  # no ratio: measured on its own


def test_rounds_alternate_the_cases_of_a_group() -> None:
    calls = []

    class Env:
        def close(self) -> None:
            calls.append("close")

    def loop(name):
        return lambda env, seconds: (calls.append(name), (10, 0.5))[1]

    cases = [(name, "", "", "steps/s", Env, loop(name)) for name in ("ref", "fig")]
    results = throughput._measure_rounds(cases, 1.0, 3, verbose=False)
    assert calls == ["ref", "fig"] + ["ref", "fig"] * 3 + ["close", "close"]  # warm-ups, then 3 rounds
    assert [r["rates"] for r in results] == [[20.0] * 3] * 2
