"""Attention space: turns the context (facts heard) into policy shaping of the Q-tables.

The ``paper`` preset reproduces the paper exactly: once the verbal input is grounded, for every
hazard cell each move into it from a neighbouring cell gets Q = -100, for every point of interest
Q = +2, and ``save`` at a victim's cell Q = +100, in the states where every information type is
held (the paper's (row, col, X, Y, Z)). The values, the combination (set or add), the states
shaped and confidence weighting are parameters.

Trust (see `sar_pz.robot.trust`): the context may be a `TrustModel`, whose trusted view (refuted
facts dropped, contradictions resolved) is shaped instead; with ``use_reliability`` every value
is scaled by the fact's weight there (1 verified, else the source's reliability). Re-applying as
the view changes is `sar_pz.robot.trust.Shaper`'s job.

Modes: ``mode="q"`` (the default, the paper): the values are written into Q (`entries`,
`apply`). ``mode="potential"``: potential-based reward shaping (Ng, Harada and Russell 1999)
instead: `potential` gives Phi over learner states (``hazard_move * w`` on a cell reported as a
hazard, ``poi_move * w`` on a point of interest or victim, in the states of `held`, 0 elsewhere)
and the learner adds ``F = gamma * Phi(s') - Phi(s)`` (``Phi(s') = 0`` when s' is terminal) to its
learning reward, never to the reported return. F telescopes along any trajectory, so it cannot
change which policy is optimal: a wrong fact can only slow learning down, not mislead it for good.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from sar_pz.robot.context import Context
from sar_pz.world import MOVE_DELTAS, SAVE, World


@dataclass(frozen=True)
class AttentionSpace:
    """How facts shape Q: ``hazard_move``, ``poi_move``, ``victim_save`` values; ``combine``
    "set" (overwrite, the paper) or "add"; ``held`` "all" (only states holding every type, the
    paper) or "any"; ``use_confidence`` scales values by the fact's confidence;
    ``victim_is_poi`` also shapes moves into a victim's cell as a point of interest (the paper
    counts the hospital, the victim's place, among its five points of interest)."""

    hazard_move: float = -100.0
    poi_move: float = 2.0
    victim_save: float = 100.0
    combine: str = "set"
    held: str = "all"
    use_confidence: bool = False
    min_confidence: float = 0.0
    victim_is_poi: bool = True
    mode: str = "q"
    use_reliability: bool = False

    def __post_init__(self) -> None:
        if self.mode not in ("q", "potential"):
            raise ValueError("mode must be 'q' or 'potential'")
        if self.combine not in ("set", "add"):
            raise ValueError("combine must be 'set' or 'add'")
        if self.held not in ("all", "any"):
            raise ValueError("held must be 'all' or 'any'")

    @classmethod
    def preset(cls, name: str = "paper", **overrides) -> "AttentionSpace":
        """A named preset (``paper``), with optional overrides."""
        if name != "paper":
            raise ValueError(f"unknown attention preset {name!r} (known: paper)")
        return cls(**overrides)

    def entries(self, world: World, context: Context | Iterable[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The shaping as arrays (learner state, action, value); learner states are
        ``saved_mask * world.n_states + world state``."""
        facts = tuple(_facts(context))
        # The entries of one fact, and of a whole list of facts, computed once per world (a robot
        # hearing contradicting reports flips between a few contexts); the arrays are read-only.
        cache, whole = _ENTRIES.setdefault(world, ({}, {}))
        hit = whole.get((self, facts))
        if hit is not None:
            return hit
        out: dict[tuple[int, int], float] = {}
        for fact in facts:
            part = cache.get((self, fact))
            if part is None:
                part = cache[(self, fact)] = self._fact_entries(world, *fact)
            out.update(part)  # a later fact overrides an earlier one, entry by entry
        if not out:
            arrays = np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
        else:
            keys = np.array(list(out.keys()), np.int64)
            arrays = keys[:, 0].copy(), keys[:, 1].copy(), np.array(list(out.values()), np.float64)
        for a in arrays:
            a.setflags(write=False)
        if len(whole) >= _WHOLE_MAX:
            whole.clear()
        whole[(self, facts)] = arrays
        return arrays

    def _fact_entries(self, world: World, cell: tuple[int, int], category: str, confidence: float,
                      trust: float) -> dict[tuple[int, int], float]:
        """The shaping of one fact: (learner state, action) -> value."""
        out: dict[tuple[int, int], float] = {}
        if confidence < self.min_confidence:
            return out
        sc = world.scenario
        K = world.n_held - 1
        helds = [K] if self.held == "all" else list(range(world.n_held))
        masks = range(1 << world.n_victims)
        weight = confidence if self.use_confidence else 1.0
        if self.use_reliability:
            weight *= trust
        category_moves = "poi" if category == "victim" and self.victim_is_poi else category
        if category_moves in ("hazard", "poi"):
            value = (self.hazard_move if category_moves == "hazard" else self.poi_move) * weight
            r, c = cell
            for a, (dr, dc) in enumerate(MOVE_DELTAS):
                nr, nc = r - dr, c - dc  # the neighbour from which action `a` enters `cell`
                if 0 <= nr < world.rows and 0 <= nc < world.cols and (nr, nc) not in sc.ditches:
                    for k in helds:
                        for m in masks:
                            out[(m * world.n_states + world.encode(nr, nc, k), a)] = value
        victims = {tuple(v): i for i, v in enumerate(sc.victims)}
        if category == "victim" and cell in victims:
            bit = 1 << victims[cell]
            for m in masks:  # a save is only right with every type held
                if not m & bit:
                    out[(m * world.n_states + world.encode(*cell, K), SAVE)] = self.victim_save * weight
        return out

    def potential(self, world: World, context: Any, n_states: int | None = None) -> np.ndarray:
        """Phi over learner states (``saved_mask * world.n_states + world state``; `n_states`
        pads to a learner's state count) for ``mode="potential"``."""
        masks = 1 << world.n_victims
        phi = np.zeros(n_states if n_states is not None else masks * world.n_states)
        K = world.n_held - 1
        helds = [K] if self.held == "all" else list(range(world.n_held))
        for cell, category, confidence, trust in _facts(context):
            if confidence < self.min_confidence:
                continue
            if category == "victim" and self.victim_is_poi:
                category = "poi"
            if category not in ("hazard", "poi"):
                continue
            weight = (confidence if self.use_confidence else 1.0) * (trust if self.use_reliability else 1.0)
            value = (self.hazard_move if category == "hazard" else self.poi_move) * weight
            for k in helds:
                for m in range(masks):
                    phi[m * world.n_states + world.encode(cell[0], cell[1], k)] = value
        return phi

    def apply(self, q: np.ndarray, entries: tuple[np.ndarray, np.ndarray, np.ndarray], runs: np.ndarray | None = None) -> None:
        """Shape Q-tables `q` (runs, states, actions) in place, for the runs selected by `runs`."""
        xs, acts, values = entries
        if xs.size == 0:
            return
        idx = np.arange(q.shape[0]) if runs is None else np.flatnonzero(runs)
        if idx.size == 0:
            return
        if self.combine == "set":
            q[idx[:, None], xs[None, :], acts[None, :]] = values[None, :]
        else:
            q[idx[:, None], xs[None, :], acts[None, :]] += values[None, :]


_ENTRIES: "weakref.WeakKeyDictionary[World, tuple[dict, dict]]" = weakref.WeakKeyDictionary()
_WHOLE_MAX = 4096  # cached fact lists per world; the cache starts over when full


def potential_shaping(phi: np.ndarray, x: Any, x2: Any, terminated: Any, gamma: float) -> Any:
    """The shaping term ``F = gamma * Phi(x2) - Phi(x)``, with ``Phi = 0`` at a terminal x2."""
    return gamma * np.where(terminated, 0.0, phi[x2]) - phi[x]


def _facts(context: Any) -> list[tuple[tuple[int, int], str, float, float]]:
    """(cell, category, confidence, trust weight) of every fact of a `Context`, a
    `TrustModel` (its trusted view) or a list of fact dicts (``weight`` defaults to 1)."""
    if isinstance(context, Context):
        return [(h.cell, h.category, h.confidence, 1.0) for h in context.entries.values()]
    if hasattr(context, "view") and hasattr(context, "reliability"):  # a TrustModel
        return [(cell, cat, 1.0, w) for cell, (cat, w, _src) in context.view().items()]
    return [((int(f["cell"][0]), int(f["cell"][1])), f["category"], float(f.get("confidence", 1.0)),
             float(f.get("weight", 1.0))) for f in context]
