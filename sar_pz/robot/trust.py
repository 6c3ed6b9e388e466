"""Trust: how much the robot believes each informant, checked against what it senses.

The robot hears facts ("a fire at the bank") from informants and, in a scenario with sensing
(``sensing_radius``, see `sar_pz.world`), senses the ground truth of the cells around it. A
`TrustModel` keeps both and turns them into a *trusted view* of the map:

Reports
    The latest claim of each source on each cell: ``(source, cell) -> Report`` (category,
    confidence, the episode it was last told). A source that tells something else about a cell
    replaces its own earlier claim; a ``clear`` claim (a retraction: no hazard, no victim) is a
    claim too, so a ``clear`` retracts the source's earlier claim there and competes with other
    sources' claims.

Verification (once ever per claim)
    `observe(sensed)` checks every claim on a sensed cell against the truth: a hazard claim
    agrees with a sensed hazard, a victim claim with a victim, a ``poi`` claim with a safe place,
    a ``clear`` with anything but a hazard or a victim. Agreeing: the source's ``alpha += 1`` and
    the claim is *verified*; contradicting: ``beta += 1`` and the claim is *refuted*. Each
    (source, cell, category) claim is counted once ever, not once per episode: the world is
    static, so seeing the same cell again is no new evidence, and a liar who repeats a lie every
    episode is not punished twice for it (nor a witness rewarded twice).

Reliability
    ``Beta(alpha, beta)`` per source, prior ``Beta(1, 1)``; `reliability(source)` is the
    posterior mean ``alpha / (alpha + beta)`` (0.5 for a source never checked).

Trusted view (`view`, `facts`)
    A claim's *weight*: 0 if refuted (refuted claims are dropped for good: a refutation never
    expires, the cell's truth cannot change); 1 if verified; otherwise the source's reliability
    (times the fact's confidence), or 0 when the reliability is below ``min_reliability``
    (default 0.5: a source more often wrong than right is ignored) or when the claim was last
    told more than ``expiry`` episodes ago (default None: never expires). On every cell the
    claims of different sources are resolved by ``weight * decay ** age`` (``age``: episodes
    since the claim was last told, ``decay`` 0.9 by default), so between equally reliable sources
    the more recent report wins, and a reliable old report beats an unreliable new one (ties: the
    later report, then the source heard first). A verified claim outranks every unverified one and
    stays known (`known`) even when its source later tells something else about the cell: what
    the robot sensed itself beats hearsay. A winning ``clear`` leaves the cell without a
    fact. The view maps cell -> (category, weight, source); the weight, not the recency score, is
    what scales the shaping, so the shaping does not drift while a fact is retold each episode.

`Shaper` keeps a learner's Q-table shaped by such a view (re-applying when the view changes,
and restoring the unshaped value of an entry whose fact was dropped). The attention space's
potential mode (`sar_pz.robot.attention`) reads the same view.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from sar_pz.world import SENSE_HAZARD, SENSE_SAFE, SENSE_UNSEEN, SENSE_VICTIM

CLAIM_CATEGORIES = ("hazard", "victim", "poi", "clear")


def agrees(category: str, code: int) -> bool:
    """Whether a sensed code (``SENSE_*``) agrees with a claim of `category` on that cell."""
    if category == "hazard":
        return code == SENSE_HAZARD
    if category == "victim":
        return code == SENSE_VICTIM
    if category == "poi":
        return code == SENSE_SAFE
    return code not in (SENSE_HAZARD, SENSE_VICTIM)  # clear


@dataclass(frozen=True)
class Report:
    """A source's latest claim on one cell."""

    source: str
    cell: tuple[int, int]
    category: str
    confidence: float
    step: int
    order: int  # when the source was first heard (tie break)


