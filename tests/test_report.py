"""Result files carry their provenance, and `sar-pz report` makes the docs' results pages from them:
the pages in the repository are exactly what their result files give."""

from __future__ import annotations

import json
from pathlib import Path

from sar_pz import __version__
from sar_pz.bench.record import PAGES, RESULTS, page, report
from sar_pz.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_bench_json_carries_command_version_date_and_hardware(tmp_path, capsys):
    out = tmp_path / "explore.json"
    assert main(["bench", "explore", "--episodes", "200", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    m = doc["meta"]
    assert m["bench"] == "explore" and m["command"] == f"sar-pz bench explore --episodes 200 --json {out}"
    assert m["version"] == __version__ and len(m["date"]) == 10 and m["hardware"]["cores"] >= 1
    assert doc["rows"]  # the benchmark's own fields are kept


def test_report_writes_one_page_per_result_and_an_index(tmp_path, capsys):
    res = tmp_path / "results"
    res.mkdir()
    assert main(["bench", "explore", "--episodes", "200", "--json", str(res / "explore.json")]) == 0
    (res / "stray.json").write_text("[1, 2]")  # no meta block: skipped, and said so
    assert main(["report", "--results", str(res), "--out", str(tmp_path / "pages")]) == 0
    text = (tmp_path / "pages" / "explore.md").read_text()
    assert "sar-pz bench explore --episodes 200" in text and "| map | policy |" in text
    assert "explore.md" in (tmp_path / "pages" / "index.md").read_text()
    assert "skipped" in capsys.readouterr().out
    assert main(["report", "--results", str(tmp_path / "none"), "--out", str(tmp_path / "p2")]) == 2


def test_the_repository_pages_are_generated_from_its_result_files():
    for f in sorted((ROOT / RESULTS).glob("*.json")):
        doc = json.loads(f.read_text())
        if "meta" in doc:
            assert (ROOT / PAGES / f"{f.stem}.md").read_text() == page(doc, f.relative_to(ROOT).as_posix()), f
    assert report  # the command that regenerates them: sar-pz report


def test_result_files_are_valid_json_whatever_the_numbers(tmp_path):
    import math

    import numpy as np

    from sar_pz.bench.jsonsafe import write_json

    def strict(constant):
        raise ValueError(f"not JSON: {constant}")

    path = tmp_path / "new" / "folder" / "result.json"  # folders are made
    write_json(path, {"mean": float("nan"), "ci": [np.float32(1.5), -math.inf], "n": np.int64(3), 4: "key"})
    doc = json.loads(path.read_text(), parse_constant=strict)
    assert doc == {"mean": None, "ci": [1.5, None], "n": 3, "4": "key"}
    assert path.read_text().endswith("}\n")


def test_a_paper_row_without_a_curve_mean_still_renders(tmp_path):
    """An SB3 arm that finished no episode has no curve mean: null in the file, "-" on the page."""
    from sar_pz.bench.jsonsafe import write_json

    doc = json.loads((ROOT / RESULTS / "paper_deep_scenario.json").read_text())
    doc["rows"][0]["curve_mean"] = float("nan")
    doc["rows"][0]["last100_mean"] = float("nan")
    write_json(tmp_path / "results" / "paper_deep_scenario.json", doc)
    report(tmp_path / "results", tmp_path / "pages", log=lambda _m: None)
    page_text = (tmp_path / "pages" / "paper_deep_scenario.md").read_text()
    row = next(line for line in page_text.splitlines() if line.startswith(f"| {doc['rows'][0]['arm']} |"))
    assert "| - ± " in row and row.count("| - |") >= 1
