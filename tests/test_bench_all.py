"""``sar-pz bench all``: the report's structure, on a tiny budget (the full ``--quick`` run is CI's)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from sar_pz.bench import all as bench_all  # noqa: E402
from sar_pz.cli import main  # noqa: E402


def test_report_structure(tmp_path: Path) -> None:
    doc = bench_all.run(str(tmp_path), quick=True, sections=["paper"], runs=1, episodes=15, sb3_runs=1,
                        sb3_steps=150, workers=1, progress=False, log=lambda s: None)
    md = (tmp_path / "report.md").read_text()
    data = json.loads((tmp_path / "report.json").read_text())
    assert set(data["sections"]) == {"paper"} and data["quick"] is True
    arms = {(r["arm"], r["reward"]) for r in data["sections"]["paper"]["rows"]}
    assert arms == {(a, r) for a in bench_all.PAPER_ARMS for r in ("dense", "sparse")}
    assert "| maskable-ppo | sparse |" in md and "![curves_dense](paper/curves_dense.png)" in md
    assert (tmp_path / "paper" / "curves_dense.png").exists()
    assert set(doc["timings_s"]) == {"paper"}


def test_a_section_that_fails_is_reported_not_raised() -> None:
    res = bench_all._optional("sar_pz.bench.no_such_bench", quick=True)
    assert res["available"] is False and res["reason"] == "ModuleNotFoundError: No module named 'sar_pz.bench.no_such_bench'"


def test_unknown_section_is_a_usage_error(tmp_path: Path, capsys) -> None:
    assert main(["bench", "all", "--out", str(tmp_path), "--sections", "paper,nope", "--no-progress"]) == 2
    assert "unknown section(s) nope" in capsys.readouterr().err
