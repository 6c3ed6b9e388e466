"""How well the place-mention recognizer finds place mentions in disaster tweets it never saw.

    python benchmarks/mentions.py [--quick] [--json FILE] [--folds 5] [--jobs 1] [--data DIR] [--cache DIR]
                                  [--recipe KEY=VALUE ...]

A repository experiment (it reads ``data/idrisi_lmr_en/``, which is not in the wheel). Exact-span
precision, recall and F1, micro over tweets (a predicted span counts only if both its ends are
the gold span's), four ways:

* **held out**, by leave-events-out rotation: the 15 events (sorted by name) in `folds` folds
  (fold k holds events k, k + folds, k + 2 folds, ...; 3 events a fold with 5 folds); for each
  fold a tagger is trained with the shipped recipe on the train files of the other events (the
  epoch chosen on *their* dev files) and scored on the train files of the fold's events, which
  it never saw, nor anything of their disaster. Reported per fold, pooled over all folds (micro)
  and as the mean of the fold F1s.
* **left-out dev** (``left_out_dev_TUNED``): the same fold models scored on the *dev* files of
  the fold's events. Dev files are for choices, so this is a tuned figure; it is the one that
  chooses between recipes, as it asks what the held-out figure asks (events never trained on)
  without touching the held-out tweets.
* **held out, in lower and in upper case** (``heldout_lower``, ``heldout_upper``): the same fold
  models on the same held-out tweets written all in lower case and all in capitals, as many text
  messages are (`recase`: a character whose other case is longer stays as written). Same gold
  spans.
* **tuned**, on dev: the shipped recipe (all 15 events' train files, the epoch chosen on dev)
  scored on the dev files it chose with (and the recipe was chosen on). Marked TUNED. These are
  the shipped weights when they are this recipe's fit (else a refit).

``--recipe KEY=VALUE`` (repeatable) changes one entry of the shipped recipe
(`sar_pz.language.mentions_train.RECIPE`) for the whole run, to measure a variant: for example
``--recipe components=256 --recipe hidden=256`` (fewer axes, a wider layer).

``--quick`` (CI, tests): the first 4 events, 40 train and 10 dev tweets each, one fold of one
event, 2 epochs: it checks the pipeline, its numbers are no result. Token features are cached
under ``--cache`` (``out/mentions-cache``), so rotations pay for the encoder once.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sar_pz.language.mentions import WEIGHTS, MentionTagger  # noqa: E402
from sar_pz.language.mentions_train import (  # noqa: E402
    DEFAULT_CACHE,
    DEFAULT_DATA,
    RECIPE,
    corpus_examples,
    fit,
    gazetteer_meta,
    load_corpus,
    prf,
    with_tags_of,
)

ROOT = Path(__file__).resolve().parent.parent


def predict(model: Any, items: list[tuple]) -> list[list[tuple[int, int]]]:
    return [model.decode(o, f, gl) for o, f, _, gl in items]


def folds_of(events: list[str], k: int) -> list[list[str]]:
    return [events[i::k] for i in range(k)]


_EX: dict = {}


CASES = {"lower": str.lower, "upper": str.upper}
"""The case-changed copies of the held-out tweets that the fold models are also scored on."""


def recase(text: str, case: str) -> str:
    """`text` in lower or upper `case`, character by character; a character whose other case is
    longer ("ß".upper() is "SS", "İ".lower() two characters) stays as written, so the gold offsets
    still hold."""
    f = CASES[case]
    return "".join(c2 if len(c2) == 1 else c for c in text for c2 in (f(c),))


def recased(corpus: dict[str, dict[str, list[dict]]]) -> dict[str, dict[str, list[dict]]]:
    """Each event's train tweets under "lower" and "upper": their text in that case (`recase`)."""
    return {e: {case: [dict(t, text=recase(t["text"], case)) for t in parts["train"]] for case in CASES}
            for e, parts in corpus.items()}


