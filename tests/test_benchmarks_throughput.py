"""Smoke test of the throughput benchmark (`sar_pz.bench.throughput`): structure only, no speed
thresholds."""

from __future__ import annotations

import json
import math

import pytest

from sar_pz.bench import throughput
from sar_pz.bench.throughput import GOALS, run

NAMES = {"taxi", "minimal_aec", "rps_parallel", "aec_paper", "parallel_paper", "single_paper",
         "aec_32x32", "parallel_32x32", "single_32x32", "robots_parallel_paper", "robots_parallel_32x32_4r"}


@pytest.fixture(scope="module")
def report() -> dict:
    return run(quick=True, seconds=0.02)


def test_structure(report: dict) -> None:
    assert report["quick"] is True
    assert report["seconds"] == pytest.approx(0.02)
    assert report["repeats"] == 1
    assert {r["name"] for r in report["results"]} == NAMES
    for r in report["results"]:
        assert {"name", "kind", "scenario", "unit", "rate", "rates", "counts", "seconds"} <= set(r)
        assert r["unit"] in ("turns/s", "cycles/s", "steps/s")
        assert len(r["rates"]) == len(r["counts"]) == len(r["seconds"]) == 1
    assert set(report["ratios"]) == set(GOALS)
    for key, ratio in report["ratios"].items():
        num, den, goal = GOALS[key]
        assert (ratio["numerator"], ratio["denominator"], ratio["goal"]) == (num, den, goal)
        assert ratio["pass"] == (ratio["value"] >= goal)
    json.dumps(report)  # the report is JSON-serialisable


def test_rates_positive(report: dict) -> None:
    for r in report["results"]:
        assert r["rate"] > 0 and math.isfinite(r["rate"]), r["name"]
        assert all(c > 0 for c in r["counts"]), r["name"]
    for ratio in report["ratios"].values():
        assert ratio["value"] > 0


def test_table_and_cli(tmp_path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert throughput.main(["--quick", "--seconds", "0.01", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    for name in NAMES:
        assert name in table
    data = json.loads(out.read_text())
    assert data["quick"] is True and {r["name"] for r in data["results"]} == NAMES


@pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros")
def test_minimal_game_passes_pettingzoo_api_test() -> None:
    from pettingzoo.test import api_test

    api_test(throughput.minimal_env(), num_cycles=50)


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        run(seconds=0)
    with pytest.raises(ValueError):
        run(seconds=0.01, repeats=0)
