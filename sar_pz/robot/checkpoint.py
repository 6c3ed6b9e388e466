"""Saving and loading trained learners: arrays in a ``.npz`` plus JSON metadata (scenario
fingerprint, arm, reward mode, hyperparameters, sar-pz version). Loading against another
scenario is a clear `CheckpointError`."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from sar_pz.robot.learner import ARMS, Hyperparameters, TabularLearner
from sar_pz.scenarios import Scenario
from sar_pz.world import World

FORMAT = "sar-pz/checkpoint@1"


class CheckpointError(ValueError):
    """A checkpoint cannot be used (unreadable, another format, another scenario)."""


def save(path: str | os.PathLike, learner: TabularLearner, reward: str, extra: dict | None = None) -> Path:
    """Write `learner` (all its runs) to `path` (``.npz`` is appended when missing)."""
    import sar_pz

    p = Path(path)
    if p.suffix != ".npz":
        p = p.with_suffix(p.suffix + ".npz") if p.suffix else p.with_suffix(".npz")
    p.parent.mkdir(parents=True, exist_ok=True)
    sc = learner.world.scenario
    meta = {
        "format": FORMAT, "version": sar_pz.__version__, "scenario": sc.name,
        "scenario_fingerprint": sc.fingerprint(), "reward": reward, "arms": [a.name for a in learner.arms],
        "copies": learner.copies, "hyperparameters": learner.hp.as_dict(), **(extra or {}),
    }
    arrays = {"q": learner.q, "epsilon": learner.epsilon}
    if learner._any_smdp:
        arrays["q_manager"] = learner.q_manager
    np.savez_compressed(p, meta=np.array(json.dumps(meta)), **arrays)
    return p


def read_meta(path: str | os.PathLike) -> dict:
    """The metadata of a checkpoint."""
    return _open(path)[0]


def load(path: str | os.PathLike, scenario: Scenario | str) -> tuple[TabularLearner, dict]:
    """A learner restored from `path` for `scenario` (a `Scenario`, a built-in name or a JSON path);
    raises `CheckpointError` on mismatch."""
    from sar_pz import scenarios

    scenario = scenarios.load(scenario)
    meta, arrays = _open(path)
    if meta.get("scenario_fingerprint") != scenario.fingerprint():
        raise CheckpointError(f"{path}: trained on scenario {meta.get('scenario')!r} "
                              f"({meta.get('scenario_fingerprint')}), not on {scenario.name!r} "
                              f"({scenario.fingerprint()})")
    arms = meta.get("arms")
    if not isinstance(arms, list) or not arms or not all(isinstance(a, str) for a in arms):
        raise CheckpointError(f"{path}: corrupt metadata (arms: {str(arms)[:80]})")
    unknown = [a for a in arms if a not in ARMS]
    if unknown:
        raise CheckpointError(f"{path}: unknown arms {unknown}")
    try:  # the rest of the metadata and the arrays: any inconsistency is a corrupt checkpoint
        world = World(scenario, meta["reward"])
        hp = Hyperparameters(**meta["hyperparameters"])
        learner = TabularLearner(world, arms, len(arms), hp, copies=int(meta.get("copies", 1)))
        if arrays["q"].shape != learner.q.shape:
            raise CheckpointError(f"{path}: Q-table of shape {arrays['q'].shape}, expected {learner.q.shape}")
        learner.q[:] = arrays["q"]
        learner.epsilon[:] = arrays["epsilon"]
        if "q_manager" in arrays and learner._any_smdp:
            learner.q_manager[:] = arrays["q_manager"]
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError) as err:
        detail = f"missing {err}" if isinstance(err, KeyError) else " ".join(str(err).split())[:200]
        raise CheckpointError(f"{path}: corrupt checkpoint ({detail})") from None
    return learner, meta


def _open(path: str | os.PathLike) -> tuple[dict, dict[str, Any]]:
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"{path}: no such checkpoint") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise CheckpointError(f"{path}: not a sar-pz checkpoint ({err})") from None
    try:
        meta = json.loads(str(arrays.pop("meta")))
    except (KeyError, ValueError):
        raise CheckpointError(f"{path}: not a sar-pz checkpoint (no metadata)") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT or "q" not in arrays or "epsilon" not in arrays:
        raise CheckpointError(f"{path}: not a {FORMAT} checkpoint")
    return meta, arrays
