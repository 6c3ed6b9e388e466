"""The flat deep-RL arms: PPO, A2C, DQN (Stable-Baselines3) and MaskablePPO (sb3-contrib), each a
factory ``make(env, seed)`` that returns an untrained model with SB3's interface.

Their settings come from ``baselines/hyperparams.yml``, in the format of RL Baselines3 Zoo's
``hyperparams/<algo>.yml`` (one mapping per arm, env id -> settings): ``SAR-v0-paper`` for the
paper map, ``SAR-v0`` for every other world (tuned on a generated one). The file records the
Optuna search that produced them (`sar_pz.bench.tune`). Zoo keys understood besides the
algorithm's own arguments: ``policy``, ``n_timesteps`` (the budget the settings were tuned at;
the benchmark sets its own), ``policy_kwargs`` (a mapping, or the Zoo's ``"dict(...)"``
string), ``env_wrapper`` (a list of ``module.Class`` or ``{module.Class: kwargs}``, applied
outside the `Monitor`, so a reward bonus never reaches the reported returns), and
``learning_rate: lin_<x>`` (a linear schedule).

``maskable-ppo`` takes the `useful` action mask `sar_pz.baselines.envs.UsefulMasks` offers; the other
arms see the scenario as it is.
"""

from __future__ import annotations

import ast
import functools
import importlib
from pathlib import Path
from typing import Any, Callable

__all__ = ["SB3_ARMS", "HYPERPARAMS", "env_key", "hyperparams", "load_class", "make_sb3", "sb3_model"]

SB3_ARMS: dict[str, str] = {
    "ppo": "stable_baselines3:PPO",
    "a2c": "stable_baselines3:A2C",
    "dqn": "stable_baselines3:DQN",
    "maskable-ppo": "sb3_contrib:MaskablePPO",
}
HYPERPARAMS = Path(__file__).with_name("hyperparams.yml")
ZOO_KEYS = ("policy", "n_timesteps", "env_wrapper", "vec_env_wrapper", "n_envs", "normalize")


@functools.lru_cache(maxsize=8)
def _load(path: str) -> dict:
    import yaml

    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a mapping of arm -> env id -> settings")
    return doc


def env_key(scenario: Any) -> str:
    """The env id of the Zoo-format file for a scenario: ``SAR-v0-paper`` or ``SAR-v0``."""
    name = getattr(scenario, "name", scenario)
    return "SAR-v0-paper" if name == "paper" else "SAR-v0"


def hyperparams(arm: str, scenario: Any = "paper", path: str | Path | None = None) -> dict:
    """The settings of `arm` for `scenario` (a copy), from the Zoo-format file."""
    doc = _load(str(path or HYPERPARAMS))
    if arm not in doc:
        raise KeyError(f"{path or HYPERPARAMS} has no settings for arm {arm!r} (it has {', '.join(doc)})")
    per_env = doc[arm]
    key = env_key(scenario)
    settings = per_env.get(key, per_env.get("SAR-v0"))
    if settings is None:
        raise KeyError(f"{path or HYPERPARAMS}: arm {arm!r} has no {key!r} nor 'SAR-v0' entry")
    return dict(settings)


def load_class(path: str) -> Any:
    """``"module:Name"`` -> the object (a clear message when the package is missing)."""
    module, _, name = path.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as err:
        pkg = "sb3-contrib" if module.startswith("sb3_contrib") else module.split(".")[0].replace("_", "-")
        raise ImportError(f"{path} needs {pkg}: pip install {pkg}") from err


def _policy_kwargs(value: Any) -> dict:
    """A mapping as is; the Zoo's ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"`` parsed
    without eval (literal keywords, plus ``nn.<Name>`` activation functions)."""
    if isinstance(value, dict):
        out = dict(value)
    else:
        call = ast.parse(str(value).strip(), mode="eval").body
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", None) == "dict" and not call.args):
            raise ValueError(f"policy_kwargs must be a mapping or 'dict(key=value, ...)', got {value!r}")
        out = {}
        for kw in call.keywords:
            v = kw.value
            if isinstance(v, ast.Attribute) and getattr(v.value, "id", None) == "nn":
                out[kw.arg] = f"nn.{v.attr}"
            else:
                out[kw.arg] = ast.literal_eval(v)
    fn = out.get("activation_fn")
    if isinstance(fn, str):
        import torch.nn as nn

        out["activation_fn"] = getattr(nn, fn.removeprefix("nn."))
    return out


def _schedule(value: Any) -> Any:
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress_remaining: progress_remaining * start
    return float(value) if isinstance(value, str) else value


def apply_env_wrappers(env: Any, spec: Any) -> Any:
    """The Zoo's ``env_wrapper`` / ``vec_env_wrapper``: a ``module.Class`` name, a
    ``{name: kwargs}`` mapping, or a list of them, applied in order."""
    if not spec:
        return env
    for item in spec if isinstance(spec, list) else [spec]:
        name, kwargs = (next(iter(item.items())) if isinstance(item, dict) else (item, {}))
        module, _, cls = str(name).rpartition(".")
        env = load_class(f"{module}:{cls}")(env, **(kwargs or {}))
    return env


def algo_kwargs(settings: dict) -> dict:
    """The algorithm's own keyword arguments from a settings mapping (Zoo keys dropped)."""
    kw = {k: v for k, v in settings.items() if k not in ZOO_KEYS}
    if "policy_kwargs" in kw:
        kw["policy_kwargs"] = _policy_kwargs(kw["policy_kwargs"])
    for k in ("learning_rate", "clip_range"):
        if k in kw:
            kw[k] = _schedule(kw[k])
    return kw


def sb3_model(cls_path: str, env: Any, seed: int, settings: dict) -> Any:
    """An SB3 model of class `cls_path` on `env` with `settings`: ``n_envs`` copies (the env's
    ``clone()``, see `sar_pz.baselines.envs.make_env`) in a `DummyVecEnv` (one process), each with the
    Zoo's ``env_wrapper``, then ``vec_env_wrapper`` around them all."""
    import warnings

    from stable_baselines3.common.vec_env import DummyVecEnv

    cls = load_class(cls_path)
    n = int(settings.get("n_envs", 1))
    envs = [env]
    if n > 1:
        try:
            clone = env.get_wrapper_attr("clone")
        except AttributeError:
            warnings.warn(f"n_envs={n}: this env has no clone() (build it with baselines.make_env); using 1 copy")
        else:
            envs += [clone() for _ in range(n - 1)]
    envs = [apply_env_wrappers(e, settings.get("env_wrapper")) for e in envs]
    vec = apply_env_wrappers(DummyVecEnv([lambda e=e: e for e in envs]), settings.get("vec_env_wrapper"))
    return cls(settings.get("policy", "MlpPolicy"), vec, seed=seed, device="cpu", verbose=0,
               **algo_kwargs(settings))


def make_sb3(arm: str, env: Any, seed: int, overrides: dict | None = None) -> Any:
    """Built-in arm `arm` on `env`: its shipped settings for the env's scenario, with `overrides`."""
    if arm not in SB3_ARMS:
        raise ValueError(f"unknown SB3 arm {arm!r}; known: {', '.join(SB3_ARMS)}")
    settings = {**hyperparams(arm, env.unwrapped.scenario), **(overrides or {})}
    return sb3_model(SB3_ARMS[arm], env, seed, settings)


def factory(arm: str) -> Callable[[Any, int], Any]:
    """``make(env, seed)`` of a built-in SB3 arm."""
    return functools.partial(make_sb3, arm)
