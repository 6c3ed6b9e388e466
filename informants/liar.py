"""`liar`: an informant who misleads systematically.

When asked it turns every fact it knows into its opposite:

* a hazard is reported as a safe place (``poi``) on the same cell;
* a safe place is reported as a hazard;
* a victim is denied (``clear``: "nobody is left at the hospital") and, with ``decoys=True``
  (the default), a victim is claimed on a decoy cell instead: a landmark (else any cell) with no
  victim and no ditch, chosen once per episode so that the liar keeps its story straight;
* a retraction (``clear``) is reported as a hazard.

A lie that would happen to be true (a cell that is both a hazard and a safe place) is left out,
so every fact in `said` contradicts the ground truth. It speaks confidently: hedges default to 0.
Facts are always phrased from the templates (never the scenario's true ``report``). Other
parameters: those of `witness`.
"""

from __future__ import annotations

from typing import Any, Mapping

from informants.base import check_bool
from informants.registry import register
from informants.unreliable import true_at
from informants.witness import Claim, Witness

OPPOSITE = {"hazard": "poi", "poi": "hazard", "victim": "clear", "clear": "hazard"}


@register("liar")
class Liar(Witness):
    """Reports hazards as safe, safe places as hazards, and victims where there are none."""

    def __init__(self, decoys: bool = True, hedges: float = 0.0, **witness: Any) -> None:
        super().__init__(hedges=hedges, **witness)
        self.decoys = check_bool("decoys", decoys)
        self._decoy: dict[tuple[int, int], tuple[int, int] | None] = {}

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self._decoy = {}

    def claims(self, observation: Mapping[str, Any]) -> list[Claim]:
        sc = self.scenario
        out = []
        for claim in self.knowledge(observation):
            lie = OPPOSITE[claim.category]
            if not true_at(sc, lie, claim.cell):
                out.append(Claim(lie, claim.cell, None, claim.location))
            if claim.category == "victim" and self.decoys:
                decoy = self._decoy_for(claim.cell)
                if decoy is not None:
                    out.append(Claim("victim", decoy, None, sc.landmark_at(decoy) if sc is not None else None))
        return out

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
