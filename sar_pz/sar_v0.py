"""``sar_v0``: the PettingZoo entry point (``env()``, ``raw_env``, ``parallel_env()``).

>>> from sar_pz import sar_v0
>>> env = sar_v0.env(scenario="paper", reward="dense")
>>> env.reset(seed=0)
>>> env.agents
['robot_0', 'informant_0', 'informant_1', 'informant_2']

Every informant seat here is an agent whose action is its utterance. To let the scenario's
scripted informants speak and keep a robots-only env, wrap it with
`sar_pz.wrappers.ScriptedInformants` (or use ``sar_v0.scripted_env()``).
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_wrapper_fn

from sar_pz.env import raw_env

__all__ = ["env", "raw_env", "parallel_env", "scripted_env", "scripted_parallel_env"]


def env(**kwargs: Any) -> wrappers.OrderEnforcingWrapper:
    """The AEC env, wrapped as PettingZoo envs are (order enforcing). Actions are checked by
    the env itself: informants act with strings, which PettingZoo's bounds wrapper cannot check."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))


parallel_env = parallel_wrapper_fn(env)
parallel_env.__doc__ = "The same world as a PettingZoo ParallelEnv (all agents act at once each cycle)."


def scripted_env(**kwargs: Any):
    """A robots-only AEC env: the scenario's informant scripts speak for every informant seat."""
    from sar_pz.wrappers import ScriptedInformants

    seed_scripts = kwargs.pop("informants", None)
    return wrappers.OrderEnforcingWrapper(ScriptedInformants(raw_env(**kwargs), informants=seed_scripts))


scripted_parallel_env = parallel_wrapper_fn(scripted_env)
scripted_parallel_env.__doc__ = "`scripted_env` as a ParallelEnv (robots only)."
