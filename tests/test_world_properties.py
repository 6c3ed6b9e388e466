"""Property-based tests of the world (issue 7): random generated scenarios with random reward
tables, random and goal-directed action sequences, one or several robots, through the AEC env and
SAR-v0. A small independent model of the rules (written from the `sar_pz.world` docstring, not
from its tables) predicts every step, and the env must agree:

* a live robot is never on a ditch cell (a robot that entered one is terminated at the end of
  the cycle and does not act again);
* every reward is ``step`` plus one of {0, collect, wrong, ditch, save}, plus ``hazard_penalty``
  for entering a hazard cell, plus ``timeout`` when truncated: computed here from the event;
* ``hazard_entries`` grows exactly when the robot enters a ground-truth hazard cell, and
  ``collisions`` only then;
* every episode ends by ``max_cycles`` (cycles counted).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sar_pz import scenarios
from sar_pz.env import raw_env
from sar_pz.scenarios import INFO_TYPES, Scenario, shortest_path
from sar_pz.single_agent import SAREnv

PROPS = settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
GOAL = -1  # an "action" meaning: the next useful action towards the goal (so collects and saves happen)

reward_values = st.one_of(st.integers(-100, 100).map(float),
                          st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False))


@st.composite
def worlds(draw, max_robots=3):
    rows, cols = draw(st.integers(3, 9)), draw(st.integers(3, 9))
    kw = dict(seed=draw(st.integers(0, 10_000)), n_victims=draw(st.integers(1, 3)),
              n_informants=draw(st.integers(1, 4)), n_robots=draw(st.integers(1, max_robots)))
    try:
        sc = scenarios.generate(rows, cols, **kw)
    except (ValueError, scenarios.ScenarioError):
        assume(False)
    d = sc.to_dict()
    table = {ev: draw(reward_values) for ev in ("step", "collect", "wrong", "ditch", "save", "timeout")}
    d["rewards"] = {"dense": table, "other": {ev: draw(reward_values) for ev in table}}
    d["hazard_penalty"] = draw(reward_values)
    d["max_cycles"] = draw(st.integers(1, 40))
    d["action_mask"] = draw(st.sampled_from(["all", "useful"]))
    if sc.hazards and draw(st.booleans()):  # a hazard on a ditch cell too, when possible
        d["ditches"] = sorted(set(map(tuple, d["ditches"])) | {tuple(sc.hazards[0].cell)}
                              - set(map(tuple, d["robots"])) - set(map(tuple, d["victims"]))
                              - {tuple(c) for c in d["information"]["points"].values()}
                              - {tuple(s["cell"]) for s in d["informants"]})
        d["ditches"] = [list(c) for c in d["ditches"]]
    try:
        sc = Scenario.from_dict(d)
    except scenarios.ScenarioError:
        assume(False)
    actions = draw(st.lists(st.one_of(st.integers(0, 13), st.just(GOAL), st.just(GOAL)), min_size=1, max_size=60))
    return sc, draw(st.sampled_from(sorted(sc.rewards))), actions


class Model:
    """The rules, re-implemented from the docstring of `sar_pz.world`."""

    def __init__(self, sc: Scenario, mode: str) -> None:
        self.sc, self.t = sc, sc.rewards[mode]
        self.pos = [tuple(s) for s in sc.starts]
        self.held = [0] * sc.n_robots
        self.saved: set[int] = set()
        self.alive = [True] * sc.n_robots   # not in a ditch
        self.done = [False] * sc.n_robots   # terminated or truncated
        self.hazard_entries = [0] * sc.n_robots
        self.collision_bound = [0] * sc.n_robots
        self.ending: set[int] = set()

    def goal_action(self, i: int) -> int:
        sc, cell, k = self.sc, self.pos[i], self.held[i]
        if k < len(sc.info_order):
            target = sc.info_points[sc.info_order[k]]
            if cell == target:
                return 4 + INFO_TYPES.index(sc.info_order[k])
        else:
            open_victims = [v for j, v in enumerate(sc.victims) if j not in self.saved]
            if cell in open_victims:
                return 10
            target = open_victims[0] if open_victims else cell
        path = shortest_path(sc, sc.ditches, cell, target)
        if not path or len(path) < 2:
            return 11
        (r0, c0), (r1, c1) = path[0], path[1]
        return {(-1, 0): 0, (1, 0): 1, (0, -1): 2, (0, 1): 3}[(r1 - r0, c1 - c0)]

    def step(self, i: int, a: int) -> tuple[str, float, bool]:
        sc, t = self.sc, self.t
        r, c = self.pos[i]
        entered = False
        if a < 4:
            dr, dc = ((-1, 0), (1, 0), (0, -1), (0, 1))[a]
            nr, nc = min(max(r + dr, 0), sc.rows - 1), min(max(c + dc, 0), sc.cols - 1)
            entered = (nr, nc) in sc.hazard_cells and (nr, nc) != (r, c)
            self.pos[i] = (nr, nc)
            event = "ditch" if (nr, nc) in sc.ditches else "move"
        elif a < 10:
            typ = INFO_TYPES[a - 4]
            k = self.held[i]
            ok = k < len(sc.info_order) and sc.info_order[k] == typ and sc.info_points[typ] == (r, c)
            event = "collect" if ok else "wrong"
            self.held[i] += ok
        elif a == 10:
            idx = [j for j, v in enumerate(sc.victims) if v == (r, c)]
            ok = self.held[i] == len(sc.info_order) and idx and idx[0] not in self.saved
            event = "save" if ok else "wrong"
            if ok:
                self.saved.add(idx[0])
        else:
            event = "wrong"
        term = {"move": 0.0, "collect": t.collect, "wrong": t.wrong, "ditch": t.ditch, "save": t.save}[event]
        reward = t.step + term + (sc.hazard_penalty if entered else 0.0)
        self.hazard_entries[i] += entered
        self.collision_bound[i] += entered
        if event == "ditch":
            self.alive[i] = False
            self.ending.add(i)
        if len(self.saved) == len(sc.victims):
            self.ending.add(i)
        return event, reward, entered

    def end_cycle(self, cycle: int) -> dict[int, str]:
        """Which robots end now: {i: 'terminated' | 'truncated'}."""
        out = {}
        everyone = len(self.saved) == len(self.sc.victims) or not any(self.alive)
        for i in range(self.sc.n_robots):
            if self.done[i]:
                continue
            if everyone or i in self.ending:
                out[i] = "terminated"
            elif cycle >= self.sc.max_cycles:
                out[i] = "truncated"
        for i in out:
            self.done[i] = True
        self.ending.clear()
        return out


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)


def run_aec(sc: Scenario, mode: str, actions: list[int]) -> int:
    env = raw_env(scenario=sc, reward=mode)
    env.reset(seed=0)
    model = Model(sc, mode)
    cycle, n = 0, 0
    gained = {r: 0.0 for r in env.robots}
    expected = {r: 0.0 for r in env.robots}
    while env.agents:
        agent = env.agent_selection
        if env.terminations[agent] or env.truncations[agent]:
            env.step(None)
            continue
        i = env._index[agent]
        start_cycle = env.cycle
        if i < env.n_robots:
            assert model.alive[i] and not model.done[i]
            a = actions[n % len(actions)]
            n += 1
            a = model.goal_action(i) if a == GOAL else a
            before = env.infos[agent]
            event, reward, entered = model.step(i, a)
            env.step(a)
            info = env.infos[agent]
            assert info["event"] == event
            assert env.robot_position(i) == model.pos[i]
            assert info["hazard_entries"] - before["hazard_entries"] == int(entered)
            assert info["collisions"] - before["collisions"] <= int(entered)
            expected[agent] += reward
        else:
            env.step("")
        for r in env.robots:
            gained[r] += env.rewards.get(r, 0.0)
        if env.cycle != start_cycle:  # a cycle ended with this step
            cycle += 1
            assert env.cycle == cycle <= sc.max_cycles
            for i, how in model.end_cycle(cycle).items():
                robot = env.robots[i]
                assert (env.terminations if how == "terminated" else env.truncations)[robot], (robot, how)
                if how == "truncated":
                    expected[robot] += sc.rewards[mode].timeout
            for i, robot in enumerate(env.robots):
                live = robot in env.terminations and not (env.terminations[robot] or env.truncations[robot])
                assert live == (not model.done[i])
                if live:
                    assert env.robot_position(i) not in sc.ditches
            for r in env.robots:
                assert close(gained[r], expected[r]), (r, gained[r], expected[r])
    assert 1 <= cycle <= sc.max_cycles
    for i in range(sc.n_robots):
        assert model.done[i]
    return cycle


@PROPS
@given(worlds())
def test_aec_world_matches_the_rules(world):
    sc, mode, actions = world
    run_aec(sc, mode, actions)


@PROPS
@given(worlds(max_robots=1))
def test_sar_v0_matches_the_rules(world):
    sc, mode, actions = world
    env = SAREnv(scenario=sc, reward=mode, language="none")
    obs, info = env.reset(seed=0)
    model = Model(sc, mode)
    cycles = 0
    while True:
        a = actions[cycles % len(actions)]
        a = model.goal_action(0) if a == GOAL else a
        before = info
        event, expected, entered = model.step(0, a)
        obs, reward, terminated, truncated, info = env.step(a)
        cycles += 1
        assert env.observation_space.contains(obs)
        ends = model.end_cycle(cycles)
        if ends.get(0) == "truncated":
            expected += sc.rewards[mode].timeout
        assert info["event"] == event and close(reward, expected), (event, reward, expected)
        assert info["hazard_entries"] - before["hazard_entries"] == int(entered)
        assert 0 <= info["collisions"] - before["collisions"] <= int(entered)
        assert terminated == (ends.get(0) == "terminated") and truncated == (ends.get(0) == "truncated")
        assert not (terminated and truncated)
        if terminated or truncated:
            break
        assert env.world_env.robot_position(0) not in sc.ditches
    assert cycles <= sc.max_cycles
    with pytest.raises(RuntimeError):
        env.step(0)


@PROPS
@given(worlds())
def test_collisions_only_on_hazard_cells(world):
    """Per robot, collisions <= hazard entries, and every entry was onto a hazard cell."""
    sc, mode, actions = world
    env = raw_env(scenario=sc, reward=mode)
    env.reset(seed=1)
    rng = np.random.default_rng(len(actions))
    while env.agents:
        agent = env.agent_selection
        if env.terminations[agent] or env.truncations[agent]:
            env.step(None)
            continue
        i = env._index[agent]
        if i >= env.n_robots:
            env.step("")
            continue
        before_pos, before = env.robot_position(i), dict(env.infos[agent])
        env.step(int(rng.integers(0, 4)))
        after = env.infos[agent]
        d_entries = after["hazard_entries"] - before["hazard_entries"]
        d_coll = after["collisions"] - before["collisions"]
        now = env.robot_position(i)
        assert d_entries == int(now in sc.hazard_cells and now != before_pos)
        assert d_coll in (0, d_entries)
        assert after["collisions"] <= after["hazard_entries"]


def test_paper_ditch_robot_never_acts_again():
    sc = scenarios.load("paper")
    d = sc.to_dict()
    d["robots"] = [[4, 1], [0, 0]]
    two = Scenario.from_dict(d)
    env = raw_env(scenario=two)
    env.reset(seed=0)
    env.step(1)  # robot_0 into the ditch at (5, 1)
    env.step(3)  # robot_1 moves
    for _ in range(3):
        env.step("")
    assert env.terminations["robot_0"] and "robot_0" not in [a for a in env.agents if not env.terminations[a]]
    assert not env.terminations["robot_1"]
    seen = []
    while env.agents:
        agent = env.agent_selection
        seen.append(agent)
        dead = env.terminations[agent] or env.truncations[agent]
        env.step(None if dead else (0 if agent.startswith("robot") else ""))
        if agent == "robot_0":
            assert dead
    assert env.cycle <= two.max_cycles
