"""Quality and speed of the context extractor (the ``embedded`` backend by default).

    python -m sar_pz.bench.extraction [--quick] [--json FILE] [--backend embedded|ollama] [--set all|synthetic|real|...]
    python -m sar_pz.bench.extraction --backend ollama --set real [--model mistral] [--host URL]

or ``from sar_pz.bench.extraction import run; run(quick=True)`` (returns a dict).

Quality, on ``sar_pz/bench/data/extraction_dev.jsonl`` (the development set: maps ``paper`` and
``town``) and separately on ``sar_pz/bench/data/extraction_ood.jsonl`` (out of domain: disaster-style
messages on ``sar_pz/bench/data/haiti_knowledge.json``, real Haitian place names) and
``sar_pz/bench/data/extraction_heldout.jsonl`` (held out: 30 utterances on ``town`` and ``paper`` written
after the extractor was finished, scored once and never used to change it),
``sar_pz/bench/data/extraction_synth_heldout.jsonl`` (``synthetic``: 80 utterances on ``paper`` and ``town``
written before the real-text work changed the extractor: typos, negation, several facts, hedges,
keyword-only cues, discourse, place forms) and ``sar_pz/bench/data/real/messages.jsonl`` (``real``: 216
direct messages of the Disaster Response validation split, R. Munro, CC BY 4.0, on maps of the
places they name; its ``test`` part is held out and reported apart from the ``train``+``dev``
parts it was tuned on, and also as ``real_test_v1`` (the 83 test messages of the first labelled
batch) and ``real_test_fresh`` (the 26 of the second batch, ``"batch2"``); see
``sar_pz/bench/data/real/README.md``): precision, recall and
F1 over (cell, category) pairs, micro-averaged (summed over utterances), overall, per map and
per phenomenon (and, for each real part as a whole, a 95% bootstrap interval of F1 over its messages), plus the share of utterances whose facts are exactly right (``exact``; the only
meaningful number for phenomena whose gold is mostly "no fact", e.g. ``injection``). A
phenomenon with no gold and no predicted pair has F1 1.0.

``paper_exact``: the paper's verbal input (the Z informant's nine reports, joined) must give
exactly the 4 hazards and the victim at the hospital, and the 5 points of interest where the
victim's place (the hospital) counts as one of them (the paper lists it among its POIs), with no
other fact.

Speed: warm latency p50 / p95 of single ``extract`` calls over the dev set (after a warm-up, with
the query-embedding cache emptied first so retrieval is paid for), batch throughput of
``extract_many`` over the whole dev set (cache emptied), and the cold start: a fresh Python
process, timed from its launch to the first fact (imports, model load and index build
included), for a lexical utterance and for one that needs retrieval.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from sar_pz.bench.jsonsafe import write_json

ROOT = Path(__file__).resolve().parents[2]  # the folder that holds sar_pz
DATA = Path(__file__).resolve().parent / "data"
DEV = DATA / "extraction_dev.jsonl"
OOD = DATA / "extraction_ood.jsonl"
HELDOUT = DATA / "extraction_heldout.jsonl"  # written after the extractor, scored once, never tuned on
SYNTHETIC = DATA / "extraction_synth_heldout.jsonl"  # written before the real-text changes, scored before and after
REAL = DATA / "real" / "messages.jsonl"  # real messages; the "test" part is held out
REAL_EXTRA = DATA / "real" / "extra.jsonl"  # more real messages, labelled later: tuning data only
MAPS = {"paper": "paper", "town": str(DATA / "town.json"), "haiti": str(DATA / "haiti_knowledge.json"),
        "real_haiti": str(DATA / "real" / "haiti.json"), "real_pakistan": str(DATA / "real" / "pakistan.json"),
        "real_sandy": str(DATA / "real" / "sandy.json")}
SETS = ("dev", "ood", "heldout", "synthetic", "real")
TUNED_ONLY = "real_tuned"  # the real parts tuned on (train, dev, extra), without scoring the test part
PAPER_HAZARDS = {(5, 6), (6, 5), (3, 6), (2, 5)}
PAPER_POIS = {(0, 3), (4, 1), (3, 0), (2, 0), (1, 2)}
PAPER_VICTIM = (0, 3)


def load_set(path: Path = DEV) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def paper_text() -> str:
    from sar_pz import scenarios

    sc = scenarios.load("paper")
    return " ".join(k.report for seat in sc.informants for k in seat.knows if k.report)


def pairs(facts: list[dict]) -> set[tuple[int, int, str]]:
    return {(int(f["cell"][0]), int(f["cell"][1]), f["category"]) for f in facts}


def score(items: list[dict], predictions: list[list[dict]]) -> dict[str, Any]:
    """Micro P/R/F1 over (cell, category) overall, per map and per phenomenon."""
    groups: dict[str, list[int]] = {"overall": list(range(len(items)))}
    for i, it in enumerate(items):
        groups.setdefault(f"map:{it['map']}", []).append(i)
        for ph in it.get("phenomena", []):
            groups.setdefault(ph, []).append(i)
    out: dict[str, Any] = {}
    for name, idx in groups.items():
        tp = fp = fn = exact = 0
        for i in idx:
            gold, pred = pairs(items[i]["facts"]), pairs(predictions[i])
            tp += len(gold & pred)
            fp += len(pred - gold)
            fn += len(gold - pred)
            exact += gold == pred
        p = tp / (tp + fp) if tp + fp else 1.0
        r = tp / (tp + fn) if tp + fn else 1.0
        f1 = 2 * p * r / (p + r) if p + r else 0.0
        out[name] = {"n": len(idx), "precision": round(p, 4), "recall": round(r, 4), "f1": round(f1, 4),
                     "exact": round(exact / len(idx), 4), "tp": tp, "fp": fp, "fn": fn}
    return out


def f1_interval(items: list[dict], predictions: list[list[dict]], reps: int = 2000, seed: int = 0) -> list[float]:
    """A 95% bootstrap interval of the micro F1, resampling whole messages (a fixed seed, so the
    same predictions give the same interval)."""
    import numpy as np

    counts = np.array([[len(g & p), len(p - g), len(g - p)] for g, p in
                       ((pairs(it["facts"]), pairs(pr)) for it, pr in zip(items, predictions))], dtype=float)
    if not len(counts):
        return [1.0, 1.0]
    idx = np.random.default_rng(seed).integers(0, len(counts), size=(reps, len(counts)))
    tp, fp, fn = (counts[idx][:, :, k].sum(axis=1) for k in range(3))
    f1 = np.where(2 * tp + fp + fn > 0, 2 * tp / np.maximum(2 * tp + fp + fn, 1), 1.0)
    return [round(float(q), 3) for q in np.percentile(f1, [2.5, 97.5])]


def errors(items: list[dict], predictions: list[list[dict]]) -> list[dict]:
    out = []
    for it, pred in zip(items, predictions):
        gold, got = pairs(it["facts"]), pairs(pred)
        if gold != got:
            out.append({"map": it["map"], "text": it["text"], "missing": sorted(gold - got), "extra": sorted(got - gold)})
    return out


def paper_exact(extractor: Any) -> dict[str, Any]:
    facts = extractor.extract(paper_text())
    hz = {tuple(f["cell"]) for f in facts if f["category"] == "hazard"}
    vi = {tuple(f["cell"]) for f in facts if f["category"] == "victim"}
    po = {tuple(f["cell"]) for f in facts if f["category"] == "poi"}
    cl = {tuple(f["cell"]) for f in facts if f["category"] == "clear"}
    ok = hz == PAPER_HAZARDS and vi == {PAPER_VICTIM} and (po | vi) == PAPER_POIS and not cl \
        and not (po & hz)
    return {"ok": ok, "hazards": sorted(hz), "victims": sorted(vi), "pois_with_victim_place": sorted(po | vi),
            "clear": sorted(cl), "n_facts": len(facts)}


def load_sets(which: tuple[str, ...] = SETS) -> dict[str, list[dict]]:
    """The evaluation sets by name; ``real`` comes as ``real_test`` (held out), ``real_tuned``
    (its train and dev parts, tuned on) and ``real_extra`` (messages labelled later, tuned on);
    ``real_tuned`` alone gives the last two and never loads the test part."""
    out: dict[str, list[dict]] = {}
    for name in which:
        if name in ("real", TUNED_ONLY):
            items = load_set(REAL)
            if name == "real":
                out["real_test"] = [it for it in items if it["split"] == "test"]
            out["real_tuned"] = [it for it in items if it["split"] != "test"]
            out["real_extra"] = load_set(REAL_EXTRA)
        else:
            out[name] = load_set({"dev": DEV, "ood": OOD, "heldout": HELDOUT, "synthetic": SYNTHETIC}[name])
    return out


def extractors(backend: str = "embedded", maps: set[str] | None = None, **options: Any) -> dict[str, Any]:
    """One extractor per map; the ``ollama`` backend without fallback, so a figure is never the
    embedded backend's in disguise (a server that cannot answer raises `OllamaUnavailable`)."""
    from sar_pz.language import make_extractor

    if backend == "ollama":
        options.setdefault("fallback", False)
    return {name: make_extractor(backend, knowledge=spec, **options) for name, spec in MAPS.items()
            if maps is None or name in maps}


