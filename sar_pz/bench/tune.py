"""Tune a deep arm with Optuna, the way RL Baselines3 Zoo does, and ship the result.

    sar-pz bench tune --arm ppo|a2c|dqn|maskable-ppo [--world paper|generated] [--trials 10]
                      [--steps 30000] [--evals 5] [--reward dense] [--seed 0] [--out DIR] [--write]

(also ``python -m sar_pz.bench.tune ...``). Each trial samples settings from the arm's search
space (`SAMPLERS`: the Zoo's idea of one sampler per algorithm, with ranges for this task),
trains the arm on the world for ``--steps`` environment steps through the benchmark's own
protocol (`sar_pz.bench.deep`: the same env, seeds and greedy evaluation), and reports the greedy
episode's return ``--evals`` times during training; Optuna's TPE sampler proposes, its median
pruner stops trials that trail the median of earlier ones at the same step (after 3 trials and
the first report), as the Zoo's ``--pruner median`` does. The objective is the last greedy
return, plus 100 for a greedy success (a success outranks every failure).

``--world paper`` is the paper map; ``generated`` is `GENERATED` (a 10 x 10 world of
`sar_pz.scenarios.generate`, the ladder rung). ``--write`` stores the best settings in
``baselines/hyperparams.yml`` under the arm and the world's env id (``SAR-v0-paper`` /
``SAR-v0``), with the command that reproduces the search; every trial goes to
``DIR/<arm>-<world>.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable

from sar_pz.bench.jsonsafe import write_json
from sar_pz.extras import require

# generator 1: the world the stored settings (hyperparams.yml, docs/tuning) were tuned on
GENERATED = {"rows": 10, "cols": 10, "seed": 0, "n_victims": 1, "n_informants": 3, "generator": 1}
NETS = {"small": [64, 64], "medium": [128, 128]}


def _ppo(trial: Any) -> dict:
    n_steps = trial.suggest_categorical("n_steps", [32, 64, 128])
    return {
        "n_envs": 8, "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
        "n_epochs": trial.suggest_categorical("n_epochs", [4, 10]),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-3, 0.1, log=True),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "policy_kwargs": {"net_arch": NETS[trial.suggest_categorical("net_arch", list(NETS))]},
    }


def _a2c(trial: Any) -> dict:
    return {
        "n_envs": 8,
        "n_steps": trial.suggest_categorical("n_steps", [5, 8, 16, 32]),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 1.0]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "ent_coef": trial.suggest_float("ent_coef", 1e-3, 0.1, log=True),
        "normalize_advantage": trial.suggest_categorical("normalize_advantage", [False, True]),
        "policy_kwargs": {"net_arch": NETS[trial.suggest_categorical("net_arch", list(NETS))]},
    }


def _dqn(trial: Any) -> dict:
    return {
        "n_envs": 8,
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99, 0.995]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128]),
        "buffer_size": trial.suggest_categorical("buffer_size", [10_000, 50_000, 100_000]),
        "learning_starts": trial.suggest_categorical("learning_starts", [0, 1000, 5000]),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4, 8]),
        "target_update_interval": trial.suggest_categorical("target_update_interval", [250, 1000, 5000]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.1, 0.7),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.01, 0.2),
        "policy_kwargs": {"net_arch": NETS[trial.suggest_categorical("net_arch", list(NETS))]},
    }


SAMPLERS: dict[str, Callable[[Any], dict]] = {"ppo": _ppo, "a2c": _a2c, "dqn": _dqn, "maskable-ppo": _ppo}


def world(name: str) -> Any:
    from sar_pz import scenarios

    if name == "paper":
        return scenarios.load("paper")
    if name == "generated":
        return scenarios.generate(**GENERATED)
    return scenarios.load(name)


def _objective(arm: str, sc: Any, reward: str, steps: int, evals: int, seed: int, language: str) -> Callable:
    import optuna
    import torch

    from sar_pz.baselines import make_agent, make_env
    from sar_pz.bench.deep import greedy_episode

    torch.set_num_threads(1)

    def objective(trial: Any) -> float:
        settings = SAMPLERS[arm](trial)
        env = make_env(sc, reward=reward, language=language, seed=seed)
        log = env.get_wrapper_attr("log")
        agent = make_agent(arm, env, seed, settings)
        every = max(1, steps // evals)
        state = {"next": every, "value": -math.inf, "k": 0, "pruned": False}

        def on_episode(lg: Any) -> None:
            if lg.steps >= state["next"] and not state["pruned"]:
                g = greedy_episode(agent, sc, reward, language, seed)
                state["value"] = g["return"] + 100.0 * g["success"]
                state["k"] += 1
                state["next"] = (lg.steps // every + 1) * every
                trial.report(state["value"], lg.steps)
                if trial.should_prune():
                    state["pruned"] = True
                    raise optuna.TrialPruned()

        log.on_episode = on_episode
        try:
            agent.learn(total_timesteps=steps)
        finally:
            log.on_episode = None
            trial.set_user_attr("env_steps", log.steps)
            trial.set_user_attr("train_success", float(sum(log.success[-200:]) / max(1, len(log.success[-200:]))))
            env.close()
        g = greedy_episode(agent, sc, reward, language, seed)
        trial.set_user_attr("greedy_success", g["success"])
        return g["return"] + 100.0 * g["success"]

    return objective


def settings_of(arm: str, params: dict) -> dict:
    """The settings a trial's sampled parameters stand for (as written to hyperparams.yml)."""
    import optuna

    trial = optuna.trial.FixedTrial(params)
    return SAMPLERS[arm](trial)


