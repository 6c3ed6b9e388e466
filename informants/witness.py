"""`witness`: a truthful informant that tells everything it knows when a robot asks."""

from __future__ import annotations

from typing import Any, Mapping

from informants.base import MAX_UTTERANCE, Informant
from informants.phrasing import phrase
from informants.registry import register


@register("witness")
class Witness(Informant):
    """Answers each question with every fact of its seat's knowledge, in order, one sentence a
    fact (the fact's own ``report`` wording when the scenario gives one). Silent when not asked."""

    def act(self, observation: Mapping[str, Any]) -> str:
        self.said = []
        if not observation["asked"].any() or self.seat is None:
            return ""
        sentences: list[str] = []
        length = -1
        for fact in self.seat.knows:
            sentence = phrase(self.scenario, fact, self.np_random)
            if length + 1 + len(sentence) > MAX_UTTERANCE:
                break
            sentences.append(sentence)
            length += 1 + len(sentence)
            self.said.append(fact.as_fact())
        return " ".join(sentences)
