"""Import a repository script of ``benchmarks/`` (not part of the installed package) by its path."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

SCRIPTS = Path(__file__).resolve().parent.parent / "benchmarks"


def repo_script(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module named ``benchmarks_<name>`` (loaded once)."""
    key = f"benchmarks_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[key] = module
        spec.loader.exec_module(module)
    return sys.modules[key]
