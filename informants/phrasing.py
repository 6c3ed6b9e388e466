"""Shared wording: how informants name places and phrase facts."""

from __future__ import annotations

from typing import Any, Sequence

TEMPLATES: dict[str, tuple[str, ...]] = {
    "hazard": (
        "There is a {kind} at the {place}.",
        "Watch out, {kind} reported at the {place}.",
        "Stay away from the {place}, there's {kind} there.",
    ),
    "victim": (
        "Someone is trapped at the {place}.",
        "There's a victim at the {place}.",
        "People at the {place} need help.",
    ),
    "poi": (
        "The {place} is a {kind}.",
        "You can use the {place}, it's a {kind}.",
        "There is a {kind} at the {place}.",
    ),
}


def place_name(scenario: Any, cell: Sequence[int], location: str | None) -> str:
    """How to refer to a cell: its landmark's name, else "row R, column C"."""
    if location:
        return location
    name = scenario.landmark_at(tuple(cell)) if scenario is not None else None
    return name or f"row {cell[0]}, column {cell[1]}"


def kind_of(scenario: Any, category: str, cell: Sequence[int]) -> str:
    """The kind of hazard or safe place on a cell ("fire", "shelter", ...), from the ground truth."""
    cell = tuple(cell)
    if scenario is not None:
        pool = scenario.hazards if category == "hazard" else scenario.safe_places
        for item in pool:
            if item.cell == cell:
                return item.kind
    return "fire" if category == "hazard" else "safe area"


def phrase(scenario: Any, fact: Any, rng: Any) -> str:
    """One sentence for a `Knowledge` fact: its own `report` when it has one, else a template."""
    if fact.report:
        return fact.report
    templates = TEMPLATES[fact.category]
    template = templates[int(rng.integers(len(templates)))]
    return template.format(place=place_name(scenario, fact.cell, fact.location),
                           kind=kind_of(scenario, fact.category, fact.cell))
