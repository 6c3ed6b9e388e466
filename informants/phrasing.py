"""Shared wording: how informants refer to places and phrase facts.

Every built-in speaking kind (witness, unreliable, liar, late) words its facts here, so that they
all sound alike and what they say can be checked the same way.

References (`refer`)
    A cell is named in one of four ways (`REFERENCE_KINDS`):

    * ``name``: its landmark's name, "the bank";
    * ``alias``: one of that landmark's aliases, "the railway station";
    * ``coords``: its coordinates, "row 2, column 5" (0-based, row 0 at the north);
    * ``direction``: an offset from another landmark, "just north of the bank", "two blocks
      east of the school". The cell is the landmark's cell plus ``k`` times the unit offset of
      the direction (`DIRECTIONS`), ``k`` given by the distance words (`DISTANCES`); diagonal
      directions are used with ``k = 1`` only.

    The fact a sentence expresses has ``location`` set to the landmark's name only when the
    sentence names the cell's own landmark (``name`` or ``alias``); otherwise ``None``. Its
    ``cell`` is always the true cell referred to. Coordinates are the fallback when no other
    allowed reference exists for a cell.

Sentences (`sentence`)
    One template per fact, drawn from `TEMPLATES` (at least 8 per category: ``hazard``,
    ``victim``, ``poi``, ``clear``), filled with the reference and the kind of hazard or safe
    place from the ground truth ("a fire", "an access route"). Optional extras, each drawn with
    its own probability: a filler ("Uh,", "Listen,") or, after the first sentence, a connector
    ("Also,", "Oh, and"); a hedge ("I think", "not sure, but") on declarative templates.

Held-out wording (`PHRASINGS`: ``phrasing="train"``, ``"test"`` or ``"all"``)
    Every kind of wording is split into two disjoint sets, about 70 / 30, so that an agent
    trained on ``"train"`` sentences can be tested on sentences it never saw (as Messenger's
    train and test manuals are). ``"all"``, the default, is their union in today's order: the
    same draws, the same sentences as before the split. The test members:

    * templates: 3 of the 10 of each category (`Template.split`; the hazard and safe-place
      template "there's {a_kind} {at}." reads the same in both categories, so both are train);
      train and test templates mix declarative and not, ``{np}`` and ``{at}`` places;
    * `HELD_OUT`: 2 of the 8 hedges, 2 of the 8 fillers, 2 of the 6 connectors, 2 of the 6
      openers of a call-out (`ATTENTION`), 2 of the 7 people (`WHO`), one of the two nouns of a
      coordinate or direction reference ("the place at row 2, column 5"; train says "the spot")
      and one of the four distance words ("a block", a synonym of train's "just");
    * aliases, by their text (`alias_split`): an alias is test when ``crc32`` of its lower-case
      text is 7, 8 or 9 modulo 10 (about 30% of any gazetteer; 5 of the 12 aliases of the
      built-in gazetteers: "shopping centre", "infirmary", "city hall", "picture house",
      "campus"), so a place's synonym is held out on every map.

    Shared by both splits, as they are the meaning rather than the wording: the landmarks' own
    names (reference kind ``name``: the place itself), the coordinates' "row R, column C", the
    locative "at", the eight direction words, the distance words for two and three cells, and
    the nouns of the hazard and safe-place kinds ("a fire", "a shelter"), which the ground truth
    picks. So every reference kind exists in both splits. With a split, a reference kind with no
    member for a cell (a landmark whose aliases are all of the other split) is not drawn, and the
    weights of the others are renormalised. A sentence frame (the sentence with the place, the
    numbers, the kind and the person abstracted) of ``"test"`` never occurs in ``"train"``
    (``tests/test_phrasing_split.py``).
"""

from __future__ import annotations

import re
import string
import weakref
import zlib
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

from informants.base import check_choice

Cell = tuple[int, int]
_PRINTABLE = frozenset(string.printable)
REFERENCE_KINDS = ("name", "alias", "coords", "direction")
PHRASINGS = ("train", "test", "all")
"""The wording an informant draws from: the train split, the held-out test split, or both."""


