"""The project's module docstrings as markdown, for the docs site.

The docstrings of `sar_pz.world` and `sar_pz.env` are the environment's specification, written
in a plain-text form: paragraphs, then sections (a heading line, its body indented by four
spaces), inline ````code````, bullets and reStructuredText simple tables (``===`` rules). This
turns that form into markdown: each section a ``###`` heading, tables as markdown tables.
"""

from __future__ import annotations

import re
import textwrap

_RULE = re.compile(r"^=+(\s+=+)+\s*$")


def _inline(text: str) -> str:
    return re.sub(r"``(.+?)``", r"`\1`", text)


def _columns(rule: str) -> list[tuple[int, int | None]]:
    spans = [(m.start(), m.end()) for m in re.finditer(r"=+", rule)]
    return [(start, spans[i + 1][0] if i + 1 < len(spans) else None) for i, (start, _) in enumerate(spans)]


def _table(lines: list[str]) -> list[str]:
    """A reST simple table (rule, header, rule, rows, rule) as markdown; a row whose first cell is
    empty continues the row above."""
    cols = _columns(lines[0])
    cut = lambda line: [line[a:b].strip() for a, b in cols]  # noqa: E731
    header, rows = cut(lines[1]), []
    for line in lines[3:]:
        if _RULE.match(line) or not line.strip():
            continue
        cells = cut(line)
        if rows and not cells[0]:
            rows[-1] = [f"{old} {new}".strip() for old, new in zip(rows[-1], cells)]
        else:
            rows.append(cells)
    fmt = lambda cells: "| " + " | ".join(_inline(c) for c in cells) + " |"  # noqa: E731
    return [fmt(header), "|" + "---|" * len(cols), *map(fmt, rows)]


def _body(lines: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(lines):
        if _RULE.match(lines[i]):
            j = i + 1
            rules = 1
            while j < len(lines) and rules < 3:
                rules += bool(_RULE.match(lines[j]))
                j += 1
            out += [""] + _table(lines[i:j]) + [""]
            i = j
            continue
        line = lines[i]
        if line.lstrip().startswith(("* ", "- ")) and out and out[-1].strip() and not out[-1].lstrip().startswith(("* ", "- ")):
            out.append("")
        out.append(_inline(line))
        i += 1
    return out


def to_markdown(doc: str, level: int = 3) -> str:
    """Markdown for a docstring in the form above; section headings at `level`."""
    lines = textwrap.dedent(doc).strip("\n").splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip() and not line.startswith(" ") and nxt.startswith("    "):
            j = i + 1
            while j < len(lines) and (lines[j].startswith("    ") or not lines[j].strip()):
                j += 1
            body = textwrap.dedent("\n".join(lines[i + 1:j])).splitlines()
            out += ["", "#" * level + " " + _inline(line.strip()), ""] + _body(body) + [""]
            i = j
            continue
        out.append(_inline(line))
        i += 1
    return re.sub(r"\n{3,}", "\n\n", "\n".join(out)).strip() + "\n"