def _fold(task: tuple) -> tuple[dict[str, Any], list, list, list, list, dict[str, list]]:
    """One rotation fold: fit on the other events' train files (epoch chosen on their dev files),
    score on the fold's events' train files (held out), on their lower- and upper-case copies, and
    on their dev files (for choices): gold and predicted spans of each."""
    k, test_events, events, recipe, seed = task
    rest = [e for e in events if e not in test_events]
    tr = with_tags_of([x for e in rest for x in _EX[e, "train"]])
    dv = [x for e in rest for x in _EX[e, "dev"]]
    te = [x for e in test_events for x in _EX[e, "train"]]
    model, info = fit(tr, dv, recipe, seed=seed)
    pred = predict(model, te)
    cased = {case: predict(model, [x for e in test_events for x in _EX[e, case]]) for case in CASES}
    left_dev = [x for e in test_events for x in _EX[e, "dev"]]
    left_dev_pred = predict(model, left_dev)
    gold = [x[2] for x in te]
    per_event, i = {}, 0
    for e in test_events:
        n = len(_EX[e, "train"])
        per_event[e] = prf(gold[i:i + n], pred[i:i + n])
        i += n
    row = {"test_events": test_events, "train_tweets": len(tr), "epochs": info["epochs"], "heldout": prf(gold, pred),
           "per_event": per_event, "left_out_dev_TUNED": prf([x[2] for x in left_dev], left_dev_pred)}
    row.update({f"heldout_{case}": prf(gold, p) for case, p in cased.items()})
    return row, gold, pred, [x[2] for x in left_dev], left_dev_pred, cased