class TrustModel:
    """Beta reliability per source, claims verified by sensing, and the trusted view (see the
    module docstring). `version` grows with every change that can alter the view (a claim told
    again, only more recently, changes it only where claims compete or expire)."""

    def __init__(self, prior: tuple[float, float] = (1.0, 1.0), decay: float = 0.9, min_reliability: float = 0.5,
                 expiry: int | None = None) -> None:
        if len(prior) != 2 or min(prior) <= 0:
            raise ValueError(f"prior must be (alpha, beta) with both > 0, got {prior!r}")
        if not 0 < decay <= 1:
            raise ValueError(f"decay must be in (0, 1], got {decay!r}")
        if expiry is not None and expiry < 0:
            raise ValueError(f"expiry must be >= 0 or None, got {expiry!r}")
        self.prior = (float(prior[0]), float(prior[1]))
        self.decay, self.min_reliability, self.expiry = float(decay), float(min_reliability), expiry
        self.counts: dict[str, list[float]] = {}
        self.reports: dict[tuple[str, tuple[int, int]], Report] = {}
        self.checked: dict[tuple[str, tuple[int, int], str], bool] = {}  # claim -> agreed
        self.known: dict[tuple[int, int], Report] = {}  # cell -> the verified claim
        self.now = 0
        self.version = 0
        self._order: dict[str, int] = {}
        self._sources_at: dict[tuple[int, int], set[str]] = {}  # cell -> the sources with a claim there

    # -- evidence ---------------------------------------------------------------------------
    def hear(self, facts: Iterable[dict], source: str, step: int | None = None) -> int:
        """Add what `source` said (grounded facts); returns how many claims changed."""
        if step is not None:
            self.now = max(self.now, int(step))
        step = self.now if step is None else int(step)
        self._order.setdefault(source, len(self._order))
        self.counts.setdefault(source, list(self.prior))
        changed = 0
        for f in facts:
            category = f.get("category")
            if category not in CLAIM_CATEGORIES:
                continue
            cell = (int(f["cell"][0]), int(f["cell"][1]))
            rep = Report(source, cell, category, float(f.get("confidence", 1.0)), step, self._order[source])
            old = self.reports.get((source, cell))
            if old != rep:
                new_claim = old is None or (old.category, old.confidence) != (rep.category, rep.confidence)
                changed += new_claim
                self.reports[(source, cell)] = rep
                self._sources_at.setdefault(cell, set()).add(source)
                # A claim told again (only its step newer) can alter the view only through recency:
                # on a cell where claims compete, or when claims expire.
                if new_claim or self.expiry is not None or self._competing(cell, rep):
                    self.version += 1
        return changed

    def _competing(self, cell: tuple[int, int], rep: Report) -> bool:
        known = self.known.get(cell)
        return len(self._sources_at[cell]) > 1 or (known is not None and (known.source, known.category)
                                                    != (rep.source, rep.category))

    def observe(self, sensed: np.ndarray, step: int | None = None) -> int:
        """Check the claims on the cells sensed in `sensed` (a ``(rows, cols)`` grid of
        ``SENSE_*`` codes, -1 where not sensed); returns how many claims were newly checked."""
        if step is not None:
            self.now = max(self.now, int(step))
        n = 0
        for (source, cell), rep in self.reports.items():
            key = (source, cell, rep.category)
            if key in self.checked:
                continue
            code = int(sensed[cell])
            if code == SENSE_UNSEEN:
                continue
            ok = agrees(rep.category, code)
            self.checked[key] = ok
            if ok:
                self.known[cell] = rep  # a verified claim stays known even if its source later says otherwise
            self.counts[source][0 if ok else 1] += 1.0
            n += 1
        if n:
            self.version += 1
        return n

    def advance(self, step: int) -> None:
        """Move the clock to episode `step` (recency and expiry are measured in episodes)."""
        if step > self.now:
            self.now = int(step)
            if self.expiry is not None or any(True for _ in self._contested()):
                self.version += 1

    # -- beliefs ----------------------------------------------------------------------------
    def reliability(self, source: str) -> float:
        """The posterior mean of `source`'s Beta (the prior mean for an unknown source)."""
        a, b = self.counts.get(source, self.prior)
        return a / (a + b)

    def sources(self) -> list[str]:
        return sorted(self.counts, key=lambda s: self._order.get(s, 0))

    def status(self, source: str, cell: tuple[int, int], category: str) -> str:
        """``"verified"``, ``"refuted"`` or ``"unchecked"``."""
        ok = self.checked.get((source, tuple(cell), category))
        return "unchecked" if ok is None else ("verified" if ok else "refuted")

    def weight(self, rep: Report) -> float:
        """How much the claim counts (see the module docstring); 0 drops it."""
        ok = self.checked.get((rep.source, rep.cell, rep.category))
        if ok is not None:
            return 1.0 if ok else 0.0
        if self.expiry is not None and self.now - rep.step > self.expiry:
            return 0.0
        r = self.reliability(rep.source)
        return r * rep.confidence if r >= self.min_reliability else 0.0

    def view(self) -> dict[tuple[int, int], tuple[str, float, str]]:
        """The trusted map: cell -> (category, weight, source), contradictions resolved; cells
        whose winning claim is a ``clear`` (or with no claim of weight > 0) are absent."""
        best: dict[tuple[int, int], tuple[tuple, Report, float]] = {}
        checked, now, decay = self.checked, self.now, self.decay
        reliable = {s: r for s in self.counts if (r := self.reliability(s)) >= self.min_reliability}
        for rep in list(self.known.values()) + list(self.reports.values()):
            ok = checked.get((rep.source, rep.cell, rep.category))
            if ok is None:  # the weight (see `weight`), inlined: this runs on every change of belief
                if rep.source not in reliable or (self.expiry is not None and now - rep.step > self.expiry):
                    continue
                w = reliable[rep.source] * rep.confidence
            else:
                w = 1.0 if ok else 0.0
            if w <= 0:
                continue
            # Sensed (verified) claims outrank any hearsay; then reliability x recency.
            score = (ok is True, w * decay ** max(0, now - rep.step), rep.step, -rep.order)
            cur = best.get(rep.cell)
            if cur is None or score > cur[0]:
                best[rep.cell] = (score, rep, w)
        return {cell: (rep.category, w, rep.source) for cell, (_, rep, w) in best.items() if rep.category != "clear"}

    def facts(self) -> list[dict]:
        """The trusted view as facts (``weight`` and ``source`` added to each)."""
        return [{"cell": list(cell), "category": cat, "confidence": 1.0, "weight": w, "source": src}
                for cell, (cat, w, src) in sorted(self.view().items())]

    def _contested(self):
        seen: dict[tuple[int, int], str] = {}
        for (source, cell) in self.reports:
            if cell in seen and seen[cell] != source:
                yield cell
            seen.setdefault(cell, source)

    def summary(self) -> dict[str, Any]:
        return {s: {"reliability": self.reliability(s), "alpha": self.counts[s][0], "beta": self.counts[s][1]}
                for s in self.sources()}


