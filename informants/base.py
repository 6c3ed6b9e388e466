"""The `Informant` base class: a civilian script that turns what it knows into words."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

MAX_UTTERANCE = 2048
"""The longest utterance (characters) an informant may emit; the Text spaces use it."""
Fact = dict  # {"location": str | None, "cell": [row, col], "category": "hazard"|"victim"|"poi"|"clear"}
CATEGORIES = ("hazard", "victim", "poi", "clear")
"""Fact categories: a hazard, a victim, a safe place or route (``poi``), and ``clear`` (a
retraction: no hazard and nobody left on that cell)."""


class InformantError(RuntimeError):
    """An informant cannot produce its utterance (e.g. its language model cannot be reached)."""


class Informant:
    """A scripted civilian holding one informant seat.

    Subclasses override `act`; the rest has working defaults:

    * `reset(seed)` reseeds `np_random` and clears `said`.
    * `act(observation) -> str` returns the utterance for this cycle (``""`` is silence).
      `observation` is the seat's numeric observation (see `sar_pz.env`): what it knows
      (``hazards``, ``victims``, ``safe_places``: 0/1 grids), ``asked`` (which robots asked it
      this cycle), ``time``, its ``position`` and the ``robot_positions``.
    * `said`: the facts its last utterance literally expresses (``[]`` by default), so that
      extraction and trust can be scored against what was really said.

    The env calls `attach(scenario, seat_index)` before the first `reset`, which gives the
    script the gazetteer (`scenario.landmarks`) and its seat (`seat`, including `seat.knows`).
    """

    speaks_only_when_asked: bool = False
    """True when `act` is silent (and says nothing) in every cycle in which no robot asked: the
    scripted-informant wrapper then skips the call (a pure speed-up; the result is the same).
    Subclasses that can only answer questions set it."""

    def __init__(self) -> None:
        """Subclasses that take parameters declare them in their own `__init__` (so that an
        unknown parameter is an error) and call ``super().__init__()``."""
        self.said: list[Fact] = []
        self.scenario: Any = None
        self.seat: Any = None
        self.seat_index: int | None = None
        self._seed: int | None = None
        self._rng: np.random.Generator | None = None

    def attach(self, scenario: Any, seat_index: int) -> None:
        """Bind the script to a scenario and one of its informant seats."""
        self.scenario = scenario
        self.seat_index = seat_index
        self.seat = scenario.informants[seat_index]

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; the same seed gives the same utterances."""
        self._seed, self._rng = seed, None
        self.said = []

    @property
    def np_random(self) -> np.random.Generator:
        """The script's random generator, seeded by `reset` (made on first use)."""
        if self._rng is None:
            self._rng = np.random.default_rng(self._seed)
        return self._rng

    def act(self, observation: Mapping[str, Any]) -> str:
        """The utterance for this cycle; the base informant says nothing."""
        self.said = []
        return ""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(seat={self.seat_index})"


# -- parameter checks shared by the built-in kinds (each raises a one-line ValueError) ---------

def check_probability(name: str, value: Any) -> float:
    """`value` as a float in [0, 1]."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not 0 <= float(value) <= 1:
        raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
    return float(value)


def check_int(name: str, value: Any, low: int = 0, allow_none: bool = False) -> int | None:
    """`value` as an int >= `low` (or None when allowed)."""
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        extra = " or null" if allow_none else ""
        raise ValueError(f"{name} must be an integer >= {low}{extra}, got {value!r}")
    return int(value)


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}, got {value!r}")
    return value


def check_number(name: str, value: Any, low: float = 0.0, strict: bool = True) -> float:
    """`value` as a finite float > `low` (>= when not `strict`)."""
    ok = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating)) \
        and np.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        raise ValueError(f"{name} must be a number {'>' if strict else '>='} {low:g}, got {value!r}")
    return float(value)


def asked_robots(observation: Mapping[str, Any]) -> list[int]:
    """Indices of the robots that asked this cycle."""
    asked = np.asarray(observation["asked"])
    if not asked.any():  # the common case, kept cheap: this runs for every informant every cycle
        return []
    return [int(i) for i in np.flatnonzero(asked)]


def now(observation: Mapping[str, Any]) -> int:
    """The cycle the observation was made at (0 when the observation has no ``time``)."""
    try:
        return int(np.asarray(observation["time"]).reshape(-1)[0])
    except (KeyError, IndexError):
        return 0
