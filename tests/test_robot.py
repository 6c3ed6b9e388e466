"""The robot's brain: schedule, shaping, manager, learners, trainers' agreement, checkpoints,
and the paper's findings on a reduced budget."""

import numpy as np
import pytest

from sar_pz import scenarios
from sar_pz.robot import (
    AttentionSpace,
    Context,
    Hyperparameters,
    InformationSpace,
    TabularLearner,
    checkpoint,
    epsilon_schedule,
)
from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
from sar_pz.robot.env_trainer import train_in_env
from sar_pz.robot.manager import COLLECT, EXPLORE, OPERATE, rule_options
from sar_pz.world import SAVE, World, stack_worlds

PAPER = scenarios.load("paper")
UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def test_epsilon_schedule_is_the_papers():
    eps = epsilon_schedule(Hyperparameters())
    ramp = eps != 0.01
    n = int(ramp.sum())
    assert ramp[:n].all() and not ramp[n:].any()  # a linear ramp, then 0.01 for good
    np.testing.assert_allclose(eps[:n], 1.0 - 2 / 1500 * np.arange(n))
    assert 0.1 - 2 / 1500 <= eps[n - 1] <= 0.1 + 1e-9 and eps[n - 2] > 0.1


def test_information_space():
    m = InformationSpace.from_scenario(PAPER)
    assert m.order == ("X", "Y", "Z") and m.priority("Z") == 2 and m.next_type(1) == "Y" and m.next_type(3) is None
    assert m.collect_action("Z") == 6
    with pytest.raises(KeyError):
        m.priority("A")


def test_context_updates_retracts_and_ignores_repeats():
    c = Context()
    assert c.update([{"cell": [6, 5], "category": "hazard"}], source="informant_2") == 1
    v = c.version
    assert c.update([{"cell": [6, 5], "category": "hazard"}], source="informant_2", step=9) == 0 and c.version == v
    c.update([{"cell": [6, 5], "category": "clear"}])
    assert c.cells("hazard") == [] and c.version == v + 1


def test_paper_shaping_values():
    w = World(PAPER, "dense")
    facts = heard_facts(PAPER)[2]
    xs, acts, vals = AttentionSpace.preset("paper").entries(w, facts)
    table = {(int(x), int(a)): float(v) for x, a, v in zip(xs, acts, vals)}
    K = 3
    # moves into the train station (5, 6) from its neighbours, with X, Y, Z held
    assert table[(w.encode(4, 6, K), DOWN)] == -100
    assert table[(w.encode(6, 6, K), UP)] == -100
    assert table[(w.encode(5, 5, K), RIGHT)] == -100
    # the petrol station (2, 5): its neighbour (2, 4) is a ditch, so no entry from there
    assert (w.encode(2, 4, K), RIGHT) not in table
    assert table[(w.encode(1, 5, K), DOWN)] == -100
    # points of interest: +2 (the mall from (4, 2), the hospital as the victim's place)
    assert table[(w.encode(4, 2, K), LEFT)] == 2
    assert table[(w.encode(1, 3, K), UP)] == 2
    # save at the victim
    assert table[(w.encode(0, 3, K), SAVE)] == 100
    # only states holding every type are shaped
    assert all((x % w.n_states) % w.n_held == K for x, _ in table)
    n_hazard = sum(v == -100 for (x, _), v in table.items() if x < w.n_states)  # victim not yet saved
    assert n_hazard == 3 + 3 + 3 + 3  # four fires, three open neighbours each
    held_any = AttentionSpace.preset("paper", held="any").entries(w, facts)
    n_moves = sum(a != SAVE for _, a in table)
    assert held_any[0].size == 4 * n_moves + 1  # moves shaped at every held level, save only with all


def test_rule_manager_switches_like_the_paper():
    w = World(PAPER, "dense")
    opt = rule_options(w)
    assert opt[w.encode(4, 4, 0)] == COLLECT and opt[w.encode(4, 4, 1)] == EXPLORE
    assert opt[w.encode(6, 2, 1)] == COLLECT and opt[w.encode(6, 2, 0)] == EXPLORE
    assert opt[w.encode(5, 5, 2)] == COLLECT
    assert opt[w.encode(0, 3, 3)] == OPERATE and opt[w.encode(0, 3, 2)] == EXPLORE
    assert opt[w.encode(4, 1, 0)] == EXPLORE


def test_hierarchical_workers_act_within_their_option():
    w = World(PAPER, "dense")
    learner = TabularLearner(w, "hrl", 64, rng=np.random.default_rng(0))
    for state, lo, hi in ((w.encode(4, 4, 0), 4, 10), (w.encode(0, 3, 3), 10, 14), (w.encode(2, 1, 1), 0, 4)):
        a, _ = learner.choose(np.full(64, state))
        assert a.min() >= lo and a.max() < hi
    flat = TabularLearner(w, "flat", 2000, rng=np.random.default_rng(0))
    a, _ = flat.choose(np.full(2000, w.encode(4, 4, 0)))
    assert set(a.tolist()) == set(range(14))


def test_stacked_worlds_keep_each_reward_mode():
    dense, sparse = World(PAPER, "dense"), World(PAPER, "sparse")
    tables, offsets = stack_worlds([dense, sparse])
    s = dense.encode(4, 4, 0)
    i_dense = s * 14 + 4
    i_sparse = (s + offsets[1]) * 14 + 4
    assert tables.reward[i_dense] == 9 and tables.reward[i_sparse] == -1
    assert tables.next_state[i_sparse] == dense.tables.next_state[i_dense] + offsets[1]


