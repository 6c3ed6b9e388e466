"""``sar-pz bench ladder``: the world and budget rules, the rows, the arm families, the greedy
checkpoints of the batched trainer, and the scaled learner's two changes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sar_pz import scenarios
from sar_pz.bench import ladder
from sar_pz.cli import main
from sar_pz.robot.batched import RunSpec, train_batched
from sar_pz.robot.learner import Hyperparameters, TabularLearner
from sar_pz.robot.manager import COLLECT, EXPLORE
from sar_pz.world import World

ROW_FIELDS = {"arm", "size", "map_seed", "reward", "runs", "success_rate", "success_ci95", "collisions",
              "greedy_steps", "curve_mean", "steps_to_90"}


def test_rules_grow_with_the_world_and_keep_the_papers_budget():
    paper = scenarios.load("paper")
    w = World(paper)
    assert ladder.PAPER_STATES == (1 << w.n_victims) * w.n_states
    assert ladder.budget_rule(ladder.PAPER_STATES) == 1500
    rungs = [ladder.Rung.of(n, 0) for n in (7, 10, 14, 20, 28, 40)]
    assert rungs[0].episodes == 1500 and (rungs[0].victims, rungs[0].informants) == (1, 3)
    assert [r.victims for r in rungs] == [1, 1, 1, 1, 2, 4] and [r.informants for r in rungs] == [3, 3, 3, 3, 3, 4]
    assert all(a.episodes <= b.episodes for a, b in zip(rungs, rungs[1:])) and rungs[-1].episodes > 1500
    sc = rungs[4].scenario()
    assert (sc.rows, len(sc.victims), sc.n_informants) == (28, 2, 3)
    assert rungs[4].states == (1 << 2) * World(sc).n_states


def test_wilson_interval_and_steps_to_90():
    lo, hi = ladder.wilson95(10, 10)
    assert hi == pytest.approx(1.0) and 0.69 < lo < 0.73
    assert ladder.wilson95(0, 10)[0] == 0.0
    evals = [{"env_steps": 10.0, "success_rate": 0.5}, {"env_steps": 20.0, "success_rate": 0.9},
             {"env_steps": 30.0, "success_rate": 1.0}]
    assert ladder.steps_to(evals) == 20.0 and ladder.steps_to(evals[:1]) is None


def test_checkpoints_evaluate_a_copy_and_training_goes_on(monkeypatch):
    from sar_pz.robot import batched

    seen = []
    real = batched._evaluate

    def spy(learner, *args):
        seen.append((learner.q, bool(np.isnan(learner.q).any())))
        out = real(learner, *args)
        learner.q[:] = np.nan  # whatever a checkpoint does to its Q must not reach training
        return out

    monkeypatch.setattr(batched, "_evaluate", spy)
    sc = scenarios.load("paper")
    specs = [RunSpec("hrl-att", "dense"), RunSpec("flat", "dense"), RunSpec("hrl-smdp", "sparse")]
    res = train_batched(sc, specs, Hyperparameters(episodes=120), seed=3, checkpoints=[40, 80, 500])
    assert [e["episode"] for e in res.evaluations] == [40, 80]  # 500 is past the budget
    assert len(seen) == 3 and seen[2][0] is res.learner.q and not seen[2][1]  # training's Q: no NaN
    assert seen[0][0] is not res.learner.q and seen[1][0] is not res.learner.q
    assert (res.curves != 0).all()  # every run did all its episodes
    a, b = res.evaluations
    assert (a["env_steps"] >= 40).all() and (b["env_steps"] > a["env_steps"]).all()
    assert (res.env_steps > b["env_steps"]).all()
    assert a["success"].shape == (3,) and a["steps"].dtype.kind == "i"


def test_hp_overrides_parse_into_fields():
    assert ladder._overrides("intra_option=false, alpha=0.1,bootstrap=option") == {
        "intra_option": False, "alpha": 0.1, "bootstrap": "option"}
    with pytest.raises(Exception, match="KEY=VALUE"):
        ladder._overrides("episodes=5")


def test_presets():
    assert Hyperparameters.preset("paper") == Hyperparameters()
    scaled = Hyperparameters.preset("scaled", episodes=7)
    assert scaled.bootstrap == "next" and scaled.intra_option and scaled.episodes == 7
    with pytest.raises(ValueError, match="unknown hyperparameter preset"):
        Hyperparameters.preset("nope")


def test_next_bootstrap_credits_the_option_that_follows():
    w = World(scenarios.load("paper"), "dense")
    x_before, x_point = w.encode(4, 3, 0), w.encode(4, 4, 0)  # X's point is (4, 4): COLLECT there
    for bootstrap, expected in (("option", -1.0), ("next", -1.0 + 0.98 * 9.0)):
        learner = TabularLearner(w, "hrl", 1, Hyperparameters(alpha=1.0, bootstrap=bootstrap))
        learner.q[0, x_point, 4] = 9.0  # the COLLECT worker's value of collecting X there
        opts = learner.options[[x_before]]
        assert opts[0] == EXPLORE and learner.options[x_point] == COLLECT
        learner.learn(np.array([x_before]), np.array([3]), np.array([-1.0]), np.array([x_point]),
                      np.array([False]), np.ones(1, bool), opts)
        assert learner.q[0, x_before, 3] == pytest.approx(expected), bootstrap


def test_intra_option_learns_a_move_at_every_level_the_explorer_runs():
    w = World(scenarios.load("paper"), "dense")
    hp = Hyperparameters(alpha=1.0, bootstrap="next", intra_option=True)
    learner = TabularLearner(w, "hrl", 1, hp)
    x, x2 = w.encode(4, 3, 1), w.encode(4, 4, 1)  # right, into X's point while holding X already
    learner.learn(np.array([x]), np.array([3]), np.array([-1.0]), np.array([x2]), np.array([False]),
                  np.ones(1, bool), learner.options[[x]])
    for k in range(4):  # every held level of the unsaved mask learns the move ...
        assert learner.q[0, w.encode(4, 3, k), 3] == pytest.approx(-1.0)
    assert not learner.q[0, w.n_states:].any()  # ... not the saved mask (terminal), nothing else
    assert np.count_nonzero(learner.q) == 4
    flat = TabularLearner(w, "flat", 1, hp)  # flat learners are untouched by the option machinery
    flat.learn(np.array([x]), np.array([3]), np.array([-1.0]), np.array([x2]), np.array([False]),
               np.ones(1, bool), np.array([-1]))
    assert np.count_nonzero(flat.q) == 1


def test_cli_ladder_writes_rows_table_and_plots(tmp_path):
    out, js = tmp_path / "out", tmp_path / "ladder.json"
    rc = main(["bench", "ladder", "--sizes", "7", "--maps-per-size", "2", "--map-seed", "2", "--runs", "2",
               "--arms", "flat,hrl-att", "--episodes", "200", "--out", str(out), "--json", str(js), "--no-progress",
               "--workers", "1"])
    assert rc == 0
    doc = json.loads(js.read_text())
    rows = doc["rows"]
    assert len(rows) == 4 and all(ROW_FIELDS <= set(r) for r in rows)
    assert {(r["arm"], r["map_seed"]) for r in rows} == {(a, s) for a in ("flat", "hrl-att") for s in (2, 3)}
    assert {r["tuned"] for r in rows} == {True, False}  # seed 2 is a tuning seed, 3 is held out
    for r in rows:
        assert r["size"] == 7 and r["runs"] == 2 and r["episodes"] == 200 and len(r["evals"]) == ladder.CHECKPOINTS
        assert 0 <= r["success_rate"] <= 1 and r["evals"][-1]["success_rate"] == r["success_rate"]
    table = (out / "table.md").read_text()
    assert table.count("| 7x7 |") == 2 and "mixed: 2,3" in table
    assert (out / "ladder_success.png").exists() and (out / "ladder_steps.png").exists()


def _fake_family(job, report=None):
    n = job.runs
    return [ladder.make_row(a, job.rung, r, np.ones(n, bool), np.zeros(n), np.full(n, 9), np.zeros((n, 3)),
                            [{"env_steps": 5.0, "success_rate": 1.0}]) for a in job.arms for r in job.rewards]


def test_deep_arms_go_to_the_deep_family():
    assert ladder.family_of("ppo").name == "deep" and ladder.family_of("hrl-att").name == "tabular"


def test_deep_and_plug_in_arms_train_on_a_rung(tmp_path):
    """An SB3 arm and a user's factory (`package.module:make`) run on a rung for real, with the rows
    and greedy checkpoints of the tabular arms."""
    js = tmp_path / "ladder.json"
    rc = main(["bench", "ladder", "--sizes", "7", "--maps-per-size", "1", "--runs", "1", "--episodes", "60",
               "--arms", "hrl-att,ppo,examples.own_agent:make", "--json", str(js), "--no-progress", "--workers", "1"])
    assert rc == 0
    rows = {r["arm"]: r for r in json.loads(js.read_text())["rows"]}
    assert set(rows) == {"hrl-att", "ppo", "examples.own_agent:make"}
    for r in rows.values():
        assert ROW_FIELDS <= set(r) and r["size"] == 7 and r["runs"] == 1
        assert r["evals"] and r["evals"][-1]["env_steps"] > 0 and 0 <= r["success_rate"] <= 1


def test_other_arm_families_plug_in(monkeypatch):
    monkeypatch.setattr(ladder, "FAMILIES", list(ladder.FAMILIES))
    ladder.register_family("fake", lambda arm: arm.startswith("fake-"), _fake_family)
    doc = ladder.run([7], 1, 0, ["fake-a", "flat"], runs=1, workers=1, progress=False, log=lambda s: None,
                     episodes=50)
    by_arm = {r["arm"]: r for r in doc["rows"]}
    assert set(by_arm) == {"fake-a", "flat"} and by_arm["fake-a"]["steps_to_90"] == 5.0
    assert "| fake-a |" in doc["table"]


def test_claims_compare_the_arms_map_by_map():
    rung = ladder.Rung.of(7, 0, episodes=10)
    row = lambda arm, ok, curve: ladder.make_row(arm, rung, "dense", np.array([ok] * 10), np.zeros(10),  # noqa: E731
                                                 np.zeros(10), np.full((10, 2), curve), [])
    rows = [row("hrl-att", True, 5.0), row("hrl", True, 1.0), row("flat", True, 2.0), row("flat-att", False, 9.0)]
    (c,) = ladder.claims(rows)
    assert c["hrl-att >= 90%"] and c["hrl-att >= flat"] and c["hrl-att >= flat-att"] is False
    assert c["hrl >= flat"] is False and not c["holds"] and c["tuned"]


def test_plots_draw_rows_that_all_succeed(tmp_path):
    # Regression: the Wilson upper bound of 10/10 rounds to just below 1 (a negative error bar).
    rung = ladder.Rung.of(7, 0, episodes=10)
    rows = [ladder.make_row(arm, rung, "dense", np.ones(10, bool), np.zeros(10), np.zeros(10), np.zeros((10, 2)),
                            [{"env_steps": 3.0, "success_rate": 0.5}, {"env_steps": 6.0, "success_rate": 1.0}])
            for arm in ("flat", "hrl-att")]
    files = ladder.plot(rows, tmp_path)
    assert [f.name for f in files] == ["ladder_success.png", "ladder_steps.png"] and all(f.stat().st_size for f in files)


def test_bad_input_is_a_one_line_error(capsys):
    assert main(["bench", "ladder", "--arms", "flat,sac", "--no-progress"]) == 2
    assert "unknown arm 'sac'" in capsys.readouterr().err
    assert main(["bench", "ladder", "--sizes", "7,x", "--no-progress"]) == 2
    assert main(["bench", "ladder", "--hp", "alpha=x", "--no-progress"]) == 2
    assert "not a valid float" in capsys.readouterr().err
    assert main(["bench", "ladder", "--hp", "bootstrap=later", "--no-progress"]) == 2
    assert "bootstrap must be" in capsys.readouterr().err
    assert main(["bench", "ladder", "--preset", "fast", "--no-progress"]) == 2
    assert "unknown preset" in capsys.readouterr().err
