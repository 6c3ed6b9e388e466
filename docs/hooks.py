"""MkDocs hook: ``<!-- docstring: module.path -->`` in a page becomes that module's docstring,
converted to markdown (`sar_pz.docstrings.to_markdown`), so the environment's card is written
once, in `sar_pz/world.py` and `sar_pz/env.py`."""

from __future__ import annotations

import importlib
import re

from sar_pz.docstrings import to_markdown

MARKER = re.compile(r"<!-- docstring: ([\w.]+) -->")


def on_page_markdown(markdown: str, **kwargs) -> str:
    return MARKER.sub(lambda m: to_markdown(importlib.import_module(m.group(1)).__doc__ or ""), markdown)
