"""`sar_pz.teamwork`: who did what in a team's episodes (no BenchMARL needed): the measures on
hand-made episodes, the recorder's attribution of saves on hand-made step infos, and `evaluate`
on the real multi-robot vector env with the expert and random teams."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sar_pz import teamwork
from sar_pz.teamwork import SEVERAL, UNSAVED, TeamEpisode, TeamRecorder
from sar_pz.world import EV_COLLECT, EV_MOVE, EV_SAVE

TYPES = ("X", "Y", "Z")


def episode(collected: list[list[int]], saves: list[int], saved_by: tuple[int, ...] = (0,)) -> TeamEpisode:
    return TeamEpisode(np.array(collected, bool), np.array(saves), saved_by, TYPES)


def test_one_robot_doing_everything_is_no_split() -> None:
    ep = episode([[1, 1, 1], [0, 0, 0]], [1, 0])
    assert teamwork.work(ep).tolist() == [4, 0]
    assert teamwork.episode_division(ep) == {"split": 0.0, "work_entropy": 0.0, "overlap": 0.0, "idle": 0.5}


def test_a_backup_robot_that_collects_too_overlaps() -> None:
    ep = episode([[1, 1, 1], [1, 1, 0]], [0, 1], (1,))
    d = teamwork.episode_division(ep)
    assert d["split"] == 1.0 and d["idle"] == 0.0
    assert d["overlap"] == pytest.approx(2 / 3)  # X and Y held by both; Z by one
    p = np.array([3, 3]) / 6
    assert d["work_entropy"] == pytest.approx(1.0) == pytest.approx(-(p * np.log(p)).sum() / math.log(2))


def test_share_entropy_bounds() -> None:
    assert teamwork.share_entropy([0, 0, 0]) == 0.0
    assert teamwork.share_entropy([5]) == 0.0
    assert teamwork.share_entropy([2, 2, 2]) == pytest.approx(1.0)
    assert 0.0 < teamwork.share_entropy([3, 1, 0]) < 1.0
    with pytest.raises(ValueError):
        teamwork.share_entropy([-1, 2])


def test_division_averages_and_reports_per_robot() -> None:
    eps = [episode([[1, 1, 1], [0, 0, 0]], [1, 0]), episode([[1, 0, 0], [1, 1, 1]], [0, 1], (1,))]
    d = teamwork.division(eps)
    assert d["split"] == 0.5 and d["idle"] == 0.25 and d["overlap"] == pytest.approx(1 / 6)
    assert d["saves_by_robot"] == [0.5, 0.5] and d["types_by_robot"] == [2.0, 1.5]
    assert d["collected_by"] == {"X": [1.0, 0.5], "Y": [0.5, 0.5], "Z": [0.5, 0.5]}
    with pytest.raises(ValueError):
        teamwork.division([])


def _infos(milestones: list[list[list[int]]], events: list[list[int]], active: list[list[bool]]) -> dict:
    ms = np.array(milestones, np.int8)
    return {"milestones": ms, "event": np.array(events), "active": np.array(active),
            "collisions": np.zeros(ms.shape[:2], np.int64), "hazard_entries": np.zeros(ms.shape[:2], np.int64)}


def test_recorder_credits_each_victim_to_its_saver() -> None:
    """Two worlds, two robots, milestones (collect_X, save_0, save_1, no_collision): in world 0 robot
    1 saves victim 1 then robot 0 victim 0; in world 1 both save in one cycle (not told apart)."""
    rec = TeamRecorder(2, 2, ("collect_X", "save_0", "save_1", "no_collision"))
    both = [[True, True], [True, True]]
    rec.step(np.ones((2, 2)), _infos([[[1, 0, 0, 1], [0, 0, 0, 1]], [[1, 0, 0, 1], [1, 0, 0, 1]]],
                                     [[EV_COLLECT, EV_MOVE], [EV_COLLECT, EV_COLLECT]], both))
    rec.step(np.ones((2, 2)), _infos([[[1, 0, 1, 1], [0, 0, 1, 1]], [[1, 1, 1, 1], [1, 1, 1, 1]]],
                                     [[EV_MOVE, EV_SAVE], [EV_SAVE, EV_SAVE]], both))
    rec.step(np.ones((2, 2)), _infos([[[1, 1, 1, 1], [0, 1, 1, 1]], [[0] * 4, [0] * 4]],
                                     [[EV_SAVE, EV_MOVE], [0, 0]], [[True, True], [False, False]]))
    w0, w1 = rec.episodes()
    assert w0.saved_by == (0, 1) and w0.saves.tolist() == [1, 1] and w0.collected.tolist() == [[True], [False]]
    assert w1.saved_by == (SEVERAL, SEVERAL) and w1.saves.tolist() == [1, 1] and w1.collected.tolist() == [[True], [True]]
    assert rec.steps.tolist() == [3, 2] and rec.returns.tolist() == [3.0, 2.0]
    assert len(rec.ends(1)) == 2 and rec.ends(1)[0]["milestones"].tolist() == [1, 1, 1, 1]  # its last active step


def test_an_unsaved_victim_has_no_saver() -> None:
    rec = TeamRecorder(1, 2, ("save_0", "no_collision"))
    rec.step(np.zeros((1, 2)), _infos([[[0, 1], [0, 1]]], [[EV_MOVE, EV_MOVE]], [[True, True]]))
    (ep,) = rec.episodes()
    assert ep.saved_by == (UNSAVED,) and ep.collected.shape == (2, 0) and ep.saves.tolist() == [0, 0]


COLLECT_2 = {"level": "Collect", "n_robots": 2, "size": 7, "map_seed": "test", "reward_sharing": "team",
             "episode_end": "all"}


def test_expert_team_on_collect_saves_every_victim_one_saver_each() -> None:
    """The expert team (victims assigned to minimise the makespan; a robot with none collects as a
    backup) saves the one victim in every episode, by exactly one robot, which holds X; the other
    robot mostly holds X too (unless the saver ends the episode first): with one type, an episode
    is split exactly when it overlaps."""
    row = teamwork.evaluate(COLLECT_2, "expert", episodes=12)
    assert row["success"] == 1.0 and row["victims_saved"] == 1.0 and row["score"] == pytest.approx(100.0)
    assert sum(row["saves_by_robot"]) == pytest.approx(1.0) and min(row["saves_by_robot"]) > 0  # not one fixed saver
    assert row["split"] == row["overlap"] > 0.5 and row["idle"] == pytest.approx((1 - row["split"]) / 2)
    assert row["types_by_robot"] == row["collected_by"]["X"]
    assert sum(row["types_by_robot"]) == pytest.approx(1 + row["split"])
    assert 0.0 < row["work_entropy"] <= 1.0


def test_random_team_is_seeded_and_consistent() -> None:
    a = teamwork.evaluate(COLLECT_2, "random", episodes=10, seed=3)
    assert a == teamwork.evaluate(COLLECT_2, "random", episodes=10, seed=3)
    assert sum(a["saves_by_robot"]) == pytest.approx(a["victims_saved"])  # every save credited to one robot
    assert all(0.0 <= a[m] <= 1.0 for m in teamwork.DIVISION)
    assert a["types_by_robot"] == pytest.approx([a["collected_by"]["X"][r] for r in range(2)])


def test_a_policy_callable_is_played() -> None:
    """`act(obs)` gets the batch observation; always the first allowed action."""
    seen = []

    def first_allowed(obs: dict) -> np.ndarray:
        seen.append(obs["observation"].shape)
        return obs["action_mask"].argmax(-1)

    row = teamwork.evaluate(dict(COLLECT_2, level="Rescue"), first_allowed, episodes=4)
    assert seen and seen[0][:2] == (4, 2) and row["collected_by"] == {}
    assert row["steps"] == len(seen)
