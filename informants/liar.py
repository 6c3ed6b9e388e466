"""`liar`: an informant who misleads systematically.

When asked it turns every fact it knows into its opposite:

* a hazard is reported as a safe place (``poi``) on the same cell;
* a safe place is reported as a hazard;
* a victim is denied (``clear``: "nobody is left at the hospital") and, with ``decoys=True``
  (the default), a victim is claimed on a decoy cell instead: a landmark (else any cell) with no
  victim and no ditch, chosen once per episode so that the liar keeps its story straight;
* a retraction (``clear``) is reported as a hazard.

A lie that would happen to be true (a cell that is both a hazard and a safe place) is left out,
so every lie in `said` contradicts the ground truth. It speaks confidently: hedges default to 0.
Lies are always phrased from the templates (never the scenario's true ``report``).

``share`` (default 1: every fact) is the share of its facts it lies about: once per episode it
picks ``round(share * n)`` of its ``n`` facts at random (rounding half up) and tells the others
truthfully, as a witness would, for the rest of the episode. Other parameters: those of
`witness`.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from informants.base import check_bool, check_probability
from informants.registry import register
from informants.unreliable import true_at
from informants.witness import Claim, Witness

OPPOSITE = {"hazard": "poi", "poi": "hazard", "victim": "clear", "clear": "hazard"}


@register("liar")
class Liar(Witness):
    """Reports hazards as safe, safe places as hazards, and victims where there are none."""

    def __init__(self, decoys: bool = True, hedges: float = 0.0, share: float = 1.0, **witness: Any) -> None:
        super().__init__(hedges=hedges, **witness)
        self.decoys = check_bool("decoys", decoys)
        self.share = check_probability("share", share)
        self._decoy: dict[tuple[int, int], tuple[int, int] | None] = {}
        self._lies: set[int] | None = None

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._decoy = {}
        self._lies = None

    def claims(self, observation: Mapping[str, Any]) -> list[Claim]:
        sc = self.scenario
        out = []
        knowledge = self.knowledge(observation)
        lies = self._lies_among(len(knowledge))
        for i, claim in enumerate(knowledge):
            if i not in lies:
                out.append(claim)
                continue
            lie = OPPOSITE[claim.category]
            if not true_at(sc, lie, claim.cell):
                out.append(Claim(lie, claim.cell, None, claim.location))
            if claim.category == "victim" and self.decoys:
                decoy = self._decoy_for(claim.cell)
                if decoy is not None:
                    out.append(Claim("victim", decoy, None, sc.landmark_at(decoy) if sc is not None else None))
        return out

    def _lies_among(self, n: int) -> set[int]:
        """Which of its `n` facts it lies about this episode (chosen once, at the first answer)."""
        if self._lies is None:
            if self.share >= 1.0:
                self._lies = set(range(n))  # no draw: the default liar's words do not change
            else:
                k = int(math.floor(self.share * n + 0.5))
                self._lies = {int(i) for i in self.np_random.permutation(n)[:k]} if k else set()
        return self._lies

    def _decoy_for(self, cell: tuple[int, int]) -> tuple[int, int] | None:
        if cell not in self._decoy:
            self._decoy[cell] = self._pick_decoy()
        return self._decoy[cell]

    def _pick_decoy(self) -> tuple[int, int] | None:
        sc = self.scenario
        if sc is None:
            return None
        taken = set(sc.victims) | set(sc.ditches) | {c for c in self._decoy.values() if c is not None}
        named = sorted({lm.cell for lm in sc.landmarks.values()} - taken)
        pool = named or [(r, c) for r in range(sc.rows) for c in range(sc.cols) if (r, c) not in taken]
        if not pool:
            return None
        return pool[int(self.np_random.integers(len(pool)))]
