"""Training through the PettingZoo env: the canonical path, with the scenario's informants
speaking and an extractor grounding what the robot hears.

The robot only sees its observation: position, information held, victims saved and the
utterance. Utterances go through the extractor (results cached per text, as the paper caches
its one LLM answer), the facts into the `Context`, the context through the `AttentionSpace`
into the learner's Q-table. With one run and the same seed this reproduces the batched trainer
step for step (a test checks it).

Trust hooks (`sar_pz.robot.trust`; both off by default, and then the path above is unchanged):

* ``trust=TrustModel(...)`` (or ``True`` for the defaults): every heard fact also goes to the
  trust model under its speaker's name, and in a scenario with sensing every observation's
  ``sensed`` grid verifies or refutes the claims on the cells sensed (after the utterance of the
  same observation is heard). The attention space then shapes the *trusted view*; with
  ``mode="q"`` a `Shaper` re-applies it whenever the view changes (a fact dropped, a contradiction
  resolved differently, a weight moving by more than ``reshape_delta``), restoring entries whose
  fact was dropped. An attention arm acts greedily while the trusted view holds a fact (not merely
  after hearing something), and keeps epsilon at its minimum only after episodes that end with
  one: so an informant that is distrusted at once does not stop the robot from exploring.
* ``attention=AttentionSpace(mode="potential")``: potential-based shaping; the learning reward of
  every step becomes ``r + gamma * Phi(s') - Phi(s)`` with Phi from the context (or the trusted
  view), recomputed when it changes. The curve and the greedy episode report the true reward.
  The advice is in the rewards, not in Q, so this arm does not turn greedy on hearing: epsilon
  follows the schedule of an arm without attention (greedy exploitation of an unshaped Q-table
  would stall, e.g. on the +2 per step PBRS pays for staying in a cell of potential -100).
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
from sar_pz.robot.attention import AttentionSpace, potential_shaping
from sar_pz.robot.context import Context
from sar_pz.robot.learner import Hyperparameters, TabularLearner
from sar_pz.robot.trust import view_changed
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
    attention = attention or AttentionSpace.preset("paper")
    if language not in ("none", "oracle") and extractor is None:
        from sar_pz.language import make_extractor

        extractor = make_extractor(language, knowledge=sc)
    if trust is True:
        from sar_pz.robot.trust import TrustModel

        trust = TrustModel()
    trust = trust or None
    env = sar_v0.scripted_env(scenario=sc, reward=reward, informants=informants)
    ground = _Grounder(env.env, language, extractor)  # env.env: the ScriptedInformants layer
    context = Context()
    shaped_version = -1
    curve = np.zeros(hp.episodes)
    heard_log: list[HeardUtterance] = []
    first_seen: set[tuple[int, str]] = set()
    # The trust / potential path (off for the paper's arms, whose path stays exactly as it was).
    tracked = trust is not None or attention.mode == "potential"
    belief = trust if trust is not None else context
    phi = np.zeros(learner.n_states) if attention.mode == "potential" else None
    shaper = None
    if trust is not None and attention.mode == "q":
        from sar_pz.robot.trust import Shaper

        shaper = Shaper(attention, world)
    state = {"version": -1, "view": None, "trusted": False}
    reliability: dict[str, np.ndarray] = {}

    def reshape() -> bool:
        """Re-shape from the belief if it changed; returns whether it holds a fact now."""
        nonlocal phi
        version = belief.version
        if version == state["version"]:
            return state["trusted"]
        state["version"] = version
        if trust is not None:
            view = trust.view()
            state["trusted"] = bool(view)
            if not learner.att[0] or not (view_changed(state["view"], view, reshape_delta)):
                return state["trusted"]
            state["view"] = view
        else:
            state["trusted"] = bool(len(context))
            if not learner.att[0]:
                return state["trusted"]
        if phi is not None:
            phi = attention.potential(world, belief, learner.n_states)
        elif shaper is not None:
            shaper.update(learner.q, belief)
        return state["trusted"]

    def hear(obs: dict, episode: int) -> bool:
        nonlocal shaped_version
        text = obs["utterance"]
        if tracked:
            return hear_tracked(obs, episode, text)
        if not text:
            return False
        speaker = int(obs["speaker"])
        facts = ground(speaker, text)
        if (speaker, text) not in first_seen:
            first_seen.add((speaker, text))
            heard_log.append(HeardUtterance(episode, f"informant_{speaker - 1}", text, facts))
        context.update(facts, source=f"informant_{speaker - 1}", step=episode)
        if learner.att[0] and context.version != shaped_version and len(context):
            learner.attend(attention, attention.entries(world, context))
            shaped_version = context.version
        return bool(facts)

    def hear_tracked(obs: dict, episode: int, text: str) -> bool:
        facts: list[dict] = []
        if text:
            speaker = int(obs["speaker"])
            facts = ground(speaker, text)
            source = f"informant_{speaker - 1}"
            if (speaker, text) not in first_seen:
                first_seen.add((speaker, text))
                heard_log.append(HeardUtterance(episode, source, text, facts))
            context.update(facts, source=source, step=max(episode, 0))
            if trust is not None:
                trust.hear(facts, source, step=episode if episode >= 0 else None)
        if trust is not None and "sensed" in obs:
            trust.observe(obs["sensed"])
        trusted = reshape()
        if phi is not None:
            return False  # potential shaping advises through rewards: exploration keeps its schedule
        return trusted if trust is not None else bool(facts)

    env.reset(seed=seed)
    for episode in range(hp.episodes):
        if episode:
            env.reset()
        heard, total, pending = False, 0.0, None
        if trust is not None:
            trust.advance(episode)
        for _agent in env.agent_iter():
            obs, r, terminated, truncated, _ = env.last()
            x2 = learner.state_of(obs)
            if pending is not None:
                x, a, opts = pending
                r_learn = float(r)
                if phi is not None:
                    r_learn += float(potential_shaping(phi, x, x2, terminated, hp.gamma))
                learner.learn(np.array([x]), np.array([a]), np.array([r_learn]), np.array([x2]),
                              np.array([terminated]), np.ones(1, bool), opts)
                total += r
            if trust is not None:
                heard = hear(obs, episode)  # greedy while something is trusted
            else:
                heard = hear(obs, episode) or heard
            if terminated or truncated:
                env.step(None)
                continue
            a, opts = learner.choose(np.array([x2]), greedy_only=np.array([heard]) & learner.att)
            pending = (x2, int(a[0]), opts)
            env.step(int(a[0]))
        curve[episode] = total
        learner.end_episodes(np.ones(1, bool), np.array([heard]))
        if trust is not None:
            for src in trust.sources():
                if src not in reliability:
                    reliability[src] = np.full(hp.episodes, np.nan)
                reliability[src][episode] = trust.reliability(src)
        if on_episode is not None:
            on_episode(episode, total)

    greedy = play_greedy(sc, learner, reward, hear, record_frames, informants)
    return EnvTrainingResult(arm, reward, curve, learner, context, heard_log, greedy, trust, reliability)


def play_greedy(sc, learner, reward, hear, record_frames, informants=None) -> GreedyEpisode:
    env = sar_v0.scripted_env(scenario=sc, reward=reward, render_mode="rgb_array" if record_frames else None,
                              informants=informants)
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
        hear(obs, -1)
        if terminated or truncated:
            ep.success = bool(terminated and obs["victims_saved"].all())
            env.step(None)
            continue
        a = int(learner.greedy(np.array([learner.state_of(obs)]))[0])
        ep.actions.append(ACTIONS[a])
        env.step(a)
    ep.steps = len(ep.actions)
    return ep
