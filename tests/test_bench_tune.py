"""``sar-pz bench tune`` (a tiny Optuna search) writes Zoo-format settings; ``bench explore``."""

from __future__ import annotations

import json
import shutil

import pytest

pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")


def test_a_tiny_search_writes_zoo_format_settings(tmp_path, monkeypatch) -> None:
    import yaml

    from sar_pz.baselines import sb3
    from sar_pz.bench import tune

    hp = tmp_path / "hyperparams.yml"
    shutil.copy(sb3.HYPERPARAMS, hp)
    monkeypatch.setattr(sb3, "HYPERPARAMS", hp)
    doc = tune.run("a2c", "paper", trials=2, steps=160, evals=1, out=str(tmp_path / "tune"), write=True,
                   log=lambda s: None)
    assert doc["best"] is not None and len(doc["all"]) == 2
    assert json.loads((tmp_path / "tune" / "a2c-paper.json").read_text())["command"].startswith("sar-pz bench tune")
    written = yaml.safe_load(hp.read_text())
    assert written["a2c"]["SAR-v0-paper"]["gamma"] == doc["best"]["settings"]["gamma"]
    assert written["a2c"]["SAR-v0-paper"]["n_timesteps"] == 160
    assert set(written) >= {"ppo", "dqn", "maskable-ppo", "ppo-att", "hrl-ppo"}  # the rest kept
    assert "# tuned: sar-pz bench tune --arm a2c --world paper" in hp.read_text()
    sb3._load.cache_clear()
    assert sb3.hyperparams("a2c", "paper", hp)["gamma"] == doc["best"]["settings"]["gamma"]
    # a second run resumes the journal: no new trials when the count is reached
    again = tune.run("a2c", "paper", trials=2, steps=160, evals=1, out=str(tmp_path / "tune"), log=lambda s: None)
    assert len(again["all"]) == 2


def test_random_exploration_rarely_gets_far() -> None:
    from sar_pz import scenarios
    from sar_pz.bench.exploration import no_start_ditch, random_policy

    paper = scenarios.load("paper")
    assert len(no_start_ditch().ditches) == len(paper.ditches) - 1 and (5, 1) not in no_start_ditch().ditches
    uniform = random_policy(paper, "uniform", 4000, seed=1)
    moves = random_policy(paper, "moves", 4000, seed=1)
    assert uniform["success"] == 0.0 and uniform["ditch"] > 0.8
    assert moves["held_at_least"][0] > uniform["held_at_least"][0]  # the hierarchy's structure helps
    assert uniform["held_at_least"] == sorted(uniform["held_at_least"], reverse=True)
