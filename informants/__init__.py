"""Informant scripts: civilians who speak to the SAR robot, and the plug-in point for new ones.

>>> import informants
>>> sorted(informants.available())[:4]
['decoy', 'human', 'late', 'liar']
>>> w = informants.create("witness", verbatim=False, proactive_radius=2)

Built-in kinds, one module each: `witness` (truthful), `unreliable` (wrong with probability
``p_wrong``), `liar` (systematically misleading), `decoy` (false versions of another seat's facts
about the same places), `late` (answers after ``k`` questions or ``t`` cycles after the first,
whichever comes first), `silent`, `replay` (a transcript file), `human` (a callback or standard
input) and `llm` (an Ollama model). Shared wording lives in `informants.phrasing`.

Write your own by subclassing `Informant` and decorating it with ``@informants.register("name")``,
or publish it from another distribution under the entry-point group ``sar_pz.informants``.
"""

from informants.base import CATEGORIES, MAX_UTTERANCE, Fact, Informant, InformantError
from informants.registry import ENTRY_POINT_GROUP, available, create, lookup, register

# Built-in kinds register themselves on import (none of them imports a heavy library).
from informants import silent as _silent  # noqa: E402,F401
from informants import witness as _witness  # noqa: E402,F401
from informants import unreliable as _unreliable  # noqa: E402,F401
from informants import liar as _liar  # noqa: E402,F401
from informants import late as _late  # noqa: E402,F401
from informants import decoy as _decoy  # noqa: E402,F401
from informants import replay as _replay  # noqa: E402,F401
from informants import human as _human  # noqa: E402,F401
from informants import llm as _llm  # noqa: E402,F401
from informants.phrasing import check_phrasing, check_references  # noqa: E402  (wording options)

__all__ = ["CATEGORIES", "ENTRY_POINT_GROUP", "MAX_UTTERANCE", "Fact", "Informant", "InformantError", "available",
           "check_phrasing", "check_references", "create", "lookup", "register"]
