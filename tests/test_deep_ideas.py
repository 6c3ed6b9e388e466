"""ppo-att's shaping and masks, hrl-ppo's routing, the count bonus, and plug-in arms."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from sar_pz.baselines import make_agent, make_env  # noqa: E402
from sar_pz.baselines.attention import FactShaping, HazardMasks, hazard_mask  # noqa: E402
from sar_pz.baselines.layout import ObsLayout  # noqa: E402

# The paper route: X at (4,4), Y at (6,2), Z at (5,5), whose informant tells the facts.
ROUTE = [3, 3, 3, 4, 1, 1, 2, 2, 5, 3, 3, 0, 3, 6]


def _walk(env, actions):
    obs, _ = env.reset(seed=0)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
    return out


def test_hazard_mask_blocks_moves_into_told_hazards_only() -> None:
    env = make_env("paper", language="oracle", seed=0)
    obs = _walk(env, ROUTE)[-1]  # at Z (5,5), every type held, the facts told
    lay = ObsLayout.of(env)
    assert lay.held(obs) == 3 and lay.cell(obs) == 5 * 7 + 5
    mask = hazard_mask(lay, obs)
    # from (5,5): down is (6,5) the bank (a fire), right is (5,6) the train station (a fire)
    assert not mask[1] and not mask[3] and mask[0] and mask[2] and mask[4:].all()
    first = _walk(env, [])[0]
    assert hazard_mask(lay, first).all()  # nothing told yet


def test_potential_shaping_telescopes() -> None:
    plain = make_env("paper", language="oracle", seed=0)
    shaped = FactShaping(make_env("paper", language="oracle", seed=0), gamma=1.0, hazard=-100.0, poi=2.0)
    plain.reset(seed=0)
    shaped.reset(seed=0)
    phis, total_f = [shaped._phi], 0.0
    for a in ROUTE + [2, 0, 2, 2, 2]:  # from Z on to the mall (4,1), a told point of interest
        _, r, *_ = plain.step(a)
        _, r_shaped, term, trunc, _ = shaped.step(a)
        assert not (term or trunc)
        phis.append(shaped._phi)
        total_f += r_shaped - r
    assert phis[-1] == pytest.approx(2.0) and phis[0] == 0.0  # the mall, once every type is held
    assert total_f == pytest.approx(phis[-1] - phis[0])  # F telescopes (gamma 1)


def test_ppo_att_needs_the_fact_channels() -> None:
    with pytest.raises(ValueError, match="language"):
        make_agent("ppo-att", make_env("paper", language="none", seed=0), 0)


def test_ppo_att_plays_within_its_hazard_mask() -> None:
    env = make_env("paper", language="oracle", seed=0)
    agent = make_agent("ppo-att", env, 0)
    obs = _walk(env, ROUTE)[-1]
    for _ in range(20):
        a, _ = agent.predict(obs, deterministic=False)
        assert hazard_mask(agent.layout, obs)[int(a)]
    assert isinstance(HazardMasks(env).action_masks(), np.ndarray)


def test_hrl_ppo_routes_each_step_to_its_option() -> None:
    env = make_env("paper", language="oracle", seed=0)
    agent = make_agent("hrl-ppo", env, 0, {"worker_n_steps": [64, 16, 16], "batch_size": 16})
    agent.learn(400)
    assert env.get_wrapper_attr("log").steps == 400
    assert sum(w.num_timesteps for w in agent.workers) == 400
    assert agent.workers[0].num_timesteps > 0
    obs, _ = env.reset(seed=0)
    a, _ = agent.predict(obs)
    assert 0 <= int(a) < 4  # EXPLORE at the start
    at_x = _walk(env, [3, 3, 3])[-1]
    assert 4 <= int(agent.predict(at_x)[0]) < 10  # COLLECT on the X point


@pytest.mark.parametrize("credit", ["none", "next"])
def test_hrl_ppo_option_credit_at_a_hand_over(credit) -> None:
    """At a hand-over EXPLORE -> COLLECT (reaching X), EXPLORE's trajectory is worth nothing more
    ("none", the paper's semantics) or COLLECT's discounted value of the new state ("next")."""
    import torch

    env = make_env("paper", language="oracle", seed=0)
    agent = make_agent("hrl-ppo", env, 0, {"option_credit": credit})
    at_x = _walk(env, [3, 3, 3])[-1]
    assert agent.option_of(at_x) == 1
    collect = agent.workers[1]
    value = float(collect.policy.predict_values(torch.as_tensor(at_x[None]))[0, 0])
    tail = agent.tail_value(0, 1, at_x, terminated=False, truncated=False)
    assert tail == (0.0 if credit == "none" else pytest.approx(agent.workers[0].gamma * value))
    assert agent.tail_value(0, 0, at_x, terminated=False, truncated=False) == 0.0  # the option goes on
    assert agent.tail_value(0, 1, at_x, terminated=True, truncated=False) == 0.0  # the episode ended
    with pytest.raises(ValueError, match="option_credit"):
        make_agent("hrl-ppo", env, 0, {"option_credit": "all"})


def test_hrl_ppo_explore_bonus_is_beta_over_sqrt_visits() -> None:
    env = make_env("paper", language="oracle", seed=0)
    agent = make_agent("hrl-ppo", env, 0, {"explore_bonus": 2.0})
    start, right = _walk(env, [3])
    first, second = (agent.layout.learner_state(obs) for obs in (start, right))
    assert [agent.bonus(first), agent.bonus(first), agent.bonus(second)] == pytest.approx([2.0, 2.0 / np.sqrt(2), 2.0])
    with pytest.raises(ValueError, match="explore_bonus"):
        make_agent("hrl-ppo", env, 0, {"explore_bonus": -1})


def test_count_bonus_is_beta_over_sqrt_n() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sar_pz.baselines.exploration import CountBonus

    venv = CountBonus(DummyVecEnv([lambda: make_env("paper", seed=0)]), beta=2.0)
    venv.reset()
    rewards = []
    for _ in range(3):  # "collect A" at the start: wrong, stays put, the same observation
        _, r, _, _ = venv.step(np.array([7]))
        rewards.append(float(r[0]))
    raw = -6.0  # step -1 + wrong -5
    np.testing.assert_allclose(np.array(rewards) - raw, [2.0, 2.0 / np.sqrt(2), 2.0 / np.sqrt(3)], rtol=1e-5)


def test_plug_in_arms_run_on_the_same_protocol(tmp_path, monkeypatch) -> None:
    from sar_pz.bench.paper import run

    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_agent.py").write_text(
        "import numpy as np\n"
        "class Agent:\n"
        "    def __init__(self, env, seed): self.env = env\n"
        "    def learn(self, total_timesteps):\n"
        "        self.env.reset()\n"
        "        for _ in range(total_timesteps):\n"
        "            _, _, te, tr, _ = self.env.step(0)\n"
        "            if te or tr: self.env.reset()\n"
        "    def predict(self, observation, deterministic=True, action_masks=None):\n"
        "        self.masks = action_masks\n"
        "        return 0, None\n"
        "def make(env, seed): return Agent(env, seed)\n"
        "def broken(env, seed): return object()\n"
        "def boom(env, seed): raise KeyError('no such key')\n")
    doc = run(["flat", "my_agent:make", "my_agent.py:make"], "dense", 2, 20,
              "paper", None, str(tmp_path / "out"), 1, 2, 0, "oracle", progress=False, sb3_steps=120, sb3_runs=2,
              log=lambda s: None)
    rows = {r["arm"]: r for r in doc["rows"]}
    for arm in ("my_agent:make", "my_agent.py:make"):
        row = rows[arm]
        assert row["runs"] == 2 and row["env_steps"] == 120 and row["greedy_steps"] >= 1
        assert "success_vs_steps" in row and row["success_vs_steps"]["steps"][-1] >= 120
        assert row["checkpoint_success"] == 0.0  # always "up": no checkpoint saves the victim
    assert rows["my_agent:make"]["greedy_return"] == rows["my_agent.py:make"]["greedy_return"]
    assert "success_vs_steps" in rows["flat"] and "checkpoint_success" not in rows["flat"]
    assert (tmp_path / "out" / "success_steps_dense.png").exists()
    with pytest.raises(ValueError, match="cannot import"):
        run(["nosuchmodule_xyz:make"], "dense", 1, 5, "paper", progress=False, log=lambda s: None, sb3_steps=10)
    with pytest.raises(TypeError, match="arm my_agent:broken: the factory returned 'object', which has no learn"):
        run(["my_agent:broken"], "dense", 1, 5, "paper", progress=False, log=lambda s: None, sb3_steps=10,
            sb3_runs=1, workers=1)
    with pytest.raises(RuntimeError, match="arm my_agent:boom: make.env, seed. raised KeyError"):
        run(["my_agent:boom"], "dense", 1, 5, "paper", progress=False, log=lambda s: None, sb3_steps=10,
            sb3_runs=1, workers=1)


def test_the_examples_plug_in(monkeypatch) -> None:
    from pathlib import Path

    from sar_pz.bench.deep import run_deep_arms

    monkeypatch.chdir(Path(__file__).resolve().parents[1])
    out = run_deep_arms("paper", ["examples.own_agent:make", "examples.sb3_qrdqn:make"], ["dense"], 1, 10,
                        budget=200, progress=False, evals=1)
    for key in (("examples.own_agent:make", "dense"), ("examples.sb3_qrdqn:make", "dense")):
        assert int(out[key]["env_steps"][0]) == 200


@pytest.mark.parametrize("sensing", [None, 1])
def test_obs_layout_reads_the_envs_own_blocks(sensing) -> None:
    """ObsLayout takes its offsets from the env's builder, so it stays right when blocks are added
    (here the ``sensed`` grid after the told channels)."""
    from dataclasses import replace

    from sar_pz import scenarios

    sc = replace(scenarios.load("paper"), sensing_radius=sensing)
    env = make_env(sc, language="oracle", seed=0)
    lay = ObsLayout.of(env)
    assert ("sensed" in lay.blocks) == (sensing is not None)
    obs, info = env.reset(seed=0)
    n_states = lay.cells * (lay.n_types + 1)
    for a in ROUTE:
        assert lay.learner_state(obs) % n_states == info["state"]
        obs, _, _, _, info = env.step(a)
    assert lay.cell(obs) == 5 * 7 + 5 and lay.held(obs) == 3 and lay.saved(obs) == 0  # at Z, all held
    assert lay.told(obs, 0).sum() > 0  # the hazards Z's informant told
