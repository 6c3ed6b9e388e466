"""``sar-pz bench marl`` where the benchmarl extra is missing (the suite's venv: the extra lives in
its own, see docs/installation.md): a one-line error naming the install, exit status 2."""

from __future__ import annotations

import importlib.util

import pytest

from sar_pz.cli import main


@pytest.mark.skipif(importlib.util.find_spec("benchmarl") is not None, reason="the benchmarl extra is installed")
def test_bench_marl_without_the_extra_names_it(capsys) -> None:
    assert main(["bench", "marl", "--quick"]) == 2
    assert "pip install 'sar-pz[benchmarl]'" in capsys.readouterr().err


# The result document's logic needs no BenchMARL: the tables of a stored result, and --resume's checks.

from pathlib import Path  # noqa: E402

from sar_pz.bench import marl  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CONFIG = {"tasks": ["RESCUE_2"], "algorithms": ["mappo"], "seeds": 1, "frames": 2000, "episodes": 8, "quick": True,
          "test_seed": marl.TEST_SEED}


def _interval(v: float) -> dict:
    return {"iqm": v, "low": v, "high": v}


def test_jobs_run_the_references_first_then_seed_by_seed() -> None:
    assert marl.jobs(["A", "B"], ["mappo", "vdn"], 2) == [
        ("A", "expert", 0), ("B", "expert", 0), ("A", "random", 0), ("A", "random", 1), ("B", "random", 0),
        ("B", "random", 1), ("A", "mappo", 0), ("A", "vdn", 0), ("B", "mappo", 0), ("B", "vdn", 0),
        ("A", "mappo", 1), ("A", "vdn", 1), ("B", "mappo", 1), ("B", "vdn", 1)]


def test_the_stored_result_says_who_did_what_was_not_recorded() -> None:
    import json

    text = marl.markdown(json.loads((ROOT / "benchmarks" / "results" / "marl.json").read_text()))
    assert "| RESCUE_2 | mappo | 5 |" in text and "Not recorded: this result was measured before" in text
    assert "| split | work entropy |" not in text and "who did what:" not in text


def test_the_division_table_and_findings_read_the_summary() -> None:
    division = {"split": _interval(0.95), "work_entropy": _interval(0.87), "overlap": _interval(0.95),
                "idle": _interval(0.03)}
    outcome = {m: _interval(1.0) for m in marl.METRICS}
    summary = [{"task": "COLLECT_2", "algorithm": a, "seeds": 1, **outcome, **division, "saves_by_robot": [0.53, 0.47],
                "types_by_robot": [1.0, 0.95]} for a in ("expert", "random", "mappo")]
    text = marl.markdown({"summary": summary, "config": CONFIG, "not_run": []})
    assert "| COLLECT_2 | expert | 1 | 0.95 [0.95, 0.95] | 0.87 [0.87, 0.87] | 0.95 [0.95, 0.95] | 0.03 [0.03, 0.03] " \
           "| 0.53 / 0.47 | 1.00 / 0.95 |" in text
    assert ("- COLLECT_2, who did what: the expert team: more than one robot worked in 95% of episodes, work entropy "
            "0.87, overlap 95%, victims saved per episode by robot 0.53 / 0.47; mappo:") in text
    assert "Not recorded" not in text


def test_resume_keeps_the_stored_runs_of_the_same_budget(tmp_path) -> None:
    from sar_pz.bench.jsonsafe import write_json

    rows = [{"task": "RESCUE_2", "algorithm": a, "seed": 0} for a in ("expert", "random", "mappo")]
    path = tmp_path / "marl.json"
    write_json(path, {"config": CONFIG, "rows": rows})
    assert marl.resumed_rows(path, CONFIG) == rows
    assert marl.resumed_rows(path, dict(CONFIG, seeds=3, algorithms=["mappo", "vdn"])) == rows  # a larger grid
    with pytest.raises(ValueError, match="frames=2000"):
        marl.resumed_rows(path, dict(CONFIG, frames=4000))
    with pytest.raises(ValueError, match="RESCUE_2 mappo seed 0"):
        marl.resumed_rows(path, dict(CONFIG, algorithms=["vdn"]))
