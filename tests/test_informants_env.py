"""Every built-in kind inside the real env: a scripted robot drives to the informant's point, the
utterance reaches the robot's ``obs["utterance"]`` and ``infos["ground_truth"]`` records it."""

import io
import json
from pathlib import Path

import pytest

import informants
from sar_pz import sar_v0, scenarios
from sar_pz.scripted_robot import ShortestPathRobot

DATA = Path(__file__).parent / "data"
PAPER = scenarios.load("paper")
Z = 2


def run(script, scenario=PAPER, seat=Z, seed=0, steps=200, listen=True):
    """One episode with `script` on `seat`; returns what the robot heard and the ground truth."""
    env = sar_v0.scripted_env(scenario=scenario, informants={seat: script})
    env.reset(seed=seed)
    robot = ShortestPathRobot(scenario, listen=listen)
    heard, truth = [], []
    for _ in env.agent_iter(steps):
        o, _, term, trunc, info = env.last()
        if o["utterance"]:
            heard.append((int(o["speaker"]), o["utterance"]))
        records = info.get("ground_truth", [])
        truth += records
        for rec in records:
            robot.hear(rec["facts"])
        env.step(None if term or trunc else robot.act(o))
    return heard, truth


def check(heard, truth, seat=Z):
    """What the robot heard from `seat` is exactly what the ground truth logs for it; returns
    the seat's records."""
    mine = [r for r in truth if r["speaker"] == f"informant_{seat}"]
    assert mine, "the robot heard nothing from the seat"
    assert [t for s, t in heard if s == seat + 1] == [r["text"] for r in mine]
    return mine


@pytest.mark.parametrize("kind, params", [
    ("witness", {}),
    ("witness", {"verbatim": False}),
    ("unreliable", {"p_wrong": 0.5}),
    ("liar", {}),
    ("late", {"k": 3, "t": 5}),
])
def test_speaking_kinds_reach_the_robot(kind, params):
    script = informants.create(kind, **params)
    heard, truth = run(script)
    check(heard, truth)
    assert len(truth) == 1  # asked once, at the Z point
    facts = truth[0]["facts"]
    assert facts and all(set(f) == {"location", "cell", "category"} for f in facts)
    if kind == "witness":
        assert len(facts) == 9
    if kind == "liar":
        assert all(tuple(f["cell"]) not in PAPER.hazard_cells for f in facts if f["category"] == "hazard")
    if kind == "late":
        assert truth[0]["cycle"] == 18  # asked once at cycle 13, answered 5 cycles later, unasked


def test_late_with_its_defaults_speaks_on_the_paper_route():
    """The paper's robot asks Z once; `late` (k=2, t=5) answers 5 cycles later, in the episode."""
    heard, truth = run(informants.create("late"))
    check(heard, truth)
    assert [r["cycle"] for r in truth] == [18] and len(truth[0]["facts"]) == 9
    _, never = run(informants.create("late", k=2, t=None))  # only a second question would do
    assert never == []


def test_seeded_episodes_repeat_exactly():
    def episode(seed):
        return run(informants.create("unreliable", verbatim=False), seed=seed)

    assert episode(3) == episode(3)
    assert episode(3) != episode(4)


def test_proactive_witness_calls_out_to_a_passing_robot():
    sc = scenarios.generate(12, 12, seed=5, n_informants=3)
    seat = 1  # the Y point: the robot passes near it on its way from X
    assert sc.informants[seat].knows
    heard, truth = run(informants.create("witness", proactive_radius=3, verbatim=False), scenario=sc, seat=seat)
    truth = check(heard, truth, seat)
    assert len(truth) == 2  # called out when the robot came within 3 cells, then asked at the point
    assert any(truth[0]["text"].startswith(a) for a in informants.phrasing.ATTENTION)
    assert truth[0]["cycle"] < truth[1]["cycle"]
    assert len(truth[0]["facts"]) == len(truth[1]["facts"]) == len(sc.informants[seat].knows)


def test_silent_reaches_nobody():
    heard, truth = run(informants.create("silent"))
    assert heard == [] and truth == []


def test_replay_reaches_the_robot(tmp_path):
    heard, truth = run(informants.create("replay", path=str(DATA / "paper_z_transcript.jsonl")))
    check(heard, truth)
    assert [r["cycle"] for r in truth] == [0, 3, 7]
    assert truth[0]["facts"][1] == {"location": "train station", "cell": [5, 6], "category": "hazard"}
    lines = [json.loads(x) for x in (DATA / "paper_z_transcript.jsonl").read_text().splitlines() if x.strip()]
    assert heard[0][1] == " ".join(x["text"] for x in lines if x["step"] == 0)


def test_human_reaches_the_robot():
    heard, truth = run(informants.create("human", stream=io.StringIO("Fire at the bank, go around!\n")))
    check(heard, truth)
    assert heard == [(Z + 1, "Fire at the bank, go around!")] and truth[0]["facts"] == []
    calls = []
    heard, _ = run(informants.create("human", callback=lambda o: calls.append(1) or "mind the bakery"))
    assert heard == [(Z + 1, "mind the bakery")] and calls == [1]


def test_scenario_seats_choose_kinds_and_params():
    data = PAPER.to_dict()
    data["informants"][Z]["kind"] = "late"
    data["informants"][Z]["params"] = {"k": 5, "t": 7, "verbatim": False}
    sc = scenarios.Scenario.from_dict(data)
    env = sar_v0.scripted_env(scenario=sc)
    env.reset(seed=0)
    robot = ShortestPathRobot(sc)
    said = []
    for _ in env.agent_iter(200):
        o, _, term, trunc, info = env.last()
        said += [(r["speaker"], r["cycle"], len(r["facts"])) for r in info.get("ground_truth", [])]
        env.step(None if term or trunc else robot.act(o))
    assert said == [("informant_2", 20, 9)]


def test_a_retraction_reaches_the_robot():
    data = PAPER.to_dict()
    data["informants"][Z]["knows"].append({"category": "clear", "location": "school",
                                           "report": "Nobody is left in the school."})
    sc = scenarios.Scenario.from_dict(data)
    heard, truth = run(informants.create("witness"), scenario=sc)
    assert heard[0][1].endswith("Nobody is left in the school.")
    assert truth[0]["facts"][-1] == {"location": "school", "cell": [3, 0], "category": "clear"}
