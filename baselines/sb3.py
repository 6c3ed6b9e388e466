"""The flat deep-RL arms of the paper benchmark: PPO, A2C, DQN (Stable-Baselines3) and
MaskablePPO (sb3-contrib) on ``sar_pz/SAR-v0``.

An arm is a name of `SB3_ARMS`, optionally suffixed with the observation mode,
``ppo:none`` / ``ppo:oracle`` (the default is the benchmark's ``--language``): with ``none``
the observation is the robot's cell, the information types held and the victims saved; with a
language mode the three told-fact channels (hazard, point of interest, victim per cell) are
appended, so grounded facts reach the network as inputs.

``maskable-ppo`` masks the actions that would be wrong: it trains and plays on the scenario with
``"action_mask": "useful"`` (the paper scenario allows all 14 actions and penalises the wrong
ones, so its mask is all ones and masking it would change nothing), and gets the mask from
`SAREnv.action_masks`. The other arms see the scenario as it is.

Each run trains for a budget of environment steps (by default the mean steps the tabular
``flat`` learner took over the same number of episodes), logs every episode's return through
SB3's `Monitor` (the learning curve: the first ``episodes`` returns, NaN past the episodes the
run completed), then plays one deterministic greedy episode. Run ``i`` of arm ``a`` under reward
``r`` is seeded by `run_seed` ``(seed, a, r, i)``, so results depend neither on the number of
workers nor on the backend (torch uses one thread per process).
"""

from __future__ import annotations

import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["SB3_ARMS", "Sb3Arm", "parse_arm", "run_seed", "sb3_kwargs", "train_sb3_run", "run_sb3_arms"]


@dataclass(frozen=True)
class Sb3Arm:
    """One SB3 learner: its class (``module:Name``), whether it uses the action mask, and its
    settings (SB3's defaults unless listed)."""

    name: str
    cls: str
    masked: bool = False
    kwargs: dict = field(default_factory=dict)


_ON_POLICY = {"gamma": 0.98, "ent_coef": 0.01}
SB3_ARMS: dict[str, Sb3Arm] = {a.name: a for a in (
    Sb3Arm("ppo", "stable_baselines3:PPO", kwargs={**_ON_POLICY, "n_steps": 512, "batch_size": 64}),
    Sb3Arm("a2c", "stable_baselines3:A2C", kwargs=dict(_ON_POLICY)),
    Sb3Arm("dqn", "stable_baselines3:DQN", kwargs={"gamma": 0.98, "train_freq": 4, "target_update_interval": 500,
                                                   "exploration_fraction": 0.45, "exploration_final_eps": 0.01}),
    Sb3Arm("maskable-ppo", "sb3_contrib:MaskablePPO", masked=True,
           kwargs={**_ON_POLICY, "n_steps": 512, "batch_size": 64}),
)}
OBS_MODES = ("none", "oracle", "embedded", "ollama")


def parse_arm(name: str, language: str = "oracle") -> tuple[str, str]:
    """``"ppo:none"`` -> ``("ppo", "none")``; a bare arm takes `language`."""
    base, _, mode = name.partition(":")
    if base not in SB3_ARMS:
        raise ValueError(f"unknown SB3 arm {base!r}; known: {', '.join(SB3_ARMS)}")
    mode = mode or language
    if mode not in OBS_MODES:
        raise ValueError(f"arm {name!r}: observation mode must be one of {', '.join(OBS_MODES)}")
    return base, mode


def is_sb3_arm(name: str) -> bool:
    base, _, mode = name.partition(":")
    return base in SB3_ARMS and (not mode or mode in OBS_MODES)


def run_seed(seed: int, arm: str, reward: str, i: int) -> int:
    """The seed of run `i` of `arm` under `reward` (stable across processes and machines)."""
    ss = np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(arm.encode()), zlib.crc32(reward.encode()), int(i)])
    return int(ss.generate_state(1)[0] & 0x7FFFFFFF)