def parse_recipe(pairs: list[str]) -> dict[str, Any]:
    """``["hidden=256", ...]`` as recipe entries; keys must be `RECIPE`'s, values JSON (numbers, lists)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in RECIPE:
            raise ValueError(f"--recipe {pair!r}: expected KEY=VALUE with KEY one of {', '.join(RECIPE)}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            raise ValueError(f"--recipe {pair!r}: the value must be a number or a JSON list") from None
        if type(out[key]) is not type(RECIPE[key]) and not (isinstance(RECIPE[key], float) and isinstance(out[key], int)):
            raise ValueError(f"--recipe {pair!r}: {key} is a {type(RECIPE[key]).__name__}")
    return out


def run(quick: bool = False, folds: int = 5, data: Path = DEFAULT_DATA, cache: Path | None = DEFAULT_CACHE,
        seed: int = 13, jobs: int = 1, log: Any = print, recipe_changes: dict[str, Any] | None = None) -> dict[str, Any]:
    """Held-out (leave-events-out) and tuned (dev) exact-span figures of the recognizer's recipe
    (with `recipe_changes` applied: a variant's figures)."""
    t0 = time.time()
    corpus = load_corpus(data)
    recipe = dict(RECIPE, **(recipe_changes or {}))
    if quick:
        corpus = {e: {"train": s["train"][:40], "dev": s["dev"][:10]} for e, s in list(corpus.items())[:4]}
        recipe["max_epochs"], folds = 2, 1
    events = sorted(corpus)
    log(f"token features of {sum(len(t) for s in corpus.values() for t in s.values())} tweets ({len(events)} events)")
    ex = corpus_examples(corpus, recipe["layers"], cache)
    ex.update(corpus_examples(recased(corpus), recipe["layers"], cache))
    t_feat = time.time() - t0
    plan = [[events[0]]] if quick else folds_of(events, folds)
    result: dict[str, Any] = {"metric": "exact-span P/R/F1, micro over tweets", "recipe": recipe, "seed": seed,
                              "quick": quick, "events": events, "folds": []}
    global _EX
    _EX = ex
    jobs = max(1, min(jobs, len(plan)))
    tasks = [(k, test_events, events, recipe, seed) for k, test_events in enumerate(plan)]
    if jobs > 1:  # forked workers share the cached features
        import multiprocessing

        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            done = pool.map(_fold, tasks)
    else:
        done = [_fold(t) for t in tasks]
    pooled_gold: list = []
    pooled_pred: list = []
    dev_gold: list = []
    dev_pred: list = []
    cased_pred: dict[str, list] = {case: [] for case in CASES}
    for (k, test_events, *_), (row, gold, pred, d_gold, d_pred, cased) in zip(tasks, done):
        pooled_gold += gold
        pooled_pred += pred
        for case, p in cased.items():
            cased_pred[case] += p
        dev_gold += d_gold
        dev_pred += d_pred
        result["folds"].append(row)
        log(f"fold {k + 1}/{len(plan)}: test on {', '.join(test_events)} ({len(gold)} tweets, epoch {row['epochs']}): "
            f"held out P {row['heldout']['precision']:.4f}  R {row['heldout']['recall']:.4f}  F1 {row['heldout']['f1']:.4f}")
    f1s = [r["heldout"]["f1"] for r in result["folds"]]
    result["heldout_pooled"] = prf(pooled_gold, pooled_pred)
    result["left_out_dev_TUNED"] = prf(dev_gold, dev_pred)
    result.update({f"heldout_pooled_{case}": prf(pooled_gold, p) for case, p in cased_pred.items()})
    result["heldout_mean_fold_f1"] = round(sum(f1s) / len(f1s), 4)
    dv = [x for e in events for x in ex[e, "dev"]]
    shipped = MentionTagger.load() if WEIGHTS.exists() and not quick else None
    fit_of = (shipped.meta.get("recipe"), shipped.meta.get("seed"), shipped.meta.get("events"),
              shipped.meta.get("gazetteer", {}).get("sha256")) if shipped is not None else None
    if fit_of == (recipe, seed, events, gazetteer_meta()["sha256"]):  # the shipped weights are this fit: score them
        model, info = shipped, {"epochs": shipped.meta["epochs_chosen_on_dev"]}
        result["dev_TUNED_model"] = "the shipped weights (sar_pz/language/data/mentions.npz)"
    else:
        model, info = fit(with_tags_of([x for e in events for x in ex[e, "train"]]), dv, recipe, seed=seed)
        result["dev_TUNED_model"] = "refitted on every event's train files"
    result["dev_TUNED"] = dict(prf([x[2] for x in dv], predict(model, dv)), epochs=info["epochs"])
    log(f"dev (TUNED): P {result['dev_TUNED']['precision']:.4f}  R {result['dev_TUNED']['recall']:.4f}  "
        f"F1 {result['dev_TUNED']['f1']:.4f}  (epoch {info['epochs']})")
    log(f"dev files of the left-out events (TUNED: for choices), pooled: F1 {result['left_out_dev_TUNED']['f1']:.4f}")
    log(f"held out, pooled over {len(plan)} folds: F1 {result['heldout_pooled']['f1']:.4f} "
        f"(P {result['heldout_pooled']['precision']:.4f}, R {result['heldout_pooled']['recall']:.4f}); "
        f"mean of fold F1s {result['heldout_mean_fold_f1']:.4f}")
    log("held out, pooled, the same tweets " + ", ".join(
        f"in {case} case: F1 {result[f'heldout_pooled_{case}']['f1']:.4f}" for case in CASES))
    result["seconds"] = {"features": round(t_feat, 1), "total": round(time.time() - t0, 1)}
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tiny run that checks the pipeline (no result)")
    ap.add_argument("--json", type=Path, default=ROOT / "out" / "mentions.json", help="where to write the result")
    ap.add_argument("--folds", type=int, default=5, help="folds of the leave-events-out rotation (default 5)")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the IDRISI-R folder (default data/idrisi_lmr_en)")
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="token-feature cache (default out/mentions-cache)")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--jobs", type=int, default=1, help="folds trained in parallel (forked processes; default 1)")
    ap.add_argument("--recipe", action="append", default=[], metavar="KEY=VALUE",
                    help="change one entry of the shipped recipe (repeatable), to measure a variant")
    args = ap.parse_args(argv)
    try:
        changes = parse_recipe(args.recipe)
    except ValueError as err:
        ap.error(str(err))
    if not args.data.is_dir():
        print(f"benchmarks/mentions.py: error: {args.data}: no such folder (the IDRISI-R copy)", file=sys.stderr)
        return 2
    if not 2 <= args.folds <= 15:
        ap.error("--folds must be between 2 and 15")
    res = run(quick=args.quick, folds=args.folds, data=args.data, cache=args.cache, seed=args.seed, jobs=args.jobs,
              recipe_changes=changes)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
