"""The PettingZoo API of `sar_pz.sar_v0`: PettingZoo's own conformance tests on the paper world and
on generated worlds of several sizes, spaces, metadata, pickling, the registries and misuse."""

from __future__ import annotations

import functools
import pickle
import string
import types
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
)

import sar_pz
from informants.base import MAX_UTTERANCE
from sar_pz import sar_v0
from sar_pz.env import raw_env
from sar_pz.scenarios import Scenario, generate, load

# name -> generate() arguments ("paper" is the built-in scenario)
SCENARIO_ARGS = {
    "paper": None,
    "5x5": dict(rows=5, cols=5, seed=1),
    "9x13": dict(rows=9, cols=13, seed=2),
    "16x16": dict(rows=16, cols=16, seed=3),
    "24x24-2robots-3victims": dict(rows=24, cols=24, seed=4, n_robots=2, n_victims=3),
    "32x32-6informants": dict(rows=32, cols=32, seed=5, n_informants=6),
    "64x64": dict(rows=64, cols=64, seed=6),
}
SCENARIO_NAMES = list(SCENARIO_ARGS)
KINDS = {
    # kind -> (AEC factory, parallel factory)
    "all": (sar_v0.env, sar_v0.parallel_env),
    "scripted": (sar_v0.scripted_env, sar_v0.scripted_parallel_env),
}


@functools.lru_cache(maxsize=None)
def scenario(name: str) -> Scenario:
    args = SCENARIO_ARGS[name]
    return load("paper") if args is None else generate(**args)


def factories(name: str, kind: str):
    aec, par = KINDS[kind]
    sc = scenario(name)
    return functools.partial(aec, scenario=sc), functools.partial(par, scenario=sc)


def expected_agents(sc: Scenario, kind: str) -> list[str]:
    robots = [f"robot_{i}" for i in range(sc.n_robots)]
    if kind == "scripted":
        return robots
    return robots + [f"informant_{j}" for j in range(sc.n_informants)]


def test_generated_scenarios_have_the_intended_shapes():
    assert (scenario("24x24-2robots-3victims").n_robots, len(scenario("24x24-2robots-3victims").victims)) == (2, 3)
    assert scenario("32x32-6informants").n_informants == 6
    assert {(scenario(n).rows, scenario(n).cols) for n in SCENARIO_NAMES} == {
        (7, 7), (5, 5), (9, 13), (16, 16), (24, 24), (32, 32), (64, 64)}


# -- PettingZoo's conformance tests ----------------------------------------------------------------

# Robots and informants have different spaces by design; api_test only warns about it.
@pytest.mark.filterwarnings("ignore:The class of action spaces is different:UserWarning")
@pytest.mark.filterwarnings("ignore:Agents have different:UserWarning")
@pytest.mark.filterwarnings("ignore:Action space for each agent probably should be:UserWarning")
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_api_test(name, kind):
    aec, _ = factories(name, kind)
    env = aec()
    api_test(env, num_cycles=60)
    env.reset(seed=0)
    assert env.possible_agents == expected_agents(scenario(name), kind)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_parallel_api_test(name, kind):
    _, par = factories(name, kind)
    parallel_api_test(par(), num_cycles=60)
    env = par()
    obs, infos = env.reset(seed=0)
    assert sorted(obs) == sorted(expected_agents(scenario(name), kind))


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", SCENARIO_NAMES)
def test_seed_test(name, kind):
    aec, par = factories(name, kind)
    seed_test(aec, num_cycles=25)
    parallel_seed_test(par, num_cycles=25)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("name", ["paper", "5x5", "24x24-2robots-3victims", "64x64"])
def test_render_test(name, kind, capsys):
    aec, _ = factories(name, kind)
    render_test(aec)
    # "human" prints the ansi picture
    assert "cycle" in capsys.readouterr().out


def can_end_within(sc: Scenario, cycles: int) -> bool:
    """Whether some robot's episode can end within `cycles` cycles, whatever the actions: a
    search over the world's own transition from every start (a ditch entered, or all saved)."""
    from sar_pz.world import N_ACTIONS, World, episode_end, transition

    w = World(sc)
    frontier = {(s, 0) for s in w.start_states()}
    for cycle in range(1, cycles + 1):
        reached = set()
        for s, saved in frontier:
            for a in range(N_ACTIONS):
                s2, ev, _, saved2, *_ = transition(w.lists, s, a, saved)
                if episode_end(w.lists, ev, saved2, cycle)[0]:
                    return True
                reached.add((s2, saved2))
        frontier = reached
    return False


