"""The protocol of the deep arms, built-in or your own: same maps, seeds, budgets, greedy
evaluation, rows and plots as the tabular arms.

An arm is
* a built-in deep arm (`sar_pz.baselines.DEEP_ARMS`: ``ppo``, ``a2c``, ``dqn``, ``maskable-ppo``,
  ``ppo-att``, ``hrl-ppo``), optionally ``arm:<mode>``, the language mode of its observation (``none``, ``oracle``,
  ``embedded``, ``ollama``: how what the robot hears is grounded; default: the benchmark's ``--language``);
* or a plug-in ``package.module:make`` (or ``path/to/file.py:make``), optionally followed by
  ``:<mode>``: any factory ``make(env, seed)`` returning an object with Stable-Baselines3's
  interface, ``learn(total_timesteps)`` and ``predict(observation, deterministic=True,
  action_masks=None) -> (action, state)``. Every SB3 / sb3-contrib algorithm fits
  (``lambda env, seed: QRDQN("MlpPolicy", env, seed=seed)``), and so does your own code. A module
  that is not installed is looked up from the current directory too.

Each run: `baselines.make_env` builds the env (SAR-v0 on the map, seeded by `run_seed`), the
factory builds the agent on it, ``learn(budget)`` trains it; the env records every training
episode (return, length, success, environment steps so far), and every ``budget / evals`` steps
(at an episode's end) and after training the agent plays one greedy episode
(``deterministic=True``; ``action_masks`` is passed, the `useful` mask, when its ``predict``
takes it). A run is one unit of `sar_pz.bench.backend.map_jobs` (a process or a Ray task) and
depends only on its job, so results depend neither on the workers nor on the backend.
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from sar_pz.bench.backend import map_jobs, progress_bar
from sar_pz.observation import (
    LANGUAGE_MODES as OBS_MODES,  # an arm's observation: a language mode
)

EVALS = 10  # greedy evaluations during a run (plus the final one)


@dataclass(frozen=True)
class DeepArm:
    """A parsed arm: its label (as given), the built-in name or the plug-in target, its mode."""

    label: str
    builtin: str | None
    target: str | None
    mode: str
    path: str | None = None  # a directory the plug-in's module is found from


def _builtin_names() -> tuple[str, ...]:
    from sar_pz.baselines import DEEP_ARMS

    return DEEP_ARMS


def parse_arm(name: str, language: str = "oracle") -> DeepArm:
    """``"ppo"``, ``"ppo:none"``, ``"pkg.mod:make"``, ``"pkg.mod:make:oracle"``, ``"file.py:make"``."""
    name = name.strip()
    head, _, tail = name.partition(":")
    if head in _builtin_names():
        return DeepArm(name, head, None, _check_mode(name, tail or language))
    if not tail:
        raise ValueError(f"unknown arm {name!r}")
    attr, _, mode = tail.partition(":")
    mode = _check_mode(name, mode or language)
    if not attr.isidentifier():
        raise ValueError(f"arm {name!r}: expected package.module:factory, with a factory name after ':'")
    return DeepArm(name, None, f"{head}:{attr}", mode)


def _check_mode(name: str, mode: str) -> str:
    if mode not in OBS_MODES:
        raise ValueError(f"arm {name!r}: the language mode after ':' must be one of {', '.join(OBS_MODES)}")
    return mode


def is_deep_arm(name: str) -> bool:
    try:
        parse_arm(name)
    except ValueError:
        return False
    return True


def load_factory(arm: DeepArm) -> Callable[[Any, int], Any]:
    """The ``make(env, seed)`` of an arm; a clear error when a plug-in cannot be found."""
    if arm.builtin is not None:
        from sar_pz.baselines import factory

        return factory(arm.builtin)
    module, _, attr = arm.target.partition(":")
    if module.endswith(".py"):
        path = Path(module)
        if not path.exists():
            raise ValueError(f"--arms {arm.label}: no file {module}")
        spec = importlib.util.spec_from_file_location(f"sar_pz_plugin_{path.stem}", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    else:
        for extra in [arm.path or os.getcwd()]:
            if importlib.util.find_spec(module.split(".")[0]) is None and extra not in sys.path:
                sys.path.insert(0, extra)
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as err:
            raise ValueError(f"--arms {arm.label}: cannot import {module!r} ({err}); give an installed module "
                             "or one importable from the current directory, or a file path.py:factory") from None
    make = getattr(mod, attr, None)
    if not callable(make):
        raise ValueError(f"--arms {arm.label}: {module} has no callable {attr!r}")
    return make


def resolve(name: str, language: str) -> DeepArm:
    """`parse_arm`, then the plug-in is imported once here (a built-in arm's extra is checked), so a
    bad or missing one fails before training."""
    arm = parse_arm(name, language)
    if arm.target is None:
        from sar_pz.baselines import require_arm

        require_arm(arm.builtin)
    else:
        arm = DeepArm(arm.label, None, arm.target, arm.mode, os.getcwd())
        load_factory(arm)
    return arm


def run_seed(seed: int, arm: str, reward: str, i: int) -> int:
    """The seed of run `i` of `arm` under `reward` (stable across processes and machines)."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(arm.encode()), zlib.crc32(reward.encode()), int(i)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def _takes_masks(agent: Any) -> bool:
    try:
        params = inspect.signature(agent.predict).parameters
    except (TypeError, ValueError):
        return False
    return "action_masks" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def greedy_episode(agent: Any, scenario: Any, reward: str, language: str, seed: int) -> dict:
    """One deterministic episode of `agent` on a fresh env: steps, collisions, success, return."""
    from sar_pz.baselines import sar_env

    env = sar_env(scenario, reward, language)
    obs, info = env.reset(seed=seed)
    masks = _takes_masks(agent)
    steps, total, terminated, truncated = 0, 0.0, False, False
    while not (terminated or truncated):
        kw = {"action_masks": env.action_masks()} if masks else {}
        action, _ = agent.predict(obs, deterministic=True, **kw)
        obs, r, terminated, truncated, info = env.step(int(np.asarray(action).reshape(-1)[0]))
        steps += 1
        total += r
    env.close()
    return {"steps": steps, "collisions": int(info.get("collisions", 0)), "success": bool(info.get("is_success")),
            "return": float(total)}


def train_run(job: tuple, report: Callable[[int], None] | None = None) -> dict:
    """One run (a unit of `sar_pz.bench.backend.map_jobs`):
    ``job = (scenario, arm, reward, budget, episodes, seed, evals)``; returns plain arrays."""
    try:  # one thread per run process (a plug-in arm may not use torch at all)
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    from sar_pz.baselines import make_env

    scenario, arm, reward, budget, episodes, seed, evals = job
    t0 = time.perf_counter()
    env = make_env(scenario, reward=reward, language=arm.mode, seed=seed)
    log = env.get_wrapper_attr("log")
    factory = load_factory(arm)
    try:
        agent = factory(env, seed)
    except Exception as err:  # a plug-in's own failure, named as the arm's
        raise RuntimeError(f"arm {arm.label}: make(env, seed) raised {type(err).__name__}: {err}") from err
    for method in ("learn", "predict"):
        if not callable(getattr(agent, method, None)):
            raise TypeError(f"arm {arm.label}: the factory returned {type(agent).__name__!r}, which has no {method}(); "
                            "it must have SB3's learn(total_timesteps) and predict(observation, deterministic=True)")
    checkpoints = {"steps": [], "success": [], "return": []}
    every = max(1, int(budget) // max(1, evals))
    next_eval = [every]

    def on_episode(lg: Any) -> None:
        if lg.steps >= next_eval[0] and lg.steps < budget:
            g = greedy_episode(agent, scenario, reward, arm.mode, seed)
            checkpoints["steps"].append(lg.steps)
            checkpoints["success"].append(g["success"])
            checkpoints["return"].append(g["return"])
            next_eval[0] = (lg.steps // every + 1) * every

    log.on_episode = on_episode if evals > 0 else None
    log.on_step = report
    agent.learn(total_timesteps=int(budget))
    log.on_episode = log.on_step = None
    train_s = time.perf_counter() - t0
    final = greedy_episode(agent, scenario, reward, arm.mode, seed)
    checkpoints["steps"].append(log.steps)
    checkpoints["success"].append(final["success"])
    checkpoints["return"].append(final["return"])
    returns = np.asarray(log.returns, float)
    curve = np.full(episodes, np.nan)
    curve[: min(episodes, returns.size)] = returns[:episodes]
    env.close()
    return {"curves": curve, "steps": final["steps"], "collisions": final["collisions"], "success": final["success"],
            "greedy_return": final["return"], "env_steps": int(log.steps), "episodes_done": int(returns.size),
            "train_s": train_s, "episode_steps": np.asarray(log.lengths, np.int32),
            "episode_success": np.asarray(log.success, bool), "episode_held": np.asarray(log.held, np.int8),
            "checkpoints": checkpoints}


def run_deep_arms(scenario: Any, arms: Sequence[str], rewards: Sequence[str], runs: int, episodes: int, seed: int = 0,
                  language: str = "oracle", progress: bool = True, budget: int | dict | None = None,
                  workers: int = 1, backend: str = "local", address: str | None = None,
                  evals: int = EVALS) -> dict[tuple[str, str], dict]:
    """Train and evaluate deep arms: per (arm label, reward), the runs' arrays in the form of
    `sar_pz.bench.paper.run_tabular` (``curves`` runs x episodes, NaN past a run's completed
    episodes; ``steps``, ``collisions``, ``success``, ``greedy_return``, ``env_steps``,
    ``episodes_done``, ``train_s``) plus per-run lists ``episode_steps``, ``episode_success``
    and ``checkpoints``. `budget`: environment steps per run, one number or one per reward; by
    default the tabular ``flat`` learner's (`measure_budget`)."""
    from sar_pz import scenarios

    sc = scenarios.load(scenario)
    parsed = [resolve(a, language) for a in arms]
    if budget is None:
        budget = measure_budget(sc, rewards, episodes, seed=seed)
    budgets = budget if isinstance(budget, dict) else {r: int(budget) for r in rewards}
    jobs, keys = [], []
    for arm in parsed:
        for r in rewards:
            for i in range(runs):
                jobs.append((sc, arm, r, int(budgets[r]), episodes, run_seed(seed, arm.label, r, i), evals))
                keys.append((arm.label, r))
    sizes = [j[3] for j in jobs]
    bar = progress_bar(sum(sizes), "deep", unit="step") if progress else None
    try:
        # spawn: torch in forked children of a process that used it can hang
        results = map_jobs(train_run, jobs, backend=backend, workers=workers, address=address, bar=bar,
                           sizes=sizes, start_method="spawn")
    finally:
        if bar is not None:
            bar.close()
    ragged = ("episode_steps", "episode_success", "episode_held", "checkpoints")
    out: dict[tuple[str, str], dict] = {}
    for key in dict.fromkeys(keys):
        mine = [res for k, res in zip(keys, results) if k == key]
        out[key] = {name: (list if name in ragged else np.stack)([res[name] for res in mine]) for name in mine[0]}
        out[key]["budget"] = budgets[key[1]]
    return out


def measure_budget(scenario: Any, rewards: Sequence[str], episodes: int, seed: int = 0, runs: int = 4) -> dict[str, int]:
    """Mean environment steps of `runs` tabular ``flat`` runs over `episodes` episodes, per reward
    (the batched trainer, one seeded shard: about a second for the paper's 1500 episodes)."""
    from sar_pz import scenarios
    from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
    from sar_pz.robot.learner import Hyperparameters

    sc = scenarios.load(scenario)
    specs = [RunSpec("flat", r) for r in rewards for _ in range(runs)]
    res = train_batched(sc, specs, Hyperparameters(episodes=episodes), seed=seed * 1009, facts=heard_facts(sc, seed=seed))
    steps = np.asarray(res.env_steps, float).reshape(len(rewards), runs)
    return {r: int(round(float(steps[j].mean()))) for j, r in enumerate(rewards)}


