"""``sar-pz play``: a person takes an informant's seat and talks to the robot.

Every cycle the map is drawn, the person types a line for the seat (an empty line is silence,
``quit`` or end of input ends the session), the robot hears it in its next observation, the
extractor grounds it, the attention space reshapes the robot's Q-table (one
`sar_pz.robot.hearing.Hearing`, as in training), and the robot acts greedily. Standard input that is not a terminal is read the same way, so a session can be
scripted (``printf 'fire at the bank\\n\\n' | sar-pz play``).

The robot is loaded from ``--checkpoint`` or, without one, trained on the spot (HRL with
attention, about a second) with the other seats speaking as the scenario says. When the person
tells it something new, it shapes its Q-table at once and re-plans: it learns again in
simulation, hearing those facts from the person's seat (the way it learnt from the scenario's
informants), then carries on from where it stands.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from sar_pz import sar_v0, scenarios
from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.hearing import Hearing
from sar_pz.world import ACTIONS


@dataclass
class PlayReport:
    """What happened in a session."""

    said: list[str] = field(default_factory=list)
    facts: list[list[dict]] = field(default_factory=list)
    actions: list[str] = field(default_factory=list)
    route: list[tuple[int, int]] = field(default_factory=list)
    reward: float = 0.0
    collisions: int = 0
    success: bool = False
    quit: bool = False


def robot_for(sc: scenarios.Scenario, seat: int, checkpoint: str | None, episodes: int = 1500, seed: int = 0,
              seat_facts: list[dict] | None = None):
    """A trained learner: from a checkpoint, or trained now (HRL with attention) with the other
    seats speaking as the scenario says and the person's seat saying `seat_facts` (nothing
    known in advance). Returns (learner, reward mode)."""
    if checkpoint and seat_facts is None:
        from sar_pz.robot.checkpoint import load

        learner, meta = load(checkpoint, sc)
        return learner.take(0), meta["reward"]
    from sar_pz.robot.batched import RunSpec, heard_facts, train_batched
    from sar_pz.robot.learner import Hyperparameters

    facts = heard_facts(sc)
    facts[seat] = list(seat_facts or [])
    res = train_batched(sc, [RunSpec("hrl-att", "dense")], Hyperparameters(episodes=episodes), seed=seed, facts=facts)
    return res.learner, "dense"


def play(scenario: scenarios.ScenarioLike = "paper", seat: int | None = None, checkpoint: str | None = None,
         language: str = "embedded", stdin: TextIO | None = None, stdout: TextIO | None = None,
         extractor: Any = None, episodes: int = 1500) -> PlayReport:
    """Run one interactive episode; returns what happened."""
    import informants
    from sar_pz.render import render_ansi

    sc = scenarios.load(scenario)
    if sc.n_robots != 1:
        raise ValueError("play drives one robot; the scenario has several")
    if not sc.informants:
        raise ValueError(f"scenario {sc.name!r} has no informant seat to take")
    seat = sc.n_informants - 1 if seat is None else seat
    if not 0 <= seat < sc.n_informants:
        raise ValueError(f"--seat must be in 0..{sc.n_informants - 1}, got {seat}")
    stdin = stdin or sys.stdin
    stdout = stdout or sys.stdout
    color = stdout.isatty() if hasattr(stdout, "isatty") else False
    say = lambda text="": print(text, file=stdout, flush=True)  # noqa: E731
    if checkpoint is None:
        say("training the robot (HRL with attention) ...")
    learner, reward = robot_for(sc, seat, checkpoint, episodes)  # a bad checkpoint fails before the slow part
    if extractor is None:
        from sar_pz.language import make_extractor

        say(f"loading the {language} extractor ...")
        extractor = make_extractor(language, knowledge=sc)
    # What the robot does when it hears (sar_pz.robot.hearing): ground, remember, shape its Q-table
    # at once (the paper's attention, adapted to whatever it holds), whatever arm it is.
    hearing = Hearing(learner, AttentionSpace.preset("paper", held="any"), shapes=True,
                      ground=lambda _speaker, text: extractor.extract(text))
    report = PlayReport()
    agent_name = f"informant_{seat}"

    def person(_observation) -> str:
        say(render_ansi(env.unwrapped.frame(show_truth=False), color=color))
        say(f"you are {agent_name} at {sc.informants[seat].cell}; type what you tell the robot "
            f"(empty line: silence, 'quit': stop)")
        if stdin.isatty():
            print(f"{agent_name}> ", end="", file=stdout, flush=True)
        line = stdin.readline()
        if not line or line.strip().lower() == "quit":
            report.quit = True
            return ""
        text = line.rstrip("\r\n")
        if text.strip():
            report.said.append(text)
        return text

    env = sar_v0.scripted_env(scenario=sc, reward=reward, informants={seat: informants.create("human", callback=person, when="always")})
    env.reset(seed=0)
    for _agent in env.agent_iter():
        obs, r, terminated, truncated, info = env.last()
        report.reward += r
        report.collisions = info["collisions"]
        report.route.append((int(obs["position"][0]), int(obs["position"][1])))
        if obs["utterance"]:
            speaker = int(obs["speaker"]) - 1
            version = hearing.context.version
            facts = hearing.hear_utterance(speaker + 1, obs["utterance"], 0)
            if speaker == seat:
                report.facts.append(facts)
                say("robot grounded: " + (", ".join(f"{f['category']} at {f.get('location') or tuple(f['cell'])}"
                                                   for f in facts) or "nothing"))
            env.unwrapped.record_facts(speaker, facts)
            if hearing.context.version != version and speaker == seat:
                # re-plan: learn again in simulation with what the person said
                t0 = time.perf_counter()
                told = [{"cell": list(h.cell), "category": h.category, "confidence": h.confidence}
                        for h in hearing.context.entries.values() if h.source == agent_name]
                learner, reward = robot_for(sc, seat, None, episodes, seat_facts=told)
                hearing.use(learner)
                say(f"robot re-planned with what you said ({time.perf_counter() - t0:.1f} s)")
        if terminated or truncated or report.quit:
            if terminated:
                report.success = bool(obs["victims_saved"].all())
            break
        action = int(learner.greedy(np.array([learner.state_of(obs)]))[0])
        report.actions.append(ACTIONS[action])
        say(f"robot: {ACTIONS[action]}")
        env.step(action)
    outcome = "quit" if report.quit else ("all victims saved" if report.success else "episode over")
    say(f"\n{outcome}: {len(report.actions)} steps, return {report.reward:+.0f}, collisions {report.collisions}")
    return report
