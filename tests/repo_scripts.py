"""Import a repository script (``benchmarks/``, ``examples/``: not part of the installed package) by its path."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent


def repo_script(name: str, folder: str = "benchmarks") -> ModuleType:
    """``<folder>/<name>.py`` as a module named ``<folder>_<name>`` (loaded once)."""
    key = f"{folder}_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, ROOT / folder / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]