def run(arm: str, world_name: str = "paper", trials: int = 10, steps: int = 30_000, evals: int = 5,
        reward: str = "dense", seed: int = 0, language: str = "oracle", out: str = "out/tune", write: bool = False,
        log: Callable[[str], None] = print) -> dict:
    require("tune", "optuna")
    import optuna

    if arm not in SAMPLERS:
        raise ValueError(f"--arm must be one of {', '.join(SAMPLERS)}, got {arm!r}")
    if trials < 1 or steps < 1 or evals < 1:
        raise ValueError("--trials, --steps and --evals must be at least 1")
    sc = world(world_name)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    # A journal file per search: an interrupted search resumes where it stopped (the Zoo's --storage).
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    storage = JournalStorage(JournalFileBackend(str(out_dir / f"{arm}-{world_name}.journal")))
    study = optuna.create_study(study_name=f"{arm}-{world_name}-{reward}-{steps}-s{seed}", storage=storage,
                                load_if_exists=True, direction="maximize",
                                sampler=optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(5, max(1, trials // 2))),
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0))
    trials = max(0, trials - len(study.trials))
    t0 = time.perf_counter()

    def progress(study: Any, trial: Any) -> None:
        log(f"trial {trial.number}: {trial.state.name.lower()} value {trial.value} "
            f"({time.perf_counter() - t0:.0f} s) {trial.params}")

    study.optimize(_objective(arm, sc, reward, steps, evals, seed, language), n_trials=trials, callbacks=[progress])
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = study.best_trial if done else None
    command = (f"sar-pz bench tune --arm {arm} --world {world_name} --trials {len(study.trials)} --steps {steps} --evals {evals} "
               f"--reward {reward} --seed {seed} --write")
    doc = {"arm": arm, "world": world_name, "scenario": sc.name, "reward": reward, "trials": len(study.trials), "steps": steps,
           "evals": evals, "seed": seed, "wall_s": time.perf_counter() - t0, "command": command,
           "best": None if best is None else {"number": best.number, "value": best.value, "params": best.params,
                                               "settings": settings_of(arm, best.params), **best.user_attrs},
           "all": [{"number": t.number, "state": t.state.name, "value": t.value, "params": t.params, **t.user_attrs}
                   for t in study.trials]}
    write_json(out_dir / f"{arm}-{world_name}.json", doc)
    if write and best is not None:
        from sar_pz.baselines.sb3 import env_key

        write_settings(arm, env_key(sc), doc["best"]["settings"], steps,
                       f"{command}  # best of {len(study.trials)} trials ({len(done)} completed): "
                       f"objective {best.value:.1f}")
    log(f"{arm} on {world_name}: best {None if best is None else round(best.value, 1)} "
        f"({len(done)} of {len(study.trials)} trials completed, {doc['wall_s']:.0f} s)")
    return doc


def write_settings(arm: str, key: str, settings: dict, steps: int, note: str, path: Path | None = None) -> None:
    """Store `settings` for (arm, env id) in the Zoo-format file, keeping every other entry."""
    import yaml

    from sar_pz.baselines.sb3 import HYPERPARAMS, _load

    path = Path(path or HYPERPARAMS)
    doc = yaml.safe_load(path.read_text()) or {}
    notes = _notes(path.read_text())
    entry = {"policy": "MlpPolicy", "n_timesteps": float(steps), **settings}
    doc.setdefault(arm, {})[key] = entry
    notes[(arm, key)] = note
    if arm == "ppo":  # ppo-att takes PPO's settings (it is not searched itself)
        for own, derived in derived_from_ppo(entry).items():
            doc.setdefault(own, {})[key] = derived
            notes[(own, key)] = f"ppo's settings, from {note}"
    path.write_text(dump_hyperparams(doc, notes))
    _load.cache_clear()


def derived_from_ppo(entry: dict) -> dict[str, dict]:
    """``ppo-att``: PPO's settings with hazard masks on (the same learner on the same task, plus
    the shaping). ``hrl-ppo`` keeps its own: its workers face three different, shorter tasks."""
    return {"ppo-att": {**entry, "mask_hazards": True}}


HEADER = """\
# Settings of the deep arms of sar-pz, in the format of RL Baselines3 Zoo's hyperparams/<algo>.yml:
# one mapping per arm, env id -> settings. "SAR-v0-paper" is sar_pz/SAR-v0 on the paper map;
# "SAR-v0" is every other world (tuned on sar_pz.bench.tune.GENERATED, a generated 10 x 10 world).
# Zoo keys: policy, n_timesteps (the budget the settings were tuned at; the benchmarks set their
# own), n_envs (copies in one DummyVecEnv), policy_kwargs, env_wrapper, vec_env_wrapper; the rest
# are the algorithm's own arguments. A "# tuned:" line gives the command that reproduces an entry.
"""


def _notes(text: str) -> dict:
    notes, arm = {}, None
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line and not line.startswith((" ", "#")) and line.endswith(":"):
            arm = line[:-1]
        elif line.startswith("  # tuned: ") and i + 1 < len(lines) and arm:
            key = lines[i + 1].strip().rstrip(":")
            notes[(arm, key)] = line[len("  # tuned: "):]
    return notes


def dump_hyperparams(doc: dict, notes: dict) -> str:
    import yaml

    out = [HEADER.rstrip("\n")]
    for arm, per_env in doc.items():
        out.append(f"{arm}:")
        for key, settings in per_env.items():
            if (arm, key) in notes:
                out.append(f"  # tuned: {notes[(arm, key)]}")
            out.append(f"  {key}:")
            for k, v in settings.items():
                text = yaml.safe_dump({k: v}, default_flow_style=True, width=1000).strip()
                out.append(f"    {text[1:-1]}")
    return "\n".join(out) + "\n"


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="sar-pz bench tune", description=__doc__.split("\n\n")[0])
    p.add_argument("--arm", required=True, choices=list(SAMPLERS))
    p.add_argument("--world", default="paper", help="paper, generated (the 10 x 10 ladder rung) or a scenario")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--steps", type=int, default=30_000, help="environment steps per trial (default %(default)s)")
    p.add_argument("--evals", type=int, default=5, help="greedy evaluations (pruning points) per trial")
    p.add_argument("--reward", choices=("dense", "sparse"), default="dense")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--language", choices=("oracle", "none"), default="oracle")
    p.add_argument("--out", default="out/tune")
    p.add_argument("--write", action="store_true",
                   help="store the best settings where the deep arms read them: sar_pz/baselines/hyperparams.yml "
                        "(in a clone, a link to baselines/hyperparams.yml)")
    return p


def main_args(args: argparse.Namespace) -> dict:
    return run(args.arm, args.world, args.trials, args.steps, args.evals, args.reward, args.seed, args.language,
               args.out, args.write)


if __name__ == "__main__":
    main_args(build_parser().parse_args(sys.argv[1:]))