def evaluate(exs: dict[str, Any], items: list[dict]) -> tuple[dict[str, Any], list[list[dict]]]:
    preds: list[list[dict]] = [[] for _ in items]
    for name in sorted({it["map"] for it in items}):
        idx = [i for i, it in enumerate(items) if it["map"] == name]
        for i, facts in zip(idx, exs[name].extract_many([items[i]["text"] for i in idx])):
            preds[i] = facts
    return score(items, preds), preds


def _clear_cache() -> None:
    try:
        from sar_pz.language import index

        index.ENCODER.cache.clear()
    except Exception:
        pass


def latency(exs: dict[str, Any], items: list[dict], repeats: int = 1) -> dict[str, float]:
    for it in items[:10]:
        exs[it["map"]].extract(it["text"] + " warm")
    _clear_cache()
    times = []
    for _ in range(repeats):
        for it in items:
            t = time.perf_counter()
            exs[it["map"]].extract(it["text"])
            times.append((time.perf_counter() - t) * 1000.0)
    times.sort()
    q = statistics.quantiles(times, n=100, method="inclusive")
    return {"p50_ms": round(statistics.median(times), 3), "p95_ms": round(q[94], 3), "max_ms": round(times[-1], 3),
            "mean_ms": round(statistics.fmean(times), 3), "n": len(times)}


