"""`late`: a witness who takes its time.

Parameters: ``k`` (default 2) and ``t`` (default 5), plus those of `witness`.

* Questions are counted over the episode: every robot that asks in a cycle adds one.
* The informant is *ready* once it has been asked ``k`` times in all (the current question
  included) **or** once ``t`` cycles have passed since the first question, whichever comes
  first (``t=None``: only the count counts). Before any question it is never ready.
* Before it is ready it says nothing, but remembers who asked. At the first cycle where it is
  ready and has an unanswered question, it answers as a witness would, even if nobody asks in
  that cycle (a late answer). From then on it answers every question at once.
* With ``proactive_radius`` it also calls out to robots nearby, but only once ready.

So with the defaults, a robot that asks once (the paper's robot asks each informant once, at
its information point) is answered 5 cycles later, unasked; asking again before then gets the
answer at once. On the paper route the robot asks Z at cycle 13 and hears the answer at cycle
18 (``late`` answers in cycle 18, the robot reads it in its next observation)::

    informants.create("late")               # k=2, t=5
    informants.create("late", k=3, t=None)  # only the third question is answered
"""

from __future__ import annotations

from typing import Any, Mapping

from informants.base import asked_robots, check_int, now
from informants.registry import register
from informants.witness import Witness


@register("late")
class Late(Witness):
    """Silent until asked `k` times or `t` cycles after the first question; then answers (see
    the module docstring)."""

    def __init__(self, k: int = 2, t: int | None = 5, **witness: Any) -> None:
        super().__init__(**witness)
        self.k = check_int("k", k, 1)
        self.t = check_int("t", t, 0, allow_none=True)
        self.questions = 0
        self.first_asked: int | None = None
        self._pending: set[int] = set()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.questions = 0
        self.first_asked = None
        self._pending = set()

    speaks_only_when_asked = False  # an early question is answered later, unasked

    def ready(self, observation: Mapping[str, Any]) -> bool:
        if self.first_asked is None:
            return False
        waited = self.t is not None and now(observation) - self.first_asked >= self.t
        return self.questions >= self.k or waited

    def reason_to_speak(self, observation: Mapping[str, Any]) -> str | None:
        asked = asked_robots(observation)
        if asked and self.first_asked is None:
            self.first_asked = now(observation)
        self.questions += len(asked)
        self._pending.update(asked)
        if not self.ready(observation):
            return None
        pending, self._pending = self._pending, set()
        return self._answer(pending, observation)