@pytest.mark.parametrize("arm, reward", [("flat", "dense"), ("flat-att", "dense"), ("hrl", "sparse"),
                                         ("hrl-att", "sparse"), ("hrl-smdp-att", "dense")])
def test_env_trainer_and_batched_trainer_agree_exactly(arm, reward):
    hp = Hyperparameters(episodes=250)
    env_res = train_in_env(PAPER, arm, reward, hp=hp, seed=5, language="oracle")
    batch = train_batched(PAPER, [RunSpec(arm, reward)], hp=hp, seed=5)
    np.testing.assert_array_equal(env_res.curve, batch.curves[0])
    np.testing.assert_array_equal(env_res.learner.q, batch.learner.q)
    assert env_res.greedy.steps == batch.greedy_steps[0]
    assert env_res.greedy.collisions == batch.greedy_collisions[0]


@pytest.fixture(scope="module")
def findings():
    specs = [RunSpec(a, r) for a in ("flat", "flat-att", "hrl", "hrl-att") for r in ("dense", "sparse") for _ in range(12)]
    res = train_batched(PAPER, specs, seed=1)
    out = {}
    for a in ("flat", "flat-att", "hrl", "hrl-att"):
        for r in ("dense", "sparse"):
            idx = [i for i, s in enumerate(specs) if (s.arm, s.reward) == (a, r)]
            out[(a, r)] = dict(success=res.greedy_success[idx].mean(), steps=res.greedy_steps[idx],
                               collisions=res.greedy_collisions[idx], curve=res.curves[idx].mean())
    return out


def test_dense_all_arms_succeed_with_the_papers_routes(findings):
    for arm in ("flat", "flat-att", "hrl", "hrl-att"):
        f = findings[(arm, "dense")]
        assert f["success"] == 1.0
        expected = (26, 0) if arm.endswith("att") else (24, 3)
        assert (f["steps"] == expected[0]).all() and (f["collisions"] == expected[1]).all(), arm


def test_sparse_flat_never_learns_hierarchical_does(findings):
    assert findings[("flat", "sparse")]["success"] == 0 and findings[("flat-att", "sparse")]["success"] == 0
    assert findings[("hrl", "sparse")]["success"] == 1 and findings[("hrl-att", "sparse")]["success"] == 1
    assert (findings[("hrl-att", "sparse")]["collisions"] == 0).all()


def test_attention_raises_the_learning_curve(findings):
    assert findings[("flat-att", "dense")]["curve"] > findings[("flat", "dense")]["curve"] + 10
    assert findings[("hrl-att", "dense")]["curve"] > findings[("hrl", "dense")]["curve"] + 10
    assert findings[("hrl-att", "sparse")]["curve"] > findings[("hrl", "sparse")]["curve"] + 10


def test_checkpoint_round_trip_and_errors(tmp_path):
    res = train_batched(PAPER, [RunSpec("hrl-att", "dense")], hp=Hyperparameters(episodes=100), seed=0)
    learner = res.learner
    path = checkpoint.save(tmp_path / "robot", learner, "dense")
    loaded, meta = checkpoint.load(path, PAPER)
    np.testing.assert_array_equal(loaded.q, learner.q)
    assert meta["arms"] == ["hrl-att"] and meta["hyperparameters"]["episodes"] == 100
    with pytest.raises(checkpoint.CheckpointError, match="trained on scenario 'paper'"):
        checkpoint.load(path, scenarios.generate(7, 7, seed=2))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(checkpoint.CheckpointError, match="not a sar-pz checkpoint"):
        checkpoint.load(bad, PAPER)
    with pytest.raises(checkpoint.CheckpointError, match="no such checkpoint"):
        checkpoint.load(tmp_path / "missing.npz", PAPER)


def test_generated_scenario_with_two_victims_trains():
    sc = scenarios.generate(9, 9, seed=4, n_victims=2)
    res = train_batched(sc, [RunSpec("hrl-att", "dense")] * 4, hp=Hyperparameters(episodes=600), seed=0)
    assert res.curves.shape == (4, 600)
    assert np.isfinite(res.curves).all() and res.curves[:, -50:].mean() > res.curves[:, :50].mean()


def test_learned_manager_arms_play_their_greedy_policy():
    # Regression: in greedy play the learned manager's options must end (as in training).
    res = train_batched(PAPER, [RunSpec("hrl-smdp", "dense")] * 3 + [RunSpec("hrl-smdp-att", "dense")] * 3, seed=0)
    assert res.greedy_success.all()
    assert (res.greedy_steps[:3] == 24).all() and (res.greedy_steps[3:] == 26).all()
    assert (res.greedy_collisions[3:] == 0).all()


def test_facts_for_fewer_informants_than_the_scenario_has():
    """`facts=` may cover only the first informants: the others give nothing when asked."""
    facts = heard_facts(PAPER)
    short = train_batched(PAPER, [RunSpec("flat-att", "dense")] * 2, hp=Hyperparameters(episodes=60), seed=4,
                          facts=facts[:1])
    padded = train_batched(PAPER, [RunSpec("flat-att", "dense")] * 2, hp=Hyperparameters(episodes=60), seed=4,
                           facts=facts[:1] + [[] for _ in facts[1:]])
    assert np.array_equal(short.curves, padded.curves) and np.array_equal(short.episode_steps, padded.episode_steps)