def throughput(exs: dict[str, Any], items: list[dict]) -> dict[str, float]:
    _clear_cache()
    t = time.perf_counter()
    n = 0
    for name in sorted({it["map"] for it in items}):
        texts = [it["text"] for it in items if it["map"] == name]
        exs[name].extract_many(texts)
        n += len(texts)
    dt = time.perf_counter() - t
    return {"utterances": n, "seconds": round(dt, 3), "per_second": round(n / dt, 1)}


_COLD = r"""
import json, sys, time
t0 = float(sys.argv[1])
from sar_pz.language import make_extractor
ex = make_extractor(sys.argv[3], knowledge="paper")
facts = ex.extract(sys.argv[2])
print(json.dumps({"seconds": time.time() - t0, "facts": facts}))
"""


def cold_start(backend: str = "embedded", text: str = "There is a fire at the bank.") -> dict[str, Any]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t = time.time()
    res = subprocess.run([sys.executable, "-c", _COLD, repr(t), text, backend], capture_output=True, text=True,
                         env=env, cwd=str(ROOT), timeout=300)
    wall = time.time() - t
    try:
        data = json.loads(res.stdout.strip().splitlines()[-1])
    except Exception:
        return {"ok": False, "wall_s": round(wall, 3), "stderr": res.stderr[-500:]}
    return {"ok": bool(data["facts"]), "first_fact_s": round(data["seconds"], 3), "process_wall_s": round(wall, 3),
            "text": text, "facts": data["facts"]}


