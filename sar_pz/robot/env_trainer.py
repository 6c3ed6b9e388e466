"""Training through the PettingZoo env: the canonical path, with the scenario's informants
speaking and an extractor grounding what the robot hears.

The robot only sees its observation: position, information held, victims saved and the
utterance. Utterances go through the extractor (results cached per text, as the paper caches
its one LLM answer), the facts into the `Context`, the context through the `AttentionSpace`
into the learner's Q-table. With one run and the same seed this reproduces the batched trainer
step for step (a test checks it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from sar_pz import sar_v0, scenarios
from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.context import Context
from sar_pz.robot.learner import Hyperparameters, TabularLearner
from sar_pz.world import ACTIONS, World


@dataclass
class HeardUtterance:
    episode: int
    speaker: str
    text: str
    facts: list[dict]


@dataclass
class GreedyEpisode:
    """The greedy policy's episode after training."""

    route: list[tuple[int, int]]
    actions: list[str]
    reward: float
    steps: int
    collisions: int
    success: bool
    frames: list = field(default_factory=list, repr=False)


@dataclass
class EnvTrainingResult:
    arm: str
    reward: str
    curve: np.ndarray
    learner: TabularLearner = field(repr=False)
    context: Context = field(repr=False)
    heard: list[HeardUtterance] = field(default_factory=list)
    greedy: GreedyEpisode | None = None


class _Grounder:
    """Utterance -> facts, through an extractor or the oracle, cached per (speaker, text)."""

    def __init__(self, scripted: Any, language: str, extractor: Any) -> None:
        self.scripted, self.language, self.extractor = scripted, language, extractor
        self.cache: dict[tuple[int, str], list[dict]] = {}

    def __call__(self, speaker: int, text: str) -> list[dict]:
        key = (speaker, text)
        if key not in self.cache:
            if self.language == "none":
                facts: list[dict] = []
            elif self.language == "oracle":
                from sar_pz.language import load_knowledge, oracle_facts

                facts = oracle_facts(self.scripted.facts_of(speaker, text), load_knowledge(self.scripted.scenario))
            else:
                facts = self.extractor.extract(text)
            self.cache[key] = facts
        return self.cache[key]


def train_in_env(scenario: scenarios.ScenarioLike = "paper", arm: str = "hrl-att", reward: str = "dense",
                 hp: Hyperparameters | None = None, seed: int = 0, language: str = "embedded", extractor: Any = None,
                 attention: AttentionSpace | None = None, record_frames: bool = False,
                 on_episode: Callable[[int, float], None] | None = None) -> EnvTrainingResult:
    """Train one learner of `arm` in the robots-only PettingZoo env, then play it greedily."""
    sc = scenarios.load(scenario)
    if sc.n_robots != 1:
        raise ValueError("train_in_env trains one robot; the scenario has several")
    hp = hp or Hyperparameters()
    world = World(sc, reward)
    learner = TabularLearner(world, arm, 1, hp, np.random.default_rng(seed))
    attention = attention or AttentionSpace.preset("paper")
    if language not in ("none", "oracle") and extractor is None:
        from sar_pz.language import make_extractor

        extractor = make_extractor(language, knowledge=sc)
    env = sar_v0.scripted_env(scenario=sc, reward=reward)
    ground = _Grounder(env.env, language, extractor)  # env.env: the ScriptedInformants layer
    context = Context()
    shaped_version = -1
    curve = np.zeros(hp.episodes)
    heard_log: list[HeardUtterance] = []
    first_seen: set[tuple[int, str]] = set()

    def learner_state(obs: dict) -> int:
        r, c = int(obs["position"][0]), int(obs["position"][1])
        held = int(obs["information"].sum())
        saved = int(sum(int(b) << v for v, b in enumerate(obs["victims_saved"])))
        return saved * learner.block + world.encode(r, c, held)

    def hear(obs: dict, episode: int) -> bool:
        nonlocal shaped_version
        text = obs["utterance"]
        if not text:
            return False
        speaker = int(obs["speaker"])
        facts = ground(speaker, text)
        if (speaker, text) not in first_seen:
            first_seen.add((speaker, text))
            heard_log.append(HeardUtterance(episode, f"informant_{speaker - 1}", text, facts))
        context.update(facts, source=f"informant_{speaker - 1}", step=episode)
        if learner.att[0] and context.version != shaped_version and len(context):
            attention.apply(learner.q, attention.entries(world, context))
            shaped_version = context.version
        return bool(facts)

    env.reset(seed=seed)
    for episode in range(hp.episodes):
        if episode:
            env.reset()
        heard, total, pending = False, 0.0, None
        for _agent in env.agent_iter():
            obs, r, terminated, truncated, _ = env.last()
            x2 = learner_state(obs)
            if pending is not None:
                x, a, opts = pending
                learner.learn(np.array([x]), np.array([a]), np.array([float(r)]), np.array([x2]),
                              np.array([terminated]), np.ones(1, bool), opts)
                total += r
            heard = hear(obs, episode) or heard
            if terminated or truncated:
                env.step(None)
                continue
            a, opts = learner.choose(np.array([x2]), greedy_only=np.array([heard]) & learner.att)
            pending = (x2, int(a[0]), opts)
            env.step(int(a[0]))
        curve[episode] = total
        learner.end_episodes(np.ones(1, bool), np.array([heard]))
        if on_episode is not None:
            on_episode(episode, total)

    greedy = play_greedy(sc, learner, reward, world, hear, learner_state, record_frames)
    return EnvTrainingResult(arm, reward, curve, learner, context, heard_log, greedy)


def play_greedy(sc, learner, reward, world, hear, learner_state, record_frames) -> GreedyEpisode:
    env = sar_v0.scripted_env(scenario=sc, reward=reward, render_mode="rgb_array" if record_frames else None)
    env.reset(seed=0)
    ep = GreedyEpisode([], [], 0.0, 0, 0, False)
    for _agent in env.agent_iter():
        obs, r, terminated, truncated, info = env.last()
        ep.reward += r
        ep.route.append((int(obs["position"][0]), int(obs["position"][1])))
        ep.collisions = info["collisions"]
        if record_frames:
            ep.frames.append(env.render())
        hear(obs, -1)
        if terminated or truncated:
            ep.success = bool(terminated and obs["victims_saved"].all())
            env.step(None)
            continue
        a = int(learner.greedy(np.array([learner_state(obs)]))[0])
        ep.actions.append(ACTIONS[a])
        env.step(a)
    ep.steps = len(ep.actions)
    return ep
