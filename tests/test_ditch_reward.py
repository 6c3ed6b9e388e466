"""``ditch_reward="below_limit"``: an episode that ends in a ditch scores below any episode that
runs to the step limit, every other term unchanged; the default keeps the paper's tables."""

from __future__ import annotations

import gymnasium
import pytest

import sar_pz  # noqa: F401  (registers the ids)
from sar_pz import sar_v0
from sar_pz.env import raw_env
from sar_pz.scenarios import Scenario, generate, load
from sar_pz.single_agent import SAREnv
from sar_pz.world import EV_DITCH, N_ACTIONS, World, episode_end, same_tables, transition, with_ditch_reward

DOWN = 1


def return_extremes(w: World) -> tuple[float, float]:
    """(best return of an episode ending in a ditch, worst return of one that runs to the limit),
    over every action sequence of one robot: exhaustive dynamic programming on the world's rules."""
    t = w.lists
    best = {(s, 0): 0.0 for s in w.start_states()}  # alive (state, saved) -> best return so far
    worst = dict(best)
    best_ditch = -float("inf")
    for cycle in range(1, w.max_cycles + 1):
        nb: dict = {}
        nw: dict = {}
        for key in best:
            s, saved = key
            for a in range(N_ACTIONS):
                s2, ev, r, saved2, *_ = transition(t, s, a, saved)
                terminated, _ = episode_end(t, ev, saved2, cycle)
                if ev == EV_DITCH:
                    best_ditch = max(best_ditch, best[key] + r)
                elif not terminated:
                    k2 = (s2, saved2)
                    nb[k2] = max(nb.get(k2, -float("inf")), best[key] + r)
                    nw[k2] = min(nw.get(k2, float("inf")), worst[key] + r)
        best, worst = nb, nw
    return best_ditch, min(worst.values()) + t.timeout_reward


def small_worlds() -> list[tuple[Scenario, int]]:
    two_victims = generate(4, 5, seed=2, n_victims=2, n_informants=2, ditch_density=0.3, generator=1)
    penalised = Scenario.from_dict({**generate(4, 4, seed=5, n_informants=1).to_dict(), "hazard_penalty": -2})
    return [(load("paper"), 12), (two_victims, 10), (penalised, 9)]


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("case", range(3))
def test_below_limit_never_pays_for_dying(case, reward):
    sc, limit = small_worlds()[case]
    best_ditch, worst_limit = return_extremes(World(sc, reward, max_cycles=limit, ditch_reward="below_limit"))
    assert best_ditch < worst_limit


def test_the_paper_tables_pay_for_dying_and_stay_the_default():
    w = World(load("paper"), "dense")
    assert w.rewards.ditch == -30 and w.ditch_reward == "scenario"
    best_ditch, worst_limit = return_extremes(World(load("paper"), "dense", max_cycles=12))
    assert best_ditch > worst_limit  # what the option is for


def test_paper_values_and_every_other_term_unchanged():
    sc = load("paper")
    for mode, ditch in (("dense", -335.0), ("sparse", -305.0)):
        w = World(sc, mode, ditch_reward="below_limit")
        assert w.rewards.ditch == ditch
        assert {k: v for k, v in vars(w.rewards).items() if k != "ditch"} == \
            {k: v for k, v in vars(sc.rewards[mode]).items() if k != "ditch"}
    assert World(sc, "dense", max_cycles=10, ditch_reward="below_limit").rewards.ditch == -95.0


def test_every_form_pays_the_option():
    env = sar_v0.parallel_env(ditch_reward="below_limit")
    env.reset(seed=0)
    _, rewards, terms, _, _ = env.step({a: (DOWN if a == "robot_0" else "") for a in env.agents})
    assert rewards["robot_0"] == -336.0 and terms["robot_0"]
    aec = sar_v0.scripted_env(ditch_reward="below_limit")
    aec.reset(seed=0)
    aec.step(DOWN)
    assert aec.rewards["robot_0"] == -336.0
    single = gymnasium.make("sar_pz/SAR-v0", reward="sparse", ditch_reward="below_limit")
    single.reset(seed=0)
    assert single.step(DOWN)[1] == -306.0


def test_with_ditch_reward_is_the_worlds_option():
    for sc in (load("paper"), generate(10, 10, seed=1)):
        changed = with_ditch_reward(sc, "below_limit")
        for mode in sc.rewards:
            assert same_tables(World(changed, mode), World(sc, mode, ditch_reward="below_limit"))
        assert with_ditch_reward(sc, "scenario") is sc


@pytest.mark.parametrize("bad", ["none", "BELOW_LIMIT", None, -1])
@pytest.mark.parametrize("make", [lambda v: World(load("paper"), ditch_reward=v), lambda v: raw_env(ditch_reward=v),
                                  lambda v: SAREnv(ditch_reward=v), lambda v: with_ditch_reward(load("paper"), v)])
def test_bad_ditch_reward_is_a_clear_error(make, bad):
    with pytest.raises(ValueError, match="ditch_reward must be one of 'scenario', 'below_limit'"):
        make(bad)