def run(quick: bool = False, backend: str = "embedded", sets: tuple[str, ...] = SETS, **options: Any) -> dict[str, Any]:
    """Quality on `sets` (and, with every set, speed and the paper check) of `backend`. A quick run
    of the default sets (CI's ``sar-pz bench all --quick``) scores the tuned real parts only: the
    held-out test part is scored when asked for, not on every CI run."""
    if quick and sets == SETS:
        sets = tuple(TUNED_ONLY if n == "real" else n for n in sets)
    data = load_sets(sets)
    maps = {it["map"] for items in data.values() for it in items} | {"paper"}
    t = time.perf_counter()
    exs = extractors(backend, maps, **options)
    build_s = time.perf_counter() - t
    result: dict[str, Any] = {"backend": backend, "sets": list(data), "errors": {}}
    if "real_test" in data:
        result["real_sizes"] = {k: len(data[k]) for k in ("real_test", "real_tuned", "real_extra")}
    for name, items in data.items():
        result[name], preds = evaluate(exs, items)
        result["errors"][name] = [] if name == "real_test" else errors(items, preds)  # held out: scored, never read
        if name == "real_test":  # totals only: a small group (one map, one phenomenon) would show single messages
            result[name] = {"overall": result[name]["overall"]}
        if name.startswith("real"):
            result[name]["overall"]["f1_95"] = f1_interval(items, preds)
        if name == "real_test":  # the first labelled batch and the fresh second one, apart (totals only)
            for part, fresh in (("real_test_v1", False), ("real_test_fresh", True)):
                idx = [i for i, it in enumerate(items) if ("batch2" in it.get("phenomena", ())) == fresh]
                sub_items, sub_preds = [items[i] for i in idx], [preds[i] for i in idx]
                result[part] = {"overall": score(sub_items, sub_preds)["overall"]}
                result[part]["overall"]["f1_95"] = f1_interval(sub_items, sub_preds)
                result["real_sizes"][part] = len(idx)
            result["sets"] = [n for n in result["sets"] for n in ((n, "real_test_v1", "real_test_fresh")
                                                                  if n == "real_test" else (n,))]
    result["paper_exact"] = paper_exact(exs["paper"])
    if "dev" in data:
        dev = data["dev"]
        result["latency"] = latency(exs, dev[:60] if quick else dev, repeats=1 if quick else 3)
        result["throughput"] = throughput(exs, dev)
        result["build_s_in_process"] = round(build_s, 3)
        if not quick:
            result["cold_start"] = cold_start(backend)
            result["cold_start_retrieval"] = cold_start(backend, "The walls of the shop are coming down.")
    return result


