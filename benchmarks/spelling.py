"""How well the extractor still finds a place when the place is misspelled.

    python benchmarks/spelling.py [--quick] [--seed N] [--json FILE] [--corpus CSV] [--show]

Real messages write place names in many ways: typos, Kreyol spellings, words glued together.
This stress test takes the real messages the extractor was tuned on (``train`` and ``dev`` of
``sar_pz/bench/data/real/messages.jsonl``, and ``extra.jsonl``; the ``test`` part is never loaded).
For every gold fact it finds unperturbed, it misspells the longest word (5+ letters) of the
place as the message writes it, once for each kind of error below, and checks whether the fact
is still found. It also counts the wrong facts that the misspelling adds.

Kinds of error (one edit each, at a random letter; ``--seed`` picks them):

* ``delete``: a letter dropped; ``double``: a letter doubled; ``undouble``: every double letter
  made single; ``swap``: two letters swapped; ``vowel``: a vowel changed; ``cut``: the last letter
  dropped (words of 6+ letters);
* ``kreyol``: French spelling written the Kreyol way (qu, hard c -> k; oi -> wa; eau, au -> o;
  ph -> f; ille -> iy; a final e, s or t dropped).

False alarms (``--corpus CSV``, by default the corpus file in the repository's ``data/disaster_response/``
when it is there): the same matcher on the Haiti map over every message of the Disaster Response
validation split that no labelled set holds (news and direct messages, no gold): how many place
mentions each rule finds, and (``--show``) the typo matches themselves, to be read by eye.

The ``extra`` part is reported apart: the one-typo and sound-alike rules of the place matcher
were written while looking at the ``train+dev`` part's failures only, so ``extra`` is the
held-out check of those rules (its messages are still tuning data for the rest of the
extractor).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import sys
import time
from collections import defaultdict
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sar_pz.bench.extraction import TUNED_ONLY, extractors, load_sets, pairs  # noqa: E402
from sar_pz.language.train import DEFAULT_DATA  # noqa: E402

KINDS = ("delete", "double", "undouble", "swap", "vowel", "cut", "kreyol")
_GENERIC = {"street", "avenue", "route", "church", "market", "hospital", "road", "boulevard"}
_KREYOL = (("qu", "k"), ("ca", "ka"), ("co", "ko"), ("cu", "ku"), ("oi", "wa"), ("eau", "o"), ("au", "o"),
           ("ph", "f"), ("ille", "iy"))


def misspellings(word: str, rng: random.Random) -> dict[str, str]:
    """One misspelling of `word` (5+ letters) per kind that applies to it."""
    out: dict[str, str] = {}
    i = rng.randrange(1, len(word) - 1)
    out["delete"] = word[:i] + word[i + 1:]
    out["double"] = word[:i] + word[i] + word[i:]
    single = re.sub(r"(.)\1", r"\1", word)
    if single != word:
        out["undouble"] = single
    j = rng.randrange(1, len(word) - 2)
    out["swap"] = word[:j] + word[j + 1] + word[j] + word[j + 2:]
    vowels = [k for k, c in enumerate(word) if c in "aeiou" and k > 0]
    if vowels:
        k = rng.choice(vowels)
        out["vowel"] = word[:k] + rng.choice([v for v in "aeiou" if v != word[k]]) + word[k + 1:]
    if len(word) > 5:
        out["cut"] = word[:-1]
    kreyol = word
    for a, b in _KREYOL:
        kreyol = kreyol.replace(a, b)
    kreyol = re.sub(r"(?<=[a-z])[est]$", "", kreyol)
    if kreyol != word:
        out["kreyol"] = kreyol
    return {k: v for k, v in out.items() if v != word}


def run(quick: bool = False, seed: int = 2026) -> dict[str, Any]:
    """Retention of the found gold facts under each kind of misspelling, per part."""
    from sar_pz.language.text import normalize

    t0 = time.perf_counter()
    sets = load_sets((TUNED_ONLY,))
    parts = {"train+dev": sets["real_tuned"], "extra": sets["real_extra"]}
    if quick:
        parts = {name: items[:20] for name, items in parts.items()}
    assert all(it["split"] != "test" for items in parts.values() for it in items)
    exs = extractors(maps={it["map"] for items in parts.values() for it in items})
    rng = random.Random(seed)
    result: dict[str, Any] = {"seed": seed, "quick": quick, "parts": {}}
    for part, items in parts.items():
        tally: dict[str, list[int]] = defaultdict(lambda: [0, 0, 0])  # cases, still found, wrong facts added
        for it in items:
            ex, text, gold = exs[it["map"]], normalize(it["text"]), pairs(it["facts"])
            before = pairs(ex.extract(text))
            mentions = ex.matcher.find(text)
            for fact in sorted(gold & before):
                m = next((m for m in mentions if m.cell == fact[:2]), None)
                if m is None:
                    continue
                start = m.anchor_start if m.anchor_start >= 0 else m.start
                words = [w for w in re.finditer(r"[a-z]{5,}", text[start:m.end]) if w.group() not in _GENERIC]
                if not words:
                    continue
                w = max(words, key=lambda w: len(w.group()))
                a, b = start + w.start(), start + w.end()
                for kind, wrong in misspellings(w.group(), rng).items():
                    after = pairs(ex.extract(text[:a] + wrong + text[b:]))
                    row = tally[kind]
                    row[0] += 1
                    row[1] += fact in after
                    row[2] += max(0, len(after - gold) - len(before - gold))
        total = [sum(r[i] for r in tally.values()) for i in range(3)]
        result["parts"][part] = {
            "messages": len(items), "cases": total[0],
            "retained": round(total[1] / total[0], 4) if total[0] else None, "wrong_facts_added": total[2],
            "kinds": {k: {"cases": r[0], "retained": round(r[1] / r[0], 4), "wrong_facts_added": r[2]}
                      for k, r in sorted(tally.items(), key=lambda kv: KINDS.index(kv[0]))}}
    result["seconds"] = round(time.perf_counter() - t0, 1)
    return result


CORPUS = str(DEFAULT_DATA)


def false_alarms(corpus: str = CORPUS) -> dict[str, Any]:
    """Place mentions by rule (``how``) on the corpus messages that no labelled set holds, on the
    Haiti map, with the typo matches (``fuzzy``) listed."""
    import csv

    from sar_pz.bench.extraction import REAL, REAL_EXTRA, load_set
    from sar_pz.language.text import normalize

    labelled = {str(it["id"]) for path in (REAL, REAL_EXTRA) for it in load_set(path)}
    with open(corpus, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.DictReader(f) if r["id"] not in labelled]
    matcher = extractors(maps={"real_haiti"}, semantic=False)["real_haiti"].matcher
    by_rule: dict[str, int] = defaultdict(int)
    typos = []
    for r in rows:
        text = normalize(r["message"])
        for m in matcher.find(text):
            by_rule[m.how] += 1
            if m.how == "fuzzy":
                typos.append({"id": r["id"], "genre": r["genre"], "said": text[m.start:m.end], "place": m.name})
    return {"messages": len(rows), "mentions": dict(sorted(by_rule.items())), "typo_matches": typos}


def table(res: dict[str, Any]) -> str:
    lines = [f"{'part':10s} {'cases':>6s} {'kept':>6s} {'added':>6s}  " + "  ".join(f"{k:>8s}" for k in KINDS)]
    for part, r in res["parts"].items():
        kinds = "  ".join(f"{r['kinds'][k]['retained']:8.3f}" if k in r["kinds"] else f"{'-':>8s}" for k in KINDS)
        lines.append(f"{part:10s} {r['cases']:6d} {r['retained']:6.3f} {r['wrong_facts_added']:6d}  {kinds}")
    fa = res.get("false_alarms")
    if fa:
        lines.append(f"unlabelled corpus messages on the Haiti map: {fa['messages']}; place mentions by rule: "
                     + ", ".join(f"{k} {v}" for k, v in fa["mentions"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the first 20 messages of each part")
    ap.add_argument("--seed", type=int, default=2026, help="picks the letters each misspelling changes")
    ap.add_argument("--json", help="write the result to this file")
    ap.add_argument("--corpus", default=CORPUS,
                    help="the Disaster Response validation CSV for the false-alarm count (default: data/disaster_response/...; "
                         "skipped when the file is not there)")
    ap.add_argument("--show", action="store_true", help="list the typo matches on the unlabelled messages")
    args = ap.parse_args(argv)
    res = run(quick=args.quick, seed=args.seed)
    if os.path.exists(args.corpus):
        res["false_alarms"] = false_alarms(args.corpus)
    else:
        print(f"sar-pz: warning: {args.corpus} not found: no false-alarm count", file=sys.stderr)
    print(table(res))
    if args.show and "false_alarms" in res:
        for t in res["false_alarms"]["typo_matches"]:
            print(f"  {t['id']} ({t['genre']}): {t['said']!r} -> {t['place']}")
    print(f"({res['seconds']} s; kept: share of found gold facts still found; added: wrong facts the misspellings "
          f"added)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
