"""Trust and safety: sensing, the trust model, potential-based shaping, the trust bench."""

from __future__ import annotations

import numpy as np
import pytest

from sar_pz import sar_v0, scenarios
from sar_pz.robot.attention import AttentionSpace, potential_shaping
from sar_pz.robot.env_trainer import train_in_env
from sar_pz.robot.learner import Hyperparameters
from sar_pz.robot.trust import Shaper, TrustModel
from sar_pz.world import World


def paper_sensing(radius=1):
    d = scenarios.load("paper").to_dict()
    d["sensing_radius"] = radius
    return scenarios.Scenario.from_dict(d)


# -- sensing -----------------------------------------------------------------------------------

def test_sensing_observation_on_the_paper_variant():
    env = sar_v0.env(scenario=paper_sensing())
    env.reset(seed=0)
    obs = env.observe("robot_0")
    g = obs["sensed"]
    assert g.shape == (7, 7) and g.dtype == np.int8
    assert env.observation_space("robot_0").contains(obs)
    assert g[4, 1] == 3 and g[3, 0] == 3  # the mall (start) and the school: safe places
    assert g[5, 0] == g[5, 1] == g[5, 2] == 0 and g[4, 2] == 0  # ditches and plain cells: nothing
    assert (g >= 0).sum() == 9 and g[0, 0] == -1 and g[4, 3] == -1
    env.step(3)  # right to (4,2)
    for _ in range(3):
        env.step("")
    g = env.observe("robot_0")["sensed"]
    assert g[4, 1] == 3 and g[4, 3] == 0 and g[3, 0] == -1


def test_sensing_sees_hazards_and_victims():
    sc = paper_sensing(2)
    w = World(sc)
    cells, codes = w.sensed(5 * 7 + 5)  # at Z (5,5), radius 2
    seen = dict(zip(cells.tolist(), codes.tolist()))
    assert seen[5 * 7 + 6] == 1 and seen[6 * 7 + 5] == 1 and seen[3 * 7 + 6] == 1  # train station, bank, bakery
    cells, codes = World(paper_sensing(0)).sensed(3)  # radius 0 at the hospital: the victim
    assert cells.tolist() == [3] and codes.tolist() == [2]


def test_no_sensing_keeps_the_paper_observation_and_fingerprint():
    env = sar_v0.env(scenario="paper")
    env.reset(seed=0)
    assert set(env.observe("robot_0")) == {"position", "information", "victims_saved", "action_mask", "utterance",
                                            "speaker"}
    assert "sensing_radius" not in scenarios.load("paper").to_dict()
    with pytest.raises(ValueError, match="no sensing"):
        World(scenarios.load("paper")).sensed(0)


@pytest.mark.parametrize("bad", [-1, "1", True, 1.5])
def test_sensing_radius_is_validated(bad):
    d = scenarios.load("paper").to_dict()
    d["sensing_radius"] = bad
    with pytest.raises(scenarios.ScenarioError) as err:
        scenarios.Scenario.from_dict(d)
    assert err.value.field == "sensing_radius"


def test_api_and_check_env_with_sensing():
    from gymnasium.utils.env_checker import check_env
    from pettingzoo.test import api_test

    sc = paper_sensing()
    env = sar_v0.env(scenario=sc)
    space = env.observation_space("robot_0")
    api_test(env, num_cycles=60)
    assert env.observation_space("robot_0") is space
    from sar_pz.single_agent import SAREnv

    check_env(SAREnv(scenario=sc, language="oracle"), skip_render_check=True)


def test_sensing_does_not_change_rewards_or_dynamics():
    from sar_pz.robot.batched import RunSpec, train_batched

    hp = Hyperparameters(episodes=60)
    a = train_batched(scenarios.load("paper"), [RunSpec("hrl-att", "dense")], hp=hp, seed=3)
    b = train_batched(paper_sensing(), [RunSpec("hrl-att", "dense")], hp=hp, seed=3)
    np.testing.assert_array_equal(a.curves, b.curves)


# -- the trust model -----------------------------------------------------------------------------

def sensed_grid(truth: dict, shape=(7, 7)):
    g = np.full(shape, -1, np.int8)
    for cell, code in truth.items():
        g[cell] = code
    return g


