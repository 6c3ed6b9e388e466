"""Does the reading agent of `sar-pz bench reading` read? Two checks on one trained reader.

    python benchmarks/reading_ablation.py --seed 0 --control --json docs/reports/2026-12-22-reading.json

The reader is trained as the bench trains it (`sar_pz.baselines.bc.record` of 1,000 expert
episodes on Words-7 train maps with ``phrasing="train"``, `sar_pz.baselines.bc.train`, 1,000
updates at least, 256 units), then, on the test maps:

* **ablation**: its greedy success and hazard entries under ``phrasing="test"`` as it is, with
  the words removed (``utterance`` ids and ``utterance_len`` zeroed before the network), and with
  the landmark names removed too;
* **control** (``--control``): the same network trained on the same steps with the words
  removed (``utterance`` and ``utterance_len`` zeroed in training and at test), so that what it
  gains over the egocentric MLP without reading shows (its landmark names, its cells' row and
  column embeddings);
* **grounding**: along the expert's test-map episodes (``phrasing="test"``), how well each channel
  of its per-cell told estimate (`sar_pz.baselines.reader.Reader.told`) separates the cells the
  informants have said are hazards from the others (ROC AUC; the labels are the ``hazard``
  channel of ``language="oracle"`` in the same episodes, which the same seeds and actions make
  step for step the same), at the steps whose last utterance is the Z informant's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch

from sar_pz import levels
from sar_pz.baselines import bc
from sar_pz.baselines.ego import spec_of
from sar_pz.baselines.greedy import EVAL_SEED, evaluate, level_envs
from sar_pz.bench.record import meta
from sar_pz.observation import CHANNELS


def _auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC by ranks (ties averaged)."""
    from scipy.stats import rankdata

    pos, neg = labels.sum(), (~labels).sum()
    if pos == 0 or neg == 0:
        return float("nan")
    ranks = rankdata(scores)
    return float((ranks[labels].sum() - pos * (pos + 1) / 2) / (pos * neg))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--min-updates", type=int, default=1000)
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--control", action="store_true", help="also train and test the network without words")
    p.add_argument("--json")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    data = bc.record("Words", 7, args.episodes, language="tokens", phrasing="train")
    spec = spec_of(levels.vector_env("Words", 1, size=7, language="tokens"))
    net, train = bc.train(data, spec, "reader", 256, seed=args.seed, min_updates=args.min_updates, augment=False)
    b = spec["blocks"]
    act = bc.act_fn(net)

    def without(*blocks: str):
        def a(obs: np.ndarray, infos: dict) -> np.ndarray:
            obs = obs.copy()
            for name in blocks:
                obs[:, slice(*b[name])] = 0.0
            return act(obs, infos)
        return a

    ablation = {}
    for name, fn in {"as trained": act, "no words": without("utterance", "utterance_len"),
                     "no words, no landmark names": without("utterance", "utterance_len", "landmarks")}.items():
        ev = evaluate(fn, "Words", 7, args.eval_episodes, language="tokens", phrasing="test")
        ablation[name] = {k: ev[k] for k in ("success", "hazard_entries", "score")}
        print(name, ablation[name], file=sys.stderr, flush=True)

    control = None
    if args.control:
        mute = bc.Data(data.obs.copy(), data.actions, data.masks, data.episodes)
        for name in ("utterance", "utterance_len"):
            mute.obs[:, slice(*b[name])] = 0.0
        muted, mtrain = bc.train(mute, spec, "reader", 256, seed=args.seed, min_updates=args.min_updates, augment=False)
        mact = bc.act_fn(muted)

        def muted_act(obs: np.ndarray, infos: dict) -> np.ndarray:
            obs = obs.copy()
            for name in ("utterance", "utterance_len"):
                obs[:, slice(*b[name])] = 0.0
            return mact(obs, infos)

        ev = evaluate(muted_act, "Words", 7, args.eval_episodes, language="tokens", phrasing="test")
        control = {"train_accuracy": mtrain["accuracy"], **{k: ev[k] for k in ("success", "hazard_entries",
                                                                                "collisions", "score")},
                   "milestones": ev["milestones"]}
        print("control", control, file=sys.stderr, flush=True)

    # grounding: the estimate against what was said, along the expert's test-map episodes
    n = args.eval_episodes
    tok = level_envs("Words", n, 7, "test", infos=True, expert_advice=True, language="tokens", phrasing="test")
    ora = level_envs("Words", n, 7, "test", infos=True, expert_advice=True, language="oracle", phrasing="test")
    (ot, it), (oo, _) = tok.reset(seed=EVAL_SEED), ora.reset(seed=EVAL_SEED)
    hz = ora.layout.blocks["told"][0] + CHANNELS.index("hazard") * 49
    running = np.ones(n, bool)
    est, lab = [], []
    z = levels.get("Words").scenario(7, 1_000_000).informants
    z_seat = [s.point for s in z].index("Z")
    while running.any():
        spk = ot[:, slice(*b["speaker"])]
        heard_z = running & (ot[:, b["utterance_len"][0]] > 0) & (spk.argmax(1) == z_seat)
        if heard_z.any():
            with torch.no_grad():
                told = net[0].told(torch.from_numpy(ot[heard_z])).numpy()  # (k, C, channels)
            est.append(told.reshape(-1, told.shape[2]))
            lab.append(oo[heard_z, hz:hz + 49].reshape(-1) > 0.5)
        a = it["expert_action"]
        ot, _, term, trunc, it = tok.step(a)
        oo, *_ = ora.step(a)
        running &= ~(term | trunc)
    est_a, lab_a = np.concatenate(est), np.concatenate(lab)
    grounding = {"cells": int(len(lab_a)), "told_hazard_cells": int(lab_a.sum()),
                 "auc_per_channel": [_auc(est_a[:, c], lab_a) for c in range(est_a.shape[1])]}
    print("grounding", grounding, file=sys.stderr)
    doc = {"meta": meta("reading-ablation", sys.argv[1:] if argv is None else argv,
                        program="python benchmarks/reading_ablation.py"),
           "seed": args.seed, "train": train, "ablation": ablation, "grounding": grounding, "control": control,
           "wall_s": time.perf_counter() - t0}
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
    print(json.dumps({k: doc[k] for k in ("ablation", "grounding", "control")}, indent=1))
    return doc


if __name__ == "__main__":
    main()
