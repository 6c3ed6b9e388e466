"""The paper's world, played by hand: the two greedy routes with their exact returns, steps and
collisions through every entry point; the Z informant's verbal input; the reward table; the step
limit; and episode ends with several robots (the facts of the paper's experiment)."""

from __future__ import annotations

from collections import Counter

import gymnasium
import pytest

import sar_pz  # noqa: F401  (registers sar_pz/SAR-v0)
from sar_pz import sar_v0
from sar_pz.scenarios import generate, shortest_path
from sar_pz.scripted_robot import ShortestPathRobot
from sar_pz.world import MOVE_DELTAS

U, D, L, R = 0, 1, 2, 3
CX, CY, CZ, CA, CB, CC = 4, 5, 6, 7, 8, 9
SAVE, USE, REMOVE, CARRY = 10, 11, 12, 13

TO_Z = [R, R, R, CX, D, D, L, L, CY, R, R, R, U, CZ]  # ends on Z (5, 5) holding X, Y, Z
ROUTE_24 = TO_Z + [R, U, U, U, L, U, L, L, U, SAVE]
ROUTE_26 = TO_Z + [L, U, L, L, L, U, U, U, R, R, U, SAVE]
COLLECT_Z_STEP = len(TO_Z) - 1  # 0-based index of the cycle in which Z is collected

PAPER_TEXT = (
    "Hey, there's a victim at the hospital. A fire was reported at the train station. There is a "
    "fire at the bank. A safe area is the mall. You must go to the access route in the school. "
    "Another access route at the restaurant. And there is a shelter in the shop. There are also "
    "reports of significant instances of heat at the bakery. Police told us that no access allowed "
    "around the petrol station."
)
HAZARDS = {(5, 6), (6, 5), (3, 6), (2, 5)}  # train station, bank, bakery, petrol station
POIS = {(4, 1), (3, 0), (2, 0), (1, 2)}  # mall, school, restaurant, shop
HOSPITAL = (0, 3)

# route, reward mode -> (return, collisions, steps)
EXPECTED = {
    (24, "dense"): (106.0, 3, 24),
    (24, "sparse"): (76.0, 3, 24),
    (26, "dense"): (104.0, 0, 26),
    (26, "sparse"): (74.0, 0, 26),
}
ROUTES = {24: ROUTE_24, 26: ROUTE_26}


def test_routes_are_as_described():
    assert len(ROUTE_24) == 24 and len(ROUTE_26) == 26
    cells, here = [], (4, 1)
    for a in ROUTE_24:
        if a < 4:
            here = (here[0] + MOVE_DELTAS[a][0], here[1] + MOVE_DELTAS[a][1])
            cells.append(here)
    assert here == HOSPITAL
    assert [c for c in cells if c in HAZARDS] == [(6, 5), (5, 6), (3, 6), (2, 5)]  # bank before Z is told


# -- the AEC loops -----------------------------------------------------------------------------------

def play_scripted(actions, reward="dense", seed=0, **kwargs):
    """robot_0 plays `actions` in `sar_v0.scripted_env`; returns a record of the episode."""
    env = sar_v0.scripted_env(reward=reward, **kwargs)
    env.reset(seed=seed)
    todo = iter(actions)
    rec = dict(rewards=[], obs=[], infos=[], total=0.0, steps=0)
    for agent in env.agent_iter():
        assert agent == "robot_0"
        obs, r, term, trunc, info = env.last()
        rec["obs"].append(obs)
        rec["infos"].append(info)
        if rec["steps"]:
            rec["rewards"].append(r)
            rec["total"] += r
        if term or trunc:
            rec.update(terminated=term, truncated=trunc, final_obs=obs, final_info=info)
            env.step(None)
            continue
        env.step(next(todo))
        rec["steps"] += 1
    assert env.agents == []
    return rec


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("route", [24, 26])
def test_route_scripted_aec(route, reward):
    ret, collisions, steps = EXPECTED[(route, reward)]
    rec = play_scripted(ROUTES[route], reward)
    assert rec["total"] == ret
    assert rec["steps"] == steps
    assert rec["terminated"] is True and rec["truncated"] is False
    assert rec["final_info"]["collisions"] == collisions
    assert rec["final_info"]["hazard_entries"] == (4 if route == 24 else 1)
    assert rec["final_info"]["event"] == "save"
    assert list(rec["final_obs"]["victims_saved"]) == [1]
    assert list(rec["final_obs"]["information"]) == [1, 1, 1]
    assert list(rec["final_obs"]["position"]) == list(HOSPITAL)
    collect = 10.0 if reward == "dense" else 0.0
    step_rewards = [-1.0] * steps
    for i in (3, 8, COLLECT_Z_STEP):
        step_rewards[i] += collect
    step_rewards[-1] += 100.0
    assert rec["rewards"] == step_rewards