def test_truthful_up_liar_down_once_per_claim():
    t = TrustModel()
    t.hear([{"cell": [5, 6], "category": "hazard"}, {"cell": [4, 1], "category": "poi"}], "witness", step=0)
    t.hear([{"cell": [5, 6], "category": "poi"}, {"cell": [6, 5], "category": "poi"}], "liar", step=0)
    assert t.reliability("witness") == t.reliability("liar") == 0.5
    grid = sensed_grid({(5, 6): 1, (6, 5): 1, (4, 1): 3})
    assert t.observe(grid) == 4
    assert t.reliability("witness") == pytest.approx(3 / 4) and t.reliability("liar") == pytest.approx(1 / 4)
    assert t.observe(grid) == 0  # each claim counted once ever
    t.hear([{"cell": [5, 6], "category": "poi"}], "liar", step=1)
    t.observe(grid)
    assert t.reliability("liar") == pytest.approx(1 / 4)
    assert t.status("liar", (5, 6), "poi") == "refuted" and t.status("witness", (5, 6), "hazard") == "verified"
    view = t.view()
    assert view[(5, 6)][:2] == ("hazard", 1.0) and (6, 5) not in view  # refuted claims are dropped


def test_clear_retracts_and_contradictions_resolve_by_reliability_and_recency():
    t = TrustModel(decay=0.9)
    t.hear([{"cell": [2, 0], "category": "hazard"}], "a", step=0)
    t.hear([{"cell": [2, 0], "category": "poi"}], "b", step=3)
    assert t.view()[(2, 0)][0] == "poi"  # equally reliable: the more recent report wins
    t.counts["a"] = [9.0, 1.0]  # a is reliable (0.9), b unknown (0.5)
    assert t.view()[(2, 0)][0] == "hazard"  # a reliable old report beats an unreliable new one
    t.hear([{"cell": [2, 0], "category": "clear"}], "a", step=4)
    assert (2, 0) not in t.view()  # a clear retracts a's claim and wins the cell
    t.hear([{"cell": [1, 1], "category": "hazard"}], "c", step=4)
    t.counts["c"] = [1.0, 3.0]
    assert (1, 1) not in t.view()  # below min_reliability: ignored


def test_verified_claim_stays_known():
    t = TrustModel()
    t.hear([{"cell": [3, 6], "category": "hazard"}], "u", step=0)
    t.observe(sensed_grid({(3, 6): 1}))
    t.hear([{"cell": [3, 6], "category": "poi"}], "u", step=1)  # the same source now says otherwise
    assert t.view()[(3, 6)][0] == "hazard"


def test_shaper_reapplies_and_restores():
    sc = scenarios.load("paper")
    w = World(sc)
    att = AttentionSpace(use_reliability=True)
    q = np.zeros((1, w.n_states * 2, 14)) + 7.0
    t = TrustModel()
    t.hear([{"cell": [5, 6], "category": "hazard"}], "z", step=0)
    s = Shaper(att, w)
    s.update(q, t)
    x = w.encode(4, 6, 3)
    assert q[0, x, 1] == -50.0  # down into the train station, weighted by reliability 0.5
    t.observe(sensed_grid({(5, 6): 0}))  # refuted
    s.update(q, t)
    assert q[0, x, 1] == 7.0 and not s.applied


# -- potential-based shaping ---------------------------------------------------------------------

def test_potential_shaping_telescopes():
    rng = np.random.default_rng(0)
    phi = rng.normal(size=40)
    xs = rng.integers(0, 40, 13)
    gamma = 0.98
    f = [potential_shaping(phi, xs[t], xs[t + 1], False, gamma) for t in range(12)]
    total = sum(gamma ** t * f[t] for t in range(12))
    assert total == pytest.approx(gamma ** 12 * phi[xs[12]] - phi[xs[0]])
    f[-1] = potential_shaping(phi, xs[11], xs[12], True, gamma)  # a terminal end: Phi = 0 there
    assert sum(gamma ** t * f[t] for t in range(12)) == pytest.approx(-phi[xs[0]])


def corridor(kind="liar"):
    """1 x 4: start, X (an informant who knows the safe place on the only route), safe place, victim."""
    return scenarios.Scenario.from_dict({
        "name": "corridor", "grid": [1, 4], "max_cycles": 20, "robots": [[0, 0]], "victims": [[0, 3]],
        "safe_places": [[0, 2]], "sensing_radius": 1,
        "information": {"order": ["X"], "points": {"X": [0, 1]}},
        "informants": [{"point": "X", "kind": kind, "knows": [{"category": "poi", "cell": [0, 2]}]}],
        "rewards": {"dense": {"step": -1, "collect": 10, "wrong": -5, "ditch": -30, "save": 100, "timeout": -5}},
    })


