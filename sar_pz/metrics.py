"""Scores of a set of episodes, from each episode's last infos: success, milestone rates, a
Crafter-style score and the return normalised between the random policy and the expert.

>>> from sar_pz import metrics
>>> last = [{"milestones": {"collect_X": True, "save_0": True, "no_collision": True}},
...         {"milestones": {"collect_X": True, "save_0": False, "no_collision": False}}]
>>> metrics.success_rate(last), metrics.milestone_rates(last)["collect_X"]
(0.5, 1.0)
>>> round(metrics.crafter_score(metrics.milestone_rates(last)), 2)
63.05

* success: every ``save_<i>`` milestone reached (all victims saved);
* `milestone_rates`: the share of episodes that reached each milestone (`sar_pz.milestones`);
* `crafter_score` (Hafner 2021): ``exp(mean(ln(1 + s))) - 1`` over the milestones' success
  rates ``s`` in percent, so rare milestones weigh more than with a plain mean (0..100);
* `normalized_return`: ``100 (R - R_random) / (R_expert - R_random)``;
* `team_info`: a team's last info from its robots' (who did what: `sar_pz.teamwork`).

Infos may come from any form: a dict, or (the PettingZoo numeric modes) an array in the order
of `sar_pz.milestones.milestone_names`, for which pass `names`.
"""

from __future__ import annotations

import math
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from sar_pz.milestones import as_dict


def _milestones(last_infos: Iterable[Mapping[str, Any]], names: Sequence[str] | None) -> list[dict[str, bool]]:
    out = []
    for info in last_infos:
        if "milestones" not in info:
            raise ValueError("an info without 'milestones': pass each episode's last info of a sar-pz env")
        value = info["milestones"]
        if not isinstance(value, dict) and names is None:
            raise ValueError("milestones given as an array: pass names=milestone_names(scenario)")
        out.append(as_dict(value, tuple(names or ())))
    if not out:
        raise ValueError("no episodes")
    return out


def succeeded(milestones: Mapping[str, bool]) -> bool:
    """Whether an episode that ended with these milestones saved every victim."""
    saves = [v for k, v in milestones.items() if k.startswith("save_")]
    return bool(saves) and all(saves)


def success_rate(last_infos: Iterable[Mapping[str, Any]], names: Sequence[str] | None = None) -> float:
    """The share of episodes that saved every victim."""
    ms = _milestones(last_infos, names)
    return float(np.mean([succeeded(m) for m in ms]))


def milestone_rates(last_infos: Iterable[Mapping[str, Any]], names: Sequence[str] | None = None) -> dict[str, float]:
    """Each milestone's rate: the share of episodes that reached it (in the milestones' order)."""
    ms = _milestones(last_infos, names)
    keys = list(ms[0])
    if any(list(m) != keys for m in ms):
        raise ValueError("episodes of different levels: their milestones differ")
    return {k: float(np.mean([m[k] for m in ms])) for k in keys}


def crafter_score(rates: Mapping[str, float]) -> float:
    """The geometric mean of ``1 + rate`` (rates in percent), minus 1: 0 (nothing) .. 100 (all)."""
    if not rates:
        raise ValueError("no milestone rates")
    values = [100.0 * float(r) for r in rates.values()]
    if any(not 0.0 <= v <= 100.0 for v in values):
        raise ValueError(f"rates must lie in [0, 1], got {sorted(rates.values())}")
    return math.exp(float(np.mean(np.log1p(values)))) - 1.0


def normalized_return(mean_return: float, random_return: float, expert_return: float) -> float:
    """`mean_return` on the scale random 0, expert 100."""
    if not expert_return > random_return:
        raise ValueError(f"the expert's return ({expert_return}) must exceed the random policy's ({random_return})")
    return 100.0 * (float(mean_return) - random_return) / (expert_return - random_return)


def team_info(ends: Sequence[Mapping[str, Any]], names: Sequence[str]) -> dict[str, Any]:
    """A team's last info from its robots' last infos `ends`: a milestone reached by any robot
    (``no_collision``: by every robot), the collisions and hazard entries summed."""
    from sar_pz.milestones import NO_COLLISION

    ms = [as_dict(e["milestones"], tuple(names)) for e in ends]
    return {"milestones": {n: all(m[n] for m in ms) if n == NO_COLLISION else any(m[n] for m in ms) for n in names},
            "collisions": sum(e["collisions"] for e in ends), "hazard_entries": sum(e["hazard_entries"] for e in ends)}


def summary(returns: Sequence[float], last_infos: Sequence[Mapping[str, Any]], names: Sequence[str] | None = None,
            reference: tuple[float, float] | None = None) -> dict[str, Any]:
    """Every score of a set of episodes (their returns and last infos); with `reference`
    ``(random return, expert return)``, the normalised return too."""
    if len(returns) != len(last_infos):
        raise ValueError(f"{len(returns)} returns for {len(last_infos)} episodes")
    rates = milestone_rates(last_infos, names)
    out: dict[str, Any] = {"episodes": len(returns), "success": success_rate(last_infos, names),
                           "return": float(np.mean(returns)), "milestones": rates, "score": crafter_score(rates)}
    if reference is not None:
        out["normalized_return"] = normalized_return(out["return"], *reference)
    return out