# PettingZoo's max_cycles_test steps max_cycles=4 cycles of unseeded random actions and expects the
# episode to last all 4 (and most agents to act in each). In this env a robot that enters a ditch
# ends its episode, and when no robot is left every agent's episode ends (informants have nobody
# to talk to), so the test can only pass on every run on maps where no robot can die (or finish)
# within 4 cycles. The paper map is not one: its start (4, 1) is beside the ditch (5, 1), and a
# random first move goes down with probability 1/14 per cycle.
# (Maps of generator 1, where they were found.)
SAFE_FOR_MAX_CYCLES = [generate(rows, cols, seed=seed, generator=1, **extra) for rows, cols, seed, extra in (
    (10, 10, 4, {}), (14, 14, 11, {}), (16, 16, 3, {}), (9, 13, 7, dict(ditch_density=0.0)),
    (24, 24, 4, dict(n_robots=2, n_victims=3, ditch_density=0.0)), (32, 32, 5, dict(n_informants=6, ditch_density=0.0)))]


def test_max_cycles_test_cannot_pass_on_every_run_on_the_paper_map():
    assert can_end_within(load("paper"), 4)
    env = sar_v0.parallel_env(max_cycles=4)
    env.reset(seed=0)
    actions = {a: (1 if a == "robot_0" else "") for a in env.agents}  # down, into the ditch at (5, 1)
    _, _, terminations, truncations, _ = env.step(actions)
    assert terminations == dict.fromkeys(env.possible_agents, True) and not any(truncations.values())
    assert not env.agents  # everyone's episode is over after 1 cycle, not max_cycles = 4


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("sc", SAFE_FOR_MAX_CYCLES, ids=lambda sc: sc.name)
def test_max_cycles_test_on_maps_where_no_robot_can_die_in_4_cycles(sc, kind):
    """PettingZoo's own test, unseeded random actions, repeated: on these maps it passes every time."""
    assert not can_end_within(sc, 4)
    aec, par = KINDS[kind]
    for _ in range(3):
        max_cycles_test(types.SimpleNamespace(env=functools.partial(aec, scenario=sc),
                                              parallel_env=functools.partial(par, scenario=sc)))


# -- spaces ----------------------------------------------------------------------------------------

def all_forms(name: str = "paper"):
    sc = scenario(name)
    return {
        "raw": raw_env(scenario=sc),
        "env": sar_v0.env(scenario=sc),
        "scripted": sar_v0.scripted_env(scenario=sc),
        "parallel": sar_v0.parallel_env(scenario=sc),
        "scripted_parallel": sar_v0.scripted_parallel_env(scenario=sc),
    }


@pytest.mark.parametrize("name", ["paper", "24x24-2robots-3victims", "32x32-6informants"])
def test_spaces_are_stable_objects_and_typed(name):
    sc = scenario(name)
    for form, env in all_forms(name).items():
        for agent in env.possible_agents:
            assert env.observation_space(agent) is env.observation_space(agent), (form, agent)
            assert env.action_space(agent) is env.action_space(agent), (form, agent)
        env.reset(seed=0)
        for agent in env.possible_agents:
            assert env.observation_space(agent) is env.observation_space(agent), (form, agent)
            act = env.action_space(agent)
            if agent.startswith("robot_"):
                assert isinstance(act, spaces.Discrete) and act.n == 14 and act.start == 0
                obs_space = env.observation_space(agent)
                assert set(obs_space.spaces) == {"position", "information", "victims_saved", "action_mask",
                                                 "utterance", "speaker"}
                assert list(obs_space["position"].nvec) == [sc.rows, sc.cols]
                assert obs_space["information"].n == len(sc.info_order)
                assert obs_space["victims_saved"].n == len(sc.victims)
                assert obs_space["speaker"].n == sc.n_informants + 1
            else:
                assert form in ("raw", "env", "parallel")
                assert isinstance(act, spaces.Text)
                assert act.min_length == 0 and act.max_length == MAX_UTTERANCE
                assert set(act.character_set) == set(string.printable)
                assert act.contains("") and act.contains("There is a fire at the bank.")
    # each robot owns its space object (equal, not shared)
    env = raw_env(scenario=sc)
    if sc.n_robots > 1:
        assert env.observation_space("robot_0") == env.observation_space("robot_1")
        assert env.observation_space("robot_0") is not env.observation_space("robot_1")


def test_observations_lie_in_their_spaces():
    env = sar_v0.env(scenario=scenario("24x24-2robots-3victims"))
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    for agent in env.agent_iter(200):
        obs, _, term, trunc, _ = env.last()
        assert env.observation_space(agent).contains(obs), agent
        if term or trunc:
            env.step(None)
        elif agent.startswith("robot_"):
            env.step(int(rng.integers(14)))
        else:
            env.step("")


