"""Scenarios: the `Scenario` type, loading (built-in name, JSON path, or object), validation and
procedural generation.

>>> from sar_pz import scenarios
>>> s = scenarios.load("paper")
>>> s.rows, s.cols, s.info_order
(7, 7, ('X', 'Y', 'Z'))
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Union

from sar_pz.scenarios.generate import generate
from sar_pz.scenarios.model import (
    FORMAT,
    INFO_TYPES,
    Cell,
    Hazard,
    InformantSeat,
    Knowledge,
    Landmark,
    RewardTable,
    SafePlace,
    Scenario,
    ScenarioError,
    shortest_path,
)

__all__ = [
    "FORMAT", "INFO_TYPES", "Cell", "Hazard", "InformantSeat", "Knowledge", "Landmark", "RewardTable",
    "SafePlace", "Scenario", "ScenarioError", "builtin_names", "generate", "load", "load_file",
    "shortest_path", "ScenarioLike", "as_json",
]

ScenarioLike = Union[str, os.PathLike, Scenario, dict]
_BUILTIN_DIR = Path(__file__).parent
MAX_FILE_BYTES = 16 * 1024 * 1024


def builtin_names() -> list[str]:
    """Names of the scenarios shipped with sar-pz."""
    return sorted(p.stem for p in _BUILTIN_DIR.glob("*.json"))


def load_file(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario JSON file; every failure is a `ScenarioError`."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise ScenarioError("file", f"{p} is {size} bytes, more than the {MAX_FILE_BYTES} allowed")
        raw = p.read_bytes()
    except OSError as err:
        raise ScenarioError("file", f"cannot read {p}: {err.strerror or err}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ScenarioError("file", f"{p} is not UTF-8 text") from None
    if not text.strip():
        raise ScenarioError("file", f"{p} is empty")
    try:
        data = json.loads(text)
    except RecursionError:
        raise ScenarioError("file", f"{p} is nested too deeply") from None
    except json.JSONDecodeError as err:
        raise ScenarioError("file", f"{p} is not valid JSON: {err.msg} at line {err.lineno} column {err.colno}") from None
    except ValueError as err:  # e.g. an integer too long to convert
        raise ScenarioError("file", f"{p} is not usable JSON: {err}") from None
    try:
        return Scenario.from_dict(data)
    except RecursionError:
        raise ScenarioError("file", f"{p} is nested too deeply") from None


def load(spec: ScenarioLike = "paper") -> Scenario:
    """A `Scenario` from a built-in name (``"paper"``), a path to a JSON file, a dict, or a
    `Scenario` (returned as is)."""
    if isinstance(spec, Scenario):
        return spec
    if isinstance(spec, dict):
        return Scenario.from_dict(spec)
    if isinstance(spec, (str, os.PathLike)):
        name = os.fspath(spec)
        if name in builtin_names():
            return load_file(_BUILTIN_DIR / f"{name}.json")
        if os.path.exists(name) or name.endswith(".json") or os.sep in name:
            return load_file(name)
        raise ScenarioError("scenario", f"{name!r} is neither a built-in ({', '.join(builtin_names())}) nor a file")
    raise ScenarioError("scenario", f"expected a name, a path or a Scenario, not {type(spec).__name__}")


def as_json(scenario: Scenario) -> str:
    """The scenario as pretty JSON text in the documented format."""
    return json.dumps(scenario.to_dict(), indent=2)
