"""Pure renderers of the SAR world: text (ANSI) and pictures (RGB arrays, animated GIFs).

Nothing here touches the environment: a `Frame` is a plain snapshot (scenario, robot cells, what
language revealed, the last utterance) and every function maps it to a string or an image. Only
NumPy and Pillow are used, and Pillow is imported inside the functions that need it, so
``import sar_pz.render`` stays light.

>>> from sar_pz import scenarios
>>> print(render_ansi(scenario_frame(scenarios.load("paper"))))  # doctest: +SKIP
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from sar_pz.extras import require
from sar_pz.scenarios import Scenario

Cell = tuple[int, int]

__all__ = ["Frame", "render_ansi", "render_rgb", "save_gif", "scenario_frame"]

MAX_IMAGE_PX = 1600
"""Largest width (and height) of the grid part of a picture; `render_rgb` shrinks cells to fit."""
MAX_UTTERANCE = 200
"""Utterances longer than this are cut (with an ellipsis) in the status lines."""


@dataclass
class Frame:
    """A snapshot of one step, enough to draw it.

    The revealed sets are what language told the robots (known, possibly wrong); the scenario's
    hazards are ground truth and are drawn only when `show_truth` is set.
    """

    scenario: Scenario
    robots: list[tuple[int, int]]
    robots_alive: list[bool]
    held: list[int]
    saved: list[bool]
    revealed_hazards: set[tuple[int, int]]
    revealed_pois: set[tuple[int, int]]
    revealed_victims: set[tuple[int, int]]
    cycle: int
    utterance: str = ""
    speaker: str = ""
    show_truth: bool = False


def scenario_frame(scenario: Scenario, show_truth: bool = True) -> Frame:
    """The initial state of `scenario` (robots at their starts, nothing held, saved or revealed)."""
    n = scenario.n_robots
    return Frame(
        scenario=scenario,
        robots=[tuple(c) for c in scenario.starts],
        robots_alive=[True] * n,
        held=[0] * n,
        saved=[False] * len(scenario.victims),
        revealed_hazards=set(),
        revealed_pois=set(),
        revealed_victims=set(),
        cycle=0,
        show_truth=show_truth,
    )


# -- shared helpers ---------------------------------------------------------------------------

def _at(seq: Any, i: int, default: Any) -> Any:
    try:
        return seq[i]
    except (IndexError, TypeError):
        return default


def _cell(c: Any) -> Cell:
    return (int(c[0]), int(c[1]))


def _held_text(frame: Frame, i: int) -> str:
    k = int(_at(frame.held, i, 0))
    types = frame.scenario.info_order[:max(0, k)]
    return ",".join(types) if types else "-"


def _robot_name(frame: Frame, i: int) -> str:
    return "R" if len(frame.robots) == 1 else f"R{i}"


def _short_utterance(text: str, limit: int = MAX_UTTERANCE) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def _status_lines(frame: Frame, sep: str = "  ") -> list[str]:
    """Cycle, robots (cell, held info), victims saved; then the last utterance if any."""
    sc = frame.scenario
    parts = [f"cycle {frame.cycle}/{sc.max_cycles}"]
    for i, cell in enumerate(frame.robots):
        r, c = _cell(cell)
        state = "" if _at(frame.robots_alive, i, True) else " out"
        parts.append(f"{_robot_name(frame, i)} ({r},{c}) held {_held_text(frame, i)}{state}")
    parts.append(f"saved {sum(bool(s) for s in frame.saved)}/{len(sc.victims)}")
    lines = [sep.join(parts)]
    if frame.utterance:
        who = frame.speaker or "someone"
        lines.append(f'{who}: "{_short_utterance(frame.utterance)}"')
    return lines


def _informant_label(sc: Scenario) -> dict[Cell, str]:
    """Glyphs of informants not standing on an information point: I, or I<index> for several."""
    loose = [(j, s) for j, s in enumerate(sc.informants) if s.point is None]
    return {s.cell: ("I" if len(loose) == 1 else f"I{j}") for j, s in loose}


# -- text ---------------------------------------------------------------------------------------

_ANSI = {
    "robot": "1;97;44", "robot_out": "2;37", "victim": "1;31", "saved": "32", "reported": "31",
    "point": "1;36", "informant": "1;35", "hazard": "1;33;41", "poi": "1;30;42", "truth_hazard": "33",
    "truth_poi": "32", "ditch": "90", "landmark": "34", "empty": "37",
}

_LEGEND = {
    "robot": "robot",
    "robot_out": "robot out of the episode (in a ditch)",
    "victim": "victim",
    "saved": "victim saved",
    "reported": "victim reported by language (none there)",
    "informant": "informant",
    "hazard": "hazard revealed by language",
    "poi": "point of interest revealed by language",
    "truth_hazard": "hazard (ground truth, not revealed)",
    "truth_poi": "safe place (ground truth, not revealed)",
    "ditch": "ditch",
    "landmark": "landmark (names below)",
    "empty": "free cell",
}


def _ansi_cell(frame: Frame, cell: Cell, robots_at: dict[Cell, list[int]], points: dict[Cell, str],
               loose: dict[Cell, str], victims: dict[Cell, bool]) -> tuple[str, str]:
    """(glyph, kind) of one cell, by priority: robots, victims, points, informants, revealed
    facts, ground truth, ditches, landmarks."""
    sc = frame.scenario
    here = robots_at.get(cell, [])
    alive = [i for i in here if _at(frame.robots_alive, i, True)]
    if here:
        group = alive or here
        kind = "robot" if alive else "robot_out"
        if len(group) > 1:
            glyph = "R*"
        else:
            glyph = _robot_name(frame, group[0])
        return (glyph if alive else glyph.lower()), kind
    if cell in victims:
        return ("v", "saved") if victims[cell] else ("V", "victim")
    if cell in points:
        return points[cell], "point"
    if cell in loose:
        return loose[cell], "informant"
    if cell in frame.revealed_victims:
        return "V?", "reported"
    if cell in frame.revealed_hazards:
        return "F", "hazard"
    if cell in frame.revealed_pois:
        return "P", "poi"
    if frame.show_truth and cell in sc.hazard_cells:
        return "f", "truth_hazard"
    if frame.show_truth and cell in sc.safe_cells:
        return "p", "truth_poi"
    if cell in sc.ditches:
        return "#", "ditch"
    if sc.landmark_at(cell) is not None:
        return "+", "landmark"
    return ".", "empty"


def render_ansi(frame: Frame, color: bool = False) -> str:
    """The frame as text: an indexed grid (one glyph per cell), a legend of the glyphs used, the
    landmarks with their cells, and status lines (cycle, held info, last utterance).
    ``color=True`` adds ANSI colour codes."""
    sc = frame.scenario
    robots_at: dict[Cell, list[int]] = {}
    for i, c in enumerate(frame.robots):
        robots_at.setdefault(_cell(c), []).append(i)
    points = {c: t for t, c in sc.info_points.items()}
    loose = _informant_label(sc)
    victims = {v: bool(_at(frame.saved, i, False)) for i, v in enumerate(sc.victims)}

    width = 3
    label_w = len(str(sc.rows - 1))
    paint = (lambda s, kind: f"\x1b[{_ANSI[kind]}m{s}\x1b[0m") if color else (lambda s, kind: s)

    lines = [f"{sc.name} ({sc.rows} x {sc.cols})"]
    lines.append(" " * label_w + " " + "".join(f"{c:>{width}}" for c in range(sc.cols)))
    used: dict[str, set[str]] = {}
    for r in range(sc.rows):
        row = []
        for c in range(sc.cols):
            glyph, kind = _ansi_cell(frame, (r, c), robots_at, points, loose, victims)
            used.setdefault(kind, set()).add(glyph)
            pad = " " * (width - len(glyph))
            row.append(pad + (paint(glyph, kind) if kind != "empty" else glyph))
        lines.append(f"{r:>{label_w}} " + "".join(row))

    entries: list[tuple[str, str, str]] = []  # (glyphs, kind, text)
    seats = {s.point: (j, s) for j, s in enumerate(sc.informants) if s.point is not None}
    for kind, label in _LEGEND.items():
        glyphs = sorted(used.get(kind, ()), key=lambda g: (len(g), g))
        if kind in ("robot", "robot_out"):
            single = [g for g in glyphs if not g.endswith("*")]
            if single:
                entries.append((" ".join(single), kind, label))
            if len(single) < len(glyphs):
                entries.append((glyphs[-1] if glyphs[-1].endswith("*") else "R*", kind,
                                "several robots on one cell" + (" (all out)" if kind == "robot_out" else "")))
        elif kind == "informant":
            for j, s in enumerate(sc.informants):
                if s.point is None and loose[s.cell] in glyphs:
                    entries.append((loose[s.cell], kind, f"informant_{j} ({s.kind})"))
        elif glyphs:
            entries.append((" ".join(glyphs), kind, label))
        if kind == "reported":  # information points come after the victims
            for t in sc.info_order:
                if t not in used.get("point", ()):
                    continue
                meaning = sc.info_meaning.get(t)
                text = f"information point {t}" + (f" ({meaning})" if meaning else "")
                if t in seats:
                    j, seat = seats[t]
                    text += f", informant_{j} ({seat.kind})"
                entries.append((t, "point", text))
    lines.append("")
    lines.append("legend:")
    gw = max(len(g) for g, _, _ in entries)
    for glyphs, kind, text in entries:
        lines.append(f"  {paint(glyphs, kind) if kind != 'empty' else glyphs}{' ' * (gw - len(glyphs))}  {text}")
    if sc.landmarks:
        lines.append("landmarks:")
        for lm in sorted(sc.landmarks.values(), key=lambda lm: (lm.cell, lm.name)):
            lines.append(f"  ({lm.cell[0]},{lm.cell[1]}) {lm.name}")
    lines.append("")
    lines.extend(_status_lines(frame))
    return "\n".join(lines)


# -- pictures -----------------------------------------------------------------------------------

_ROBOT_COLORS = (
    (31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (23, 190, 207),
    (227, 119, 194), (140, 86, 75), (188, 189, 34), (127, 127, 127), (0, 0, 128), (128, 0, 0),
    (0, 100, 0), (75, 0, 130), (184, 134, 11), (0, 128, 128),
)
_BG = (250, 250, 246)
_GRID = (205, 205, 200)
_DITCH = (58, 50, 44)
_HAZARD = (255, 163, 72)
_HAZARD_EDGE = (220, 60, 30)
_TRUTH = (200, 30, 30)
_POI = (170, 225, 160)
_POI_EDGE = (60, 150, 60)
_TRUTH_POI = (60, 150, 60)
_VICTIM = (210, 20, 60)
_SAVED = (40, 150, 70)
_POINT = (225, 236, 255)
_POINT_EDGE = (40, 80, 170)
_INFORMANT = (120, 40, 140)
_TEXT = (30, 30, 30)
_LANDMARK_TEXT = (70, 70, 110)


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=max(6, size))
    except TypeError:  # Pillow < 10.1: one fixed bitmap font
        return ImageFont.load_default()


def _text_size(draw: Any, text: str, font: Any) -> tuple[int, int]:
    x0, y0, x1, y1 = draw.textbbox((0, 0), text, font=font)
    return x1 - x0, y1 - y0


def _centered(draw: Any, box: tuple[float, float, float, float], text: str, font: Any, fill: Any) -> None:
    x0, y0, x1, y1 = box
    l, t, r, b = draw.textbbox((0, 0), text, font=font)
    draw.text(((x0 + x1 - (r - l)) / 2 - l, (y0 + y1 - (b - t)) / 2 - t), text, font=font, fill=fill)


def _fit_name(draw: Any, name: str, font: Any, room: float) -> str | None:
    """`name`, cut or reduced to initials until it fits in `room` pixels; None if nothing fits."""
    words = name.split()
    candidates = [name]
    if len(words) > 1:
        candidates.append("".join(w[0] for w in words).upper())
    candidates += [name[:n] + "." for n in range(min(len(name) - 1, 8), 1, -1)]
    candidates.append(name[0].upper())
    for text in candidates:
        if _text_size(draw, text, font)[0] <= room:
            return text
    return None


def _wrap(draw: Any, text: str, font: Any, room: float) -> list[str]:
    """`text` broken into lines that fit in `room` pixels (long words are cut)."""
    lines: list[str] = []
    line = ""
    for word in text.split():
        trial = f"{line} {word}" if line else word
        if _text_size(draw, trial, font)[0] <= room:
            line = trial
            continue
        if line:
            lines.append(line)
        while _text_size(draw, word, font)[0] > room and len(word) > 1:
            cut = len(word) - 1
            while cut > 1 and _text_size(draw, word[:cut], font)[0] > room:
                cut -= 1
            lines.append(word[:cut])
            word = word[cut:]
        line = word
    if line:
        lines.append(line)
    return lines


def _cell_size(sc: Scenario, cell_px: int, margin: int, below: int) -> int:
    limit = min((MAX_IMAGE_PX - margin) // sc.cols, (MAX_IMAGE_PX - margin - below) // sc.rows)
    return max(4, min(int(cell_px), limit))


def render_rgb(frame: Frame, cell_px: int = 48) -> np.ndarray:
    """The frame as a uint8 ``(H, W, 3)`` picture: the grid (cells shrink below `cell_px` so the
    grid stays within ~1600 px) with row/column indices, and status lines underneath."""
    require("plots", "PIL")
    from PIL import Image, ImageDraw

    sc = frame.scenario
    line_h, n_lines = 14, 2 + 3  # a fixed status height, so the frames of a GIF share a size
    status_h = 6 + n_lines * line_h + 4
    cell = _cell_size(sc, cell_px, 24, status_h)
    label_font = _font(max(7, min(11, cell // 2)))
    margin = 0 if cell < 10 else 6 + max(_text_size(ImageDraw.Draw(Image.new("RGB", (1, 1))), str(sc.rows - 1), label_font)[0], 8)
    top = 0 if cell < 10 else margin
    width = max(margin + sc.cols * cell + 4, 360)
    img = Image.new("RGB", (width, top + sc.rows * cell + status_h), _BG)
    canvas = _Canvas(ImageDraw.Draw(img), sc, cell, margin, top)
    canvas.indices(label_font)
    canvas.ground(frame)
    canvas.place_labels()
    canvas.points_and_informants()
    canvas.victims(frame)
    canvas.robots(frame)
    canvas.label_texts()
    canvas.status(frame, width, line_h, n_lines)
    return np.asarray(img, dtype=np.uint8).copy()


class _Canvas:
    """`render_rgb`'s drawing, layer by layer, on a grid of `cell`-pixel cells placed at
    (`margin`, `top`)."""

    def __init__(self, draw: Any, sc: Scenario, cell: int, margin: int, top: int) -> None:
        self.draw, self.sc, self.cell, self.margin, self.top = draw, sc, cell, margin, top
        self.inset = max(1, cell // 10)
        self.edge = max(1, cell // 16)
        self.small = _font(max(7, min(11, cell // 5)))
        self.labels: dict[Cell, tuple[str, tuple[float, float, float, float]]] = {}

    def box(self, r: int, c: int, inset: float = 0) -> tuple[float, float, float, float]:
        x0, y0 = self.margin + c * self.cell, self.top + r * self.cell
        return (x0 + inset, y0 + inset, x0 + self.cell - inset, y0 + self.cell - inset)

    def mbox(self, r: int, c: int) -> tuple[float, float, float, float]:
        """The part of a cell where markers go: inside the inset, above a landmark label."""
        x0, y0, x1, y1 = self.box(r, c, self.inset)
        if (r, c) in self.labels:
            y1 = self.labels[(r, c)][1][1] - 1
        return x0, y0, x1, y1

    def _on_grid(self, r: int, c: int) -> bool:
        return 0 <= r < self.sc.rows and 0 <= c < self.sc.cols

    def indices(self, font: Any) -> None:
        """Row and column numbers in the margins (every 5th on small cells)."""
        if not self.margin:
            return
        cell, margin, top = self.cell, self.margin, self.top
        step = 1 if cell >= 14 else 5
        for c in range(0, self.sc.cols, step):
            _centered(self.draw, (margin + c * cell, 0, margin + (c + 1) * cell, top), str(c), font, _TEXT)
        for r in range(0, self.sc.rows, step):
            _centered(self.draw, (0, top + r * cell, margin - 2, top + (r + 1) * cell), str(r), font, _TEXT)

    def ground(self, frame: Frame) -> None:
        """Ditches, revealed facts, the grid lines, and the ground truth when the frame shows it."""
        sc, draw = self.sc, self.draw
        for r in range(sc.rows):
            for c in range(sc.cols):
                if (r, c) in sc.ditches:
                    draw.rectangle(self.box(r, c), fill=_DITCH)
        for r, c in frame.revealed_pois:
            if self._on_grid(r, c):
                draw.rectangle(self.box(r, c), fill=_POI)
        for r, c in frame.revealed_hazards:
            if self._on_grid(r, c):
                draw.rectangle(self.box(r, c), fill=_HAZARD)
        grid_w, grid_h = sc.cols * self.cell, sc.rows * self.cell
        for c in range(sc.cols + 1):
            x = self.margin + c * self.cell
            draw.line([(x, self.top), (x, self.top + grid_h)], fill=_GRID, width=1)
        for r in range(sc.rows + 1):
            y = self.top + r * self.cell
            draw.line([(self.margin, y), (self.margin + grid_w, y)], fill=_GRID, width=1)
        for r, c in frame.revealed_hazards:
            if self._on_grid(r, c):
                draw.rectangle(self.box(r, c, 0.5), outline=_HAZARD_EDGE, width=self.edge)
        for r, c in frame.revealed_pois:
            if self._on_grid(r, c) and (r, c) not in frame.revealed_hazards:
                draw.rectangle(self.box(r, c, 0.5), outline=_POI_EDGE, width=self.edge)
        if frame.show_truth:
            self._truth(frame)

    def _truth(self, frame: Frame) -> None:
        """The true hazards hatched, the true safe places outlined (unless already revealed)."""
        draw, edge = self.draw, self.edge
        for r, c in self.sc.hazard_cells:
            x0, y0, x1, y1 = self.box(r, c, self.inset)
            draw.rectangle((x0, y0, x1, y1), outline=_TRUTH, width=edge)
            n = 4 if self.cell >= 24 else 2
            for k in range(1, n + 1):  # diagonal hatching, top-left to bottom-right strokes
                f = k / (n + 1) * 2
                if f <= 1:
                    a, b = (x0, y0 + f * (y1 - y0)), (x0 + f * (x1 - x0), y0)
                else:
                    a, b = (x0 + (f - 1) * (x1 - x0), y1), (x1, y0 + (f - 1) * (y1 - y0))
                draw.line([a, b], fill=_TRUTH, width=1)
        for r, c in self.sc.safe_cells:
            if (r, c) not in frame.revealed_pois:
                draw.rectangle(self.box(r, c, self.inset), outline=_TRUTH_POI, width=edge)

    def place_labels(self) -> None:
        """Where landmark names go: the bottom of their cells (drawn last, on a pale label);
        markers of those cells keep to the space above the label."""
        if self.cell < 20:
            return
        draw, small, inset = self.draw, self.small, self.inset
        th = _text_size(draw, "Ag", small)[1]
        for lm in self.sc.landmarks.values():
            r, c = lm.cell
            text = _fit_name(draw, lm.name, small, self.cell - 2 * inset - 4)
            if text and (r, c) not in self.labels:
                x0, y0, x1, y1 = self.box(r, c)
                tw = _text_size(draw, text, small)[0]
                cx, ly1 = (x0 + x1) / 2, y1 - max(1, inset // 2)
                self.labels[(r, c)] = (text, (cx - tw / 2 - 2, ly1 - th - 2, cx + tw / 2 + 2, ly1))

    def points_and_informants(self) -> None:
        """Information points (a tile with their letter) and informants (a little person in the
        top-right corner)."""
        draw, cell = self.draw, self.cell
        letter_font = _font(max(7, min(16, cell // 3)))
        for (r, c), t in {c: t for t, c in self.sc.info_points.items()}.items():
            x0, y0, x1, y1 = self.mbox(r, c)
            h = min((x1 - x0) * 0.55, (y1 - y0) * 0.95)
            draw.rounded_rectangle((x0, y0, x0 + h, y0 + h), radius=max(1, cell // 12), fill=_POINT,
                                   outline=_POINT_EDGE, width=1)
            if cell >= 12:
                _centered(draw, (x0, y0, x0 + h, y0 + h), t, letter_font, _POINT_EDGE)
        for seat in self.sc.informants:
            x0, y0, x1, y1 = self.mbox(*seat.cell)
            u = (x1 - x0) * 0.36
            px, py = x1 - u, y0
            head = u * 0.22
            draw.ellipse((px + u / 2 - head, py, px + u / 2 + head, py + 2 * head), fill=_INFORMANT)
            draw.pieslice((px + u * 0.1, py + 2 * head + u * 0.05, px + u * 0.9, py + 2 * head + u * 0.85),
                          180, 360, fill=_INFORMANT)

    def _diamond(self, r: int, c: int, fill: Any, outline: Any) -> None:
        x0, y0, x1, y1 = self.mbox(r, c)
        cx, cy, h = (x0 + x1) / 2, (y0 + y1) / 2, min((x1 - x0) * 0.38, (y1 - y0) * 0.55)
        self.draw.polygon([(cx, cy - h), (cx + h, cy), (cx, cy + h), (cx - h, cy)], fill=fill, outline=outline,
                          width=max(1, self.cell // 24))

    def victims(self, frame: Frame) -> None:
        """Victims as diamonds: filled red, green when saved, outlined when only reported."""
        victim_cells = set(self.sc.victims)
        for v, (r, c) in enumerate(self.sc.victims):
            saved = bool(_at(frame.saved, v, False))
            self._diamond(r, c, _SAVED if saved else _VICTIM, (255, 255, 255))
            if self.cell >= 16:
                _centered(self.draw, self.mbox(r, c), "v" if saved else "V", self.small, (255, 255, 255))
        for r, c in frame.revealed_victims:
            if (r, c) not in victim_cells and self._on_grid(r, c):
                self._diamond(r, c, None, _VICTIM)

    def robots(self, frame: Frame) -> None:
        """Robots as filled circles, one colour each (numbered when several); dead robots grey
        with a cross."""
        draw, cell = self.draw, self.cell
        robots_at: dict[Cell, list[int]] = {}
        for i, rc in enumerate(frame.robots):
            robots_at.setdefault(_cell(rc), []).append(i)
        num_font = _font(max(7, min(14, cell // 3)))
        for (r, c), ids in robots_at.items():
            if not self._on_grid(r, c):
                continue
            x0, y0, x1, y1 = self.mbox(r, c)
            n = len(ids)
            side = min(x1 - x0, (y1 - y0) * 1.3)
            rad = side * (0.36 if n == 1 else 0.2)
            for k, i in enumerate(ids):
                ang = 2 * np.pi * k / n
                off = 0 if n == 1 else side * 0.24
                cx = (x0 + x1) / 2 + off * np.cos(ang)
                cy = (y0 + y1) / 2 + off * np.sin(ang)
                alive = _at(frame.robots_alive, i, True)
                color = _ROBOT_COLORS[i % len(_ROBOT_COLORS)] if alive else (150, 150, 150)
                draw.ellipse((cx - rad, cy - rad, cx + rad, cy + rad), fill=color, outline=(255, 255, 255),
                             width=max(1, cell // 32))
                if not alive:
                    d = rad * 0.6
                    draw.line([(cx - d, cy - d), (cx + d, cy + d)], fill=(40, 40, 40), width=max(1, cell // 24))
                    draw.line([(cx - d, cy + d), (cx + d, cy - d)], fill=(40, 40, 40), width=max(1, cell // 24))
                elif len(frame.robots) > 1 and cell >= 16:
                    _centered(draw, (cx - rad, cy - rad, cx + rad, cy + rad), str(i), num_font, (255, 255, 255))

    def label_texts(self) -> None:
        """The landmark names placed by `place_labels`."""
        for (r, c), (text, label) in self.labels.items():
            if (r, c) in self.sc.ditches:
                _centered(self.draw, label, text, self.small, (235, 235, 235))
            else:
                self.draw.rectangle(label, fill=(255, 255, 252))
                _centered(self.draw, label, text, self.small, _LANDMARK_TEXT)

    def status(self, frame: Frame, width: int, line_h: int, n_lines: int) -> None:
        """The status lines under the grid (the cycle and robots, then the utterance, wrapped)."""
        status, font = _status_lines(frame, sep="  |  "), _font(11)
        wrapped = _wrap(self.draw, status[0], font, width - 8)[:2]
        if len(status) > 1:
            wrapped += _wrap(self.draw, status[1], font, width - 8)[:3]
        y = self.top + self.sc.rows * self.cell + 6
        for k, line in enumerate(wrapped[:n_lines]):
            self.draw.text((4, y + k * line_h), line, font=font, fill=_TEXT)


def save_gif(frames: list[np.ndarray], path: str | os.PathLike, fps: int = 4) -> None:
    """Write `frames` (uint8 ``(H, W, 3)`` arrays) as an animated GIF that loops forever.
    Frames of different sizes are padded to the largest. Raises ValueError on an empty list."""
    require("plots", "PIL")
    from PIL import Image

    frames = list(frames)
    if not frames:
        raise ValueError("save_gif needs at least one frame")
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    arrays = []
    for i, f in enumerate(frames):
        a = np.asarray(f)
        if a.ndim != 3 or a.shape[2] not in (3, 4):
            raise ValueError(f"frame {i} must be an (H, W, 3) array, got shape {a.shape}")
        arrays.append(np.ascontiguousarray(a[..., :3], dtype=np.uint8))
    h = max(a.shape[0] for a in arrays)
    w = max(a.shape[1] for a in arrays)
    images = []
    for a in arrays:
        if a.shape[:2] != (h, w):
            canvas = np.empty((h, w, 3), np.uint8)
            canvas[:] = _BG
            canvas[: a.shape[0], : a.shape[1]] = a
            a = canvas
        images.append(Image.fromarray(a, "RGB"))
    duration = max(20, int(round(1000 / fps)))
    images[0].save(os.fspath(path), format="GIF", save_all=True, append_images=images[1:],
                   duration=duration, loop=0, optimize=False, disposal=1)
