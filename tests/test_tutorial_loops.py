"""The four routes of the ecosystem's tutorials (`benchmarks/tutorial_loops.py`) run a few thousand
steps on the paper map and on a 3-robot generated world without a crash; and the action-mask
tutorial's single-policy loop needs ``episode_end="any"`` once a robot can die mid-cycle."""

from __future__ import annotations

import pytest
from pettingzoo.utils.wrappers import OrderEnforcingWrapper
from repo_scripts import repo_script

from sar_pz.scenarios import Scenario, load
from sar_pz.wrappers import ScriptedInformants

STEPS = 2000
NEEDS = {"maskable-ppo": "sb3_contrib", "supersuit-ppo": "supersuit", "tianshou-dqn": "tianshou", "cleanrl-ppo": "torch"}
loops = repo_script("tutorial_loops")


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.mark.parametrize("world", ["paper", "9x9-3robots"])
@pytest.mark.parametrize("route", loops.ROUTES)
def test_route_runs_a_few_thousand_steps(route, world):
    pytest.importorskip(NEEDS[route])
    sc = loops.worlds()[world]
    out = loops.LOOPS[route](sc, STEPS, seed=0)
    assert STEPS <= out["env_steps"] < STEPS + 400
    assert out["episodes"] >= 1
    assert 1 <= out["mean_cycles"] <= sc.max_cycles
    assert 0 <= out["ditch_share"] <= 1 and 0 <= out["success_share"] <= 1


def two_robots() -> Scenario:
    """The paper map with a second robot at (0, 0): robot_0's first move down enters the ditch (5, 1)."""
    return Scenario.from_dict({**load("paper").to_dict(), "robots": [[4, 1], [0, 0]]})


def tutorial_env(**kwargs):
    env = loops.ActionMaskEnv(OrderEnforcingWrapper(ScriptedInformants(
        loops.raw_env(scenario=two_robots(), observation="vector", **kwargs))))
    env.reset(seed=0)
    return env


def test_the_action_mask_tutorial_loop_needs_episode_end_any():
    down, up = 1, 0
    env = tutorial_env()  # "all": robot_0 dies, robot_1 plays on, then robot_0 is selected for its dead step
    env.step(down)
    _, _, terminated, truncated, _ = env.step(up)
    assert not (terminated or truncated)  # the loop goes on, and hands the dead robot an action
    with pytest.raises(ValueError, match="when an agent is dead, the only valid action is None"):
        env.step(up)
    env = tutorial_env(episode_end="any")
    env.step(down)
    _, _, terminated, truncated, _ = env.step(up)
    assert terminated and not truncated  # the loop resets here, as it does on any done
    obs, _ = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape
