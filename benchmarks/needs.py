"""How well the extractor hears a need said in real words, next to a place it knows.

    python benchmarks/needs.py [--quick] [--part tune|hold|both] [--json FILE] [--corpus CSV] [--show]

The labelled real messages (``sar_pz/bench/data/real/``) are few, and most of what the extractor still
misses on them is ways of saying a need that no batch has shown. The corpus has hundreds more
direct messages that name no place we could map. This stress test puts a known place next to
each of them, as a writer would ("I am in Carrefour. <message>" and "<message> We are in
Carrefour."), and asks whether the extractor makes that place a ``victim``:

* ``request`` messages (the corpus's ``request`` label): the place should become a victim place.
  The corpus's label is the truth, so a need asked only inside a question ("where can I find a
  tent?"), which our labelling rules give no fact, counts as a miss: 1.0 is not the ceiling.
* ``offer`` messages (Sandy's direct messages that are aid-related but no request: people
  offering goods, work or a car, as `sar_pz.language.train` reads them): the place should become
  a ``poi`` place (help on offer) and not a victim place. A bare list of goods offered ("canned
  food and non-perishables") is a miss.
* ``unrelated`` messages (``related`` = 0): any fact at the place is a false alarm. The corpus
  calls some needs unrelated ("I need a lot of help"), so 0 is not the floor either.

The figures compare versions of the extractor, not methods. The messages are split in two by a
hash of their id: ``tune`` (the rules may be written while reading its misses; ``--show``
prints only these) and ``hold`` (the held-out check). A first diagnostic, run before the halves
were drawn, printed 95 misses of the extractor of that time (commit ``e94cb03``), 51 of them
from what became the hold half: ``hold-unseen`` is the hold half without those
(`SEEN_BEFORE_SPLIT`), never printed. Every message of a labelled set (``messages.jsonl``,
``extra.jsonl``) is left out. The category head was trained on all the corpus's messages, both halves included
(their corpus labels, not these sentences), so what the head decides is tuned on both.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import random
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sar_pz.bench.extraction import REAL, REAL_EXTRA, extractors, load_set  # noqa: E402
from sar_pz.language.train import DEFAULT_DATA as CORPUS, is_offer  # noqa: E402

EVENT_MAP = {"haiti_earthquake": "real_haiti", "pakistan_floods": "real_pakistan", "usa_sandy": "real_sandy"}
PLACES = {"real_haiti": ("Carrefour", "Delmas 33", "Petionville", "Leogane", "Croix-des-Bouquets", "Jacmel"),
          "real_pakistan": ("Sukkur", "Thatta", "Jacobabad"),
          "real_sandy": ("Staten Island", "Red Hook", "Brooklyn")}
FORMS = {"before": "I am in {place}. {message}", "after": "{message} We are in {place}."}
KINDS = ("request", "offer", "unrelated")
# The hold half's messages that a first diagnostic printed (with the extractor of commit e94cb03)
# before the two halves were drawn: the ``hold-unseen`` rows leave them out.
SEEN_BEFORE_SPLIT = frozenset({"228", "508", "918", "1358", "1488", "1758", "2348", "2678", "2698", "2778",
    "3088", "3098", "3128", "3208", "3488", "3698", "3878", "4028", "4058", "4478", "4768", "4848", "5298",
    "5348", "5428", "5568", "5738", "6128", "6368", "6608", "6868", "6918", "7038", "7268", "7288", "7458",
    "7728", "7998", "8018", "8208", "8368", "8558", "8788", "8908", "9138", "9208", "10068", "10188",
    "10378", "10708", "10808"})


def part_of(message_id: str) -> str:
    """``tune`` or ``hold``: a property of the id, fixed before any result was computed."""
    h = int(hashlib.sha256(f"sar-pz-needs-v1:{message_id}".encode()).hexdigest()[:8], 16)
    return "tune" if h % 2 == 0 else "hold"


def load_cases(corpus: Path = CORPUS, parts: tuple[str, ...] = ("tune", "hold")) -> list[dict[str, Any]]:
    """One case per (message, form): the text, its map, the place put next to it, the kind."""
    labelled = {str(it["id"]) for path in (REAL, REAL_EXTRA) for it in load_set(path)}
    cases = []
    with open(corpus, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row.get("genre") != "direct" or row["id"] in labelled or row.get("event") not in EVENT_MAP:
                continue
            kind = ("request" if row.get("request") == "1" else "unrelated" if row.get("related") == "0"
                    else "offer" if is_offer(row) else None)
            part = part_of(row["id"])
            if kind is None or part not in parts:
                continue
            mp = EVENT_MAP[row["event"]]
            place = random.Random(row["id"]).choice(PLACES[mp])
            message = " ".join(row["message"].split())
            for form, pattern in FORMS.items():
                cases.append({"id": row["id"], "part": part, "kind": kind, "form": form, "map": mp,
                              "place": place, "message": message,
                              "text": pattern.format(place=place, message=message)})
    return cases


def run(quick: bool = False, parts: tuple[str, ...] = ("tune", "hold"), corpus: Path = CORPUS,
        show: bool = False) -> dict[str, Any]:
    t0 = time.perf_counter()
    cases = load_cases(corpus, parts)
    if quick:
        order = {m: i for i, m in enumerate(dict.fromkeys(c["id"] for c in cases))}
        cases = [c for c in cases if order[c["id"]] % 5 == 0]
    from sar_pz.language.text import normalize

    exs = extractors(maps={c["map"] for c in cases})
    cells = {}
    for mp, ex in exs.items():
        for place in PLACES[mp]:
            found = ex.matcher.find(normalize(place))
            if not found:
                raise RuntimeError(f"{place!r} is not a place of the {mp} map")
            cells[(mp, place)] = found[0].cell
    rows: dict[tuple[str, str, str], list[int]] = {}
    misses = []
    predicted = {}
    for mp, ex in exs.items():
        mine = [c for c in cases if c["map"] == mp]
        predicted.update(zip((id(c) for c in mine), ex.extract_many([c["text"] for c in mine])))
    for c in cases:
        facts = predicted[id(c)]
        cell = cells[(c["map"], c["place"])]
        at = {f["category"] for f in facts if tuple(f["cell"]) == tuple(cell)}
        good = {"request": "victim" in at, "offer": "poi" in at and "victim" not in at, "unrelated": not at}[c["kind"]]
        unseen = c["part"] == "hold" and c["id"] not in SEEN_BEFORE_SPLIT
        for part in (c["part"], "hold-unseen") if unseen else (c["part"],):
            r = rows.setdefault((part, c["kind"], c["form"]), [0, 0])
            r[0] += 1
            r[1] += good
        if show and not good and c["part"] == "tune":
            misses.append(f"{c['kind']:9s} {c['form']:6s} {sorted(at) or '-'}  {c['text']}")
    table = [{"part": p, "kind": k, "form": f, "n": n, "share": round(g / n, 3) if n else None}
             for (p, k, f), (n, g) in sorted(rows.items())]
    return {"rows": table, "misses": sorted(set(misses)), "cases": len(cases),
            "seconds": round(time.perf_counter() - t0, 1)}


def render(res: dict[str, Any]) -> str:
    lines = ["| part | messages | kind | form | share right |", "|---|---|---|---|---|"]
    for r in res["rows"]:
        what = {"request": "victim at the place", "offer": "poi, no victim, at the place",
                "unrelated": "no fact at the place"}[r["kind"]]
        lines.append(f"| {r['part']} | {r['n']} | {r['kind']} ({what}) | {r['form']} | {r['share']:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="every fifth message only")
    ap.add_argument("--part", default="both", choices=("tune", "hold", "both"))
    ap.add_argument("--corpus", default=str(CORPUS), help="the Disaster Response validation CSV")
    ap.add_argument("--json", help="write the result to this file")
    ap.add_argument("--show", action="store_true", help="print the tune part's wrong cases")
    a = ap.parse_args(argv)
    corpus = Path(a.corpus)
    if not corpus.is_file():
        print(f"needs.py: error: no corpus file at {corpus} (pass --corpus CSV)", file=sys.stderr)
        return 2
    parts = ("tune", "hold") if a.part == "both" else (a.part,)
    res = run(quick=a.quick, parts=parts, corpus=corpus, show=a.show)
    print(render(res))
    print(f"{res['cases']} cases in {res['seconds']} s")
    if a.show:
        print("\n".join(res["misses"]))
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
