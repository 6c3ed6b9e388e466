"""Tests of the pure renderers (`sar_pz.render`): text grid, RGB pictures and GIFs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sar_pz import scenarios
from sar_pz.render import Frame, render_ansi, render_rgb, save_gif, scenario_frame
from sar_pz.scenarios import Scenario

DENSE = {"step": -1, "collect": 10, "wrong": -5, "ditch": -30, "save": 100, "timeout": -5}


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return scenarios.load("paper")


def grid_of(text: str, rows: int, cols: int) -> dict[tuple[int, int], str]:
    """Parse the plain ansi grid into {cell: glyph}."""
    lines = text.splitlines()
    header = next(i for i, line in enumerate(lines) if line.split() == [str(c) for c in range(cols)])
    out = {}
    for r in range(rows):
        tokens = lines[header + 1 + r].split()
        assert tokens[0] == str(r)
        assert len(tokens) == cols + 1, lines[header + 1 + r]
        for c, glyph in enumerate(tokens[1:]):
            out[(r, c)] = glyph
    return out


def legend_of(text: str) -> str:
    return text.split("legend:", 1)[1]


def test_ansi_paper_glyphs(paper):
    text = render_ansi(scenario_frame(paper, show_truth=False))
    g = grid_of(text, 7, 7)
    assert g[(4, 1)] == "R"
    assert g[(3, 3)] == "#"
    assert g[(0, 3)] == "V"
    assert g[(4, 4)] == "X" and g[(6, 2)] == "Y" and g[(5, 5)] == "Z"
    assert all(g[d] == "#" for d in paper.ditches)
    assert "legend:" in text
    legend = legend_of(text)
    for glyph in ("R", "V", "X", "#"):
        assert f"  {glyph} " in legend
    assert "landmarks:" in text and "(0,3) hospital" in text and "(5,6) train station" in text
    assert "cycle 0" in text
    # no hazard of any kind without revelation or truth
    assert "F" not in g.values() and "f" not in g.values()
    assert "\x1b[" not in text


def test_ansi_revealed_hazards_only_when_revealed(paper):
    frame = scenario_frame(paper, show_truth=False)
    g = grid_of(render_ansi(frame), 7, 7)
    assert g[(5, 6)] != "F" and g[(6, 5)] != "F"
    frame.revealed_hazards = {(5, 6)}
    frame.revealed_pois = {(3, 0)}
    text = render_ansi(frame)
    g = grid_of(text, 7, 7)
    assert g[(5, 6)] == "F"
    assert g[(6, 5)] != "F"  # the bank's fire is true but not revealed
    assert g[(3, 0)] == "P"
    assert "hazard revealed" in legend_of(text) and "point of interest revealed" in legend_of(text)


def test_ansi_show_truth_toggles_ground_truth(paper):
    hidden = grid_of(render_ansi(scenario_frame(paper, show_truth=False)), 7, 7)
    shown_text = render_ansi(scenario_frame(paper, show_truth=True))
    shown = grid_of(shown_text, 7, 7)
    for cell in paper.hazard_cells:
        assert shown[cell] == "f"
        assert hidden[cell] != "f"
    assert "ground truth" in legend_of(shown_text)
    # a revealed hazard keeps its F even with the truth drawn
    frame = scenario_frame(paper, show_truth=True)
    frame.revealed_hazards = {(6, 5)}
    g = grid_of(render_ansi(frame), 7, 7)
    assert g[(6, 5)] == "F" and g[(5, 6)] == "f"


def test_ansi_status_and_utterance(paper):
    frame = scenario_frame(paper, show_truth=False)
    frame.robots = [(4, 2)]
    frame.held = [2]
    frame.saved = [True]
    frame.cycle = 12
    frame.utterance = "There is a fire at the bank. " * 40
    frame.speaker = "informant_2"
    text = render_ansi(frame)
    g = grid_of(text, 7, 7)
    assert g[(4, 2)] == "R" and g[(4, 1)] != "R"
    assert g[(0, 3)] == "v"
    assert "cycle 12" in text and "held X,Y" in text
    line = next(l for l in text.splitlines() if l.startswith("informant_2:"))
    assert len(line) < 240 and line.rstrip('"').endswith("...")
    assert "informant_2" not in render_ansi(scenario_frame(paper)).splitlines()[-1]


def test_ansi_several_robots_and_color(paper):
    data = paper.to_dict()
    data["robots"] = [[4, 1], [6, 1]]
    two = Scenario.from_dict(data)
    frame = scenario_frame(two, show_truth=False)
    frame.robots_alive = [True, False]
    text = render_ansi(frame)
    g = grid_of(text, 7, 7)
    assert g[(4, 1)] == "R0" and g[(6, 1)] == "r1"
    assert "R0 (4,1)" in text and "R1 (6,1)" in text
    colored = render_ansi(frame, color=True)
    assert "\x1b[" in colored


def test_rgb_dtype_shape_and_motion(paper):
    frame = scenario_frame(paper)
    a = render_rgb(frame)
    assert a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3
    assert a.shape[0] >= 7 * 48 and a.shape[1] >= 7 * 48
    moved = dataclasses.replace(frame, robots=[(4, 2)])
    b = render_rgb(moved)
    assert b.shape == a.shape
    assert not np.array_equal(a, b)
    assert not np.array_equal(a, render_rgb(dataclasses.replace(frame, revealed_hazards={(5, 6)})))
    assert not np.array_equal(render_rgb(scenario_frame(paper, show_truth=False)), a)
    small = render_rgb(frame, cell_px=16)
    assert small.shape[0] < a.shape[0]


def test_rgb_big_grid_within_limits():
    big = Scenario.from_dict({
        "grid": [64, 64], "robots": [[0, 0]], "victims": [[63, 63]],
        "information": {"order": ["X"], "points": {"X": [0, 5]}},
        "rewards": {"dense": DENSE},
    })
    a = render_rgb(scenario_frame(big))
    assert a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3
    assert a.shape[1] <= 1600 and a.shape[0] <= 1700
    assert a.shape[1] >= 64 * 4


def test_rgb_tiny_grid():
    tiny = Scenario.from_dict({
        "grid": [2, 2], "robots": [[0, 0]], "victims": [[1, 1]],
        "information": {"order": ["X"], "points": {"X": [0, 1]}},
        "rewards": {"dense": DENSE},
    })
    frame = scenario_frame(tiny)
    a = render_rgb(frame)
    assert a.dtype == np.uint8 and a.shape[2] == 3
    assert "R" in grid_of(render_ansi(frame), 2, 2).values()


def test_save_gif_writes_frames(paper, tmp_path):
    from PIL import Image

    frame = scenario_frame(paper)
    frames = [render_rgb(dataclasses.replace(frame, robots=[cell], cycle=i))
              for i, cell in enumerate([(4, 1), (4, 2), (4, 3)])]
    path = tmp_path / "run.gif"
    save_gif(frames, path, fps=5)
    with Image.open(path) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3
        assert im.size == (frames[0].shape[1], frames[0].shape[0])
        assert im.info.get("loop") == 0


def test_save_gif_empty_raises(tmp_path):
    with pytest.raises(ValueError):
        save_gif([], tmp_path / "empty.gif")


def test_frame_is_plain_data(paper):
    frame = Frame(paper, [(4, 1)], [True], [0], [False], set(), set(), set(), 0)
    assert frame.utterance == "" and frame.speaker == "" and frame.show_truth is False
    assert render_ansi(frame) == render_ansi(scenario_frame(paper, show_truth=False))


def test_import_is_light():
    import subprocess
    import sys

    code = "import sys, sar_pz.render; print('PIL' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
