"""`human`: a person speaks for the seat, through a callback or by typing.

Parameters

* ``callback`` (optional): ``callable(observation) -> str`` (or ``None`` for silence, or a pair
  ``(text, facts)`` to also declare what the text expresses). Given, it is called instead of
  reading a stream.
* ``stream`` (optional): where lines are read from, one line per turn (default: ``sys.stdin``
  at the time of the turn). When the stream is a terminal a short prompt (cycle, who asked, what
  the seat knows) is written to standard error first.
* ``when``: ``"asked"`` (default): the person is consulted only in cycles where a robot asked;
  ``"always"``: every cycle.

The text is stripped of its line end and of any character outside the Text space's printable
set, and cut to `MAX_UTTERANCE`. End of input, or a line reading ``quit`` (any case), silences
the informant for good, resets included. `said` is ``[]`` (what a person means is unknown)
unless the callback returns ``(text, facts)``.
"""

from __future__ import annotations

import sys
from typing import Any, Callable, Mapping, TextIO

from informants.base import MAX_UTTERANCE, Informant, asked_robots, check_choice, now
from informants.phrasing import clean, place_name
from informants.registry import register


@register("human")
class Human(Informant):
    """The utterance comes from a person (see the module docstring)."""

    def __init__(self, callback: Callable[[Mapping[str, Any]], Any] | None = None, stream: TextIO | None = None,
                 when: str = "asked") -> None:
        super().__init__()
        if callback is not None and not callable(callback):
            raise ValueError(f"callback must be callable, got {callback!r}")
        if stream is not None and not hasattr(stream, "readline"):
            raise ValueError(f"stream must have a readline() method, got {stream!r}")
        self.callback = callback
        self.stream = stream
        self.when = check_choice("when", when, ("asked", "always"))
        self.quit = False

    @property
    def speaks_only_when_asked(self) -> bool:
        return self.when == "asked"

    def act(self, observation: Mapping[str, Any]) -> str:
        self.said = []
        if self.quit:
            return ""
        asked = asked_robots(observation)
        if self.when == "asked" and not asked:
            return ""
        if self.callback is not None:
            reply = self.callback(observation)
            facts = None
            if isinstance(reply, tuple) and len(reply) == 2:
                reply, facts = reply
            text = clean(reply, MAX_UTTERANCE).strip()
            if text and facts:
                self.said = [dict(f) for f in facts]
            return text
        stream = self.stream if self.stream is not None else sys.stdin
        if _isatty(stream):
            sys.stderr.write(self._prompt(observation, asked))
            sys.stderr.flush()
        line = stream.readline()
        if not line or line.strip().lower() == "quit":
            self.quit = True
            return ""
        return clean(line.rstrip("\r\n"), MAX_UTTERANCE).strip()

    def _prompt(self, observation: Mapping[str, Any], asked: list[int]) -> str:
        who = ", ".join(f"robot_{i}" for i in asked) or "nobody"
        seat = f"informant_{self.seat_index}" if self.seat_index is not None else "informant"
        lines = [f"[{seat}, cycle {now(observation)}] asked by: {who}"]
        if self.seat is not None and self.seat.knows:
            known = "; ".join(f"{k.category} at {place_name(self.scenario, k.cell, k.location)}" for k in self.seat.knows)
            lines.append(f"  you know: {known}")
        lines.append("  say something (empty line: silence, 'quit': stop talking) > ")
        return "\n".join(lines)


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False
