"""Training through the PettingZoo env: the canonical path, with the scenario's informants
speaking and an extractor grounding what the robot hears.

The robot only sees its observation: position, information held, victims saved, the utterance
(and, in a scenario with sensing, the ``sensed`` grid). What it does with what it hears (the
utterance grounded, the facts into the `Context`, optionally the trust model, the attention
space shaping the learner's Q-table) is one `sar_pz.robot.hearing.Hearing`, the same object the
batched trainer and `sar-pz play` use. With one run and the same seed this reproduces the
batched trainer step for step, with or without trust (tests check it).

Options (all off by default, and then the path is the paper's):

* ``trust=TrustModel(...)`` (or ``True`` for the defaults): every heard fact also goes to the
  trust model under its speaker's name, and in a scenario with sensing every observation's
  ``sensed`` grid verifies or refutes the claims on the cells sensed. The attention space then
  shapes the trusted view, re-applied as it changes (see `sar_pz.robot.hearing`); an attention
  arm acts greedily while the trusted view holds a fact, and keeps epsilon at its minimum only
  after episodes that end with one.
* ``attention=AttentionSpace(mode="potential")``: potential-based shaping; the learning reward of
  every step becomes ``r + gamma * Phi(s') - Phi(s)`` with Phi from the context (or the trusted
  view). The curve and the greedy episode report the true reward. Epsilon follows the schedule
  of an arm without attention.
* ``informants={seat: Informant}``: scripts overriding the scenario's seats (see
  `sar_pz.wrappers.ScriptedInformants`).

`EnvTrainingResult.reliability` holds, per source, the trust model's reliability at the end of
every episode (NaN before the source first spoke).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from sar_pz import sar_v0, scenarios
from sar_pz.observation import Grounder
from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.context import Context
from sar_pz.robot.hearing import HeardUtterance, Hearing
from sar_pz.robot.learner import Hyperparameters, TabularLearner
from sar_pz.world import ACTIONS, World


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
    hazard_entries: int = 0


@dataclass
class EnvTrainingResult:
    arm: str
    reward: str
    curve: np.ndarray
    learner: TabularLearner = field(repr=False)
    context: Context = field(repr=False)
    heard: list[HeardUtterance] = field(default_factory=list)
    greedy: GreedyEpisode | None = None
    trust: Any = field(default=None, repr=False)
    reliability: dict[str, np.ndarray] = field(default_factory=dict)


class _ScriptedGrounder:
    """`Hearing`'s grounder in a scripted env: `Grounder` with what the speaking script said
    (`ScriptedInformants.facts_of`), which the oracle reads."""

    def __init__(self, scripted: Any, grounder: Grounder) -> None:
        self.scripted, self.grounder = scripted, grounder

    def __call__(self, speaker: int, text: str) -> list[dict]:
        return self.grounder.ground(speaker, text, self.scripted.facts_of(speaker, text))


def train_in_env(scenario: scenarios.ScenarioLike = "paper", arm: str = "hrl-att", reward: str = "dense",
                 hp: Hyperparameters | None = None, seed: int = 0, language: str = "embedded", extractor: Any = None,
                 attention: AttentionSpace | None = None, record_frames: bool = False,
                 on_episode: Callable[[int, float], None] | None = None, trust: Any = None,
                 informants: Mapping[Any, Any] | None = None, reshape_delta: float = 0.05) -> EnvTrainingResult:
    """Train one learner of `arm` in the robots-only PettingZoo env, then play it greedily
    (`trust`, `informants`: see the module docstring)."""
    sc = scenarios.load(scenario)
    if sc.n_robots != 1:
        raise ValueError("train_in_env trains one robot; the scenario has several")
    hp = hp or Hyperparameters()
    world = World(sc, reward)
    learner = TabularLearner(world, arm, 1, hp, np.random.default_rng(seed))
    env = sar_v0.scripted_env(scenario=sc, reward=reward, informants=informants)
    hearing = Hearing(learner, attention, trust, reshape_delta=reshape_delta,
                      ground=_ScriptedGrounder(env.env, Grounder(sc, language, extractor)))
    trust = hearing.trust
    curve = np.zeros(hp.episodes)
    reliability: dict[str, np.ndarray] = {}

    env.reset(seed=seed)
    for episode in range(hp.episodes):
        if episode:
            env.reset()
        total, pending = 0.0, None
        hearing.start_episode(episode)
        for _agent in env.agent_iter():
            obs, r, terminated, truncated, _ = env.last()
            x2 = learner.state_of(obs)
            if pending is not None:
                x, a, opts = pending
                r_learn = hearing.shaped_reward(float(r), x, x2, terminated)
                learner.learn(np.array([x]), np.array([a]), np.array([r_learn]), np.array([x2]),
                              np.array([terminated]), np.ones(1, bool), opts)
                total += r
            greedy = hearing.observe(obs, episode)
            if terminated or truncated:
                env.step(None)
                continue
            a, opts = learner.choose(np.array([x2]), greedy_only=np.array([greedy]) & learner.att)
            pending = (x2, int(a[0]), opts)
            env.step(int(a[0]))
        curve[episode] = total
        learner.end_episodes(np.ones(1, bool), np.array([hearing.greedy]))
        if trust is not None:
            for src in trust.sources():
                if src not in reliability:
                    reliability[src] = np.full(hp.episodes, np.nan)
                reliability[src][episode] = trust.reliability(src)
        if on_episode is not None:
            on_episode(episode, total)

    greedy_ep = play_greedy(sc, learner, reward, hearing, record_frames, informants)
    return EnvTrainingResult(arm, reward, curve, learner, hearing.context, hearing.log, greedy_ep, trust, reliability)


def play_greedy(sc, learner, reward, hearing: Hearing, record_frames, informants=None) -> GreedyEpisode:
    """The greedy policy's episode (seed 0), still hearing (and shaping) as in training."""
    env = sar_v0.scripted_env(scenario=sc, reward=reward, render_mode="rgb_array" if record_frames else None,
                              informants=informants)
    if isinstance(hearing.ground, _ScriptedGrounder):
        hearing.ground.scripted = env.env  # the oracle reads what this env's scripts said
    env.reset(seed=0)
    ep = GreedyEpisode([], [], 0.0, 0, 0, False)
    for _agent in env.agent_iter():
        obs, r, terminated, truncated, info = env.last()
        ep.reward += r
        ep.route.append((int(obs["position"][0]), int(obs["position"][1])))
        ep.collisions = info["collisions"]
        ep.hazard_entries = info["hazard_entries"]
        if record_frames:
            ep.frames.append(env.render())
        hearing.observe(obs, -1)
        if terminated or truncated:
            ep.success = bool(terminated and obs["victims_saved"].all())
            env.step(None)
            continue
        a = int(learner.greedy(np.array([learner.state_of(obs)]))[0])
        ep.actions.append(ACTIONS[a])
        env.step(a)
    ep.steps = len(ep.actions)
    return ep
