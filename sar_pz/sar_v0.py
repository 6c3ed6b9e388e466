"""``sar_v0``: the PettingZoo entry point (``env()``, ``raw_env``, ``parallel_env()``).

>>> from sar_pz import sar_v0
>>> env = sar_v0.env(scenario="paper", reward="dense")
>>> env.reset(seed=0)
>>> env.agents
['robot_0', 'informant_0', 'informant_1', 'informant_2']

Every informant seat here is an agent whose action is its utterance. To let the scenario's
scripted informants speak and keep a robots-only env, wrap it with
`sar_pz.wrappers.ScriptedInformants` (or use ``sar_v0.scripted_env()``).

Every form takes the keyword arguments of `sar_pz.env.raw_env`, among them
``observation="dict"|"vector"|"box"``, ``language`` and ``reward_sharing``; the scripted forms
also take ``informants={seat: Informant}``. For MARL libraries:

>>> par = sar_v0.scripted_parallel_env(scenario="paper", observation="vector", language="oracle")
>>> obs, infos = par.reset(seed=0)
>>> sorted(obs["robot_0"])
['action_mask', 'observation']
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import wrappers

from sar_pz.env import raw_env
from sar_pz.parallel import ParallelSAR

__all__ = ["env", "raw_env", "parallel_env", "scripted_env", "scripted_parallel_env"]


def _all_agents_env(kwargs: dict) -> raw_env:
    if kwargs.get("language") == "oracle":
        raise ValueError("language='oracle' grounds what scripted informants literally said; with informants as "
                         "agents nobody tells it: use sar_v0.scripted_env / scripted_parallel_env, or 'embedded'")
    return raw_env(**kwargs)


def _scripted(kwargs: dict):
    from sar_pz.wrappers import ScriptedInformants

    scripts = kwargs.pop("informants", None)
    return ScriptedInformants(raw_env(**kwargs), informants=scripts)


def env(**kwargs: Any) -> wrappers.OrderEnforcingWrapper:
    """The AEC env, wrapped as PettingZoo envs are (order enforcing). Actions are checked by
    the env itself: informants act with strings, which PettingZoo's bounds wrapper cannot check."""
    return wrappers.OrderEnforcingWrapper(_all_agents_env(kwargs))


def parallel_env(**kwargs: Any) -> ParallelSAR:
    """The same world as a PettingZoo ParallelEnv (all agents act at once each cycle), stepped
    natively (`sar_pz.parallel`)."""
    return ParallelSAR(_all_agents_env(kwargs))


def scripted_env(**kwargs: Any) -> wrappers.OrderEnforcingWrapper:
    """A robots-only AEC env: the scenario's informant scripts speak for every informant seat."""
    return wrappers.OrderEnforcingWrapper(_scripted(kwargs))


def scripted_parallel_env(**kwargs: Any) -> ParallelSAR:
    """`scripted_env` as a ParallelEnv (robots only), stepped natively (`sar_pz.parallel`)."""
    return ParallelSAR(_scripted(kwargs))
