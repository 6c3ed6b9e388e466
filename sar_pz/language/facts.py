"""Facts: what an utterance says about one cell, in the schema every backend returns.

``{"location": name or None, "cell": [row, col], "category": "hazard"|"victim"|"poi"|"clear",
"confidence": 0..1}``

`repair_fact` turns anything a backend (or an LLM) produced into a valid fact for a knowledge
base, or None: names are resolved against the gazetteer, off-map cells and unknown categories
are rejected, confidences are clamped.
"""

from __future__ import annotations

import math
from typing import Any, TypedDict

from sar_pz.language.knowledge import KnowledgeBase

CATEGORIES = ("hazard", "victim", "poi", "clear")
CATEGORY_DEFINITIONS = {
    "hazard": "a danger to avoid at that place: fire, smoke, collapsed, destroyed or unstable structures, flood, "
              "landslide, gas leak, a restricted or blocked area, a big risk, no security (armed people, bandits, "
              "looting, escaped prisoners)",
    "victim": "people there who need help: trapped, injured, sick, dead, missing, stranded, homeless or sleeping "
              "outside, calling for rescue, asking for or never having received food, water, medicine, tents or aid, "
              "left without electricity or phone service (\"we are at X. We have no food\" makes X a victim place)",
    "poi": "help on offer at that place: a safe area, a working shelter, camp or hospital that receives people, "
           "food, water or care available or being given out, volunteers or donations offered there, an access "
           "route, water source or high ground",
    "clear": "a retraction of an earlier report (\"the fire at the bank is out\", \"nobody is left in the school\", "
             "\"false alarm\") or a negation (\"there is no fire at the bank\")",
}
"""What each category means: one source for the extractors' documentation, the Ollama prompt and
the labels of the real-text evaluation set (``sar_pz/bench/data/real/README.md``)."""
GROUNDING_RULES = (
    "A need or a danger stated in one sentence belongs to the place named in the sentence next to it "
    "(\"We are in Kenscoff. We need tents.\" -> victim at Kenscoff).",
    "A place named only as where people came from, left or fled (\"we left Port-au-Prince\"), or only as a reference "
    "point of another place's location, gives no fact of its own; \"near / across from / in front of X\" with no "
    "other place is X.",
    "A place both in need and offering help is the one the message means: a hospital \"ready to receive the "
    "injured\" is a poi, not a victim.",
    "Two names for one place (one in parentheses, an alias) are one fact.",
)
CATEGORY_SYNONYMS = {
    "hazard": "hazard", "danger": "hazard", "dangerous": "hazard", "fire": "hazard", "obstacle": "hazard",
    "victim": "victim", "victims": "victim", "person": "victim", "people": "victim", "casualty": "victim",
    "poi": "poi", "point of interest": "poi", "point_of_interest": "poi", "safe": "poi", "safe place": "poi",
    "shelter": "poi", "clear": "clear", "cleared": "clear", "retraction": "clear", "none": "clear",
}


class Fact(TypedDict):
    location: str | None
    cell: list[int]
    category: str
    confidence: float


def make_fact(location: str | None, cell: tuple[int, int] | list[int], category: str, confidence: float = 1.0) -> Fact:
    """A fact, with confidence rounded to 3 decimals."""
    return {"location": location, "cell": [int(cell[0]), int(cell[1])], "category": category,
            "confidence": round(float(confidence), 3)}


def repair_fact(raw: Any, kb: KnowledgeBase) -> Fact | None:
    """A valid fact from a backend's raw output, or None when it cannot be grounded on `kb`."""
    if not isinstance(raw, dict):
        return None
    category = CATEGORY_SYNONYMS.get(str(raw.get("category", "")).strip().lower())
    if category is None:
        return None
    names = kb.names()
    location = raw.get("location")
    name = names.get(location.strip().lower()) if isinstance(location, str) and location.strip() else None
    cell = raw.get("cell")
    if isinstance(cell, (list, tuple)) and len(cell) == 2:
        try:
            cell = [int(cell[0]), int(cell[1])] if all(float(v).is_integer() for v in cell) else None
        except (TypeError, ValueError, OverflowError):
            cell = None
    else:
        cell = None
    if name is not None:
        cell = list(kb.places[name])  # the gazetteer wins over a hallucinated cell
    if cell is None or not kb.on_grid(cell):
        return None
    try:
        confidence = float(raw.get("confidence", 1.0))
    except (TypeError, ValueError):
        confidence = 0.5
    if not math.isfinite(confidence):
        confidence = 0.5
    return make_fact(name if name is not None else kb.place_at(tuple(cell)), cell, category,
                     min(1.0, max(0.0, confidence)))


def dedupe(facts: list[Fact]) -> list[Fact]:
    """One fact per (cell, category), in first-seen order, the later one winning."""
    seen: dict[tuple[int, int, str], int] = {}
    out: list[Fact] = []
    for f in facts:
        key = (f["cell"][0], f["cell"][1], f["category"])
        if key in seen:
            out[seen[key]] = f
        else:
            seen[key] = len(out)
            out.append(f)
    return out
