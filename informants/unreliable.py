"""`unreliable`: a witness who gets things wrong now and then.

Each time it answers, every fact it knows is, with probability ``p_wrong`` (default 0.3), told
with exactly one error, drawn uniformly from ``errors`` (default all three):

* ``"place"``: the fact is moved to a wrong place near the true one: another cell within
  ``radius`` (default 2, Manhattan) on the grid, preferably a landmark and not a ditch, where the
  ground truth does not have that category;
* ``"category"``: the category is flipped (hazard -> safe place, safe place -> hazard,
  victim -> safe place, clear -> hazard), unless the flipped claim happens to be true there;
* ``"omit"``: the fact is left out.

An error that cannot be made (no wrong cell nearby, the flip is true) falls back to another one,
and finally to omission, so the error rate is ``p_wrong`` exactly in expectation. A changed fact
is always phrased from the templates (the scenario's ``report`` describes the true fact). `said`
holds what it said, not what is true; `errors` lists, for the last utterance, ``(index of the
fact in its knowledge, error kind)``. Other parameters: those of `witness`.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from informants.base import check_int, check_probability
from informants.registry import register
from informants.witness import Claim, Witness

ERROR_KINDS = ("place", "category", "omit")
FLIPS = {"hazard": "poi", "poi": "hazard", "victim": "poi", "clear": "hazard"}


def true_at(scenario: Any, category: str, cell: tuple[int, int]) -> bool:
    """Whether the ground truth has `category` on `cell` (``clear``: no hazard, no victim)."""
    if scenario is None:
        return False
    if category == "hazard":
        return cell in scenario.hazard_cells
    if category == "poi":
        return cell in scenario.safe_cells
    if category == "victim":
        return cell in scenario.victims
    return cell not in scenario.hazard_cells and cell not in scenario.victims


def nearby_cells(scenario: Any, cell: tuple[int, int], radius: int) -> list[tuple[int, int]]:
    """Cells at Manhattan distance 1..radius of `cell`, on the grid, in row-major order."""
    r0, c0 = cell
    out = []
    for r in range(r0 - radius, r0 + radius + 1):
        for c in range(c0 - radius, c0 + radius + 1):
            d = abs(r - r0) + abs(c - c0)
            if 0 < d <= radius and 0 <= r < scenario.rows and 0 <= c < scenario.cols:
                out.append((r, c))
    return out


@register("unreliable")
class Unreliable(Witness):
    """Like `witness`, but each fact is wrong with probability `p_wrong` (see the module docstring)."""

    def __init__(self, p_wrong: float = 0.3, errors: Sequence[str] = ERROR_KINDS, radius: int = 2,
                 **witness: Any) -> None:
        super().__init__(**witness)
        self.p_wrong = check_probability("p_wrong", p_wrong)
        if isinstance(errors, str) or not isinstance(errors, (list, tuple)) or not errors \
                or any(e not in ERROR_KINDS for e in errors):
            raise ValueError(f"errors must be a non-empty list drawn from {list(ERROR_KINDS)}, got {errors!r}")
        self.error_kinds = tuple(dict.fromkeys(errors))
        self.radius = check_int("radius", radius, 1)
        self.errors: list[tuple[int, str]] = []

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.errors = []

    def claims(self, observation: Mapping[str, Any]) -> list[Claim]:
        self.errors = []
        rng = self.np_random
        out = []
        for i, claim in enumerate(self.knowledge(observation)):
            if float(rng.random()) >= self.p_wrong:
                out.append(claim)
                continue
            first = self.error_kinds[int(rng.integers(len(self.error_kinds)))]
            order = [first] + [e for e in self.error_kinds if e != first] + ["omit"]
            for kind in order:
                wrong = self._distort(claim, kind)
                if wrong is not None or kind == "omit":
                    break
            self.errors.append((i, kind))
            if wrong is not None:
                out.append(wrong)
        return out

    def _distort(self, claim: Claim, kind: str) -> Claim | None:
        """`claim` with one error of `kind`, or None (omitted, or the error cannot be made)."""
        sc = self.scenario
        if kind == "omit" or sc is None:
            return None
        if kind == "category":
            flipped = FLIPS[claim.category]
            if true_at(sc, flipped, claim.cell):
                return None
            return Claim(flipped, claim.cell, None, claim.location)
        cells = [c for c in nearby_cells(sc, claim.cell, self.radius) if not true_at(sc, claim.category, c)]
        if not cells:
            return None
        dry = [c for c in cells if c not in sc.ditches] or cells
        named = [c for c in dry if sc.landmark_at(c) is not None]
        rng = self.np_random
        pool = named if named and float(rng.random()) < 0.5 else dry
        cell = pool[int(rng.integers(len(pool)))]
        return Claim(claim.category, cell, None, sc.landmark_at(cell))
