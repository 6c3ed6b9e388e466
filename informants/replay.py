"""`replay`: speaks the lines of a transcript file.

Parameter ``path``: a JSON Lines file (relative paths are taken from the working directory), one
object per line (blank lines are skipped):

    {"step": 0, "speaker": "informant_2", "text": "There's a fire at the bank."}
    {"step": 4, "text": "The fire at the bank is out.", "facts": [{"location": "bank", "cell": [6, 5], "category": "clear"}]}

* ``step`` (integer >= 0): the cycle (observation ``time``) at which the line is spoken.
* ``speaker`` (optional): ``"informant_j"`` or the seat index ``j``; the line is spoken only by
  the seat it names. A line without ``speaker`` is spoken by any seat replaying the file.
* ``text``: printable characters, at most `MAX_UTTERANCE` of them.
* ``facts`` (optional): what the line expresses, in the fact schema (``location``, ``cell``,
  ``category``); it becomes `said`. Without it `said` is ``[]`` (unknown).
* The fields ``sar-pz serve`` adds to its transcripts (``asked_by``, ``grounded``,
  ``latency_s``, ``t``, ``human``; see `sar_pz.serve.transcripts`) are read and ignored, apart
  from ``human`` (kept as `Line.human`), and a session's summary line (with ``outcome`` and no
  ``text``) is skipped: a served session's transcript replays as it is.

With ``on="step"`` (the default) a line is spoken at its step whether or not anyone asks; with
``on="asked"`` the seat's lines are spoken one per question, in file order (``step`` is then only
a sort key). Several lines due in one cycle are joined by a space and their facts concatenated.
The file is read when the informant is created: a missing or malformed file is a ``ValueError``
naming the file and line.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any, Mapping

from informants.base import CATEGORIES, MAX_UTTERANCE, Informant, asked_robots, check_choice, now
from informants.phrasing import printable
from informants.registry import register


SERVED_FIELDS = ("asked_by", "grounded", "latency_s", "t", "human")
"""What ``sar-pz serve`` adds to each line of its transcripts (ignored here but ``human``)."""


@dataclass(frozen=True)
class Line:
    step: int
    speaker: int | None
    text: str
    facts: tuple[dict, ...] | None
    lineno: int
    human: bool = False


def _speaker(value: Any, where: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool):
        raise ValueError(f"{where}: speaker must be 'informant_j' or a seat index, got {value!r}")
    if isinstance(value, int) and value >= 0:
        return value
    if isinstance(value, str) and value.startswith("informant_") and value[10:].isdigit():
        return int(value[10:])
    raise ValueError(f"{where}: speaker must be 'informant_j' or a seat index, got {value!r}")


def _facts(value: Any, where: str) -> tuple[dict, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list):
        raise ValueError(f"{where}: facts must be a list")
    out = []
    for i, f in enumerate(value):
        w = f"{where}: facts[{i}]"
        if not isinstance(f, dict):
            raise ValueError(f"{w} must be an object")
        if f.get("category") not in CATEGORIES:
            raise ValueError(f"{w}.category must be one of {', '.join(CATEGORIES)}")
        cell = f.get("cell")
        if not (isinstance(cell, list) and len(cell) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                    for v in cell)):
            raise ValueError(f"{w}.cell must be [row, col]")
        loc = f.get("location")
        if loc is not None and not isinstance(loc, str):
            raise ValueError(f"{w}.location must be a string or null")
        out.append({"location": loc, "cell": list(cell), "category": f["category"]})
    return tuple(out)


def read_transcript(path: str | os.PathLike) -> list[Line]:
    """The lines of a transcript file, checked; `ValueError` naming the file and line otherwise."""
    name = os.fspath(path)
    try:
        with open(name, encoding="utf-8") as fh:
            raw = fh.read()
    except OSError as err:
        raise ValueError(f"replay: cannot read transcript {name}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"replay: transcript {name} is not UTF-8 text") from None
    lines = []
    for lineno, text in enumerate(raw.splitlines(), 1):
        if not text.strip():
            continue
        where = f"{name}, line {lineno}"
        try:
            obj = json.loads(text)
        except ValueError as err:
            raise ValueError(f"{where}: not valid JSON ({getattr(err, 'msg', err)})") from None
        if not isinstance(obj, dict):
            raise ValueError(f"{where}: must be a JSON object with step and text")
        if "outcome" in obj and "text" not in obj:
            continue  # a served session's summary line
        step = obj.get("step")
        if isinstance(step, bool) or not isinstance(step, int) or step < 0:
            raise ValueError(f"{where}: step must be an integer >= 0, got {step!r}")
        said = obj.get("text")
        if not isinstance(said, str):
            raise ValueError(f"{where}: text must be a string")
        if len(said) > MAX_UTTERANCE or not printable(said):
            raise ValueError(f"{where}: text must be at most {MAX_UTTERANCE} printable characters")
        unknown = set(obj) - {"step", "speaker", "text", "facts"} - set(SERVED_FIELDS)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {', '.join(sorted(map(str, unknown)))}")
        lines.append(Line(step, _speaker(obj.get("speaker"), where), said, _facts(obj.get("facts"), where), lineno,
                          obj.get("human") is True))
    return lines


@register("replay")
class Replay(Informant):
    """Speaks a transcript's lines at their steps (see the module docstring)."""

    def __init__(self, path: str | os.PathLike | None = None, on: str = "step") -> None:
        super().__init__()
        if path is None:
            raise ValueError("replay needs a path to a transcript file (JSON Lines: step, speaker, text)")
        if not isinstance(path, (str, os.PathLike)):
            raise ValueError(f"path must be a file path, got {path!r}")
        self.path = os.fspath(path)
        self.on = check_choice("on", on, ("step", "asked"))
        self.lines = read_transcript(self.path)
        self._mine: list[Line] = []
        self._next = 0

    def attach(self, scenario: Any, seat_index: int) -> None:
        super().attach(scenario, seat_index)
        self._select()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._select()

    def _select(self) -> None:
        mine = [ln for ln in self.lines if ln.speaker is None or ln.speaker == self.seat_index]
        self._mine = sorted(mine, key=lambda ln: ln.step)  # stable: file order within a step
        self._next = 0

    def act(self, observation: Mapping[str, Any]) -> str:
        self.said = []
        if self.on == "asked":
            due = self._mine[self._next:self._next + len(asked_robots(observation))]
        else:
            t = now(observation)
            while self._next < len(self._mine) and self._mine[self._next].step < t:
                self._next += 1  # lines of cycles that passed without an act (never replayed late)
            due = []
            while self._next + len(due) < len(self._mine) and self._mine[self._next + len(due)].step == t:
                due.append(self._mine[self._next + len(due)])
        self._next += len(due)
        text = " ".join(ln.text for ln in due)[:MAX_UTTERANCE]
        for ln in due:
            self.said.extend(dict(f) for f in (ln.facts or ()))
        return text