def test_collisions_count_only_after_z(reward="dense"):
    rec = play_scripted(ROUTE_24, reward)
    col = [info["collisions"] for info in rec["infos"]]
    ent = [info["hazard_entries"] for info in rec["infos"]]
    # step 11 enters the bank (6, 5) before Z: an entry, no collision
    assert ent[12] == 1 and col[12] == 0
    # after Z: the train station, the bakery and the petrol station
    assert col[COLLECT_Z_STEP + 2] == 1 and col[COLLECT_Z_STEP + 4] == 2 and col[COLLECT_Z_STEP + 6] == 3


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("route", [24, 26])
def test_route_scripted_parallel(route, reward):
    ret, collisions, steps = EXPECTED[(route, reward)]
    env = sar_v0.scripted_parallel_env(reward=reward)
    obs, infos = env.reset(seed=0)
    total, n = 0.0, 0
    for a in ROUTES[route]:
        assert env.agents == ["robot_0"]
        obs, rewards, terms, truncs, infos = env.step({"robot_0": a})
        total += rewards["robot_0"]
        n += 1
    assert env.agents == []
    assert (total, n) == (ret, steps)
    assert terms == {"robot_0": True} and truncs == {"robot_0": False}
    assert infos["robot_0"]["collisions"] == collisions
    assert list(obs["robot_0"]["victims_saved"]) == [1]


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("route", [24, 26])
def test_route_gymnasium(route, reward):
    ret, collisions, steps = EXPECTED[(route, reward)]
    env = gymnasium.make("sar_pz/SAR-v0", scenario="paper", reward=reward)
    obs, info = env.reset(seed=0)
    total, n = 0.0, 0
    for a in ROUTES[route]:
        obs, r, term, trunc, info = env.step(a)
        total += r
        n += 1
        assert not trunc
        assert term == (n == steps)
    assert (total, n) == (ret, steps)
    assert info["collisions"] == collisions
    assert obs[7 * 7 + 3] == 1.0  # the victim-saved bit


def hand_informant(agent, obs):
    """Silent informants, except informant_2 (Z) which tells the paper's text when asked."""
    if agent == "informant_2" and obs["asked"].any():
        return PAPER_TEXT
    return ""


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("route", [24, 26])
def test_route_with_hand_driven_informants(route, reward):
    ret, collisions, steps = EXPECTED[(route, reward)]
    env = sar_v0.env(reward=reward)
    env.reset(seed=0)
    todo = iter(ROUTES[route])
    totals = Counter()
    spoken, heard, n = [], [], 0
    for agent in env.agent_iter():
        obs, r, term, trunc, info = env.last()
        totals[agent] += r
        if term or trunc:
            assert term and not trunc
            env.step(None)
            continue
        if agent == "robot_0":
            heard.append((obs["utterance"], obs["speaker"]))
            env.step(next(todo))
            n += 1
        else:
            text = hand_informant(agent, obs)
            if text:
                spoken.append((agent, env.unwrapped.cycle))
            env.step(text)
    assert totals["robot_0"] == ret and n == steps
    assert totals["informant_0"] == totals["informant_1"] == totals["informant_2"] == 0
    assert env.unwrapped.collisions == [collisions]
    assert spoken == [("informant_2", COLLECT_Z_STEP)]
    assert heard[COLLECT_Z_STEP + 1] == (PAPER_TEXT, 3)
    assert all(h == ("", 0) for k, h in enumerate(heard) if k != COLLECT_Z_STEP + 1)


# -- the Z informant ---------------------------------------------------------------------------------

def test_z_informant_says_the_paper_text():
    rec = play_scripted(ROUTE_26)
    after = COLLECT_Z_STEP + 1  # the turn of robot_0 in the cycle after collect Z
    obs, info = rec["obs"][after], rec["infos"][after]
    assert obs["utterance"] == PAPER_TEXT
    assert obs["speaker"] == 3
    for k, o in enumerate(rec["obs"]):
        if k != after:
            assert (o["utterance"], o["speaker"]) == ("", 0), k
            assert rec["infos"][k]["ground_truth"] == [], k
    (said,) = info["ground_truth"]
    assert said["speaker"] == "informant_2" and said["text"] == PAPER_TEXT
    assert said["cycle"] == COLLECT_Z_STEP
    facts = said["facts"]
    assert len(facts) == 9
    by = {c: {tuple(f["cell"]) for f in facts if f["category"] == c} for c in ("hazard", "poi", "victim")}
    assert Counter(f["category"] for f in facts) == {"hazard": 4, "poi": 4, "victim": 1}
    assert by == {"hazard": HAZARDS, "poi": POIS, "victim": {HOSPITAL}}
    locations = {f["location"] for f in facts}
    assert locations == {"hospital", "train station", "bank", "mall", "school", "restaurant", "shop",
                         "bakery", "petrol station"}


