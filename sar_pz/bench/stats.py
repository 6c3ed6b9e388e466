"""Statistics and curves shared by the benchmarks: confidence intervals over runs, the Wilson
interval of a success rate, and success against environment steps on a fixed grid."""

from __future__ import annotations

import math
import warnings
from typing import Sequence

import numpy as np

from sar_pz.extras import require

GRID_START, GRID_PER_DOUBLING = 250, 4  # success-vs-steps points: 250 steps, then 4 per doubling


def mean_ci95(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of a 95% confidence interval (Student's t) over runs."""
    v = np.asarray(values, float)
    if v.size < 2:
        return float(v.mean()) if v.size else math.nan, 0.0
    require("bench", "scipy")
    from scipy import stats

    half = stats.t.ppf(0.975, v.size - 1) * v.std(ddof=1) / math.sqrt(v.size)
    return float(v.mean()), float(half)


def wilson95(successes: int, n: int) -> list[float]:
    """The Wilson score 95% interval of a proportion."""
    if n == 0:
        return [0.0, 1.0]
    z = 1.959963984540054
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return [max(0.0, centre - half), min(1.0, centre + half)]


def steps_to(evals: Sequence[dict], target: float = 0.9) -> float | None:
    """Mean environment steps per run at the first evaluation with success rate >= `target`."""
    for e in evals:
        if e["success_rate"] >= target - 1e-12:
            return float(e["env_steps"])
    return None


def success_by_steps(lengths: Sequence[np.ndarray], success: Sequence[np.ndarray], grid: np.ndarray) -> np.ndarray:
    """Per run, the success rate of the training episodes that ended in each interval of `grid`
    (environment steps; NaN where a run ended none)."""
    out = np.full((len(lengths), grid.size), np.nan)
    edges = np.concatenate([[0], grid])
    for i, (n, ok) in enumerate(zip(lengths, success)):
        n, ok = np.asarray(n), np.asarray(ok, float)
        if n.size == 0:
            continue
        ends = np.cumsum(n)
        k = np.searchsorted(edges, ends, side="left") - 1
        k = np.clip(k, 0, grid.size - 1)
        inside = ends <= grid[-1]
        tot = np.bincount(k[inside], minlength=grid.size)
        hit = np.bincount(k[inside], weights=ok[inside], minlength=grid.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[i] = np.where(tot > 0, hit / np.maximum(tot, 1), np.nan)
    return out


def step_grid(max_steps: int) -> np.ndarray:
    """The success-vs-steps grid: quarter-octave points from 250 steps up to `max_steps`."""
    n = int(np.ceil(GRID_PER_DOUBLING * np.log2(max(max_steps, GRID_START) / GRID_START) - 1e-9)) + 1
    return np.round(GRID_START * 2.0 ** (np.arange(n) / GRID_PER_DOUBLING))


def steps_curve(data: dict, max_steps: int) -> dict:
    """The success-vs-steps summary of one (arm, reward): training-episode success per interval
    (mean over runs), and for deep arms the greedy checkpoints; plus ``steps_to_half``: the first
    grid point where the mean training success reaches 50% (None if never).

    The grid is fixed (``250 * 2 ** (k / 4)`` steps, to the first point at or past `max_steps`),
    so an arm's ``steps_to_half`` does not depend on which other arms ran beside it."""
    grid = step_grid(max_steps)
    per_run = success_by_steps(list(data["episode_steps"]), list(data["episode_success"]), grid)
    with np.errstate(invalid="ignore"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(per_run, axis=0)
    reach = np.flatnonzero(np.nan_to_num(mean, nan=0.0) >= 0.5)
    out = {"steps": grid.round().astype(int).tolist(), "training_success": [None if np.isnan(v) else float(v) for v in mean],
           "steps_to_half": int(grid[reach[0]]) if reach.size else None}
    if "episode_held" in data:  # how far the training episodes got: the share holding >= k types
        held = [np.asarray(h) for h in data["episode_held"]]
        every = np.concatenate(held) if held else np.zeros(0)
        if every.size:
            out["held_at_least"] = [float((every >= k).mean()) for k in range(1, int(every.max(initial=0)) + 2)]
    if "checkpoints" in data:
        cps = data["checkpoints"]
        out["greedy"] = [{"steps": [int(s) for s in c["steps"]], "success": [bool(v) for v in c["success"]]} for c in cps]
    return out
