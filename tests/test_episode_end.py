"""``episode_end="all"|"any"`` on every form: with "any" the first robot in a ditch ends every
agent's episode as a team failure; PettingZoo's own conformance tests pass with it."""

from __future__ import annotations

import functools

import gymnasium
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, seed_test

import sar_pz  # noqa: F401  (registers the ids)
from sar_pz import sar_v0
from sar_pz.env import raw_env
from sar_pz.scenarios import Scenario, generate, load
from sar_pz.single_agent import SAREnv

DOWN, UP = 1, 0


def two_robots() -> Scenario:
    """The paper map with a second robot at (0, 0): robot_0's first move down is into the ditch (5, 1)."""
    return Scenario.from_dict({**load("paper").to_dict(), "robots": [[4, 1], [0, 0]]})


# A generated world where random robots die often (generator 1: starts may border ditches).
DEADLY = generate(6, 6, seed=3, n_robots=3, ditch_density=0.5, generator=1)
FORMS = {"env": (sar_v0.env, sar_v0.parallel_env), "scripted": (sar_v0.scripted_env, sar_v0.scripted_parallel_env)}


@pytest.mark.filterwarnings("ignore:The class of action spaces is different:UserWarning")
@pytest.mark.filterwarnings("ignore:Agents have different:UserWarning")
@pytest.mark.filterwarnings("ignore:Action space for each agent probably should be:UserWarning")
@pytest.mark.parametrize("kind", FORMS)
@pytest.mark.parametrize("sc", [two_robots(), DEADLY, generate(24, 24, seed=4, n_robots=2, n_victims=3)],
                         ids=["paper-2robots", "deadly-6x6-3robots", "24x24-2robots"])
def test_pettingzoo_api_tests_pass_with_any(sc, kind):
    aec, par = (functools.partial(f, scenario=sc, episode_end="any") for f in FORMS[kind])
    api_test(aec(), num_cycles=60)
    parallel_api_test(par(), num_cycles=60)
    seed_test(aec, num_cycles=25)
    parallel_seed_test(par, num_cycles=25)


def play_aec(env, first_actions: dict[str, int]) -> list[tuple[str, bool, bool]]:
    """Step one cycle with `first_actions` for robots (UP otherwise, silence for informants), then
    pass None for every dead agent; returns the (agent, terminated, truncated) of each turn after."""
    env.reset(seed=0)
    for _ in range(len(env.agents)):
        agent = env.agent_selection
        env.step(first_actions.get(agent, UP) if agent.startswith("robot") else "")
    return [(a, env.terminations[a], env.truncations[a]) for a in env.agents]


def test_any_ends_every_agent_in_the_aec_form():
    env = sar_v0.env(scenario=two_robots(), episode_end="any")
    after = play_aec(env, {"robot_0": DOWN})
    assert after and all(term and not trunc for _, term, trunc in after)
    while env.agents:
        env.step(None)  # a single-policy loop sees done for every agent and resets
    env.reset(seed=1)
    assert len(env.agents) == 5


def test_all_lets_the_other_robots_go_on():
    env = sar_v0.env(scenario=two_robots())
    after = dict((a, term) for a, term, _ in play_aec(env, {"robot_0": DOWN}))
    assert after["robot_0"] is True and after["robot_1"] is False and after["informant_0"] is False


@pytest.mark.parametrize("factory", [sar_v0.parallel_env, sar_v0.scripted_parallel_env])
def test_any_in_the_parallel_forms(factory):
    env = factory(scenario=two_robots(), episode_end="any")
    env.reset(seed=0)
    actions = {a: (DOWN if a == "robot_0" else UP) if a.startswith("robot") else "" for a in env.agents}
    _, rewards, terms, truncs, _ = env.step(actions)
    assert all(terms.values()) and not any(truncs.values()) and len(terms) == len(actions)
    assert env.agents == []
    assert rewards["robot_0"] == -31.0 and rewards["robot_1"] == -1.0  # the team failure pays nothing more


def test_any_equals_all_with_one_robot_and_on_the_gymnasium_env():
    env = gymnasium.make("sar_pz/SAR-v0", episode_end="any")
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(DOWN)
    assert (reward, terminated, truncated, info["event"]) == (-31.0, True, False, "ditch")
    a, b = sar_v0.parallel_env(episode_end="any"), sar_v0.parallel_env()
    a.reset(seed=0), b.reset(seed=0)
    for _ in range(50):
        if not a.agents:
            break
        acts = {x: (3 if x == "robot_0" else "") for x in a.agents}
        out_a, out_b = a.step(acts), b.step(dict(acts))
        assert out_a[1:4] == out_b[1:4]


@pytest.mark.parametrize("bad", ["some", "ANY", None, 1])
@pytest.mark.parametrize("make", [raw_env, sar_v0.parallel_env, sar_v0.scripted_env, SAREnv])
def test_bad_episode_end_is_a_clear_error(make, bad):
    with pytest.raises(ValueError, match="episode_end must be one of 'all', 'any'"):
        make(episode_end=bad)