def test_z_text_identical_for_every_seed():
    for seed in (0, 1, 99):
        env = sar_v0.scripted_env()
        env.reset(seed=seed)
        for a in TO_Z:
            env.step(a)
        assert env.observe("robot_0")["utterance"] == PAPER_TEXT


def test_the_shortest_path_robot_reproduces_both_routes():
    """Deaf, it takes a 24-step route through three fires; listening, the 26-step detour. (Its
    way from Y to Z differs from the paper's, by a tie between shortest paths, skirting the bank.)"""
    for listen, route in ((False, ROUTE_24), (True, ROUTE_26)):
        env = sar_v0.scripted_env()
        env.reset(seed=0)
        robot = ShortestPathRobot(env.unwrapped.scenario, listen=listen)
        actions = []
        for agent in env.agent_iter():
            obs, r, term, trunc, info = env.last()
            if term or trunc:
                env.step(None)
                continue
            for said in info["ground_truth"]:
                robot.hear(said["facts"])
            a = robot.act(obs)
            actions.append(a)
            env.step(a)
        assert len(actions) == len(route)
        assert actions[COLLECT_Z_STEP:] == route[COLLECT_Z_STEP:]
        assert info["event"] == "save"
        assert info["collisions"] == (0 if listen else 3)


# -- the reward table --------------------------------------------------------------------------------

def steps_of(actions, reward="dense", **kwargs):
    """(reward, event, terminated, truncated) of each robot step, via the scripted AEC env."""
    env = sar_v0.scripted_env(reward=reward, **kwargs)
    env.reset(seed=0)
    out = []
    for a in actions:
        assert env.agents == ["robot_0"], "the episode ended early"
        env.step(a)
        _, r, term, trunc, info = env.last()
        out.append((r, info["event"], term, trunc))
    return out, env


WRONG = (-6.0, "wrong", False, False)


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("action", [CX, CY, CZ, CA, CB, CC, SAVE, USE, REMOVE, CARRY])
def test_wrong_action_at_start_costs_six(action, reward):
    out, env = steps_of([action], reward)
    assert out == [WRONG]
    assert list(env.observe("robot_0")["position"]) == [4, 1]
    assert list(env.observe("robot_0")["information"]) == [0, 0, 0]


def test_ditch_costs_31_and_terminates():
    out, env = steps_of([D])
    assert out == [(-31.0, "ditch", True, False)]
    env.step(None)
    assert env.agents == []
    # the same through the paper's other neighbour ditch (3, 2)
    out, _ = steps_of([U, R])
    assert out[-1] == (-31.0, "ditch", True, False)


@pytest.mark.parametrize("reward,collect", [("dense", 9.0), ("sparse", -1.0)])
def test_collects(reward, collect):
    out, env = steps_of([R, R, R, CX, CX], reward)
    assert out[3] == (collect, "collect", False, False)
    assert out[4] == WRONG  # collecting again is wrong
    assert list(env.observe("robot_0")["information"]) == [1, 0, 0]


def test_collect_out_of_order_is_wrong():
    # Y before X, at Y's point
    out, env = steps_of([R, R, R, D, D, L, L, CY])
    assert out[-1] == WRONG
    assert list(env.observe("robot_0")["information"]) == [0, 0, 0]
    # Z with only X, at Z's point: wrong, and the Z informant is not asked
    out, env = steps_of([R, R, R, CX, D, R, CZ, USE])
    assert out[-2] == WRONG
    assert list(env.observe("robot_0")["information"]) == [1, 0, 0]
    assert env.observe("robot_0")["utterance"] == ""
    # a collect of the right type away from its point
    out, _ = steps_of([R, R, CX])
    assert out[-1] == WRONG
    # A, B, C at an information point
    out, _ = steps_of([R, R, R, CA, CB, CC])
    assert out[-3:] == [WRONG] * 3


def test_save_needs_xyz():
    out, env = steps_of([U, U, U, R, R, U, SAVE])
    assert list(env.observe("robot_0")["position"]) == list(HOSPITAL)
    assert out[-1] == WRONG
    assert list(env.observe("robot_0")["victims_saved"]) == [0]


