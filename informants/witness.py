"""`witness`: a truthful informant that tells everything it knows when a robot asks.

Parameters (all optional)

* ``verbatim`` (default ``True``, ``False`` with a ``phrasing`` split): a fact with a ``report``
  in the scenario is spoken exactly as that report, without fillers or hedges (so the paper's Z
  informant says the paper's text). With ``False`` every fact is phrased from the templates of
  `informants.phrasing`. A report is the scenario's own wording, in neither split, so
  ``verbatim=True`` with ``phrasing="train"`` or ``"test"`` is an error.
* ``phrasing`` (default ``"all"``): the wording drawn from, ``"train"``, ``"test"`` (held out)
  or ``"all"`` (both, today's sentences); see `informants.phrasing`.
* ``proactive_radius`` (default ``None``): when a robot comes within this Manhattan distance of
  the informant and it has not yet told that robot anything this episode, it calls out unasked
  ("Hey, over here! ..."). A robot counts as told once it has asked, or been called out to.
* ``references``: which kinds of place reference it may use, a subset of
  ``["name", "alias", "coords", "direction"]`` (default all); coordinates are the fallback.
* ``fillers``, ``hedges``, ``connectors``: the probability of a filler ("Uh,"), a hedge ("I
  think") and a connector ("Also,") on each phrased sentence (defaults 0.25, 0.2, 0.3).
* ``shuffle`` (default ``False``): tell the facts in a random order instead of the seat's order.

What it says: when asked (by any robot), every fact of its seat's knowledge, one sentence each,
joined by single spaces, cut before the sentence that would pass `MAX_UTTERANCE`. Without a seat
(`attach` not called) it tells what its observation's grids show, by coordinates. `said` lists
the facts in the order spoken; ``location`` is the landmark's name only when the sentence names
that landmark (see `informants.phrasing`). `sentences` keeps the last utterance's `Sentence`s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from informants import phrasing
from informants.base import (
    MAX_UTTERANCE,
    Informant,
    asked_robots,
    check_bool,
    check_int,
    check_probability,
)
from informants.phrasing import check_phrasing, check_references
from informants.registry import register

Cell = tuple[int, int]


@dataclass(frozen=True)
class Claim:
    """Something an informant is about to say: `category` at `cell`. `report` is the
    scenario's wording (only for a true fact, unchanged); `location` its landmark, if known."""

    category: str
    cell: Cell
    report: str | None = None
    location: str | None = None

    @classmethod
    def of(cls, knowledge: Any) -> "Claim":
        """The true claim of a seat's `Knowledge` fact."""
        return cls(knowledge.category, tuple(knowledge.cell), knowledge.report, knowledge.location)

    def as_fact(self) -> dict[str, Any]:
        return {"location": self.location, "cell": list(self.cell), "category": self.category}


