"""The informant registry: `register`, `create`, `available`.

Kinds come from two places: classes decorated with ``@informants.register("name")``, and the
entry-point group ``sar_pz.informants`` of installed distributions (``name = "pkg.module:Class"``),
loaded on first use.
"""

from __future__ import annotations

from importlib import metadata
from typing import Any, Callable, TypeVar

from informants.base import Informant

ENTRY_POINT_GROUP = "sar_pz.informants"
_KINDS: dict[str, type[Informant]] = {}
T = TypeVar("T", bound=type[Informant])


def register(name: str) -> Callable[[T], T]:
    """Class decorator: make an `Informant` subclass available as kind `name`."""
    if not isinstance(name, str) or not name.strip():
        raise ValueError("an informant kind needs a non-empty name")

    def decorate(cls: T) -> T:
        if not (isinstance(cls, type) and issubclass(cls, Informant)):
            raise TypeError(f"@register({name!r}) needs a subclass of informants.Informant, got {cls!r}")
        existing = _KINDS.get(name)
        if existing is not None and existing is not cls:
            raise ValueError(f"informant kind {name!r} is already registered by {existing.__module__}.{existing.__name__}")
        _KINDS[name] = cls
        return cls

    return decorate


def _entry_points() -> dict[str, metadata.EntryPoint]:
    return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Every kind that `create` accepts: registered ones and installed entry points."""
    return sorted(set(_KINDS) | set(_entry_points()))


def lookup(name: str) -> type[Informant]:
    """The class of kind `name`; a `KeyError` that lists the known kinds otherwise."""
    if name in _KINDS:
        return _KINDS[name]
    ep = _entry_points().get(name)
    if ep is None:
        raise KeyError(f"unknown informant kind {name!r}; available: {', '.join(available())}")
    cls = ep.load()
    if not (isinstance(cls, type) and issubclass(cls, Informant)):
        raise TypeError(f"entry point {name!r} ({ep.value}) is not a subclass of informants.Informant")
    _KINDS[name] = cls
    return cls


def create(name: str, **params: Any) -> Informant:
    """A new informant of kind `name` with its parameters."""
    cls = lookup(name)
    try:
        return cls(**params)
    except TypeError as err:
        raise TypeError(f"informant kind {name!r}: bad parameters {params}: {err}") from None
    except ValueError as err:
        raise ValueError(f"informant kind {name!r}: {err}") from None