def _table(res: dict[str, Any]) -> str:
    lines = [f"backend: {res.get('backend', 'embedded')}",
             f"{'set / group':34s} {'n':>4s} {'P':>6s} {'R':>6s} {'F1':>6s} {'exact':>6s}  F1 95% (bootstrap)"]
    labels = {"real_test": "real test (held out)", "real_tuned": "real train+dev (TUNED)",
              "real_extra": "real extra (TUNED)", "real_test_v1": "real test, batch 1",
              "real_test_fresh": "real test, batch 2 (fresh)"}
    for set_name in res.get("sets", ("dev", "ood", "heldout")):
        for name, s in sorted(res[set_name].items(), key=lambda kv: (kv[0] != "overall", not kv[0].startswith("map:"), kv[0])):
            if set_name.startswith("real") and name == "real":
                continue  # the same as overall
            if set_name.startswith("real_test") and name != "overall":
                continue  # the held-out part: totals only (a small group would show single messages)
            ci = f"  {s['f1_95'][0]:.3f}-{s['f1_95'][1]:.3f}" if "f1_95" in s else ""
            lines.append(f"{labels.get(set_name, set_name) + ' ' + name:34s} {s['n']:4d} {s['precision']:6.3f} "
                         f"{s['recall']:6.3f} {s['f1']:6.3f} {s['exact']:6.3f}{ci}")
    pe = res["paper_exact"]
    lines.append(f"paper exact: {'OK' if pe['ok'] else 'FAILED'} ({pe['n_facts']} facts)")
    if "latency" in res:
        la, th = res["latency"], res["throughput"]
        lines.append(f"warm latency: p50 {la['p50_ms']:.2f} ms, p95 {la['p95_ms']:.2f} ms, max {la['max_ms']:.1f} ms "
                     f"({la['n']} calls)")
        lines.append(f"batch throughput: {th['per_second']:.0f} utterances/s ({th['utterances']} in {th['seconds']:.2f} s)")
    for key in ("cold_start", "cold_start_retrieval"):
        if key in res:
            c = res[key]
            lines.append(f"{key.replace('_', ' ')}: " + (f"{c['first_fact_s']:.2f} s to the first fact "
                         f"(process wall {c['process_wall_s']:.2f} s)" if c.get("ok") else f"FAILED {c}"))
    return "\n".join(lines)


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    ap = parser or argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer latency calls, no cold start; with --set all, the real test part is not scored")
    ap.add_argument("--json", help="write the full result (with the errors) to this file")
    ap.add_argument("--backend", default="embedded", choices=("embedded", "ollama"))
    ap.add_argument("--set", dest="sets", default="all", choices=("all",) + SETS + (TUNED_ONLY,),
                    help="which evaluation set (default all; speed is measured with dev; real_tuned: the tuned real parts only)")
    ap.add_argument("--model", help="ollama backend: the chat model (default mistral)")
    ap.add_argument("--embed-model", help="ollama backend: the embedding model (default nomic-embed-text)")
    ap.add_argument("--host", help="ollama backend: the server (default $OLLAMA_HOST or http://127.0.0.1:11434)")
    ap.add_argument("--errors", action="store_true",
                    help="print the utterances the extractor gets wrong (never those of the real test part)")
    return ap


def main(argv: list[str] | None = None) -> int:
    from sar_pz.cli import one_line_warnings

    try:
        with one_line_warnings():
            return main_args(build_parser().parse_args(argv))
    except ValueError as err:
        print(f"sar-pz: error: {err}", file=sys.stderr)
        return 2


def main_args(args: argparse.Namespace) -> int:
    """Score the sets, print the table (and the errors with ``--errors``); 1 when Ollama cannot answer."""
    options = {k: v for k, v in (("model", args.model), ("embed_model", args.embed_model), ("host", args.host)) if v}
    if options and args.backend != "ollama":
        raise ValueError("--model, --embed-model and --host are options of --backend ollama")
    unavailable: tuple[type[Exception], ...] = ()  # the ollama backend alone imports its client (pydantic)
    if args.backend == "ollama":
        from sar_pz.language.ollama import OllamaUnavailable

        unavailable = (OllamaUnavailable,)
    try:
        res = run(quick=args.quick, backend=args.backend, sets=SETS if args.sets == "all" else (args.sets,), **options)
    except unavailable as err:
        print(f"sar-pz: error: the ollama backend cannot answer ({err.kind}): {str(err).splitlines()[0].rstrip('.')}; "
              f"no figure was measured", file=sys.stderr)
        return 1
    print(_table(res))
    if args.errors:
        for set_name, errs in res["errors"].items():
            for e in errs:
                print(f"[{set_name}/{e['map']}] {e['text']!r} missing={e['missing']} extra={e['extra']}")
    if args.json:
        write_json(args.json, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