@dataclass(frozen=True)
class Template:
    """A sentence pattern. Fields: ``{a_kind}`` ("a fire"), ``{the_kind}`` ("the fire"),
    ``{who}`` ("someone"), ``{np}`` (the place as a noun phrase, "the bank") and ``{at}`` (the
    place as a locative, "at the bank", "just north of the bank"). `declarative` templates may
    take a hedge in front ("I think ..."). `split` is ``"train"`` or ``"test"`` (held out)."""

    text: str
    declarative: bool = True
    split: str = "train"


T = Template
TEMPLATES: dict[str, tuple[Template, ...]] = {
    "hazard": (
        T("there's {a_kind} {at}."),
        T("watch out, {a_kind} was reported {at}.", False, "test"),
        T("stay away from {np}, there's {a_kind} there.", False),
        T("we saw {a_kind} {at}."),
        T("{np} is not safe, there's {a_kind}.", split="test"),
        T("don't go near {np}, there's {a_kind}.", False),
        T("{a_kind} {at}, be careful.", False),
        T("people are saying there's {a_kind} {at}."),
        T("the police closed off {np} because of {the_kind}."),
        T("there are reports of {a_kind} {at}.", split="test"),
    ),
    "victim": (
        T("{who} is trapped {at}."),
        T("there's a victim {at}."),
        T("people {at} need help."),
        T("we heard screams coming from {np}.", split="test"),
        T("please hurry, {who} is stuck {at}.", False, "test"),
        T("I saw {who} injured {at}."),
        T("{who} is still waiting to be rescued {at}."),
        T("{who} needs rescuing {at}."),
        T("a victim was last seen {at}.", split="test"),
        T("go to {np}, {who} is hurt there.", False),
    ),
    "poi": (
        T("{np} is {a_kind}."),
        T("you can use {np}, it's {a_kind}."),
        T("there's {a_kind} {at}."),
        T("head for {np}, it's {a_kind}.", False, "test"),
        T("it's safe {at}, there's {a_kind}."),
        T("you'll find {a_kind} {at}."),
        T("{at}, there's {a_kind} you can use.", split="test"),
        T("people are using {np} as {a_kind}."),
        T("{np} is a good place to regroup, it's {a_kind}."),
        T("the rescuers marked {np} as {a_kind}.", split="test"),
    ),
    "clear": (
        T("the fire {at} is out now."),
        T("nobody is left {at}."),
        T("{np} is clear now."),
        T("forget what you heard about {np}, it's safe now.", False, "test"),
        T("false alarm {at}, there's nothing there."),
        T("there's no more danger {at}."),
        T("they got everyone out of {np}."),
        T("you can go through {np} again."),
        T("the smoke {at} has cleared.", split="test"),
        T("{np} is fine now, the danger is gone.", split="test"),
    ),
}
del T

HEDGES = ("I think ", "maybe ", "not sure, but ", "I believe ", "if I remember right, ", "I'm pretty sure ",
          "from what I heard, ", "apparently, ")
FILLERS = ("uh, ", "um, ", "listen, ", "okay, ", "look, ", "so, ", "hey, ", "right, ")
CONNECTORS = ("also, ", "and ", "oh, and ", "plus, ", "on top of that, ", "besides that, ")
ATTENTION = ("Hey, over here!", "Robot! Over here!", "Hello? Robot!", "Wait, robot!", "Hey you, the robot!",
             "Over here, over here!")
WHO = ("someone", "somebody", "a person", "an old man", "a woman", "a child", "a neighbour of mine")

