"""`sar_pz.benchmarl` with the real BenchMARL and TorchRL (the ``benchmarl`` extra, which lives in a
venv of its own: ``make test-benchmarl``; the main suite skips this file): the batched env passes
TorchRL's spec check and equals the vector env, and ``bench marl --quick`` trains MAPPO through
BenchMARL's own `Experiment`."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("benchmarl", reason="the benchmarl extra is installed apart (make test-benchmarl)")

import torch  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from sar_pz.benchmarl import SARTask, SARTaskClass, SARTorchEnv  # noqa: E402
from sar_pz.vector import make_parallel_vec  # noqa: E402


def test_every_level_at_two_to_four_robots_is_a_task() -> None:
    assert len(SARTask) == 18
    task = SARTask.DITCHES_4.get_task()
    assert isinstance(task, SARTaskClass) and task.config["n_robots"] == 4 and task.config["level"] == "Ditches"
    assert task.config["reward_sharing"] == "team"
    assert SARTask.ORDERED_2.get_task({"level": "Ordered", "n_robots": 2, "size": 10}).config["size"] == 10


def test_specs_and_steps_equal_the_vector_env() -> None:
    config = SARTask.ORDERED_3.get_task().config
    env = SARTorchEnv(num_envs=6, seed=3, **config)
    check_env_specs(env)
    env = SARTorchEnv(num_envs=6, seed=3, **config)
    venv = make_parallel_vec(6, autoreset_mode="disabled", **config)
    td = env.reset()
    obs, _ = venv.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(80):
        assert torch.equal(td["agents", "observation"], torch.from_numpy(obs["observation"]))
        assert torch.equal(td["agents", "action_mask"], torch.from_numpy(obs["action_mask"].astype(bool)))
        actions = np.array([[rng.choice(np.flatnonzero(m)) for m in w] for w in obs["action_mask"]])
        td["agents", "action"] = torch.from_numpy(actions)
        td = env.step(td)
        obs, rewards, term, trunc, _ = venv.step(actions)
        nxt = td["next"]
        assert torch.equal(nxt["agents", "reward"][..., 0], torch.from_numpy(rewards.astype(np.float32)))
        done = (term | trunc).all(1)
        assert torch.equal(nxt["done"][:, 0], torch.from_numpy(done))
        assert torch.equal(nxt["truncated"][:, 0], torch.from_numpy(done & trunc.any(1)))
        if done.any():  # TorchRL's partial reset of the worlds that are over
            td = env.reset(nxt.clone().set("_reset", torch.from_numpy(done[:, None])))
            obs, _ = venv.reset(options={"reset_mask": done})
        else:
            td = nxt


ROW_KEYS = {"task", "algorithm", "seed", "frames", "seconds", "success", "score", "return", "victims_saved",
            "collisions", "steps", "split", "work_entropy", "overlap", "idle", "saves_by_robot", "types_by_robot",
            "collected_by"}
INTERVAL_METRICS = ("success", "victims_saved", "collisions", "steps", "return", "score", "split", "work_entropy",
                    "overlap", "idle")


def test_bench_marl_quick_trains_mappo_through_benchmarl(tmp_path, capsys) -> None:
    """``sar-pz bench marl --quick`` (what CI runs): BenchMARL's own Experiment trains MAPPO (its
    config unchanged but for the budget) for two iterations, the policy and the expert and random
    teams play the test maps, the result document has its schema (outcome and division-of-labour
    metrics per run, IQM intervals per task and algorithm), BenchMARL's marl-eval JSON lands beside
    it, and ``--resume`` of the finished grid runs nothing again."""
    import json

    from sar_pz.bench import marl

    out = tmp_path / "marl.json"
    argv = ["--quick", "--out", str(tmp_path), "--json", str(out), "--no-progress"]
    assert marl.main(argv) == 0
    doc = json.loads(out.read_text())
    assert set(doc) >= {"title", "config", "rows", "summary", "not_run", "marl_eval"}
    assert doc["config"] == {"tasks": ["RESCUE_2"], "algorithms": ["mappo"], "seeds": 1, "frames": 2000,
                             "episodes": 8, "quick": True, "test_seed": marl.TEST_SEED}
    rows = {r["algorithm"]: r for r in doc["rows"]}
    assert set(rows) == {"expert", "random", "mappo"} and len(doc["rows"]) == 3 and doc["not_run"] == []
    for r in doc["rows"]:
        assert set(r) == ROW_KEYS, r["algorithm"]
        assert all(0.0 <= r[m] <= 1.0 for m in ("success", "victims_saved", "split", "work_entropy", "overlap", "idle"))
        assert len(r["saves_by_robot"]) == len(r["types_by_robot"]) == 2 and r["collected_by"] == {}  # Rescue: no types
        assert sum(r["saves_by_robot"]) == pytest.approx(r["victims_saved"])
    assert rows["mappo"]["frames"] == 2000 and rows["mappo"]["seconds"] > 0
    from sar_pz import teamwork

    test_maps = dict(SARTask.RESCUE_2.get_task().config, map_seed="test")  # the rows are played on the test maps
    for ref in ("expert", "random"):
        assert {k: rows[ref][k] for k in ROW_KEYS - {"task", "algorithm", "seed", "frames", "seconds"}} == \
            teamwork.evaluate(test_maps, ref, 8, 0, marl.TEST_SEED)
    assert rows["expert"]["success"] == 1.0 and rows["expert"]["split"] == 0.0  # one victim, no types: one worker
    assert {e["algorithm"] for e in doc["summary"]} == {"expert", "random", "mappo"}
    for e in doc["summary"]:
        assert e["task"] == "RESCUE_2" and e["seeds"] == 1
        for m in INTERVAL_METRICS:
            assert set(e[m]) == {"iqm", "low", "high"} and e[m]["low"] <= e[m]["iqm"] <= e[m]["high"], m
    assert "rescue_2" in json.loads((tmp_path / "marl_eval.json").read_text())["sar_pz"]
    text = capsys.readouterr().out
    assert "| RESCUE_2 | mappo | 1 |" in text and "| split | work entropy |" in text and "who did what" in text

    assert marl.main([*argv, "--resume"]) == 0  # every run stored: nothing is trained again
    assert json.loads(out.read_text())["rows"] == doc["rows"]
    capsys.readouterr()
    grown = marl.run(tasks=("RESCUE_2",), algorithms=("mappo",), seeds=2, frames=2000, episodes=8, quick=True,
                     out=str(tmp_path), json_path=str(out), resume=True)  # a second seed: only its runs are new
    assert grown["rows"][:3] == doc["rows"] and [(r["algorithm"], r["seed"]) for r in grown["rows"][3:]] == [
        ("random", 1), ("mappo", 1)]
    assert json.loads(out.read_text())["not_run"] == [] and grown["summary"][-1]["seeds"] == 2
    log = capsys.readouterr().out
    assert "3 runs kept, 2 to run (1 training)" in log and "[1/1] RESCUE_2 mappo seed 1:" in log and "frames/s" in log
    with pytest.raises(ValueError, match="frames=2000"):
        marl.run(tasks=("RESCUE_2",), algorithms=("mappo",), seeds=1, frames=3000, episodes=8, quick=True,
                 out=str(tmp_path), json_path=str(out), resume=True)