def sb3_kwargs(arm: str, budget: int) -> dict:
    """The settings of `arm` for a training budget of `budget` environment steps."""
    spec = SB3_ARMS[arm]
    kw = dict(spec.kwargs)
    if arm == "dqn":
        kw["buffer_size"] = int(max(1000, min(budget, 100_000)))  # every transition of the run fits
        kw["learning_starts"] = int(min(1000, max(32, budget // 20)))
        kw["target_update_interval"] = int(min(kw["target_update_interval"], max(50, budget // 40)))
    if "n_steps" in kw and arm != "a2c":
        # at least 4 updates in the budget; a multiple of the minibatch (no truncated minibatches)
        kw["n_steps"] = int(max(64, min(kw["n_steps"], budget // 4) // 64 * 64))
    return kw


def _masked_scenario(scenario: Any) -> Any:
    from sar_pz import scenarios

    sc = scenarios.load(scenario)
    if sc.action_mask == "useful":
        return sc
    return scenarios.Scenario.from_dict({**sc.to_dict(), "action_mask": "useful"})


def _load_class(path: str) -> Any:
    import importlib

    module, _, name = path.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as err:
        pkg = "sb3-contrib" if module.startswith("sb3_contrib") else "stable-baselines3"
        raise ImportError(f"the SB3 arms need {pkg}: pip install {pkg}") from err


def train_sb3_run(job: tuple, report: Callable[[int], None] | None = None) -> dict:
    """One SB3 run (a unit of `benchmarks.backend.map_jobs`):
    ``job = (scenario, arm, reward, language, budget, episodes, seed)``; returns plain arrays."""
    import torch

    torch.set_num_threads(1)
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines import make_env

    scenario, arm, reward, language, budget, episodes, seed = job
    spec = SB3_ARMS[arm]
    sc = _masked_scenario(scenario) if spec.masked else scenario
    cls = _load_class(spec.cls)

    class _Progress(BaseCallback):
        def _on_step(self) -> bool:
            report(1)
            return True

    t0 = time.perf_counter()
    env = make_env(sc, reward=reward, language=language, seed=seed)
    model = cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **sb3_kwargs(arm, budget))
    model.learn(total_timesteps=int(budget), callback=_Progress() if report is not None else None)
    train_s = time.perf_counter() - t0
    returns = np.asarray(env.get_episode_rewards(), float)
    curve = np.full(episodes, np.nan)
    curve[: min(episodes, returns.size)] = returns[:episodes]
    steps, collisions, success, greedy_return = _greedy_episode(model, sc, reward, language, seed, spec.masked)
    env.close()
    return {"curves": curve, "steps": steps, "collisions": collisions, "success": success,
            "greedy_return": greedy_return, "env_steps": int(model.num_timesteps),
            "episodes_done": int(returns.size), "train_s": train_s}


def _greedy_episode(model: Any, scenario: Any, reward: str, language: str, seed: int, masked: bool):
    import gymnasium as gym

    env = gym.make("sar_pz/SAR-v0", scenario=scenario, reward=reward, language=language).unwrapped
    obs, info = env.reset(seed=seed)
    steps, total, terminated, truncated = 0, 0.0, False, False
    while not (terminated or truncated):
        kw = {"action_masks": env.action_masks()} if masked else {}
        action, _ = model.predict(obs, deterministic=True, **kw)
        obs, r, terminated, truncated, info = env.step(int(action))
        steps += 1
        total += r
    world_env = env.world_env
    success = bool(terminated and world_env.saved == world_env.world.all_saved)
    return steps, int(info.get("collisions", 0)), success, total


def run_sb3_arms(scenario: Any, arms: Sequence[str], rewards: Sequence[str], runs: int, episodes: int, seed: int = 0,
                 language: str = "oracle", progress: bool = True, budget: int | dict | None = None,
                 workers: int = 1, backend: str = "local", address: str | None = None) -> dict[tuple[str, str], dict]:
    """Train and evaluate the SB3 arms: per (arm, reward), the runs' arrays, in the form of
    `benchmarks.paper.run_tabular` (``curves`` runs x episodes with NaN past a run's completed
    episodes, ``steps``, ``collisions``, ``success``, ``greedy_return``, ``env_steps``,
    ``episodes_done``, ``train_s``).

    `budget`: environment steps per run, one number or one per reward; by default measured as
    the mean steps of the tabular ``flat`` learner over `episodes` episodes (`measure_budget`)."""
    from benchmarks.backend import map_jobs, progress_bar
    from sar_pz import scenarios

    sc = scenarios.load(scenario)
    parsed = {a: parse_arm(a, language) for a in arms}
    if budget is None:
        budget = measure_budget(sc, rewards, episodes, seed=seed)
    budgets = budget if isinstance(budget, dict) else {r: int(budget) for r in rewards}
    jobs, keys = [], []
    for a in arms:
        base, mode = parsed[a]
        for r in rewards:
            for i in range(runs):
                jobs.append((sc, base, r, mode, int(budgets[r]), episodes, run_seed(seed, a, r, i)))
                keys.append((a, r))
    sizes = [j[4] for j in jobs]
    bar = progress_bar(sum(sizes), "sb3", unit="step") if progress else None
    try:
        # spawn: torch in forked children of a process that used it can hang
        results = map_jobs(train_sb3_run, jobs, backend=backend, workers=workers, address=address, bar=bar,
                           sizes=sizes, start_method="spawn")
    finally:
        if bar is not None:
            bar.close()
    out: dict[tuple[str, str], dict] = {}
    for key in dict.fromkeys(keys):
        mine = [res for k, res in zip(keys, results) if k == key]
        out[key] = {name: np.stack([np.asarray(res[name]) for res in mine]) for name in mine[0]}
        out[key]["budget"] = budgets[key[1]]
    return out


def measure_budget(scenario: Any, rewards: Sequence[str], episodes: int, seed: int = 0, runs: int = 4) -> dict[str, int]:
    """Mean environment steps of `runs` tabular ``flat`` runs over `episodes` episodes, per reward
    (the batched trainer: about a second for the paper's 1500 episodes)."""
    from benchmarks.paper import run_tabular
    from sar_pz import scenarios
    from sar_pz.robot.batched import heard_facts

    sc = scenarios.load(scenario)
    data = run_tabular(sc, ["flat"], rewards, runs, episodes, seed=seed, workers=1, shards=1,
                       facts=heard_facts(sc, seed=seed), progress=False)
    return {r: int(round(float(data[("flat", r)]["env_steps"].mean()))) for r in rewards}