DIRECTIONS: dict[str, Cell] = {
    "north": (-1, 0), "south": (1, 0), "east": (0, 1), "west": (0, -1),
    "northeast": (-1, 1), "northwest": (-1, -1), "southeast": (1, 1), "southwest": (1, -1),
}
"""Unit offsets ``(d_row, d_col)``; row 0 is the north."""
DISTANCES: dict[str, int] = {"just": 1, "a block": 1, "two blocks": 2, "three blocks": 3}
"""Distance words of a direction reference and the number of cells they mean."""
_DIAGONAL_WORDS = ("just", "a block")
SPOTS = ("the spot", "the place")
"""The nouns of a coordinate or direction reference: "the spot at row 2, column 5"."""

HELD_OUT: dict[str, frozenset[str]] = {
    "hedges": frozenset({"not sure, but ", "apparently, "}),
    "fillers": frozenset({"um, ", "look, "}),
    "connectors": frozenset({"plus, ", "besides that, "}),
    "attention": frozenset({"Wait, robot!", "Hey you, the robot!"}),
    "who": frozenset({"a person", "a neighbour of mine"}),
    "spots": frozenset({"the place"}),
    "distances": frozenset({"a block"}),
}
"""The test members of each list of words (the rest are train); templates carry their own `split`."""


@dataclass(frozen=True)
class Wording:
    """The words of one of `PHRASINGS`, each list in its order of the full list. `templates`
    maps a category to its ``(index in TEMPLATES[category], Template)`` pairs."""

    templates: Mapping[str, tuple[tuple[int, Template], ...]]
    hedges: tuple[str, ...]
    fillers: tuple[str, ...]
    connectors: tuple[str, ...]
    attention: tuple[str, ...]
    who: tuple[str, ...]
    spots: tuple[str, ...]
    distances: Mapping[str, int]


def _in_split(phrasing: str, split: str) -> bool:
    return phrasing == "all" or split == phrasing


def _wording(phrasing: str) -> Wording:
    def pick(kind: str, words: Iterable[str]) -> tuple[str, ...]:
        return tuple(w for w in words if _in_split(phrasing, "test" if w in HELD_OUT[kind] else "train"))

    return Wording(
        templates={c: tuple((i, t) for i, t in enumerate(ts) if _in_split(phrasing, t.split))
                   for c, ts in TEMPLATES.items()},
        hedges=pick("hedges", HEDGES), fillers=pick("fillers", FILLERS), connectors=pick("connectors", CONNECTORS),
        attention=pick("attention", ATTENTION), who=pick("who", WHO), spots=pick("spots", SPOTS),
        distances={w: k for w, k in DISTANCES.items() if w in pick("distances", DISTANCES)},
    )


_WORDINGS = {p: _wording(p) for p in PHRASINGS}


def check_references(value: Any) -> tuple[str, ...] | None:
    """`value` as a tuple of reference kinds (`REFERENCE_KINDS`), None for every kind; else a ValueError."""
    if value is None:
        return None
    if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"references must be a non-empty list drawn from {list(REFERENCE_KINDS)}, got {value!r}")
    for v in value:
        if v not in REFERENCE_KINDS:
            raise ValueError(f"references: unknown kind {v!r}; kinds are {', '.join(REFERENCE_KINDS)}")
    return tuple(value)


def check_phrasing(phrasing: Any) -> str:
    """`phrasing` if it is one of `PHRASINGS`; a ValueError naming them otherwise."""
    return check_choice("phrasing", phrasing, PHRASINGS)


def wording(phrasing: str = "all") -> Wording:
    """The words of `phrasing` (``"train"``, ``"test"`` or ``"all"``)."""
    return _WORDINGS[check_phrasing(phrasing)]


def alias_split(alias: str) -> str:
    """``"test"`` for a held-out alias (``crc32`` of its lower-case text is 7, 8 or 9 modulo 10),
    else ``"train"``: the same split on every map."""
    return "test" if zlib.crc32(alias.lower().encode()) % 10 >= 7 else "train"

