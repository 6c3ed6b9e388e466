"""JSON for benchmark results: NumPy scalars become Python numbers, NaN and infinities `null`."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any


def json_safe(x: Any) -> Any:
    """`x` with every NumPy scalar turned into a Python number, non-finite floats into None and
    dict keys into strings, so `json.dumps` takes it and the output is valid JSON."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if hasattr(x, "item") and callable(x.item):  # numpy scalars
        return json_safe(x.item())
    return x


def write_json(path: str | os.PathLike, doc: Any) -> None:
    """Write `doc` to `path` as indented, valid JSON (`json_safe`), making its folder first."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(json_safe(doc), indent=2) + "\n")
