"""Informant scripts: civilians who speak to the SAR robot, and the plug-in point for new ones.

>>> import informants
>>> sorted(informants.available())[:2]
['silent', 'witness']
>>> w = informants.create("witness")

Write your own by subclassing `Informant` and decorating it with ``@informants.register("name")``,
or publish it from another distribution under the entry-point group ``sar_pz.informants``.
"""

from informants.base import MAX_UTTERANCE, Fact, Informant
from informants.registry import ENTRY_POINT_GROUP, available, create, lookup, register

# Built-in kinds register themselves on import.
from informants import silent as _silent  # noqa: E402,F401
from informants import witness as _witness  # noqa: E402,F401

__all__ = ["ENTRY_POINT_GROUP", "MAX_UTTERANCE", "Fact", "Informant", "available", "create", "lookup", "register"]
