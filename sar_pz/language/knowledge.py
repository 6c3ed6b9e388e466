"""The knowledge base the extractor grounds against: the gazetteer (place names, aliases, cells),
the grid size, and keyword lists per category, in the schema of the paper's ``sar_data.json``:

.. code-block:: json

    {"keywords_for_points_of_interest": ["shelter", "safe", ...],
     "keywords_for_danger_or_hazard": ["fire", "smoke", ...],
     "keywords_for_victims": ["trapped", "injured", ...],            (optional)
     "locations_in_the_map_and_the_corresponding_coordinates": {"bank": [6, 5], ...},
     "aliases": {"train station": ["station"], ...},                  (optional)
     "grid": [7, 7]}                                                  (optional)
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

LOCATIONS_KEY = "locations_in_the_map_and_the_corresponding_coordinates"
POI_KEY = "keywords_for_points_of_interest"
HAZARD_KEY = "keywords_for_danger_or_hazard"
VICTIM_KEY = "keywords_for_victims"
MAX_KNOWLEDGE_BYTES = 16 * 1024 * 1024


class KnowledgeError(ValueError):
    """A knowledge file or dict is unusable; the message says why in one line."""


@dataclass(frozen=True)
class KnowledgeBase:
    """Places (name -> cell), aliases (alias -> name), grid size and category keywords."""

    rows: int
    cols: int
    places: Mapping[str, tuple[int, int]]
    aliases: Mapping[str, str] = field(default_factory=dict)
    hazard_keywords: tuple[str, ...] = ()
    poi_keywords: tuple[str, ...] = ()
    victim_keywords: tuple[str, ...] = ()

    def names(self) -> dict[str, str]:
        """Every way to name a place (lower case) -> its canonical name."""
        out = {name.lower(): name for name in self.places}
        for alias, name in self.aliases.items():
            out.setdefault(alias.lower(), name)
        return out

    def on_grid(self, cell: Any) -> bool:
        return (isinstance(cell, (tuple, list)) and len(cell) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in cell)
                and 0 <= cell[0] < self.rows and 0 <= cell[1] < self.cols)

    def place_at(self, cell: tuple[int, int]) -> str | None:
        for name, c in self.places.items():
            if tuple(c) == tuple(cell):
                return name
        return None

    def fingerprint(self) -> str:
        """A stable hash of the content (the key of caches and indexes)."""
        blob = json.dumps(self.to_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def to_dict(self) -> dict[str, Any]:
        by_name: dict[str, list[str]] = {}
        for alias, name in self.aliases.items():
            by_name.setdefault(name, []).append(alias)
        return {
            POI_KEY: list(self.poi_keywords),
            HAZARD_KEY: list(self.hazard_keywords),
            VICTIM_KEY: list(self.victim_keywords),
            LOCATIONS_KEY: {n: list(c) for n, c in self.places.items()},
            "aliases": {n: sorted(a) for n, a in sorted(by_name.items())},
            "grid": [self.rows, self.cols],
        }

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_scenario(cls, scenario: Any) -> "KnowledgeBase":
        """The knowledge base of a `Scenario`: its landmarks, aliases and keyword lists."""
        kw = dict(scenario.knowledge)
        return cls(
            rows=scenario.rows, cols=scenario.cols,
            places={lm.name: tuple(lm.cell) for lm in scenario.landmarks.values()},
            aliases={a: lm.name for lm in scenario.landmarks.values() for a in lm.aliases},
            hazard_keywords=tuple(kw.get(HAZARD_KEY, ())), poi_keywords=tuple(kw.get(POI_KEY, ())),
            victim_keywords=tuple(kw.get(VICTIM_KEY, ())),
        )

    @classmethod
    def from_dict(cls, data: Any, grid: tuple[int, int] | None = None) -> "KnowledgeBase":
        """Validate a knowledge dict; `grid` (rows, cols) overrides the file's ``grid``; without
        either, the grid is the bounding box of the locations."""
        if not isinstance(data, dict):
            raise KnowledgeError("knowledge must be a JSON object")
        for key, value in data.items():  # a lone surrogate ("\\ud800") is not text: no index can hold it
            try:
                json.dumps([key, value], ensure_ascii=False).encode("utf-8")
            except UnicodeEncodeError:
                raise KnowledgeError(f"{str(key).encode('utf-8', 'backslashreplace').decode()[:60]}: contains a lone "
                                     f"surrogate (\\ud800-\\udfff), which is not valid Unicode text") from None
            except RecursionError:
                raise KnowledgeError(f"{str(key).encode('utf-8', 'backslashreplace').decode()[:60]}: nested too deeply") from None
            except (TypeError, ValueError):  # the checks below name these
                pass
        locs = data.get(LOCATIONS_KEY)
        if not isinstance(locs, dict) or not locs:
            raise KnowledgeError(f"{LOCATIONS_KEY}: must be a non-empty object of name: [row, col]")
        places: dict[str, tuple[int, int]] = {}
        for name, cell in locs.items():
            if not isinstance(name, str) or not name.strip() or len(name) > 120:
                raise KnowledgeError(f"{LOCATIONS_KEY}: place names must be 1..120 characters")
            if not (isinstance(cell, list) and len(cell) == 2
                    and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in cell)):
                raise KnowledgeError(f"{LOCATIONS_KEY}.{name[:40]}: must be [row, col] with two non-negative integers")
            places[name.strip()] = (cell[0], cell[1])
        if grid is None and data.get("grid") is not None:
            grid = data["grid"]
        if grid is None:
            grid = (max(c[0] for c in places.values()) + 1, max(c[1] for c in places.values()) + 1)
        if not (isinstance(grid, (list, tuple)) and len(grid) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 100_000 for v in grid)):
            raise KnowledgeError("grid: must be [rows, cols] with integers in 1..100000")
        rows, cols = int(grid[0]), int(grid[1])
        for name, (r, c) in places.items():
            if r >= rows or c >= cols:
                raise KnowledgeError(f"{LOCATIONS_KEY}.{name[:40]}: [{r}, {c}] is off the {rows} x {cols} grid")
        aliases: dict[str, str] = {}
        raw_aliases = data.get("aliases", {})
        if not isinstance(raw_aliases, dict):
            raise KnowledgeError("aliases: must be an object of name: [alias, ...]")
        for name, alist in raw_aliases.items():
            if name not in places:
                raise KnowledgeError(f"aliases.{str(name)[:40]}: not a location of the knowledge base")
            if not isinstance(alist, list) or not all(isinstance(a, str) and a.strip() for a in alist):
                raise KnowledgeError(f"aliases.{name[:40]}: must be a list of non-empty strings")
            for a in alist:
                aliases[a.strip()] = name

        def words(key: str) -> tuple[str, ...]:
            value = data.get(key, [])
            if not isinstance(value, list) or not all(isinstance(w, str) for w in value):
                raise KnowledgeError(f"{key}: must be a list of strings")
            return tuple(w.strip() for w in value if w.strip())

        return cls(rows, cols, places, aliases, words(HAZARD_KEY), words(POI_KEY), words(VICTIM_KEY))

    @classmethod
    def from_file(cls, path: str | os.PathLike, grid: tuple[int, int] | None = None) -> "KnowledgeBase":
        """Read a knowledge JSON file; every failure is a one-line `KnowledgeError`."""
        p = Path(path)
        try:
            if p.stat().st_size > MAX_KNOWLEDGE_BYTES:
                raise KnowledgeError(f"{p}: larger than {MAX_KNOWLEDGE_BYTES} bytes")
            text = p.read_bytes().decode("utf-8")
        except OSError as err:
            raise KnowledgeError(f"cannot read {p}: {err.strerror or err}") from None
        except UnicodeDecodeError:
            raise KnowledgeError(f"{p}: not UTF-8 text") from None
        try:
            data = json.loads(text)
        except RecursionError:
            raise KnowledgeError(f"{p}: nested too deeply") from None
        except ValueError as err:
            raise KnowledgeError(f"{p}: not valid JSON ({err})") from None
        return cls.from_dict(data, grid)
