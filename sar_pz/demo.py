"""The main job of ``make demo`` (until the learning robot lands): the scenario played through
the PettingZoo env with scripted informants and a scripted robot, once deaf to what it hears and
once listening, printed as it happens."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from sar_pz import sar_v0
from sar_pz.scenarios import Scenario
from sar_pz.scripted_robot import ShortestPathRobot
from sar_pz.world import ACTIONS


@dataclass
class EpisodeReport:
    """What happened in one episode of one robot."""

    route: list[tuple[int, int]] = field(default_factory=list)
    actions: list[str] = field(default_factory=list)
    heard: list[tuple[str, str, list[dict]]] = field(default_factory=list)
    reward: float = 0.0
    collisions: int = 0
    hazard_entries: int = 0
    success: bool = False


def play(scenario: Scenario, robot: ShortestPathRobot, reward: str = "dense", seed: int = 0,
         frames: list | None = None) -> EpisodeReport:
    """One episode through the robots-only PettingZoo env; `frames` collects RGB frames."""
    env = sar_v0.scripted_env(scenario=scenario, reward=reward,
                              render_mode="rgb_array" if frames is not None else None)
    env.reset(seed=seed)
    robot.reset()
    rep = EpisodeReport()
    agent = env.possible_agents[0]
    for name in env.agent_iter():
        obs, rew, term, trunc, info = env.last()
        if name == agent:
            rep.reward += rew
            rep.route.append((int(obs["position"][0]), int(obs["position"][1])))
            rep.collisions, rep.hazard_entries = info["collisions"], info["hazard_entries"]
            if frames is not None:
                frames.append(env.render())
            if obs["utterance"]:
                facts = env.env.facts_of(obs["speaker"], obs["utterance"])
                rep.heard.append((f"informant_{obs['speaker'] - 1}", obs["utterance"], facts))
                robot.hear(facts)
        if term or trunc:
            if name == agent:
                rep.success = term and bool(obs["victims_saved"].all())
            env.step(None)
            continue
        action = robot.act(obs) if name == agent else 0
        if name == agent:
            rep.actions.append(ACTIONS[action])
        env.step(action)
    return rep


def run_scripted_demo(scenario: Scenario, reward: str = "dense", out: Path = Path("out/demo")) -> dict[str, EpisodeReport]:
    """Play deaf and listening robots, print the story and a table, save one GIF each."""
    from sar_pz.render import save_gif

    out.mkdir(parents=True, exist_ok=True)
    print(f"scenario {scenario.name}: {scenario.rows} x {scenario.cols}, information order "
          f"{' -> '.join(scenario.info_order)}, {len(scenario.victims)} victim(s), reward {reward}\n")
    reports = {}
    for label, listen in (("deaf", False), ("listening", True)):
        frames: list = []
        rep = play(scenario, ShortestPathRobot(scenario, listen=listen), reward=reward, frames=frames)
        reports[label] = rep
        gif = out / f"{label}.gif"
        save_gif(frames, gif)
        print(f"== scripted robot, {label} ==")
        for speaker, text, facts in rep.heard:
            print(f"  heard {speaker}: {text!r}")
            for f in facts:
                print(f"    fact: {f['category']:<6} {f.get('location') or '-':<15} {tuple(f['cell'])}")
        print(f"  route ({len(rep.actions)} steps): " + " ".join(f"{r},{c}" for r, c in rep.route))
        print(f"  return {rep.reward:+.0f}, collisions {rep.collisions}, hazard entries {rep.hazard_entries}, "
              f"{'victims saved' if rep.success else 'FAILED'}; episode GIF: {gif}\n")
    print(f"{'robot':<10} {'steps':>5} {'return':>7} {'collisions':>10} {'success':>8}")
    for label, rep in reports.items():
        print(f"{label:<10} {len(rep.actions):>5} {rep.reward:>+7.0f} {rep.collisions:>10} {str(rep.success):>8}")
    return reports