def test_a_wrong_fact_cannot_mislead_potential_shaping():
    hp = Hyperparameters(episodes=150)
    lie = train_in_env(corridor("liar"), "hrl-att", hp=hp, seed=0, language="oracle",
                       attention=AttentionSpace(mode="potential"))
    assert lie.context.cells("hazard") == [(0, 2)]  # it was told the route is a hazard
    assert lie.greedy.success and lie.greedy.steps == 5
    q_mode = train_in_env(corridor("liar"), "hrl-att", hp=hp, seed=0, language="oracle")
    assert not q_mode.greedy.success  # the paper's Q shaping is misled by the same lie
    trust = train_in_env(corridor("liar"), "hrl-att", hp=hp, seed=0, language="oracle",
                         attention=AttentionSpace(use_reliability=True), trust=True)
    assert trust.greedy.success and trust.trust.reliability("informant_0") < 0.5


TRUST_CASES = [  # (map, condition, arm, attention, trust)
    ("paper", "liar", "hrl-att", AttentionSpace(use_reliability=True), True),
    ("paper", "unreliable", "hrl-att", AttentionSpace(mode="potential"), False),
    ("paper", "mix", "flat-att", AttentionSpace(use_reliability=True), True),
    ("generated", "mix", "hrl-att", AttentionSpace(use_reliability=True), True),
    ("generated", "unreliable", "hrl-att", AttentionSpace(), False),
    ("generated", "liar", "hrl-att", AttentionSpace(mode="potential", use_reliability=True), True),
]


@pytest.mark.parametrize("map_name, condition, arm, attention, trust", TRUST_CASES)
def test_batched_trainer_with_trust_agrees_with_the_env_trainer(map_name, condition, arm, attention, trust):
    """Same seed: same curves, Q-tables, greedy episodes and trust values, through the env (its
    informants speaking, sensing from its observations) and through the batched trainer."""
    from sar_pz.bench.trust import base_map, condition_scenario
    from sar_pz.robot.batched import RunSpec, train_batched

    sc = scenarios.Scenario.from_dict(condition_scenario(base_map(map_name), condition)[0])
    hp = Hyperparameters(episodes=150)
    env = train_in_env(sc, arm, "dense", hp=hp, seed=4, language="oracle", attention=attention, trust=trust)
    batch = train_batched(sc, [RunSpec(arm, "dense", attention=attention, trust=trust)], hp=hp, seed=4, voices=True)
    np.testing.assert_array_equal(env.curve, batch.curves[0])
    np.testing.assert_array_equal(env.learner.q, batch.learner.q)
    g = env.greedy
    assert (g.steps, g.collisions, g.success, g.hazard_entries) == (
        batch.greedy_steps[0], batch.greedy_collisions[0], batch.greedy_success[0], batch.greedy_hazard_entries[0])
    hearing = batch.hearing.hearings[0]
    assert hearing.context.entries == env.context.entries
    if trust:
        assert hearing.trust.summary() == env.trust.summary() and hearing.trust.view() == env.trust.view()
        rel = batch.hearing.reliability[0]
        assert rel.keys() == env.reliability.keys()
        for src in rel:
            np.testing.assert_array_equal(rel[src], env.reliability[src])


def test_runs_of_a_batch_hear_their_own_scripts_and_trust_on_their_own():
    from sar_pz.bench.trust import base_map, condition_scenario
    from sar_pz.robot.batched import RunSpec, train_batched

    sc = scenarios.Scenario.from_dict(condition_scenario(base_map("paper"), "unreliable")[0])
    specs = [RunSpec("hrl-att", "dense", attention=AttentionSpace(use_reliability=True), trust=True)] * 3
    res = train_batched(sc, specs, hp=Hyperparameters(episodes=80), seed=2, voices=True)
    trusts = [h.trust for h in res.hearing.hearings]
    assert len({id(t) for t in trusts}) == 3
    assert len({tuple(t.summary()["informant_2"].values()) for t in trusts}) > 1  # different draws, own evidence