@pytest.mark.parametrize("action", [USE, REMOVE, CARRY, CA])
def test_operate_actions_wrong_even_at_the_victim_with_xyz(action):
    out, _ = steps_of(ROUTE_26[:-1] + [action])
    assert out[-1] == WRONG


def test_repeated_question_is_wrong_but_asked_again():
    out, env = steps_of(TO_Z + [USE])
    assert env.observe("robot_0")["utterance"] == ""  # the first answer was heard last cycle
    out, env = steps_of(TO_Z + [USE, CZ])
    assert out[-1] == WRONG
    assert env.observe("robot_0")["utterance"] == PAPER_TEXT  # told again after the repeat
    assert list(env.observe("robot_0")["information"]) == [1, 1, 1]


# -- the step limit ----------------------------------------------------------------------------------

@pytest.mark.parametrize("max_cycles,expected", [(None, -55.0), (10, -15.0)])
def test_step_limit_scripted_aec(max_cycles, expected):
    limit = max_cycles or 50
    kwargs = {} if max_cycles is None else {"max_cycles": max_cycles}
    rec = play_scripted([U] * limit, **kwargs)
    assert rec["steps"] == limit
    assert rec["total"] == expected
    assert rec["rewards"] == [-1.0] * (limit - 1) + [-6.0]
    assert rec["truncated"] is True and rec["terminated"] is False
    assert list(rec["final_obs"]["position"]) == [0, 1]  # stays put at the border


@pytest.mark.parametrize("max_cycles,expected", [(None, -55.0), (10, -15.0)])
def test_step_limit_parallel_and_gymnasium(max_cycles, expected):
    limit = max_cycles or 50
    kwargs = {} if max_cycles is None else {"max_cycles": max_cycles}
    env = sar_v0.scripted_parallel_env(**kwargs)
    env.reset(seed=0)
    total = 0.0
    for k in range(limit):
        obs, rewards, terms, truncs, infos = env.step({"robot_0": U})
        total += rewards["robot_0"]
        assert truncs["robot_0"] == (k == limit - 1) and not terms["robot_0"]
    assert total == expected and env.agents == []

    genv = gymnasium.make("sar_pz/SAR-v0", **kwargs)
    genv.reset(seed=0)
    total = 0.0
    for k in range(limit):
        obs, r, term, trunc, info = genv.step(U)
        total += r
        assert trunc == (k == limit - 1) and not term
    assert total == expected


def test_step_limit_with_hand_driven_informants_truncates_everyone():
    env = sar_v0.env(max_cycles=10)
    env.reset(seed=0)
    totals = Counter()
    turns = Counter()
    for agent in env.agent_iter():
        obs, r, term, trunc, info = env.last()
        totals[agent] += r
        if term or trunc:
            assert trunc and not term
            env.step(None)
            continue
        turns[agent] += 1
        env.step(U if agent == "robot_0" else "")
    assert turns == {a: 10 for a in env.possible_agents}
    assert totals == Counter({"robot_0": -15.0})


def test_sparse_step_limit():
    rec = play_scripted([U] * 50, reward="sparse")
    assert rec["total"] == -55.0 and rec["truncated"]


# -- several robots ----------------------------------------------------------------------------------

def find_two_robot_world():
    """A generated 2-robot world where robot_0 can walk, ditch-free, next to a ditch."""
    for seed in range(100):
        sc = generate(9, 9, seed=seed, n_robots=2, n_victims=2, ditch_density=0.2)
        start = sc.starts[0]
        best = None
        for dr, dc in ((r, c) for r, c in sc.ditches):
            for k, (mr, mc) in enumerate(MOVE_DELTAS):
                nb = (dr - mr, dc - mc)  # moving by delta k from nb enters the ditch
                if not (0 <= nb[0] < sc.rows and 0 <= nb[1] < sc.cols) or nb in sc.ditches:
                    continue
                path = shortest_path(sc, sc.ditches, start, nb)
                if path is not None and (best is None or len(path) < len(best[0])):
                    best = (path, k)
        if best is not None and sc.starts[1] not in best[0]:
            path, k = best
            moves = [MOVE_DELTAS.index((b[0] - a[0], b[1] - a[1])) for a, b in zip(path, path[1:])]
            return sc, moves + [k]
    raise AssertionError("no suitable world")


