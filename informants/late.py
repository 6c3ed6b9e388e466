"""`late`: a witness who takes its time.

Parameters: ``k`` (default 3) and ``t`` (default 0), plus those of `witness`.

* Questions are counted over the episode: every robot that asks in a cycle adds one.
* The informant is *ready* once it has been asked ``k`` times in all (the current question
  included) and the cycle (observation ``time``) is at least ``t``.
* Before it is ready it says nothing, but remembers that it was asked. At the first cycle where
  it is ready and has an unanswered question, it answers as a witness would, even if nobody
  asks in that cycle (a late answer). From then on it answers every question at once.
* With ``proactive_radius`` it also calls out to robots nearby, but only once ready.

So ``k=3`` answers the third question; ``k=1, t=5`` answers a question asked at cycle 2 at
cycle 5.
"""

from __future__ import annotations

from typing import Any, Mapping

from informants.base import asked_robots, check_int, now
from informants.registry import register
from informants.witness import Witness


@register("late")
class Late(Witness):
    """Silent until asked `k` times and until cycle `t`; then answers (see the module docstring)."""

    def __init__(self, k: int = 3, t: int = 0, **witness: Any) -> None:
        super().__init__(**witness)
        self.k = check_int("k", k, 1)
        self.t = check_int("t", t, 0)
        self.questions = 0
        self._pending: set[int] = set()

    def reset(self, seed: int | None = None) -> None:
        super().reset(seed)
        self.questions = 0
        self._pending = set()

    speaks_only_when_asked = False  # an early question is answered later, unasked

    def ready(self, observation: Mapping[str, Any]) -> bool:
        return self.questions >= self.k and (self.t == 0 or now(observation) >= self.t)

    def reason_to_speak(self, observation: Mapping[str, Any]) -> str | None:
        asked = asked_robots(observation)
        self.questions += len(asked)
        self._pending.update(asked)
        if not self.ready(observation):
            return None
        pending, self._pending = self._pending, set()
        return self._answer(pending, observation)
