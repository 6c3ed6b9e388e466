"""Who did what in a team's episodes: the division of labour on the multi-robot levels.

>>> from sar_pz import teamwork
>>> row = teamwork.evaluate({"level": "Collect", "n_robots": 2, "size": 7, "map_seed": "test",
...                          "reward_sharing": "team", "episode_end": "all"}, "expert", episodes=20)
>>> row["success"], row["split"], row["saves_by_robot"]     # doctest: +SKIP

`TeamRecorder` follows the episodes of a `sar_pz.vector.make_parallel_vec` env (one per world,
``autoreset_mode="disabled"``) from the infos of its steps, and `TeamEpisode` is what it keeps of
each: which information types each robot held at its end (``collect_<T>`` is per robot: every
robot collects the types itself), how many victims each robot saved (its ``save`` events; saving
a saved victim is a wrong action, so each is one victim) and which robot saved each victim
(``-1``: not saved; ``-2``: saved in a cycle in which several robots saved, where the infos do
not tell which saved which; the generated levels have one victim, so never there).

A robot's *work* in an episode is the number of types it collected plus the victims it saved.
Per episode (`division` averages them over the episodes):

* ``split``: more than one robot did some work (1) or not (0);
* ``work_entropy``: the entropy of the robots' shares of the team's work, over ``ln R``: 0 when
  one robot did it all (or nobody did anything), 1 when every robot did the same amount;
* ``overlap``: of the types some robot collected, the share that two or more robots collected
  (the same information point visited by several robots; 0 when nobody collected any);
* ``idle``: the share of the robots that did no work;

and per robot ``r`` (over the episodes): ``saves_by_robot[r]``, the victims it saved per episode,
``types_by_robot[r]``, the types it held at its end, and ``collected_by[T][r]``, the share of
the episodes in which it held ``T``. `evaluate` plays a team on a level's maps and returns these
with the team's outcome: success, victims saved, collisions, steps, return and the Crafter-style
milestone score (`sar_pz.metrics`, a team reaching a milestone when any robot does).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from sar_pz import metrics
from sar_pz.world import EV_SAVE

__all__ = ["TeamEpisode", "TeamRecorder", "work", "share_entropy", "episode_division", "division", "evaluate",
           "DIVISION", "UNSAVED", "SEVERAL"]

DIVISION = ("split", "work_entropy", "overlap", "idle")  # the per-episode measures, in `division`'s order
UNSAVED, SEVERAL = -1, -2  # `TeamEpisode.saved_by` when no robot, or one of several in the same cycle, saved it


@dataclass(frozen=True)
class TeamEpisode:
    """One team episode: ``collected`` ``(R, T)`` bool (robot r held type t at its end),
    ``saves`` ``(R,)`` (victims robot r saved), ``saved_by`` (per victim: the robot, `UNSAVED`
    or `SEVERAL`), ``types`` (the type names, in the scenario's order)."""

    collected: np.ndarray
    saves: np.ndarray
    saved_by: tuple[int, ...]
    types: tuple[str, ...]


def work(ep: TeamEpisode) -> np.ndarray:
    """Each robot's work: the types it collected plus the victims it saved ``(R,)``."""
    return ep.collected.sum(1) + ep.saves


def share_entropy(units: Sequence[float]) -> float:
    """The entropy of the shares of `units` over ``ln(len(units))``: 0 (one did all, or none
    did anything) .. 1 (equal shares). One robot: 0."""
    u = np.asarray(units, float)
    if (u < 0).any():
        raise ValueError(f"work must be >= 0, got {u.tolist()}")
    total = u.sum()
    if len(u) < 2 or total == 0:
        return 0.0
    p = u[u > 0] / total
    return float(-(p * np.log(p)).sum() / np.log(len(u)))


def episode_division(ep: TeamEpisode) -> dict[str, float]:
    """The per-episode measures of `DIVISION` (see the module docstring)."""
    units = work(ep)
    collected_by = ep.collected.sum(0)
    any_type = int((collected_by > 0).sum())
    return {"split": float((units > 0).sum() > 1), "work_entropy": share_entropy(units),
            "overlap": float((collected_by >= 2).sum() / any_type) if any_type else 0.0,
            "idle": float((units == 0).mean())}


def division(episodes: Sequence[TeamEpisode]) -> dict[str, Any]:
    """The means over `episodes` of `episode_division`, with the per-robot ``saves_by_robot``,
    ``types_by_robot`` and ``collected_by`` (see the module docstring)."""
    if not episodes:
        raise ValueError("no episodes")
    per = [episode_division(ep) for ep in episodes]
    out: dict[str, Any] = {k: float(np.mean([p[k] for p in per])) for k in DIVISION}
    collected = np.stack([ep.collected for ep in episodes]).astype(float)  # (E, R, T)
    out["saves_by_robot"] = np.mean([ep.saves for ep in episodes], 0).tolist()
    out["types_by_robot"] = collected.sum(2).mean(0).tolist()
    out["collected_by"] = {t: collected[:, :, k].mean(0).tolist() for k, t in enumerate(episodes[0].types)}
    return out


class TeamRecorder:
    """The episodes of a team vector env, one per world, from its step infos (`step`): each robot's
    last info (`ends`), the team's return and steps, and who collected and saved what (`episodes`)."""

    def __init__(self, num_envs: int, n_robots: int, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.types = tuple(n.removeprefix("collect_") for n in self.names if n.startswith("collect_"))
        self._save_cols = [k for k, n in enumerate(self.names) if n.startswith("save_")]
        self.returns, self.steps = np.zeros(num_envs), np.zeros(num_envs, np.int64)
        self.last: list[list[dict | None]] = [[None] * n_robots for _ in range(num_envs)]
        self.saved = np.zeros((num_envs, len(self._save_cols)), bool)
        self.saves = np.zeros((num_envs, n_robots), np.int64)
        self.saved_by = np.full((num_envs, len(self._save_cols)), UNSAVED, np.int64)

    def step(self, rewards: np.ndarray, infos: dict[str, np.ndarray]) -> None:
        """Take one step's team rewards ``(N, R)`` and infos (those of `TeamVectorEnv.step`)."""
        active = infos["active"]
        running = active.any(1)
        self.steps += running
        self.returns += np.where(active, rewards, 0.0).sum(1) / np.maximum(active.sum(1), 1)  # the team reward
        for i, r in zip(*active.nonzero()):
            self.last[i][r] = {k: infos[k][i, r] for k in ("milestones", "collisions", "hazard_entries")}
        now = (infos["milestones"][:, :, self._save_cols] * active[..., None]).any(1)
        savers = active & (infos["event"] == EV_SAVE)
        self.saves += savers
        for i in (now & ~self.saved).any(1).nonzero()[0]:
            who = savers[i].nonzero()[0]
            self.saved_by[i, now[i] & ~self.saved[i]] = who[0] if len(who) == 1 else SEVERAL
        self.saved |= now

    def ends(self, i: int) -> list[dict]:
        """The last infos of world `i`'s robots (those that stepped)."""
        return [e for e in self.last[i] if e is not None]

    def episodes(self) -> list[TeamEpisode]:
        """Every world's `TeamEpisode`."""
        t = len(self.types)
        out = []
        for i, ends in enumerate(self.last):
            collected = np.array([np.asarray(e["milestones"][:t], bool) if e is not None else np.zeros(t, bool)
                                  for e in ends]).reshape(len(ends), t)
            out.append(TeamEpisode(collected, self.saves[i].copy(), tuple(int(v) for v in self.saved_by[i]),
                                   self.types))
        return out


Act = Callable[[dict], np.ndarray]


def evaluate(config: dict, act: Act | str, episodes: int, seed: int = 0, reset_seed: int = 1_000_000_000
             ) -> dict[str, Any]:
    """`episodes` team episodes of a `make_parallel_vec` env of `config` (its kwargs, as given: its
    ``map_seed`` chooses the maps), one per world, world ``k`` reset with seed ``reset_seed + k``: `act` is ``act(obs) -> (N, R) actions``,
    ``"expert"`` (`sar_pz.expert`'s team plan) or ``"random"`` (uniform among the allowed actions,
    from ``default_rng(seed)``). Returns success, score, return, victims_saved, collisions, steps
    (means over the episodes) and `division`'s measures."""
    from sar_pz.milestones import milestone_names
    from sar_pz.vector import make_parallel_vec

    venv = make_parallel_vec(episodes, autoreset_mode="disabled", expert_advice=act == "expert", **config)
    obs, infos = venv.reset(seed=reset_seed)
    names = milestone_names(venv.scenario)
    rec = TeamRecorder(episodes, venv.n_robots, names)
    rng = np.random.default_rng(seed)
    while not (venv.terminated | venv.truncated).all():
        if act == "expert":
            actions = infos["expert_action"]
        elif act == "random":
            actions = ((rng.random(obs["action_mask"].shape) + 1.0) * obs["action_mask"]).argmax(-1)
        else:
            actions = act(obs)
        obs, rewards, _, _, infos = venv.step(np.asarray(actions, np.int64))
        rec.step(rewards, infos)
    teams = [metrics.team_info(rec.ends(i), names) for i in range(episodes)]
    victims = [k for k in names if k.startswith("save_")]
    summary = metrics.summary(list(rec.returns), teams)
    return {"success": summary["success"], "score": summary["score"], "return": summary["return"],
            "victims_saved": float(np.mean([sum(t["milestones"][v] for v in victims) for t in teams])),
            "collisions": float(np.mean([t["collisions"] for t in teams])), "steps": float(rec.steps.mean()),
            **division(rec.episodes())}
