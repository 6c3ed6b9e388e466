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
from pettingzoo.utils.conversions import aec_to_parallel_wrapper

from sar_pz.env import _robot_action, _utterance, raw_env

__all__ = ["env", "raw_env", "parallel_env", "scripted_env", "scripted_parallel_env"]


def env(**kwargs: Any) -> wrappers.OrderEnforcingWrapper:
    """The AEC env, wrapped as PettingZoo envs are (order enforcing). Actions are checked by
    the env itself: informants act with strings, which PettingZoo's bounds wrapper cannot check."""
    return wrappers.OrderEnforcingWrapper(raw_env(**kwargs))


class CheckedParallelWrapper(aec_to_parallel_wrapper):
    """PettingZoo's AEC-to-parallel conversion, but every action is checked before any is
    applied: a missing, ill-typed or out-of-space action raises and leaves the cycle untouched
    (PettingZoo's wrapper would already have applied the actions before it, leaving half a
    cycle done and every later ``step`` failing). A step after the end warns, as in AEC form."""

    def step(self, actions):
        if not isinstance(actions, dict):
            raise TypeError(f"a parallel step takes a dict of agent: action, got {type(actions).__name__}")
        world = self.aec_env.unwrapped
        if not self.aec_env.agents:  # as the AEC env's order-enforcing wrapper does
            from pettingzoo.utils.env_logger import EnvLogger

            EnvLogger.warn_step_after_terminated_truncated()
        unknown = [a for a in actions if a not in self.aec_env.possible_agents]
        if unknown:
            raise KeyError(f"unknown agent(s) {unknown}; agents are {self.aec_env.possible_agents}")
        for agent in self.aec_env.agents:
            if agent not in actions:
                raise KeyError(f"no action for {agent}: a parallel step needs one for every live agent "
                               f"({', '.join(self.aec_env.agents)})")
            action = actions[agent]
            if agent in world.robots:
                _robot_action(agent, action)
            elif not (isinstance(action, str) and not action):
                _utterance(agent, action)
        return super().step(actions)


def _parallel_fn(env_fn):
    def par_fn(**kwargs: Any) -> CheckedParallelWrapper:
        return CheckedParallelWrapper(env_fn(**kwargs))

    return par_fn


parallel_env = _parallel_fn(env)
parallel_env.__doc__ = "The same world as a PettingZoo ParallelEnv (all agents act at once each cycle)."


def scripted_env(**kwargs: Any):
    """A robots-only AEC env: the scenario's informant scripts speak for every informant seat."""
    from sar_pz.wrappers import ScriptedInformants

    seed_scripts = kwargs.pop("informants", None)
    return wrappers.OrderEnforcingWrapper(ScriptedInformants(raw_env(**kwargs), informants=seed_scripts))


scripted_parallel_env = _parallel_fn(scripted_env)
scripted_parallel_env.__doc__ = "`scripted_env` as a ParallelEnv (robots only)."