def test_two_robots_one_falls_into_a_ditch():
    sc, to_ditch = find_two_robot_world()
    env = sar_v0.scripted_env(scenario=sc)
    env.reset(seed=0)
    assert env.agents == ["robot_0", "robot_1"]
    plan0 = iter(to_ditch)
    robot1 = ShortestPathRobot(sc, listen=False)
    cycle_turns: list[list[str]] = []
    last_cycle = -1
    rewards = Counter()
    ended = {}
    for agent in env.agent_iter(10_000):
        obs, r, term, trunc, info = env.last()
        rewards[agent] += r
        cycle = env.unwrapped.cycle
        if term or trunc:
            ended[agent] = (cycle, term, trunc, info["event"])
            env.step(None)
            continue
        if cycle != last_cycle:
            cycle_turns.append([])
            last_cycle = cycle
        cycle_turns[-1].append(agent)
        env.step(next(plan0) if agent == "robot_0" else robot1.act(obs))
    n0 = len(to_ditch)
    # both robots act in every cycle until robot_0's fatal step, then robot_1 alone
    assert all(t == ["robot_0", "robot_1"] for t in cycle_turns[:n0])
    assert all(t == ["robot_1"] for t in cycle_turns[n0:])
    assert len(cycle_turns) > n0
    assert ended["robot_0"] == (n0, True, False, "ditch")
    # robot_1 carries on, collects everything and saves both victims, which ends its episode
    c1, term1, trunc1, ev1 = ended["robot_1"]
    assert (term1, trunc1, ev1) == (True, False, "save") and c1 == len(cycle_turns)
    assert env.unwrapped.saved == 0b11
    assert rewards["robot_0"] == -1.0 * (n0 - 1) - 31.0


def test_two_robots_ditch_ends_only_that_robot_at_the_end_of_the_cycle():
    sc, to_ditch = find_two_robot_world()
    env = sar_v0.env(scenario=sc)
    env.reset(seed=0)
    for k, a in enumerate(to_ditch):
        assert env.agent_selection == "robot_0"
        env.step(a)
        assert env.agent_selection == "robot_1"
        assert not env.terminations["robot_0"]  # not before the cycle ends
        env.step(USE)
        for j in range(sc.n_informants):
            env.step("")
    assert env.terminations == {"robot_0": True, "robot_1": False,
                                **{f"informant_{j}": False for j in range(sc.n_informants)}}
    assert env.infos["robot_0"]["event"] == "ditch"
    env.step(None)  # robot_0's dead step
    assert "robot_0" not in env.agents and env.agent_selection == "robot_1"
    env.step(USE)
    assert env.rewards["robot_1"] == -6.0


def test_two_robots_saving_every_victim_terminates_everyone():
    sc = generate(12, 12, seed=8, n_robots=2, n_victims=2)
    env = sar_v0.env(scenario=sc)
    env.reset(seed=0)
    robot0 = ShortestPathRobot(sc, listen=False)
    ended_at = {}
    for agent in env.agent_iter(100_000):
        obs, r, term, trunc, info = env.last()
        if term or trunc:
            ended_at[agent] = (env.unwrapped.cycle, term, trunc)
            env.step(None)
            continue
        if agent == "robot_0":
            env.step(robot0.act(obs))
        elif agent == "robot_1":
            env.step(USE)  # stays alive, doing nothing useful
        else:
            env.step("")
    assert env.unwrapped.saved == 0b11
    cycles = {c for c, _, _ in ended_at.values()}
    assert len(cycles) == 1 and cycles.pop() < sc.max_cycles
    assert set(ended_at) == set(env.possible_agents)
    assert all(term and not trunc for _, term, trunc in ended_at.values())


def test_useful_masks_in_infos_follow_a_save_later_in_the_cycle():
    """Regression: robot_0 reaches a victim holding every type, then robot_1 saves that victim
    later in the same cycle; robot_0's infos mask must no longer offer `save`."""
    from sar_pz import scenarios as sc_mod

    data = {"grid": [1, 4], "robots": [[0, 1], [0, 0]], "victims": [[0, 1], [0, 3]],
            "information": {"order": ["X"], "points": {"X": [0, 0]}},
            "rewards": {"dense": {"step": -1, "collect": 10, "wrong": -5, "ditch": -30, "save": 100, "timeout": -5}},
            "action_mask": "useful"}
    env = sar_v0.raw_env(scenario=sc_mod.Scenario.from_dict(data))
    env.reset(seed=0)
    for robot_0, robot_1 in ((2, 4), (4, 3), (3, 10)):  # left / collect X; collect X / right; right / save
        env.step(robot_0)
        env.step(robot_1)
    assert env.saved == 1 and env.robot_position(0) == (0, 1)
    assert env.observe("robot_0")["action_mask"][10] == 0
    assert env.infos["robot_0"]["action_mask"][10] == 0