@pytest.mark.parametrize("form", ["raw", "env", "scripted", "parallel", "scripted_parallel"])
def test_unknown_agent_is_a_clear_key_error(form):
    env = all_forms()[form]
    for method in (env.observation_space, env.action_space):
        with pytest.raises(KeyError, match="unknown agent 'robot_9'"):
            method("robot_9")
        with pytest.raises(KeyError, match="robot_0"):  # the message lists the agents
            method("nobody")


# -- metadata --------------------------------------------------------------------------------------

@pytest.mark.parametrize("form", ["raw", "env", "scripted", "parallel", "scripted_parallel"])
def test_metadata(form):
    env = all_forms()[form]
    md = env.metadata
    assert md["name"] == "sar_v0"
    assert md["render_modes"] == ["ansi", "rgb_array", "human"]
    assert md["is_parallelizable"] is True
    assert md["render_fps"] == 4
    assert raw_env.metadata is raw_env(scenario="paper").metadata


def test_bad_render_mode_is_refused():
    with pytest.raises(ValueError, match="render_mode"):
        sar_v0.env(render_mode="pygame")


# -- pickling --------------------------------------------------------------------------------------

def drive(env, n_turns: int, seed: int):
    """Play `n_turns` AEC turns with seeded random actions; returns what every turn saw."""
    rng = np.random.default_rng(seed)
    log = []
    for agent in env.agent_iter(n_turns):
        obs, reward, term, trunc, info = env.last()
        log.append((agent, obs, reward, term, trunc, info))
        if term or trunc:
            env.step(None)
        elif agent.startswith("robot_"):
            env.step(int(rng.integers(14)))
        else:
            env.step("over here" if rng.random() < 0.3 else "")
    return log


@pytest.mark.parametrize("factory", [sar_v0.env, sar_v0.scripted_env])
@pytest.mark.parametrize("name", ["paper", "24x24-2robots-3victims"])
def test_pickle_mid_episode_continues_identically(factory, name):
    env = factory(scenario=scenario(name))
    env.reset(seed=11)
    drive(env, 9, seed=1)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.agent_selection == env.agent_selection
    assert clone.agents == env.agents
    a, b = drive(env, 300, seed=2), drive(clone, 300, seed=2)
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        assert data_equivalence(x, y), (x, y)


@pytest.mark.parametrize("factory", [sar_v0.env, sar_v0.scripted_env, raw_env])
def test_pickle_fresh_env(factory):
    env = factory(scenario="paper")
    clone = pickle.loads(pickle.dumps(env))
    env.reset(seed=5)
    clone.reset(seed=5)
    a, b = drive(env, 200, seed=3), drive(clone, 200, seed=3)
    assert len(a) == len(b) > 0
    for x, y in zip(a, b):
        assert data_equivalence(x, y)


# -- registries ------------------------------------------------------------------------------------

def test_gymnasium_registry():
    assert sar_pz.ENV_ID == "sar_pz/SAR-v0"
    assert "sar_pz/SAR-v0" in gymnasium.registry
    env = gymnasium.make("sar_pz/SAR-v0")
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space == spaces.Discrete(14)
    obs, reward, term, trunc, info = env.step(3)
    assert reward == -1.0 and not term and not trunc
    env = gymnasium.make("sar_pz/SAR-v0", scenario=scenario("9x13"), reward="sparse", language="oracle")
    assert env.unwrapped.scenario.rows == 9
    env.close()


def test_pettingzoo_registry():
    import pettingzoo

    assert hasattr(pettingzoo, "aec_registry") and hasattr(pettingzoo, "parallel_registry")
    for env_id in ("sar_pz/SAR-v0", "sar_pz/SAR-scripted-v0"):
        assert env_id in pettingzoo.aec_registry
        assert env_id in pettingzoo.parallel_registry
    assert pettingzoo.aec_registry["sar_pz/SAR-v0"].entry_point == "sar_pz.sar_v0:env"
    assert pettingzoo.parallel_registry["sar_pz/SAR-scripted-v0"].entry_point == "sar_pz.sar_v0:scripted_parallel_env"

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make() warns when the env is not of the expected type
        aec = pettingzoo.make("aec", "sar_pz/SAR-v0")
        par = pettingzoo.make("parallel", "sar_pz/SAR-v0", reward="sparse")
        scripted = pettingzoo.make("aec", "sar_pz/SAR-scripted-v0", max_cycles=10)
        scripted_par = pettingzoo.make("parallel", "sar_pz/SAR-scripted-v0", scenario=scenario("5x5"))
    assert isinstance(aec, AECEnv) and isinstance(scripted, AECEnv)
    assert isinstance(par, ParallelEnv) and isinstance(scripted_par, ParallelEnv)
    assert aec.possible_agents == ["robot_0", "informant_0", "informant_1", "informant_2"]
    assert scripted.possible_agents == ["robot_0"]
    assert par.unwrapped.reward_mode == "sparse"
    assert scripted.unwrapped.max_cycles == 10
    assert scripted_par.unwrapped.scenario.rows == 5
    api_test(scripted, num_cycles=20)