def view_changed(old: dict | None, new: dict, delta: float = 0.05) -> bool:
    """Whether a trusted view differs from the one last applied: a cell, category or source
    changed, or a weight moved by more than `delta`."""
    if old is None or old.keys() != new.keys():
        return True
    for cell, (cat, w, src) in new.items():
        ocat, ow, osrc = old[cell]
        if cat != ocat or src != osrc or abs(w - ow) > delta:
            return True
    return False


class Shaper:
    """Keeps run `run` of a Q-table shaped by an attention space's entries for the current
    view, re-applied on demand: entries that appear are set (``combine="set"``) or added, and an
    entry whose fact is gone gets back the value it had just before it was first shaped.
    `lift` maps the entries' single-world learner states to the Q-table's (a learner over
    stacked reward copies: `TabularLearner.lift`)."""

    def __init__(self, attention: Any, world: Any, run: int = 0, lift: Any = None) -> None:
        self.attention, self.world, self.run, self.lift = attention, world, run, lift
        self.base: dict[tuple[int, int], float] = {}
        self.applied: dict[tuple[int, int], float] = {}

    def update(self, q: np.ndarray, belief: Any) -> None:
        xs, acts, vals = self.attention.entries(self.world, belief)
        if self.lift is not None:
            xs = self.lift(xs)
        new = dict(zip(zip(xs.tolist(), acts.tolist()), vals.tolist()))
        qr = q[self.run]
        for key in [k for k in self.applied if k not in new]:
            qr[key] = self.base.pop(key) if self.attention.combine == "set" else qr[key] - self.applied[key]
        for key, v in new.items():
            if key not in self.base:
                self.base[key] = float(qr[key])
            if self.attention.combine == "set":
                qr[key] = v
            else:
                qr[key] = qr[key] - self.applied.get(key, 0.0) + v
        self.applied = new


__all__ = ["CLAIM_CATEGORIES", "Report", "Shaper", "TrustModel", "agrees", "view_changed"]
