"""An experiment, not the shipped recognizer: fine-tune MiniLM's last two layers for place mentions.

    python benchmarks/mentions_finetune.py [--folds 0,1,...] [--epochs 3] [--lr 5e-5] [--json FILE] [--cache DIR] [--quick]

The shipped recognizer (`sar_pz.language.mentions`) reads the *frozen* encoder's layers 4 and 6.
This script asks how much fine-tuning buys: it trains copies of the encoder's layers 5 and 6
(initialised from all-MiniLM-L6-v2) together with a linear O/B/I head over their output and the
token features (orthographic and, since the fourth session, gazetteer: the 0.781 of the report
had the 15 orthographic ones only), on the cached layer-4 states of `benchmarks/mentions.py`'s cache (the
two layers attend over the text's tokens, special tokens left out, as at layer 4's output in the
cache). AdamW (encoder layers at ``--lr``, the head at 1e-3), linear warm-up over 10 % of the
steps then linear decay, batches of 32 tweets of similar length, one thread, seeded.

Each fold is `benchmarks/mentions.py`'s leave-events-out fold of the same number (5 folds over
the 15 events sorted by name): trained on the other 12 events' train files and scored, after
every epoch, on their dev files (tuned figures: the epoch would be chosen on them) and on the
fold's 3 events' train files (held out). Exact-span P/R/F1, micro over tweets. Two layers of
weights are 3.5 M parameters (7 MB in float16): they would fit the package's 20 MB budget.
Findings: ``docs/reports/2026-12-19-place-mentions.md`` (addendum). ``--quick`` (tests): the first
5 events, 40 train and 10 dev tweets each, one epoch: it checks the pipeline, its numbers are no result.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from sar_pz.language.mentions import TOKEN_FEATURES, decode_spans  # noqa: E402
from sar_pz.language.mentions_train import (  # noqa: E402
    DEFAULT_CACHE,
    DEFAULT_DATA,
    corpus_examples,
    load_corpus,
    prf,
    with_tags_of,
)

LAYERS = [4, 6]  # the cache's layers: columns 0-383 are layer 4's states, 768- the token features (orthographic, gazetteer)
WIDTH = 384
N_FOLDS = 5


class Tuned:
    """Copies of the encoder's layers 5 and 6 and a linear head: O/B/I logits per token."""

    def __init__(self, lr: float, seed: int) -> None:
        import torch

        from sar_pz.language.index import model

        torch.manual_seed(seed)
        self.layers = torch.nn.ModuleList(copy.deepcopy(model().bert.layers[4:6]))
        self.head = torch.nn.Sequential(torch.nn.Dropout(0.1), torch.nn.Linear(WIDTH + len(TOKEN_FEATURES), 3))
        self.params = list(self.layers.parameters()) + list(self.head.parameters())
        self.opt = torch.optim.AdamW([{"params": self.layers.parameters(), "lr": lr},
                                      {"params": self.head.parameters(), "lr": 1e-3}], weight_decay=0.01)

    def logits(self, states: Any, ortho: Any, mask: Any) -> Any:
        import torch

        h = states
        for layer in self.layers:
            h = layer(h, mask[:, None, None, :])
        return self.head(torch.cat([h, ortho], dim=-1))

    def train(self, on: bool) -> None:
        self.layers.train(on)
        self.head.train(on)


def batch(items: list[tuple], with_tags: bool) -> tuple[Any, Any, Any, Any]:
    """Padded (layer-4 states, token features, mask, tags) of (offsets, features, tags|gold, glue) items."""
    import numpy as np
    import torch

    n, L = len(items), max(len(x[0]) for x in items)
    H = np.zeros((n, L, WIDTH), np.float32)
    O = np.zeros((n, L, len(TOKEN_FEATURES)), np.float32)
    M = np.zeros((n, L), bool)
    Y = np.full((n, L), -1, np.int64)
    for j, (offsets, feats, tags, _) in enumerate(items):
        k = len(offsets)
        H[j, :k], O[j, :k], M[j, :k] = feats[:, :WIDTH], feats[:, 2 * WIDTH:], True
        if with_tags:
            Y[j, :k] = tags
    return torch.from_numpy(H), torch.from_numpy(O), torch.from_numpy(M), torch.from_numpy(Y)


