"""Greedy evaluation of a learned policy on a level's held-out maps, shared by every deep arm
(``baselines/ppo.py --level``, `sar_pz.baselines.bc`, the SB3 arms of ``sar-pz bench levels``).

>>> from sar_pz.baselines.greedy import evaluate
>>> evaluate(lambda obs, infos: infos["action_mask"].argmax(axis=1), "Rescue", 7, episodes=4)["episodes"]  # doctest: +SKIP
4

`evaluate` runs one episode in each of `episodes` worlds of the level's native vector env on its
**test** maps (``map_seed="test"``; world ``i`` reset with seed ``EVAL_SEED + i``, so its map is
drawn from the test split by that seed, and every arm and run sees the same episodes) and scores
them with `sar_pz.metrics.summary` from each episode's last infos: success, return, milestone
rates and the Crafter-style score, plus the mean ``hazard_entries`` and ``collisions`` per episode. ``act(observations, infos) -> actions`` is the policy; the
infos are the vector env's (``infos["action_mask"]``, which an arm that does not mask ignores,
and ``infos["expert_action"]``, which only the `expert` reference reads). `reference` scores the
expert and the random policy (uniform among the allowed actions) on the same episodes: the ends
of the normalised return (random 0, expert 100). The evaluation env of a level, size and episode
count is built once per process and kept (its maps stay compiled); every call resets it with the
same seeds, so it plays the same episodes.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from sar_pz import levels, metrics

EVAL_SEED = 2_000_000  # reset seeds of the evaluation episodes: EVAL_SEED + i (no dataset or training run uses them)
EVAL_EPISODES = 100

Act = Callable[[np.ndarray, dict], np.ndarray]
_EVAL_ENVS: dict[tuple, Any] = {}


def level_envs(level: str, num_envs: int, size: int, map_seed: str | int = "train", infos: bool = False,
               autoreset_mode: str = "next_step", expert_advice: bool = False, **options: Any) -> Any:
    """The native vector env of `level` at `size` (``gymnasium.make_vec(..., vectorization_mode=
    "vector_entry_point")``); `options` are further env or level options (``language``,
    ``phrasing``, ``decoys``, ...)."""
    return levels.vector_env(level, num_envs, size=size, map_seed=map_seed, infos=infos,
                             autoreset_mode=autoreset_mode, expert_advice=expert_advice, **options)


def evaluate(act: Act, level: str, size: int, episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED,
             **options: Any) -> dict[str, Any]:
    """`act`'s greedy episodes on the test maps (see the module docstring): `sar_pz.metrics.summary`.
    `options` (``language=``, ``phrasing=``, ``decoys=``: none by default, the level's own) go to
    `level_envs`; each set of them has its own kept evaluation env."""
    key = (levels.get(level).name, int(size), int(episodes), repr(sorted(options.items())))
    if key not in _EVAL_ENVS:
        _EVAL_ENVS[key] = level_envs(level, episodes, size, "test", infos=True, expert_advice=True, **options)
    envs = _EVAL_ENVS[key]
    obs, infos = envs.reset(seed=seed)
    running = np.ones(episodes, bool)
    returns = np.zeros(episodes)
    counts = {"hazard_entries": np.zeros(episodes), "collisions": np.zeros(episodes)}
    last: list[dict | None] = [None] * episodes
    while running.any():
        actions = np.asarray(act(obs, infos), dtype=np.int64)
        obs, reward, term, trunc, infos = envs.step(actions)
        returns += np.where(running, reward, 0.0)
        ended = running & (term | trunc)
        ms = infos["milestones"]
        for i in ended.nonzero()[0].tolist():
            last[i] = {"milestones": {k: bool(v[i]) for k, v in ms.items() if not k.startswith("_")}}
            for name, count in counts.items():
                count[i] = infos[name][i]
        running &= ~ended
    out = metrics.summary(returns.tolist(), last)
    out.update({name: float(count.mean()) for name, count in counts.items()})  # per episode
    return out


def reference(level: str, size: int, episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED) -> dict[str, dict[str, Any]]:
    """``{"expert": ..., "random": ...}``: `evaluate` of the expert (``infos["expert_action"]``) and of
    the random policy (uniform among the allowed actions, drawn from ``default_rng(seed)``)."""
    rng = np.random.default_rng(seed)

    def uniform(obs: np.ndarray, infos: dict) -> np.ndarray:
        mask = infos["action_mask"].astype(bool)
        pick = rng.random(mask.shape) * mask
        return pick.argmax(axis=1)

    return {"expert": evaluate(lambda obs, infos: infos["expert_action"], level, size, episodes, seed),
            "random": evaluate(uniform, level, size, episodes, seed)}


def write_run(doc: dict, out: str | None) -> None:
    """The end of an arm's command line: its final greedy success on standard error, and its
    result `doc` as JSON in the file `out` (its folder made first) or on standard output."""
    import json
    import os
    import sys

    text = json.dumps(doc, indent=1)
    final = doc["eval"] if "eval" in doc else doc["evaluations"][-1]
    print(f"greedy success {final['success']:.2f} on {final['episodes']} test episodes", file=sys.stderr)
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        with open(out, "w", encoding="utf-8") as f:
            f.write(text + "\n")
    else:
        print(text)