@register("witness")
class Witness(Informant):
    """Truthful: tells every fact it knows when asked (see the module docstring)."""

    def __init__(self, verbatim: bool | None = None, proactive_radius: int | None = None,
                 references: Sequence[str] | None = None, fillers: float = 0.25, hedges: float = 0.2,
                 connectors: float = 0.3, shuffle: bool = False, phrasing: str = "all") -> None:
        super().__init__()
        self.phrasing = check_phrasing(phrasing)
        split = self.phrasing != "all"
        self.verbatim = not split if verbatim is None else check_bool("verbatim", verbatim)
        if split and self.verbatim:
            raise ValueError(f"verbatim reports are the scenario's own wording, in neither split: with "
                             f"phrasing={self.phrasing!r} verbatim must be false (its default there)")
        self.proactive_radius = check_int("proactive_radius", proactive_radius, 0, allow_none=True)
        self.references = check_references(references)
        self.fillers = check_probability("fillers", fillers)
        self.hedges = check_probability("hedges", hedges)
        self.connectors = check_probability("connectors", connectors)
        self.shuffle = check_bool("shuffle", shuffle)
        self.sentences: list[phrasing.Sentence] = []
        self._told: set[int] = set()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.sentences = []
        self._told = set()

    # -- when to speak --------------------------------------------------------------------
    @property
    def speaks_only_when_asked(self) -> bool:  # a witness without a proactive radius only answers
        return self.proactive_radius is None

    def act(self, observation: Mapping[str, Any]) -> str:
        self.said, self.sentences = [], []
        reason = self.reason_to_speak(observation)
        if reason is None:
            return ""
        return self.compose(self.claims(observation), attention=reason == "proactive")

    def reason_to_speak(self, observation: Mapping[str, Any]) -> str | None:
        """``"asked"``, ``"proactive"`` or None (stay silent). Marks the robots told."""
        return self._answer(asked_robots(observation), observation)

    def _answer(self, asked: list[int] | set[int], observation: Mapping[str, Any]) -> str | None:
        """Answer the robots in `asked`, else call out to robots near; marks them told."""
        if asked:
            self._told.update(asked)
            return "asked"
        near = self.robots_near(observation)
        if near:
            self._told.update(near)
            return "proactive"
        return None

    def robots_near(self, observation: Mapping[str, Any]) -> list[int]:
        """Robots within `proactive_radius` that it has not told yet (none without a radius)."""
        if self.proactive_radius is None:
            return []
        here = np.asarray(observation["position"]).reshape(2)
        robots = np.asarray(observation["robot_positions"]).reshape(-1, 2)
        dist = np.abs(robots - here).sum(axis=1)
        return [i for i in range(len(robots)) if dist[i] <= self.proactive_radius and i not in self._told]

    # -- what to say ----------------------------------------------------------------------
    def knowledge(self, observation: Mapping[str, Any]) -> list[Claim]:
        """What the informant knows, as true claims: the seat's facts in order, or (without a
        seat) the observation's grids in row-major order, hazards, victims, safe places."""
        if self.seat is not None:
            return [Claim.of(k) for k in self.seat.knows]
        out = []
        for key, category in (("hazards", "hazard"), ("victims", "victim"), ("safe_places", "poi")):
            grid = observation.get(key) if hasattr(observation, "get") else None
            if grid is None:
                continue
            for r, c in np.argwhere(np.asarray(grid) > 0):
                out.append(Claim(category, (int(r), int(c))))
        return out

    def claims(self, observation: Mapping[str, Any]) -> list[Claim]:
        """What it will say this time; a witness says what it knows. Subclasses distort it."""
        return self.knowledge(observation)

    def compose(self, claims: Iterable[Claim], attention: bool = False) -> str:
        """The utterance for `claims`; sets `said` and `sentences`."""
        claims = list(claims)
        if self.shuffle and len(claims) > 1:
            claims = [claims[i] for i in self.np_random.permutation(len(claims))]
        parts: list[str] = []
        length = -1
        if attention:
            opener = phrasing.call_out(self.np_random, self.phrasing)
            parts.append(opener)
            length = len(opener)
        for claim in claims:
            s = self.say(claim, first=not self.sentences)
            if length + 1 + len(s.text) > MAX_UTTERANCE:
                break
            parts.append(s.text)
            length += 1 + len(s.text)
            self.sentences.append(s)
            self.said.append(dict(s.fact))
        if not self.sentences:
            self.said = []
            return ""
        return " ".join(parts)

    def say(self, claim: Claim, first: bool = True) -> phrasing.Sentence:
        """One sentence for one claim: its report verbatim when allowed, else a template."""
        if claim.report and self.verbatim:
            text = phrasing.clean(claim.report, MAX_UTTERANCE)
            return phrasing.Sentence(text, claim.as_fact())
        return phrasing.sentence(self.scenario, claim.category, claim.cell, self.np_random, first=first,
                                        references_allowed=self.references, fillers=self.fillers,
                                        hedges=self.hedges, connectors=self.connectors, phrasing=self.phrasing)