def test_cells_trained_in_one_batch_equal_each_cell_alone():
    """Cells of one map in one batch (`streams`, `VoiceBlocks`, a `RunSpec.scenario` variant with
    its own collision table: ``mix``) train exactly as each in a batch of its own."""
    from sar_pz.bench.trust import base_map, condition_scenario
    from sar_pz.robot.batched import RunSpec, train_batched
    from sar_pz.robot.hearing import VoiceBlocks, Voices

    hp = Hyperparameters(episodes=60)
    arms = [("hrl-att", AttentionSpace(use_reliability=True), True), ("flat-att", AttentionSpace(), False),
            ("hrl-att", AttentionSpace(mode="potential"), False)]
    cells = []
    for k, cond in enumerate(("none", "liar", "mix")):
        sc = scenarios.Scenario.from_dict(condition_scenario(base_map("paper"), cond)[0])
        specs = [RunSpec(a, "dense", attention=att, trust=t, scenario=sc) for a, att, t in arms for _ in range(2)]
        cells.append((sc, specs, 11 + 5 * k))
    alone = [train_batched(sc, specs, hp=hp, seed=seed, voices=Voices(sc, [seed] * len(specs)))
             for sc, specs, seed in cells]
    merged = train_batched(cells[0][0], [s for _, specs, _ in cells for s in specs], hp=hp, seed=0,
                           voices=VoiceBlocks([Voices(sc, [seed] * len(specs)) for sc, specs, seed in cells]),
                           streams=[(seed, len(specs)) for _, specs, seed in cells])
    assert len(merged.copies) == 2  # none and liar share the paper's tables; mix counts collisions apart
    n = len(cells[0][1])
    for k, res in enumerate(alone):
        rows = slice(k * n, (k + 1) * n)
        np.testing.assert_array_equal(res.curves, merged.curves[rows])
        for name in ("greedy_steps", "greedy_collisions", "greedy_success", "greedy_hazard_entries"):
            np.testing.assert_array_equal(getattr(res, name), getattr(merged, name)[rows])
        for r in range(n):
            mine, theirs = res.hearing.hearings[r], merged.hearing.hearings[k * n + r]
            assert mine.context.entries == theirs.context.entries
            if mine.trust is not None:
                assert mine.trust.summary() == theirs.trust.summary()
    with pytest.raises(ValueError, match="streams cover"):
        train_batched(cells[0][0], cells[0][1], hp=hp, streams=[(0, 1)], voices=True)


def test_fixed_facts_cannot_be_heard_with_trust():
    from sar_pz.robot.batched import RunSpec, train_batched

    with pytest.raises(ValueError, match="fixed facts"):
        train_batched(scenarios.load("paper"), [RunSpec("hrl-att", "dense", trust=True)], hp=Hyperparameters(episodes=2),
                      facts=[[], [], []])


def test_the_batched_trainer_refuses_informants_that_speak_between_questions():
    from sar_pz.robot.batched import RunSpec, train_batched

    d = scenarios.load("paper").to_dict()
    d["informants"][2]["kind"] = "late"
    with pytest.raises(ValueError, match="env_trainer"):
        train_batched(scenarios.Scenario.from_dict(d), [RunSpec("hrl-att", "dense")], hp=Hyperparameters(episodes=2),
                      voices=True)


# -- the trust bench -----------------------------------------------------------------------------

def test_liar_trust_collapses_in_the_mix_condition():
    from sar_pz.bench.trust import base_map, condition_scenario

    d, liars = condition_scenario(base_map("paper"), "mix")
    assert liars == ["informant_0"]
    res = train_in_env(scenarios.Scenario.from_dict(d), "hrl-att", hp=Hyperparameters(episodes=120), seed=1,
                       language="oracle", attention=AttentionSpace(use_reliability=True), trust=True)
    curve = res.reliability["informant_0"]
    assert np.nanmin(curve) < 0.5 and curve[-1] < 0.5
    assert res.trust.reliability("informant_2") > 0.5


def test_trust_bench_rows(tmp_path):
    from sar_pz.bench.trust import LIAR_SHARES, P_WRONGS, run

    doc = run(arms=["hrl-att", "hrl-att-trust"], conditions=["none", "liar"], maps=["paper"], runs=2, episodes=40,
              workers=1, progress=False, out=str(tmp_path), json_path=str(tmp_path / "t.json"), sweep=True)
    need = {"arm", "condition", "runs", "success_rate", "collisions", "greedy_steps", "curve_mean"}
    assert len(doc["rows"]) == 4 and all(need <= set(r) for r in doc["rows"])
    assert (tmp_path / "trust.md").exists() and (tmp_path / "t.json").exists()
    assert (tmp_path / "trust_curve.png").exists() and (tmp_path / "trust_sweep.png").exists()
    liar = next(r for r in doc["rows"] if r["condition"] == "liar" and r["arm"] == "hrl-att-trust")
    assert "trust_in_liar" in liar and "episodes_to_distrust" in liar
    points = {(r["arm"], r["sweep"], r["value"]) for r in doc["sweep"]}
    assert points == {(a, k, v) for a in ("hrl-att", "hrl-att-trust")
                      for k, vs in (("liar_share", LIAR_SHARES), ("p_wrong", P_WRONGS)) for v in vs}


def test_sweep_conditions_set_the_share_and_p_wrong():
    from sar_pz.bench.trust import base_map, condition_scenario

    d, liars = condition_scenario(base_map("paper"), "liar", share=0.25)
    assert liars == ["informant_2"] and d["informants"][2]["params"] == {"share": 0.25}
    d, _ = condition_scenario(base_map("generated"), "unreliable", p_wrong=0.75)
    assert {s["params"]["p_wrong"] for s in d["informants"] if s["kind"] == "unreliable"} == {0.75}
