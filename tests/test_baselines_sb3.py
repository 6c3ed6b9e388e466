"""The SB3 arms (`baselines.SB3_ARMS`) train through `run_sb3_arms` on a tiny budget and give
rows in the form of the tabular arms'."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from baselines import SB3_ARMS, parse_arm, run_sb3_arms, run_seed  # noqa: E402
from baselines.sb3 import _masked_scenario, sb3_kwargs  # noqa: E402
from benchmarks.paper import summarize  # noqa: E402

EPISODES = 20


@pytest.fixture(scope="module")
def data() -> dict:
    return run_sb3_arms("paper", list(SB3_ARMS), ["dense"], 1, EPISODES, seed=3, budget=256, progress=False)


def test_arm_names() -> None:
    assert list(SB3_ARMS) == ["ppo", "a2c", "dqn", "maskable-ppo"]
    assert parse_arm("ppo", "oracle") == ("ppo", "oracle")
    assert parse_arm("dqn:none", "oracle") == ("dqn", "none")
    with pytest.raises(ValueError):
        parse_arm("sac")


def test_every_arm_gives_a_valid_row(data: dict) -> None:
    for arm in SB3_ARMS:
        d = data[(arm, "dense")]
        assert d["curves"].shape == (1, EPISODES)
        done = int(d["episodes_done"][0])
        assert done >= 1 and int(d["env_steps"][0]) >= 256
        finite = np.isfinite(d["curves"][0])
        assert finite.sum() == min(done, EPISODES) and finite[: finite.sum()].all()  # NaN only past the end
        row = summarize(arm, "dense", d, EPISODES)
        assert row["arm"] == arm and row["runs"] == 1 and row["budget_steps"] == 256
        assert row["episodes_done"] == [done]
        assert 1 <= row["greedy_steps"] <= 50 and row["collisions"] >= 0
        assert row["success_rate"] in (0.0, 1.0)
        assert math.isfinite(row["curve_mean"]) and math.isfinite(row["last100_mean"])


def test_seeds_depend_on_arm_reward_and_run_only() -> None:
    seeds = {run_seed(0, a, r, i) for a in SB3_ARMS for r in ("dense", "sparse") for i in range(3)}
    assert len(seeds) == 4 * 2 * 3
    assert run_seed(5, "ppo", "dense", 2) == run_seed(5, "ppo", "dense", 2)


def test_same_seed_same_results_whatever_the_workers() -> None:
    a = run_sb3_arms("paper", ["a2c"], ["sparse"], 2, 10, seed=1, budget=128, progress=False, workers=1)
    b = run_sb3_arms("paper", ["a2c"], ["sparse"], 2, 10, seed=1, budget=128, progress=False, workers=2)
    for key in ("curves", "steps", "collisions", "success", "greedy_return", "env_steps", "episodes_done"):
        np.testing.assert_array_equal(a[("a2c", "sparse")][key], b[("a2c", "sparse")][key])


def test_maskable_ppo_masks_wrong_actions() -> None:
    import gymnasium as gym

    sc = _masked_scenario("paper")
    assert sc.action_mask == "useful"
    env = gym.make("sar_pz/SAR-v0", scenario=sc).unwrapped
    env.reset(seed=0)
    mask = env.action_masks()
    assert mask.dtype == bool and 0 < mask.sum() < 14
    plain = gym.make("sar_pz/SAR-v0", scenario="paper").unwrapped
    plain.reset(seed=0)
    assert plain.action_masks().all()  # the paper scenario allows every action


def test_language_none_drops_the_fact_channels() -> None:
    import gymnasium as gym

    with_facts = gym.make("sar_pz/SAR-v0", language="oracle").observation_space.shape[0]
    without = gym.make("sar_pz/SAR-v0", language="none").observation_space.shape[0]
    assert with_facts == without + 3 * 49


def test_kwargs_scale_with_the_budget() -> None:
    kw = sb3_kwargs("dqn", 5000)
    assert kw["buffer_size"] == 5000 and kw["learning_starts"] <= 1000
    assert sb3_kwargs("ppo", 1000)["n_steps"] == 192 and sb3_kwargs("ppo", 100_000)["n_steps"] == 512
