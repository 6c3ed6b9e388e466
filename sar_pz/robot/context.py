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
        entries = self.entries
        for f in facts:
            c = f["cell"]
            cell = (int(c[0]), int(c[1]))
            category = f["category"]
            if category == "clear":
                for key in [k for k in entries if k[0] == cell]:
                    del entries[key]
                    changed += 1
                continue
            confidence, location = float(f.get("confidence", 1.0)), f.get("location")
            old = entries.get((cell, category))
            if old is not None and old.confidence == confidence and old.source == source and old.location == location:
                continue  # a repeated report changes nothing
            entries[(cell, category)] = Heard(cell, category, confidence, source, step, location)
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
