"""The batched trainer: many independent runs (arms, reward modes, seeds) stepped at once.

It steps the world through `sar_pz.world.step_table`: `sar_pz.world.transition`, the function the
PettingZoo env steps with on Python lists, evaluated once at every (saved mask, state, action) of
the compiled NumPy tables, so a step of every run is one gather per field and there is one copy of
the dynamics. Each run is asynchronous: it resets when its own episode ends, until every run has done its episodes.

Language enters exactly as in the env: when a run asks an informant, the facts that informant's
utterance grounds to (computed once by `heard_facts`, through the informant script and the
extractor) reach the run before its next decision; attention arms then shape their Q-tables and
act greedily for the rest of the episode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.learner import ARMS, Hyperparameters, TabularLearner
from sar_pz.scenarios import Scenario
from sar_pz.world import N_ACTIONS, World, same_tables, stack_worlds, step_table, truncation


@dataclass(frozen=True)
class RunSpec:
    """One training run: which arm, which reward mode; optionally its own attention space (else
    the batch's) and a trust model (``True`` for `TrustModel`'s defaults, or its keyword
    arguments as a dict); optionally its own `scenario`, a variant of the batch's with the same
    layout (its informants, and so which collisions count, may differ; see `train_batched`)."""

    arm: str
    reward: str
    attention: AttentionSpace | None = None
    trust: Any = False
    scenario: Scenario | None = None


@dataclass
class BatchResult:
    """Learning curves (runs x episodes), greedy-episode metrics per run, and the learner."""

    specs: list[RunSpec]
    curves: np.ndarray
    greedy_steps: np.ndarray
    greedy_collisions: np.ndarray
    greedy_success: np.ndarray
    greedy_return: np.ndarray
    learner: TabularLearner = field(repr=False)
    env_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    copies: dict[str, int] = field(default_factory=dict)
    greedy_hazard_entries: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    hearing: Any = field(default=None, repr=False)  # BatchedHearing: contexts, trust, reliabilities
    episode_steps: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int32))  # runs x episodes
    episode_success: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), bool))  # runs x episodes
    episode_held: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int8))  # types held at the end
    evaluations: list[dict] = field(default_factory=list)  # greedy checkpoints (see `train_batched`)


class RunStreams:
    """Random draws for a batch whose blocks of runs have their own generators (see
    `train_batched`'s ``streams``): ``random(n)`` and ``integers(lo, hi, n)`` for all `runs`
    runs concatenate each block's own draw, so each block sees the stream it would see alone."""

    def __init__(self, streams: Sequence[tuple[int, int]], runs: int) -> None:
        sizes = [int(n) for _, n in streams]
        if sum(sizes) != runs or min(sizes, default=0) < 1:
            raise ValueError(f"streams cover {sum(sizes)} runs in blocks {sizes}; the batch has {runs}")
        self.blocks = [(np.random.default_rng(seed), n) for (seed, _), n in zip(streams, sizes)]

        self.runs = runs

    def random(self, size: int) -> np.ndarray:
        self._check(size)
        return np.concatenate([g.random(n) for g, n in self.blocks])

    def integers(self, low: int, high: int, size: int) -> np.ndarray:
        self._check(size)
        return np.concatenate([g.integers(low, high, n) for g, n in self.blocks])

    def _check(self, size: int) -> None:
        if size != self.runs:
            raise ValueError(f"RunStreams draws for all {self.runs} runs of its batch at once, not {size}")


def heard_facts(scenario: Scenario, language: str = "oracle", extractor: Any = None, seed: int = 0) -> list[list[dict]]:
    """For every informant seat: the facts a robot grounds from its answer when asked.

    The seat's script is asked once (seeded); ``oracle`` takes its `said`, otherwise `extractor`
    (an `sar_pz.language.Extractor`) grounds the text; ``none`` hears nothing.
    """
    from sar_pz.env import raw_env
    from sar_pz.observation import Grounder
    from sar_pz.wrappers import AskedEnv, InformantView, build_scripts, clean_utterance, script_seed

    if language == "none":
        return [[] for _ in scenario.informants]
    grounder = Grounder.for_trainers(scenario, language, extractor)
    env = raw_env(scenario=scenario)
    env.reset(seed=seed)
    out = []
    asked = AskedEnv(env, 0)
    for j, script in enumerate(build_scripts(env)):
        script.reset(seed=script_seed(seed, j))
        text = clean_utterance(script.act(InformantView(asked, j)))
        out.append(grounder.ground(j + 1, text, script.said or []))
    return out


def train_batched(scenario: Scenario, specs: Sequence[RunSpec], hp: Hyperparameters | None = None,
                  seed: int = 0, facts: list[list[dict]] | None = None, attention: AttentionSpace | None = None,
                  progress: Callable[[int], None] | None = None, voices: Any = None,
                  reshape_delta: float = 0.05, checkpoints: Sequence[int] = (),
                  streams: Sequence[tuple[int, int]] | None = None) -> BatchResult:
    """Train every run of `specs` (one seed stream) and evaluate its greedy policy.

    Hearing: with the paper's attention and no trust, every run hears the fixed `facts` (default
    `heard_facts`) when it asks. With trust, potential or reliability-weighted attention in any
    run, or with `voices` (``True``, or a `sar_pz.robot.hearing.Voices`), every run hears its own
    informant scripts answer (`Voices`, run ``r`` seeded like an env reset with seed
    ``seed + 7919 * r``) through a `sar_pz.robot.hearing.Hearing`, as the env trainer does.

    `checkpoints`: episode counts at which every run pauses (at an episode boundary, once all
    runs got there) and plays one greedy episode on a copy of its learner, so training goes on
    untouched by it; `BatchResult.evaluations` then holds, per checkpoint, ``episode`` and per run
    ``env_steps``, ``success``, ``steps`` and ``collisions``. Pausing changes the random stream,
    so a run with checkpoints is not step for step the run without them. Fixed facts only (the
    paper's attention, no trust).

    Runs with their own `RunSpec.scenario` (the same layout, other informants) train on their
    own copy of the world's tables, stacked beside the reward modes' copies (`stack_worlds`);
    variants whose tables are the batch's share its copy.

    `streams`: ``[(seed_k, n_k), ...]``, consecutive blocks of runs covering `specs`, block ``k``
    drawing its exploration from its own generator seeded ``seed_k``. A block then trains exactly
    as a batch of its runs alone with ``seed=seed_k`` (every step draws for every run of a block,
    whether or not the others still train), so batches that share a world (scenarios differing
    only in their informants: give `voices` a `sar_pz.robot.hearing.VoiceBlocks`) can run as one
    and pay the per-step NumPy overhead once. Learned managers (``hrl-smdp*``) keep stepping
    their option after their last episode, so they cannot share a batch this way."""
    hp = hp or Hyperparameters()
    if scenario.n_robots != 1:
        raise ValueError("the batched trainer drives one robot per run")
    worlds, copy_of, copies = _copies(scenario, specs)
    modes = list(copies)
    tables, offsets = stack_worlds(worlds)
    runs = len(specs)
    steps_of = step_table(tables, 1 << worlds[0].n_victims)  # learner states are (saved mask, stacked state)
    rng = np.random.default_rng(seed) if streams is None else RunStreams(streams, runs)
    if streams is not None and any(ARMS[s.arm].manager == "smdp" for s in specs):
        raise ValueError("streams= cannot hold learned-manager (hrl-smdp) arms: train their batches apart")
    if streams is not None and len(checkpoints):
        raise ValueError("greedy checkpoints re-seed the exploration stream: they cannot be combined with streams=")
    learner = TabularLearner(worlds[0], [ARMS[s.arm] for s in specs], runs, hp, rng, copies=len(modes))
    attention = attention or AttentionSpace.preset("paper")
    hearing = _hearing(learner, specs, attention, copy_of, scenario, seed, facts, voices, reshape_delta)
    if hearing is not None and len(checkpoints):
        raise ValueError("greedy checkpoints need the fixed facts of the paper's attention (no trust, no voices)")
    facts = [] if hearing is not None else (facts if facts is not None else heard_facts(scenario))
    told = _FixedFacts(worlds[0], facts, attention, learner, copy_of, len(modes), scenario.n_informants)
    shaping, speaking, shaped, speaks = told.shaping, told.speaking, told.shaped, told.speaks

    start = worlds[0].start_states()[0] + offsets[copy_of]
    block = learner.block
    n_held = worlds[0].n_held
    timeout = tables.timeout_reward[copy_of]
    x = start.copy()  # learner states: saved mask * block + stacked world state (start: nobody saved)
    t = np.zeros(runs, np.int64)
    ep = np.zeros(runs, np.int64)
    ret = np.zeros(runs)
    heard = np.zeros(runs, bool)
    curves = np.zeros((runs, hp.episodes))
    lengths = np.zeros((runs, hp.episodes), np.int32)
    final_x = np.zeros((runs, hp.episodes), np.int64)  # the learner state each episode ended in
    done_episodes = 0
    active = np.ones(runs, bool)
    if hearing is not None:
        heard = hearing.greedy  # updated in place as the runs hear
        hearing.start(active, ep, x)
    stops = sorted({int(c) for c in checkpoints if 0 < int(c) < hp.episodes}) + [hp.episodes]
    limit = stops.pop(0)
    evaluations: list[dict] = []
    eval_args = lambda: (steps_of, start, timeout, shaping, speaking, shaped, copy_of, len(modes), attention)  # noqa: E731
    # Flat views of the per-episode records: (run, episode) is at run * episodes + episode.
    lengths_at, curves_at, final_x_at = lengths.reshape(-1), curves.reshape(-1), final_x.reshape(-1)
    while True:
        a, opts = learner.choose(x, greedy_only=heard & learner.att)
        i = x * N_ACTIONS + a
        x2, r, terminated, asked = (steps_of.next.take(i), steps_of.reward.take(i), steps_of.terminated.take(i),
                                    steps_of.asked.take(i))
        t += 1
        truncated = truncation(steps_of, terminated, t)
        r = r + truncated * timeout
        learner.learn(x, a, r if hearing is None else hearing.shaped_rewards(r, x, x2, terminated), x2,
                      terminated, active, opts)
        ret += r
        if hearing is not None:
            hearing.step(asked, x2 % block, active, ep, t)
        asking = (speaks.take(asked) & active).nonzero()[0] if speaking else ()  # runs that asked one who speaks
        if len(asking):
            heard[asking] = True
            told.hear(asking, asked)
        done = (terminated | truncated) & active
        idx = done.nonzero()[0]
        if idx.size:
            at = idx * hp.episodes + ep.take(idx)
            lengths_at[at], curves_at[at], final_x_at[at] = t.take(idx), ret.take(idx), x2.take(idx)
            learner.end_episodes(done, heard, idx)
            if hearing is not None:
                hearing.record(done, ep)
            ep += done
            active = ep < limit
            if not np.count_nonzero(active):
                if limit == hp.episodes:
                    break
                evaluations.append(_checkpoint(limit, lengths[:, :limit].sum(axis=1), learner, eval_args()))
                limit = stops.pop(0)
                active = ep < limit
                done = np.ones(runs, bool)  # every run resumes with a fresh episode
                idx = np.arange(runs)
            x2[idx], t[idx], ret[idx] = start.take(idx), 0, 0.0
            x = x2
            if hearing is not None:
                hearing.start(done & active, ep, x % block)
            else:
                heard &= ~done
            if progress is not None:
                finished = int(ep.sum())
                progress(finished - done_episodes)
                done_episodes = finished
        else:
            x = x2

    # An episode saved everyone exactly when it ended with every victim saved (that terminates it).
    succeeded = final_x // block == tables.all_saved
    held_end = (final_x % n_held).astype(np.int8)  # masks and copies are offset by whole states
    env_steps = lengths.sum(axis=1, dtype=np.int64)  # training steps per run (e.g. the SB3 arms' budget)
    steps, collisions, success, greedy_ret, entries = _evaluate(learner, steps_of, start, timeout, shaping, speaking,
                                                                 shaped, copy_of, len(modes), attention, hearing)
    return BatchResult(list(specs), curves, steps, collisions, success, greedy_ret, learner,
                       copies=copies, env_steps=env_steps,
                       greedy_hazard_entries=entries, hearing=hearing, episode_steps=lengths,
                       episode_success=succeeded, episode_held=held_end, evaluations=evaluations)


class _FixedFacts:
    """The paper's hearing in `train_batched`: every run hears the same `facts` of informant ``j``
    when it asks ``j``, and attention shapes its Q once per informant, in the run's reward copy."""

    def __init__(self, world: World, facts: list[list[dict]], attention: AttentionSpace, learner: TabularLearner,
                 copy_of: np.ndarray, n_copies: int, n_informants: int) -> None:
        self.learner, self.attention, self.copy_of, self.n_copies = learner, attention, copy_of, n_copies
        runs = learner.runs
        self.shaping = {}  # attention entries per (informant, reward copy), in learner-state coordinates
        for j, fs in enumerate(facts):
            if fs:
                xs, acts, vals = attention.entries(world, fs)
                for c in range(n_copies):
                    self.shaping[(j, c)] = (learner.lift(xs, c), acts, vals)
        self.speaking = [j for j, fs in enumerate(facts) if fs]
        self.unshaped = {j: runs for j in self.speaking}  # runs informant j has not shaped yet (0: skip the check)
        self.speaks = np.zeros(max(len(facts), n_informants) + 1, bool)  # by `asked` (0: nobody, j + 1: informant j)
        self.speaks[[j + 1 for j in self.speaking]] = True
        self.shaped = np.zeros((runs, len(facts)), bool)

    def hear(self, asking: np.ndarray, asked: np.ndarray) -> None:
        """Runs `asking` asked the informants `asked` names: shape the attentive ones not shaped yet."""
        learner, copy_of, runs = self.learner, self.copy_of, self.learner.runs
        for j in self.speaking:
            if self.unshaped[j]:
                hit = asking[asked.take(asking) == j + 1]
                if not hit.size:
                    continue
                new = hit[~self.shaped[hit, j] & learner.att[hit]]
                for c in range(self.n_copies) if new.size else ():
                    sel = np.zeros(runs, bool)
                    sel[new[copy_of[new] == c]] = True
                    if sel.any():
                        learner.attend(self.attention, self.shaping[(j, c)], sel)
                self.shaped[hit, j] = True
                self.unshaped[j] = runs - int(np.count_nonzero(self.shaped[:, j]))


def _checkpoint(episode, env_steps, learner, args) -> dict:
    """A greedy episode per run on a copy of the learner (Q, random stream, running options)."""
    q, rng, option, pinned = learner.q, learner.rng, learner.option.copy(), learner._pinned
    learner.q, learner.rng = q.copy(), np.random.default_rng(episode)
    learner._pinned = None if pinned is None else pinned.copy()
    try:
        steps, collisions, success, _, _ = _evaluate(learner, *args)
    finally:
        learner.q, learner.rng, learner.option, learner._pinned = q, rng, option, pinned
    learner.option[:] = -1
    return {"episode": episode, "env_steps": env_steps.copy(), "success": success, "steps": steps,
            "collisions": collisions}


def _copies(scenario: Scenario, specs: Sequence[RunSpec]) -> tuple[list[World], np.ndarray, dict[str, int]]:
    """The stacked world copies of a batch: one per reward mode (sorted), then one per (variant
    scenario, mode) whose tables differ from every copy before; the copy of every run; and the
    copies by name (the mode, or ``"scenario name:mode"`` for a variant)."""
    modes = sorted({s.reward for s in specs})
    worlds = [World(scenario, m) for m in modes]
    names = list(modes)
    copy_of = np.zeros(len(specs), np.int64)
    seen: dict[tuple[int, str], int] = {}  # (id of a variant, mode) -> its copy
    for r, spec in enumerate(specs):
        if spec.scenario is None or spec.scenario is scenario:
            copy_of[r] = modes.index(spec.reward)
            continue
        key = (id(spec.scenario), spec.reward)
        if key not in seen:
            world = World(spec.scenario, spec.reward)
            w = next((c for c, have in enumerate(worlds) if have.reward_mode == spec.reward
                      and same_tables(have, world)), None)
            if w is None:
                worlds.append(world)
                names.append(f"{spec.scenario.name}:{spec.reward}")
                w = len(worlds) - 1
            seen[key] = w
        copy_of[r] = seen[key]
    return worlds, copy_of, {name: i for i, name in enumerate(names)}


def _hearing(learner, specs, attention, copy_of, scenario, seed, facts, voices, reshape_delta):
    """The runs' `BatchedHearing` when the batch needs one (see `train_batched`), else None."""
    attentions = [s.attention or attention for s in specs]
    trusts = [s.trust for s in specs]
    if voices is None and not any(trusts) and all(a.mode == "q" and not a.use_reliability for a in attentions):
        return None
    if facts is not None:
        raise ValueError("fixed facts= are heard with the paper's attention only; trust and potential or "
                         "reliability-weighted attention hear the scenario's scripts (voices=)")
    from sar_pz.robot.hearing import BatchedHearing, Voices
    from sar_pz.robot.trust import TrustModel

    if voices is None or voices is True:
        voices = Voices(scenario, seed + 7_919 * np.arange(len(specs)))
    trusts = [TrustModel(**t) if isinstance(t, dict) else (TrustModel() if t is True else (t or None))
              for t in trusts]
    return BatchedHearing(learner, attentions, trusts, copy_of, voices, reshape_delta, learner.hp.episodes)


def _evaluate(learner, steps_of, start, timeout, shaping, speaking, shaped, copy_of, n_copies, attention, hearing=None):
    """One greedy episode per run (attention arms still shape on hearing)."""
    runs = learner.runs
    block = learner.block
    x = start.copy()
    t = np.zeros(runs, np.int64)
    alive = np.ones(runs, bool)
    steps = np.zeros(runs, np.int64)
    collisions = np.zeros(runs, np.int64)
    entries = np.zeros(runs, np.int64)
    success = np.zeros(runs, bool)
    total = np.zeros(runs)
    shaped = shaped.copy()
    if hearing is not None:
        hearing.start(alive, np.full(runs, -1), x, new_episode=False)
    while alive.any():
        i = x * N_ACTIONS + learner.greedy(x)
        x2, r, terminated, asked = steps_of.next[i], steps_of.reward[i], steps_of.terminated[i], steps_of.asked[i]
        t += 1
        truncated = truncation(steps_of, terminated, t)
        r = r + truncated * timeout
        steps += alive
        collisions += np.where(alive, steps_of.collision[i], 0)
        entries += np.where(alive, steps_of.entered_hazard[i], 0)
        total += np.where(alive, r, 0.0)
        if hearing is not None:
            hearing.step(asked, x2 % block, alive, -1, t)
        for j in speaking:
            new = alive & (asked == j + 1) & ~shaped[:, j] & learner.att
            for c in range(n_copies):
                sel = new & (copy_of == c)
                if sel.any():
                    learner.attend(attention, shaping[(j, c)], sel)
            shaped[:, j] |= alive & (asked == j + 1)
        finished = alive & (terminated | truncated)
        success |= finished & terminated & (x2 // block == steps_of.all_saved)
        alive &= ~finished
        x = np.where(alive, x2, x)
    return steps, collisions, success, total, entries