HAZARD_NOUNS: dict[str, tuple[str, str]] = {
    "fire": ("a fire", "the fire"),
    "smoke": ("heavy smoke", "the smoke"),
    "collapse": ("a collapsed building", "the collapse"),
    "flood": ("flooding", "the flooding"),
    "gas": ("a gas leak", "the gas leak"),
    "restricted": ("a restricted zone", "the restricted zone"),
    "heat": ("intense heat", "the heat"),
}
SAFE_NOUNS: dict[str, tuple[str, str]] = {
    "safe area": ("a safe area", "the safe area"),
    "shelter": ("a shelter", "the shelter"),
    "access route": ("an access route", "the access route"),
    "water source": ("a water source", "the water source"),
    "high ground": ("high ground", "the high ground"),
}


@dataclass(frozen=True)
class Reference:
    """How a sentence names a cell: `how` (one of `REFERENCE_KINDS`), the `cell` meant, the
    noun phrase `np` ("the bank"), the locative `at` ("at the bank"), the literal `mention`
    ("bank", "row 2, column 5", "just north of the bank"), the landmark `location` when the
    reference names the cell's own landmark, and for ``direction`` the `anchor` landmark and
    `offset`."""

    how: str
    cell: Cell
    np: str
    at: str
    mention: str
    location: str | None = None
    anchor: str | None = None
    offset: Cell | None = None


@dataclass(frozen=True)
class Sentence:
    """One spoken sentence and the fact it expresses. `template` is the index in
    ``TEMPLATES[category]`` (None for a scenario's verbatim ``report``)."""

    text: str
    fact: dict
    template: int | None = None
    reference: Reference | None = None


# -- helpers -------------------------------------------------------------------------------

def printable(text: str) -> bool:
    """True when every character of `text` is in `string.printable` (the Text space's charset)."""
    return _PRINTABLE.issuperset(text)


def clean(text: Any, limit: int | None = None) -> str:
    """`text` with every non-printable character removed (and whitespace runs made single
    spaces when it spans several lines), cut to `limit` characters."""
    text = "" if text is None else str(text)
    text = "".join(c for c in text if c in _PRINTABLE)
    if any(c in text for c in "\n\r\t\x0b\x0c"):
        text = " ".join(text.split())
    return text[:limit] if limit is not None else text


def with_article(name: str) -> str:
    """"the bank" for "bank"; names that already start with "the" or with a capital (proper
    nouns) are left alone."""
    if name[:4].lower() == "the " or name[:1].isupper():
        return name
    return f"the {name}"


def indefinite(noun: str) -> str:
    return f"{'an' if noun[:1].lower() in 'aeiou' else 'a'} {noun}"


def kind_of(scenario: Any, category: str, cell: Sequence[int]) -> str:
    """The kind of hazard or safe place on a cell ("fire", "shelter", ...), from the ground
    truth; "fire" / "safe area" when the cell has none of that category."""
    cell = tuple(cell)
    if scenario is not None and category in ("hazard", "poi"):
        pool = scenario.hazards if category == "hazard" else scenario.safe_places
        for item in pool:
            if item.cell == cell:
                return item.kind
    return "fire" if category == "hazard" else "safe area"


def kind_phrases(category: str, kind: str) -> tuple[str, str]:
    """("a fire", "the fire") for a hazard or safe-place kind."""
    table = HAZARD_NOUNS if category == "hazard" else SAFE_NOUNS
    if kind in table:
        return table[kind]
    kind = clean(kind) or ("danger" if category == "hazard" else "safe area")
    return indefinite(kind), f"the {kind}"


def place_name(scenario: Any, cell: Sequence[int], location: str | None) -> str:
    """How to refer to a cell plainly: its landmark's name, else "row R, column C"."""
    if location:
        return location
    name = scenario.landmark_at(tuple(cell)) if scenario is not None else None
    return name or coords_text(cell)


def coords_text(cell: Sequence[int]) -> str:
    return f"row {int(cell[0])}, column {int(cell[1])}"


def _landmarks(scenario: Any) -> list[Any]:
    if scenario is None:
        return []
    return [lm for lm in scenario.landmarks.values() if printable(lm.name) and lm.name.strip()]