# -- misuse ----------------------------------------------------------------------------------------

@pytest.fixture()
def paper_env():
    env = sar_v0.env(scenario="paper")
    env.reset(seed=0)
    return env


@pytest.mark.parametrize("action", [14, -1, 100, np.int64(14)])
def test_robot_action_out_of_range(paper_env, action):
    assert paper_env.agent_selection == "robot_0"
    with pytest.raises(ValueError, match="outside Discrete"):
        paper_env.step(action)
    # the env is unharmed: the robot still acts, from where it stood
    assert paper_env.agent_selection == "robot_0"
    assert list(paper_env.observe("robot_0")["position"]) == [4, 1]
    paper_env.step(3)
    assert list(paper_env.observe("robot_0")["position"]) == [4, 2]


@pytest.mark.parametrize("action", [1.0, "3", True, None, [3], np.array([1.5]), np.array([1, 2])])
def test_robot_action_wrong_type(paper_env, action):
    with pytest.raises(TypeError, match="robot_0"):
        paper_env.step(action)
    assert paper_env.agent_selection == "robot_0"


def test_robot_accepts_numpy_integers(paper_env):
    paper_env.step(np.int64(3))
    for _ in range(3):
        paper_env.step("")
    paper_env.step(np.array(3))
    for _ in range(3):
        paper_env.step("")
    assert list(paper_env.observe("robot_0")["position"]) == [4, 3]


def to_informant(env):
    env.step(11)  # robot_0 does 'use'
    assert env.agent_selection == "informant_0"


@pytest.mark.parametrize("utterance", [5, None, b"hello", ["hi"], 3.5, np.array(5), np.array([1, 2]), np.array(["a", "b"])])
def test_informant_non_string(paper_env, utterance):
    to_informant(paper_env)
    with pytest.raises(TypeError, match="informant_0"):
        paper_env.step(utterance)


@pytest.mark.parametrize("utterance", ["\x00", "fire \U0001F525 at the bank", "caf\u00e9", "\x7f"])
def test_informant_unprintable(paper_env, utterance):
    to_informant(paper_env)
    with pytest.raises(ValueError, match="printable"):
        paper_env.step(utterance)
    assert paper_env.agent_selection == "informant_0"
    paper_env.step("fine\twith\ttabs and newlines\n")  # string.printable includes whitespace


def test_informant_too_long(paper_env):
    to_informant(paper_env)
    with pytest.raises(ValueError, match=str(MAX_UTTERANCE)):
        paper_env.step("a" * (MAX_UTTERANCE + 1))
    paper_env.step("a" * MAX_UTTERANCE)  # exactly the limit is fine
    paper_env.step("")
    paper_env.step("")
    assert paper_env.observe("robot_0")["utterance"] == "a" * MAX_UTTERANCE
    assert paper_env.observe("robot_0")["speaker"] == 1


def test_render_before_reset():
    for factory in (raw_env, lambda **kw: sar_v0.scripted_env(**kw).unwrapped):
        with pytest.raises(RuntimeError, match="reset"):
            factory(render_mode="ansi").render()
    # the order-enforcing wrapper reports it PettingZoo's way
    with pytest.raises(AssertionError, match="reset"):
        sar_v0.env(render_mode="ansi").render()


def test_dead_agent_must_step_none():
    env = sar_v0.env(scenario="paper")
    env.reset(seed=0)
    env.step(1)  # robot_0: down into the ditch at (5, 1)
    for _ in range(3):
        env.step("")
    assert env.terminations == {a: True for a in env.possible_agents}
    assert env.agent_selection == "robot_0"
    with pytest.raises(ValueError, match="when an agent is dead, the only valid action is None"):
        env.step(3)
    for _ in env.possible_agents:
        env.step(None)
    assert env.agents == []

    scripted = sar_v0.scripted_env(scenario="paper")
    scripted.reset(seed=0)
    scripted.step(1)
    assert scripted.terminations == {"robot_0": True}
    with pytest.raises(ValueError, match="only valid action is None"):
        scripted.step(0)
    scripted.step(None)
    assert scripted.agents == []
