"""The `Informant` base class: a civilian script that turns what it knows into words."""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

MAX_UTTERANCE = 2048
"""The longest utterance (characters) an informant may emit; the Text spaces use it."""
Fact = dict  # {"location": str | None, "cell": [row, col], "category": "hazard"|"victim"|"poi"|"clear"}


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
