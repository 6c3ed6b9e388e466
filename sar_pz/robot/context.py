"""Context: the facts the robot has heard, with confidence and source.

One entry per (cell, category); a later, different report replaces an earlier one (the same
report repeated changes nothing), and a ``clear`` fact retracts every category at its cell. `version` grows with every change, so consumers (the
attention space) know when to recompute.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable


@dataclass(frozen=True)
class Heard:
    """One fact in context: where, what, how sure, who said it, when."""

    cell: tuple[int, int]
    category: str
    confidence: float
    source: str
    step: int
    location: str | None = None


@dataclass
class Context:
    """What the robot believes it has been told."""

    entries: dict[tuple[tuple[int, int], str], Heard] = field(default_factory=dict)
    version: int = 0

    def update(self, facts: Iterable[dict], source: str = "", step: int = 0) -> int:
        """Add grounded facts; returns how many entries changed."""
        changed = 0
        for f in facts:
            cell = (int(f["cell"][0]), int(f["cell"][1]))
            category = f["category"]
            if category == "clear":
                for key in [k for k in self.entries if k[0] == cell]:
                    del self.entries[key]
                    changed += 1
                continue
            heard = Heard(cell, category, float(f.get("confidence", 1.0)), source, step, f.get("location"))
            old = self.entries.get((cell, category))
            if old is None or (old.confidence, old.source, old.location) != (heard.confidence, heard.source, heard.location):
                self.entries[(cell, category)] = heard  # a repeated report changes nothing
                changed += 1
        if changed:
            self.version += 1
        return changed

    def cells(self, category: str, min_confidence: float = 0.0) -> list[tuple[int, int]]:
        """Cells reported in `category` with at least `min_confidence`, in insertion order."""
        return [h.cell for (cell, cat), h in self.entries.items() if cat == category and h.confidence >= min_confidence]

    def clear(self) -> None:
        self.entries.clear()
        self.version += 1

    def __len__(self) -> int:
        return len(self.entries)
