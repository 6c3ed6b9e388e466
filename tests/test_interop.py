"""The env in other MARL libraries, unmodified, with the real libraries: TorchRL's
`PettingZooWrapper` (its spec check, a masked rollout, the MAPPO example), RLlib's
`ParallelPettingZooEnv` with PPO and a shared module (two training iterations on a 3-robot
world), SuperSuit's vector env with SB3 PPO (a few thousand steps). The examples in
``examples/`` are run as they are, with small budgets."""

from __future__ import annotations

import numpy as np
import pytest

from sar_pz import sar_v0, scenarios
from sar_pz.scenarios import Scenario

from repo_scripts import repo_script

WORLD = scenarios.generate(9, 9, seed=1, n_robots=3, n_victims=2)


def example(name: str):
    return repo_script(name, "examples")


# -- TorchRL -----------------------------------------------------------------------------------------

@pytest.mark.filterwarnings("ignore:PettingZoo in TorchRL is tested using version")
@pytest.mark.parametrize("mode", ["vector", "box"])
@pytest.mark.parametrize("world", ["paper", "9x9-3robots"])
def test_torchrl_wrapper_specs_and_masked_rollout(world, mode, one_torch_thread):
    import torch
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    sc = scenarios.load("paper") if world == "paper" else WORLD
    useful = Scenario.from_dict(dict(sc.to_dict(), action_mask="useful"))  # masks that are not all ones
    env = PettingZooWrapper(env=sar_v0.scripted_parallel_env(scenario=useful, observation=mode, language="oracle"),
                            use_mask=True, categorical_actions=True, done_on_any=False, seed=0)
    n = sc.n_robots
    assert env.group_map == {"robot": [f"robot_{i}" for i in range(n)]}  # one group: identical spaces
    check_env_specs(env)  # TorchRL's own check: specs and real data agree
    td = env.rollout(120, break_when_any_done=False)
    mask, action = td["robot", "action_mask"], td["robot", "action"]
    live = td["robot", "mask"]
    assert mask.shape == (120, n, 14) and mask.dtype == torch.bool and not mask.all()
    chosen = mask.gather(-1, action.unsqueeze(-1)).squeeze(-1)
    assert chosen[live].all()  # random actions drawn from the masked spec are allowed ones
    obs = td["robot", "observation", "observation"] if mode == "vector" else td["robot", "observation"]
    assert obs.shape[-1] == sar_v0.scripted_parallel_env(scenario=useful, observation=mode,
                                                         language="oracle").unwrapped.layout.size
    assert td["next", "robot", "reward"].shape == (120, n, 1)
    assert td["next", "done"].any()  # episodes ended (and the wrapper reset the env)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_torchrl_mappo_example_trains(one_torch_thread):
    history = example("torchrl_mappo").train(iterations=2, frames=300, minibatch=100, epochs=1, log=lambda s: None)
    assert [h["frames"] for h in history] == [300, 600]
    for h in history:
        assert np.isfinite([h["mean_reward"], h["loss_objective"], h["loss_critic"]]).all()


# -- RLlib -------------------------------------------------------------------------------------------

@pytest.fixture()
def ray_session():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


@pytest.mark.parametrize("world", ["paper", "9x9-3robots"])
def test_rllib_parallel_pettingzoo_env_takes_the_env(world):
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    sc = scenarios.load("paper") if world == "paper" else WORLD
    env = ParallelPettingZooEnv(sar_v0.scripted_parallel_env(scenario=sc, observation="box", language="oracle"))
    obs, infos = env.reset(seed=0)
    assert sorted(obs) == [f"robot_{i}" for i in range(sc.n_robots)]
    assert all(env.observation_space[a].contains(o) for a, o in obs.items())
    for _ in range(200):
        obs, rew, term, trunc, infos = env.step({a: env.action_space[a].sample() for a in obs if a in env.par_env.agents})
        if term["__all__"] or trunc["__all__"]:
            break
    assert term["__all__"] or trunc["__all__"] or not env.par_env.agents


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_rllib_ppo_shared_module_trains_two_iterations_on_three_robots(ray_session, one_torch_thread):
    history = example("rllib_ppo_shared_policy").train(iterations=2, robots=3, size=9, batch=400, log=lambda s: None)
    assert len(history) == 2 and history[-1]["env_steps"] >= 800
    assert set(history[-1]["agent_steps"]) == {"robot_0", "robot_1", "robot_2"}  # all three, one module
    for h in history:
        assert np.isfinite([h["policy_loss"], h["vf_loss"]]).all()
    assert ray_session.is_initialized()  # the example left the session it did not start alone


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_rllib_takes_the_vector_form_through_its_flatten_connector(ray_session, one_torch_thread):
    history = example("rllib_ppo_shared_policy").train(iterations=1, robots=3, size=9, batch=200,
                                                       observation="vector", log=lambda s: None)
    assert history[0]["env_steps"] >= 200 and np.isfinite(history[0]["policy_loss"])


# -- SuperSuit + Stable-Baselines3 ---------------------------------------------------------------------

def test_supersuit_vec_env_keeps_every_robot_slot():
    vec = example("supersuit_sb3_ppo").make_vec_env(robots=3, size=9, copies=1)
    obs = vec.reset()
    assert obs.shape == (3, vec.observation_space.shape[0])
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(300):
        obs, rew, done, infos = vec.step(rng.integers(0, 14, 3))
        assert obs.shape[0] == rew.shape[0] == 3
        dones += int(done.all())
    assert dones > 0  # episodes end for every slot together and the vec env resets
    vec.close()


def test_supersuit_sb3_ppo_learns_a_few_thousand_steps(one_torch_thread):
    model, summary = example("supersuit_sb3_ppo").train(steps=3000, robots=3, size=9, copies=2, log=lambda s: None)
    assert summary["timesteps"] >= 3000 and summary["slots"] == 6
    assert np.isfinite(summary["mean_reward_last_rollout"])
