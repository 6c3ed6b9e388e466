"""The deep arms (`sar_pz.baselines.DEEP_ARMS`) train through the benchmark protocol
(`sar_pz.bench.deep.run_deep_arms`) on a tiny budget and give rows in the form of the tabular arms'."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from sar_pz.baselines import DEEP_ARMS, make_agent, make_env  # noqa: E402
from sar_pz.baselines.sb3 import _policy_kwargs, hyperparams  # noqa: E402
from sar_pz.bench.deep import parse_arm, run_deep_arms, run_seed  # noqa: E402
from sar_pz.bench.stats import success_by_steps  # noqa: E402
from sar_pz.bench.paper import summarize  # noqa: E402

EPISODES = 20


@pytest.fixture(scope="module")
def data() -> dict:
    return run_deep_arms("paper", list(DEEP_ARMS), ["dense"], 1, EPISODES, seed=3, budget=256, progress=False, evals=2)


def test_arm_names() -> None:
    assert list(DEEP_ARMS) == ["ppo", "a2c", "dqn", "maskable-ppo", "ppo-att", "hrl-ppo"]
    assert parse_arm("ppo", "oracle").builtin == "ppo" and parse_arm("ppo", "oracle").mode == "oracle"
    assert parse_arm("dqn:none", "oracle").mode == "none"
    plug = parse_arm("examples.own_agent:make:none")
    assert plug.builtin is None and plug.target == "examples.own_agent:make" and plug.mode == "none"
    for bad in ("sac", "ppo:weird", "pkg.mod:", "pkg.mod:make:weird"):
        with pytest.raises(ValueError):
            parse_arm(bad)


def test_every_arm_gives_a_valid_row(data: dict) -> None:
    for arm in DEEP_ARMS:
        d = data[(arm, "dense")]
        assert d["curves"].shape == (1, EPISODES)
        done = int(d["episodes_done"][0])
        assert done >= 1 and int(d["env_steps"][0]) >= 256
        assert len(d["episode_steps"][0]) == done and int(np.sum(d["episode_steps"][0])) <= int(d["env_steps"][0])
        finite = np.isfinite(d["curves"][0])
        assert finite.sum() == min(done, EPISODES) and finite[: finite.sum()].all()  # NaN only past the end
        row = summarize(arm, "dense", d, EPISODES)
        assert row["arm"] == arm and row["runs"] == 1 and row["budget_steps"] == 256
        assert row["episodes_done"] == [done]
        assert 1 <= row["greedy_steps"] <= 50 and row["collisions"] >= 0
        assert row["success_rate"] in (0.0, 1.0)
        assert math.isfinite(row["curve_mean"]) and math.isfinite(row["last100_mean"])
        cps = d["checkpoints"][0]
        assert len(cps["steps"]) == len(cps["success"]) >= 1 and cps["steps"] == sorted(cps["steps"])


def test_seeds_depend_on_arm_reward_and_run_only() -> None:
    seeds = {run_seed(0, a, r, i) for a in DEEP_ARMS for r in ("dense", "sparse") for i in range(3)}
    assert len(seeds) == len(DEEP_ARMS) * 2 * 3
    assert run_seed(5, "ppo", "dense", 2) == run_seed(5, "ppo", "dense", 2)


def test_same_seed_same_results_whatever_the_workers() -> None:
    a = run_deep_arms("paper", ["a2c"], ["sparse"], 2, 10, seed=1, budget=128, progress=False, workers=1)
    b = run_deep_arms("paper", ["a2c"], ["sparse"], 2, 10, seed=1, budget=128, progress=False, workers=2)
    for key in ("curves", "steps", "collisions", "success", "greedy_return", "env_steps", "episodes_done"):
        np.testing.assert_array_equal(a[("a2c", "sparse")][key], b[("a2c", "sparse")][key])


def test_masked_arms_get_the_useful_mask_and_others_the_task_as_is() -> None:
    env = make_env("paper", seed=0)
    mask = env.get_wrapper_attr("action_masks")()
    assert mask.dtype == bool and 0 < mask.sum() < 14  # the useful mask
    assert env.unwrapped.action_masks().all()  # the paper scenario itself allows every action


def test_settings_come_from_the_zoo_format_file() -> None:
    for arm in DEEP_ARMS:
        for scenario in ("paper", "generated-10x10-s0"):
            s = hyperparams(arm, scenario)
            assert s["policy"] == "MlpPolicy" and "gamma" in s
    model = make_agent("ppo", make_env("paper", seed=0), 0)
    assert model.gamma == pytest.approx(hyperparams("ppo", "paper")["gamma"])
    assert model.n_envs == int(hyperparams("ppo", "paper").get("n_envs", 1))
    import torch.nn as nn

    assert _policy_kwargs("dict(net_arch=[64, 64], activation_fn=nn.Tanh)") == {"net_arch": [64, 64],
                                                                                 "activation_fn": nn.Tanh}
    with pytest.raises(ValueError):
        _policy_kwargs("__import__('os')")


def test_vectorised_copies_count_every_step() -> None:
    env = make_env("paper", seed=0)
    model = make_agent("ppo", env, 0, {"n_envs": 4, "n_steps": 32, "batch_size": 64})
    model.learn(256)
    log = env.get_wrapper_attr("log")
    assert model.n_envs == 4 and log.steps == model.num_timesteps == 256


def test_success_by_steps() -> None:
    grid = np.array([10.0, 20.0, 30.0])
    out = success_by_steps([np.array([5, 5, 10, 5])], [np.array([False, True, True, False])], grid)
    np.testing.assert_allclose(out[0], [0.5, 1.0, 0.0])  # episodes end at 5, 10 | 20 | 25


def test_language_none_drops_the_fact_channels() -> None:
    import gymnasium as gym

    with_facts = gym.make("sar_pz/SAR-v0", language="oracle").observation_space.shape[0]
    without = gym.make("sar_pz/SAR-v0", language="none").observation_space.shape[0]
    assert with_facts == without + 3 * 49


def test_baselines_do_not_import_benchmarks() -> None:
    code = ("import sys, sar_pz.baselines, sar_pz.baselines.sb3, sar_pz.baselines.envs, sar_pz.baselines.attention, "
            "sar_pz.baselines.hrl, sar_pz.baselines.exploration; "
            "assert not [m for m in sys.modules if m.startswith('sar_pz.bench')], "
            "[m for m in sys.modules if m.startswith('sar_pz.bench')]")
    subprocess.run([sys.executable, "-c", code], check=True)
