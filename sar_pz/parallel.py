"""The Parallel form, stepped natively: one ``step(actions)`` runs a whole cycle through the same
`raw_env` methods the AEC form calls turn by turn (`raw_env._robot_step`, the informants' step,
`raw_env._end_cycle`), without PettingZoo's AEC-to-parallel conversion. Same rules, same order
(robots, then informants, then the end of the cycle); a test checks that both forms agree step by
step.

Every action is checked before any is applied: a missing, unknown or ill-typed action raises and
leaves the cycle untouched. A step after the end returns empty dicts, and warns (as the AEC form's
order enforcing does) unless it was given no actions, which is what a caller with a fixed agent
set does at the end (SuperSuit's ``black_death_v3``).
"""

from __future__ import annotations

from typing import Any

from pettingzoo import ParallelEnv

from sar_pz.env import _robot_action, _utterance, raw_env
from sar_pz.wrappers import GROUND_TRUTH_KEY, ScriptedInformants


class ParallelSAR(ParallelEnv):
    """`raw_env` (all agents) or `ScriptedInformants` (robots only) as a PettingZoo ParallelEnv."""

    def __init__(self, env: raw_env | ScriptedInformants) -> None:
        self.scripted = env if isinstance(env, ScriptedInformants) else None
        self.env: raw_env = env.unwrapped
        self.metadata = dict(self.env.metadata, is_parallelizable=True)
        self.render_mode = self.env.render_mode
        self.possible_agents = list(env.possible_agents)
        self._robot_index = {a: i for i, a in enumerate(self.env.robots)}
        self.observation_spaces = {a: self.env.observation_space(a) for a in self.possible_agents}
        self.action_spaces = {a: self.env.action_space(a) for a in self.possible_agents}
        self._log_in_infos = self.scripted is not None and self.env.observation_mode == "dict"
        self.agents: list[str] = []

    @property
    def unwrapped(self) -> raw_env:
        return self.env

    @property
    def scenario(self):
        return self.env.scenario

    def observation_space(self, agent: str):
        return self.env.observation_space(agent)

    def action_space(self, agent: str):
        return self.env.action_space(agent)

    @property
    def ground_truth(self) -> list[dict]:
        """With scripted informants: who said what in the last cycle (see `ScriptedInformants`)."""
        if self.scripted is None:
            raise AttributeError("ground_truth needs scripted informants (sar_v0.scripted_parallel_env)")
        return self.scripted.ground_truth

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        (self.scripted or self.env).reset(seed=seed, options=options)
        self.agents = self.possible_agents[:]
        return {a: self.env.observe(a) for a in self.agents}, self._infos(self.agents)

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        env = self.env
        agents = self.agents
        self._check(actions)
        if not agents:  # an empty step of an empty agent set is a no-op, as in PettingZoo's conversion
            if actions:
                from pettingzoo.utils.env_logger import EnvLogger

                EnvLogger.warn_step_after_terminated_truncated()
            return {}, {}, {}, {}, {}
        env.rewards = {a: 0.0 for a in agents}
        for agent in agents:
            i = self._robot_index.get(agent)
            if i is not None:
                env._robot_step(i, actions[agent])
        if self.scripted is not None:
            self.scripted.speak_and_end_cycle()
        else:
            n = env.n_robots
            for agent in agents:
                if agent not in self._robot_index:
                    action = actions[agent]
                    env._informant_step(env._index[agent] - n, "" if isinstance(action, str) and not action else action)
            env._end_cycle()
        rewards = env.rewards
        terms, truncs = env.terminations, env.truncations
        observations = {a: env.observe(a) for a in agents}
        out_rewards = {a: rewards[a] for a in agents}
        out_terms = {a: terms[a] for a in agents}
        out_truncs = {a: truncs[a] for a in agents}
        infos = self._infos(agents)
        live = [a for a in agents if not (terms[a] or truncs[a])]
        if len(live) != len(agents):
            for a in agents:
                if terms[a] or truncs[a]:  # gone, as the AEC form's dead step removes them
                    for d in (env.rewards, env._cumulative_rewards, env.terminations, env.truncations, env.infos):
                        d.pop(a, None)
            env.agents = live
        self.agents = live
        return observations, out_rewards, out_terms, out_truncs, infos

    def _infos(self, agents: list[str]) -> dict[str, dict]:
        infos = self.env.infos
        if self._log_in_infos:
            log = self.scripted.ground_truth
            return {a: dict(infos[a], **{GROUND_TRUTH_KEY: list(log)}) for a in agents}
        return {a: dict(infos[a]) for a in agents}

    def _check(self, actions: Any) -> None:
        if not isinstance(actions, dict):
            raise TypeError(f"a parallel step takes a dict of agent: action, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self.possible_agents]
        if unknown:
            raise KeyError(f"unknown agent(s) {unknown}; agents are {self.possible_agents}")
        for agent in self.agents:
            if agent not in actions:
                raise KeyError(f"no action for {agent}: a parallel step needs one for every live agent "
                               f"({', '.join(self.agents)})")
            action = actions[agent]
            if agent in self._robot_index:
                _robot_action(agent, action)
            elif not (isinstance(action, str) and not action):
                _utterance(agent, action)

    def render(self) -> Any:
        return self.env.render()

    def close(self) -> None:
        self.env.close()