def direction_words(offset: Cell, phrasing: str = "all") -> list[tuple[str, str]]:
    """Every (distance words, direction) pair of `phrasing` that means `offset`, e.g. (-2, 0) ->
    [("two blocks", "north")]."""
    out = []
    distances = wording(phrasing).distances
    for d, (ur, uc) in DIRECTIONS.items():
        diagonal = ur != 0 and uc != 0
        for words, k in distances.items():
            if diagonal and words not in _DIAGONAL_WORDS:
                continue
            if (ur * k, uc * k) == tuple(offset):
                out.append((words, d))
    return out


def references(scenario: Any, cell: Sequence[int], phrasing: str = "all") -> list[Reference]:
    """Every way of `phrasing` to refer to `cell` (the coordinates always among them)."""
    cell = (int(cell[0]), int(cell[1]))
    spots = wording(phrasing).spots
    out: list[Reference] = []
    own = scenario.landmark_at(cell) if scenario is not None else None
    lms = _landmarks(scenario)
    for lm in lms:
        if lm.name == own:
            np_ = with_article(lm.name)
            out.append(Reference("name", cell, np_, f"at {np_}", lm.name, location=lm.name))
            for alias in lm.aliases:
                if printable(alias) and alias.strip() and _in_split(phrasing, alias_split(alias)):
                    np_ = with_article(alias)
                    out.append(Reference("alias", cell, np_, f"at {np_}", alias, location=lm.name))
    for spot in spots:
        c = coords_text(cell)
        out.append(Reference("coords", cell, f"{spot} at {c}", f"at {c}", c))
    for lm in lms:
        if lm.cell == cell:
            continue
        offset = (cell[0] - lm.cell[0], cell[1] - lm.cell[1])
        for words, d in direction_words(offset, phrasing):
            at = f"{words} {d} of {with_article(lm.name)}"
            for spot in spots:
                out.append(Reference("direction", cell, f"{spot} {at}", at, at, anchor=lm.name, offset=offset))
    return out


REFERENCE_WEIGHTS = {"name": 0.55, "alias": 0.15, "coords": 0.15, "direction": 0.15}
"""How often each kind of reference is chosen (renormalised over the kinds available)."""


def refer(scenario: Any, cell: Sequence[int], rng: Any, allowed: Iterable[str] | None = None,
          phrasing: str = "all") -> Reference:
    """One reference of `phrasing` to `cell`, drawn with `REFERENCE_WEIGHTS` among the `allowed`
    kinds that exist for it; the coordinates when none does."""
    allowed = tuple(REFERENCE_KINDS if allowed is None else allowed)
    kinds, probs, by_kind = _reference_pools(scenario, (int(cell[0]), int(cell[1])), allowed, check_phrasing(phrasing))
    pool = by_kind[kinds[_pick_weighted(rng, probs)]]
    return pool[int(rng.integers(len(pool)))]


_POOLS: dict[int, tuple[Any, dict]] = {}  # id(scenario) -> (weak reference, {(cell, allowed, phrasing): pools})


def _reference_pools(scenario: Any, cell: Cell, allowed: tuple[str, ...], phrasing: str) -> tuple[list, list, dict]:
    """The kinds of reference of `phrasing` to `cell` among `allowed`, their probabilities and
    the references of each kind; computed once per (scenario, cell, allowed, phrasing), as
    informants speak every episode."""
    entry = _POOLS.get(id(scenario)) if scenario is not None else None
    if scenario is not None and (entry is None or entry[0]() is not scenario):
        entry = _POOLS[id(scenario)] = (weakref.ref(scenario), {})
    key = (cell, allowed, phrasing)
    if entry is not None and key in entry[1]:
        return entry[1][key]
    options = references(scenario, cell, phrasing)
    by_kind: dict[str, list[Reference]] = {}
    for ref in options:
        if ref.how in allowed:
            by_kind.setdefault(ref.how, []).append(ref)
    if not by_kind:
        by_kind = {"coords": [r for r in options if r.how == "coords"]}
    kinds = [k for k in REFERENCE_KINDS if k in by_kind]
    weights = [REFERENCE_WEIGHTS[k] for k in kinds]
    total = sum(weights)
    pools = (kinds, [w / total for w in weights], by_kind)
    if entry is not None:
        entry[1][key] = pools
    return pools