def predict(model: Tuned, items: list[tuple]) -> list[list[tuple[int, int]]]:
    import torch

    model.train(False)
    pred: list[list[tuple[int, int]]] = [[] for _ in items]
    rows = sorted((i for i in range(len(items)) if len(items[i][0])), key=lambda i: len(items[i][0]))
    with torch.no_grad():
        for s in range(0, len(rows), 64):
            part = rows[s:s + 64]
            H, O, M, _ = batch([items[i] for i in part], False)
            logp = torch.log_softmax(model.logits(H, O, M), -1).numpy()
            for j, i in enumerate(part):
                pred[i] = decode_spans(items[i][0], logp[j, :len(items[i][0])], items[i][3])
    return pred


def run_fold(ex: dict, events: list[str], fold: int, epochs: int, lr: float, seed: int, log: Any = print) -> dict:
    """Train on the fold's other events, score dev (tuned) and the fold's events (held out) every epoch."""
    import numpy as np
    import torch

    test_events = events[fold::N_FOLDS]
    rest = [e for e in events if e not in test_events]
    train = with_tags_of([x for e in rest for x in ex[e, "train"] if len(x[0])])
    dev = [x for e in rest for x in ex[e, "dev"]]
    test = [x for e in test_events for x in ex[e, "train"]]
    log(f"fold {fold}: held out {', '.join(test_events)} ({len(test)} tweets); {len(train)} train, {len(dev)} dev tweets")
    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    model = Tuned(lr, seed)
    order = sorted(range(len(train)), key=lambda i: len(train[i][0]))
    batches = [order[s:s + 32] for s in range(0, len(order), 32)]
    total = epochs * len(batches)
    sched = torch.optim.lr_scheduler.LambdaLR(model.opt, lambda k: min(1.0, (k + 1) / (0.1 * total)) * max(0.0, 1 - k / total))
    lossf = torch.nn.CrossEntropyLoss(ignore_index=-1)
    t0, history = time.time(), []
    for ep in range(1, epochs + 1):
        model.train(True)
        for b in rng.permutation(len(batches)):
            H, O, M, Y = batch([train[i] for i in batches[b]], True)
            loss = lossf(model.logits(H, O, M).reshape(-1, 3), Y.reshape(-1))
            model.opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.params, 1.0)
            model.opt.step()
            sched.step()
        row = {"epoch": ep, "dev_TUNED": prf([x[2] for x in dev], predict(model, dev)),
               "heldout": prf([x[2] for x in test], predict(model, test)), "seconds": round(time.time() - t0, 1)}
        history.append(row)
        log(f"  epoch {ep}: dev (tuned) F1 {row['dev_TUNED']['f1']:.4f}; held out F1 {row['heldout']['f1']:.4f} "
            f"(P {row['heldout']['precision']:.4f}, R {row['heldout']['recall']:.4f}); {row['seconds']:.0f} s")
    best = max(history, key=lambda r: r["dev_TUNED"]["f1"])  # the epoch dev would choose
    return {"fold": fold, "test_events": test_events, "history": history, "epoch_chosen_on_dev": best["epoch"],
            "heldout_at_that_epoch": best["heldout"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--folds", default="0", help="comma-separated fold numbers, 0-4 (default 0)")
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--lr", type=float, default=5e-5)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--cache", type=Path, default=DEFAULT_CACHE, help="benchmarks/mentions.py's feature cache")
    ap.add_argument("--json", help="write the per-epoch figures here")
    ap.add_argument("--quick", action="store_true", help="a few tweets of 5 events, one epoch (checks the pipeline)")
    args = ap.parse_args(argv)
    try:
        folds = [int(f) for f in args.folds.split(",")]
    except ValueError:
        ap.error("--folds: comma-separated integers")
    if not folds or any(not 0 <= f < N_FOLDS for f in folds) or args.epochs < 1:
        ap.error(f"--folds must be in 0-{N_FOLDS - 1} and --epochs >= 1")
    corpus = load_corpus(args.data)
    if args.quick:
        corpus = {e: {"train": t["train"][:40], "dev": t["dev"][:10]} for e, t in sorted(corpus.items())[:5]}
        args.epochs = 1
    events = sorted(corpus)
    ex = corpus_examples(corpus, LAYERS, args.cache)
    out = {"experiment": "fine-tuned MiniLM layers 5-6 + linear head (not shipped)", "quick": args.quick, "epochs": args.epochs,
           "lr": args.lr, "seed": args.seed, "folds": [run_fold(ex, events, f, args.epochs, args.lr, args.seed) for f in folds]}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