def _pick_weighted(rng: Any, probs: Sequence[float]) -> int:
    u, acc = float(rng.random()), 0.0
    for i, p in enumerate(probs):
        acc += p
        if u < acc:
            return i
    return len(probs) - 1


def _choice(rng: Any, seq: Sequence[str]) -> str:
    return seq[int(rng.integers(len(seq)))]


def _capitalize(text: str) -> str:
    return text[:1].upper() + text[1:]


def sentence(scenario: Any, category: str, cell: Sequence[int], rng: Any, *, first: bool = True,
             references_allowed: Iterable[str] | None = None, fillers: float = 0.25, hedges: float = 0.2,
             connectors: float = 0.3, kind: str | None = None, phrasing: str = "all") -> Sentence:
    """One sentence expressing "`category` at `cell`" in the words of `phrasing`, and the fact
    it expresses.

    The kind of hazard or safe place comes from the ground truth at `cell` unless `kind` is
    given. A connector (not on the `first` sentence), else a filler, then a hedge (declarative
    templates only) are added with their probabilities."""
    if category not in TEMPLATES:
        raise ValueError(f"no templates for category {category!r}; categories: {', '.join(TEMPLATES)}")
    words = wording(phrasing)
    cell = (int(cell[0]), int(cell[1]))
    templates = words.templates[category]
    index, template = templates[int(rng.integers(len(templates)))]
    ref = refer(scenario, cell, rng, references_allowed, phrasing)
    a_kind, the_kind = kind_phrases(category, kind or kind_of(scenario, category, cell))
    body = template.text.format(a_kind=a_kind, the_kind=the_kind, who=_choice(rng, words.who), np=ref.np, at=ref.at)
    prefix = ""
    if not first and float(rng.random()) < connectors:
        prefix = _choice(rng, words.connectors)
    elif float(rng.random()) < fillers:
        prefix = _choice(rng, words.fillers)
    if template.declarative and float(rng.random()) < hedges:
        prefix += _choice(rng, words.hedges)
    text = _capitalize(prefix + body)
    fact = {"location": ref.location, "cell": list(cell), "category": category}
    return Sentence(text, fact, index, ref)


def call_out(rng: Any, phrasing: str = "all") -> str:
    """The opener of an unasked call-out ("Hey, over here!") in the words of `phrasing`."""
    return _choice(rng, wording(phrasing).attention)


def phrase(scenario: Any, fact: Any, rng: Any) -> str:
    """One sentence for a `Knowledge` fact: its own `report` when it has one, else a template
    with the place's name (or coordinates) and no extras."""
    if fact.report:
        return fact.report
    return sentence(scenario, fact.category, fact.cell, rng, references_allowed=("name",),
                    fillers=0.0, hedges=0.0, connectors=0.0).text


def mentions(text: str, scenario: Any, fact: dict) -> int | None:
    """Where (character offset) `text` first names the place of `fact` (its landmark's name or
    an alias as a whole word, case-insensitive, or its coordinates "row R, column C"); None when
    it does not."""
    cell = tuple(fact["cell"])
    names: list[str] = [coords_text(cell)]
    name = fact.get("location") or (scenario.landmark_at(cell) if scenario is not None else None)
    if name and scenario is not None and name in scenario.landmarks:
        names += [name, *scenario.landmarks[name].aliases]
    elif name:
        names.append(name)
    best = None
    for n in names:
        m = re.search(r"(?<![A-Za-z0-9])" + re.escape(n) + r"(?![A-Za-z0-9])", text, re.IGNORECASE)
        if m and (best is None or m.start() < best):
            best = m.start()
    return best
