"""What the robot does when it hears: utterance -> facts -> context -> trust -> shaped Q.

`Hearing` is that path for one robot (one run of a `TabularLearner`), in reading order:

1. Grounding (`hear_utterance`): an utterance becomes facts through a grounder (an extractor, or
   the oracle: the informant script's own `said`), cached per (speaker, text); each utterance
   heard for the first time is logged in `log`.
2. Context (`hear`): the facts enter the `Context`, what the robot has been told.
3. Trust (optional, ``trust=TrustModel(...)``): the facts also go to the trust model under the
   speaker's name, and `sense` checks the claims on the cells the robot senses.
4. Shaping (`settle`, after each observation's hearing and sensing): without trust, the paper's
   attention writes the context's entries into Q whenever the context changes. With trust, a
   `Shaper` keeps Q shaped by the *trusted view*, re-applied when the view changes (a fact
   dropped, a contradiction resolved differently, a weight moving by more than `reshape_delta`),
   restoring entries whose fact was dropped. With ``AttentionSpace(mode="potential")`` it keeps
   Phi (`phi`) instead, from the context or the trusted view, and `shaped_reward` adds
   ``gamma * Phi(s') - Phi(s)`` to the learning reward.
5. Acting (`greedy`): whether an attention arm acts greedily now. Without trust: from the first
   fact heard to the end of the episode (the paper). With trust: while the trusted view holds a
   fact, so an informant distrusted at once does not stop the robot from exploring. With
   potential shaping: never (the advice is in the rewards, not in Q; greedy exploitation of an
   unshaped Q-table would stall).

Only arms with attention shape; every arm keeps the context and trust, so what it heard and
whom it trusts can be read off any run. `BatchedHearing` drives one `Hearing` per run of a
batched learner: it detects in NumPy which runs asked an informant or sensed a cell with an
unchecked claim, and calls their `Hearing` only then; `Voices` gives it the answers of the
scenario's informant scripts, seeded per run as the PettingZoo env seeds them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from sar_pz.robot.attention import AttentionSpace
from sar_pz.robot.context import Context
from sar_pz.robot.trust import Shaper, TrustModel, view_changed


@dataclass
class HeardUtterance:
    episode: int
    speaker: str
    text: str
    facts: list[dict]


class Hearing:
    """One robot's hearing (see the module docstring): run `run` of `learner`, whose learner
    states for this robot are those of stacked reward copy `copy`."""

    def __init__(self, learner: Any, attention: AttentionSpace | None = None, trust: TrustModel | bool | None = None,
                 run: int = 0, copy: int = 0, reshape_delta: float = 0.05,
                 ground: Callable[[int, str], list[dict]] | None = None, phi: np.ndarray | None = None,
                 shapes: bool | None = None) -> None:
        self.learner, self.world, self.run, self.copy = learner, learner.world, run, copy
        self.attention = attention or AttentionSpace.preset("paper")
        self.trust = TrustModel() if trust is True else (trust or None)
        self.reshape_delta = reshape_delta
        self.ground = ground
        self.context = Context()
        self.log: list[HeardUtterance] = []
        self.shapes = bool(learner.att[run]) if shapes is None else bool(shapes)  # default: the arm's attention
        self.potential = self.attention.mode == "potential"
        self.tracked = self.trust is not None or self.potential  # re-shape as the belief changes
        self.phi = None
        if self.potential:
            self.phi = phi if phi is not None else np.zeros(learner.n_states)
        self.shaper = None
        if self.trust is not None and not self.potential:
            self.shaper = Shaper(self.attention, self.world, run, lift=self._lift)
        self.greedy = False
        self._runs = np.arange(learner.runs) == run
        self._cache: dict[tuple[int, str], list[dict]] = {}
        self._first_seen: set[tuple[int, str]] = set()
        self._shaped_version = -1  # of the context, without trust
        self._last: dict[str, tuple[list[dict], int]] = {}  # source -> the last facts it was heard saying, the version after
        self._version, self._view, self._trusted = -1, None, False  # of the belief, tracked

    def use(self, learner: Any) -> None:
        """Hand the hearing to a new one-run learner (a re-planned robot) and shape it at once
        from what has been heard."""
        self.learner, self.world, self.run = learner, learner.world, 0
        self._runs = np.ones(1, bool)
        if self.shaper is not None:
            self.shaper = Shaper(self.attention, self.world, 0, lift=self._lift)
        self._version, self._view, self._shaped_version = -1, None, -1
        if self.tracked:
            self.settle()
        elif self.shapes and len(self.context):
            self.apply_context()

    @property
    def belief(self) -> Any:
        """What shapes: the trust model, else the context."""
        return self.trust if self.trust is not None else self.context

    # -- an episode ---------------------------------------------------------------------------
    def start_episode(self, episode: int) -> None:
        """A training episode begins: the trust clock moves on; without trust the robot is no
        longer greedy until it hears a fact again."""
        if self.trust is not None:
            self.trust.advance(episode)
        if not self.tracked:
            self.greedy = False

    def observe(self, obs: dict, episode: int) -> bool:
        """One robot observation of `sar_pz.env`: its utterance heard, its ``sensed`` grid
        checked, the shaping settled; returns `greedy`. `episode` is -1 in greedy play."""
        if obs["utterance"]:
            self.hear_utterance(int(obs["speaker"]), obs["utterance"], episode)
        if self.trust is not None and "sensed" in obs:
            self.sense(obs["sensed"])
        return self.settle()

    # -- 1. grounding ---------------------------------------------------------------------------
    def hear_utterance(self, speaker: int, text: str, episode: int) -> list[dict]:
        """`text` from ``informant_{speaker - 1}``: grounded (cached), logged, heard."""
        key = (speaker, text)
        facts = self.facts_of(speaker, text)
        source = f"informant_{speaker - 1}"
        if key not in self._first_seen:
            self._first_seen.add(key)
            self.log.append(HeardUtterance(episode, source, text, facts))
        self.hear(facts, source, episode)
        return facts

    def facts_of(self, speaker: int, text: str) -> list[dict]:
        """What the grounder takes from `text` of ``informant_{speaker - 1}`` (cached), without
        hearing it."""
        key = (speaker, text)
        facts = self._cache.get(key)
        if facts is None:
            if self.ground is None:
                raise ValueError("this Hearing has no grounder: pass ground=, or hear facts with hear()")
            facts = self._cache[key] = self.ground(speaker, text)
        return facts

    # -- 2. context and 3. trust ----------------------------------------------------------------
    def hear(self, facts: list[dict], source: str, episode: int) -> bool:
        """Grounded facts from `source` (``"informant_j"``); returns whether the context changed.
        Without trust or potential shaping, an attention arm shapes Q here, at once."""
        if self._repeats(facts, source):
            changed = False  # the same answer again, nothing heard since: Context.update would change nothing
        else:
            changed = bool(self.context.update(facts, source=source, step=max(episode, 0)))
            self._last[source] = (facts, self.context.version)
        if self.trust is not None:
            self.trust.hear(facts, source, step=episode if episode >= 0 else None)
        if not self.tracked:
            if facts:
                self.greedy = True
            if self.shapes and self.context.version != self._shaped_version and len(self.context):
                self.apply_context()
        return changed

    def _repeats(self, facts: list[dict], source: str) -> bool:
        """Whether `facts` (the very list) is what `source` said last, with the context unchanged
        since, and re-applying it is a no-op (no ``clear`` shares a cell with another fact)."""
        last = self._last.get(source)
        if last is None or last[0] is not facts or last[1] != self.context.version:
            return False
        clears = {tuple(f["cell"]) for f in facts if f["category"] == "clear"}
        return not clears or sum(tuple(f["cell"]) in clears for f in facts) == len(clears)

    def apply_context(self) -> None:
        """Write the context's attention entries into this run's Q-table."""
        xs, acts, vals = self.attention.entries(self.world, self.context)
        self.learner.attend(self.attention, (self._lift(xs), acts, vals), self._runs)
        self._shaped_version = self.context.version

    def sense(self, sensed: np.ndarray) -> int:
        """A ``sensed`` grid (``SENSE_*`` codes, -1 unseen): the trust model checks its claims."""
        return self.trust.observe(sensed) if self.trust is not None else 0

    # -- 4. shaping and 5. acting -----------------------------------------------------------------
    def settle(self) -> bool:
        """Re-shape from the belief if it changed; returns `greedy`."""
        if not self.tracked:
            return self.greedy
        belief = self.belief
        if belief.version != self._version:
            self._version = belief.version
            self._reshape(belief)
        self.greedy = self._trusted and not self.potential
        return self.greedy

    def _reshape(self, belief: Any) -> None:
        if self.trust is not None:
            view = self.trust.view()
            self._trusted = bool(view)
            if not self.shapes or not view_changed(self._view, view, self.reshape_delta):
                return
            self._view = view
        else:
            self._trusted = bool(len(self.context))
            if not self.shapes:
                return
        if self.phi is not None:
            w = self.world
            single = self.attention.potential(w, belief)
            self.phi[:] = 0.0
            self.phi[self._lift(np.arange(single.size))] = single
        elif self.shaper is not None:
            self.shaper.update(self.learner.q, belief)

    def shaped_reward(self, r: float, x: int, x2: int, terminated: bool) -> float:
        """The learning reward of a step: `r`, plus the potential-based term in potential mode."""
        if self.phi is None:
            return r
        gamma = self.learner.hp.gamma
        return r + float(gamma * (0.0 if terminated else self.phi[x2]) - self.phi[x])

    def _lift(self, xs: np.ndarray) -> np.ndarray:
        return self.learner.lift(xs, self.copy)


class Voices:
    """The informant scripts of `scenario` answering robots' questions, for every run.

    Run `r` hears the scripts as `sar_pz.wrappers.ScriptedInformants` runs them in an env reset
    with seed ``seeds[r]``: reset every episode (episode ``e`` as `sar_pz.wrappers.episode_script_seed`
    gives it; episode -1 is the greedy episode, played in an env reset with seed 0). An answer
    is a function of the seed, the episode and the questions asked before in it (true of every
    script that speaks exactly when asked), so runs with the same seed share the answers: each
    is computed once, by a real script. Answers are grounded by the oracle (the script's `said`)
    or by `extractor`, cached per (seat, said) or (seat, text). A script that speaks between questions (`late`, a
    proactive witness) cannot be heard this way: use the env trainer."""

    def __init__(self, scenario: Any, seeds: Sequence[int], language: str = "oracle", extractor: Any = None) -> None:
        from sar_pz.env import raw_env
        from sar_pz.wrappers import build_scripts

        self.env = raw_env(scenario=scenario)
        self.env.reset(seed=0)
        self.seeds = [int(s) for s in seeds]
        self.scripts = {seed: build_scripts(self.env) for seed in dict.fromkeys(self.seeds + [0])}
        for j, script in enumerate(self.scripts[0]):
            if not script.speaks_only_when_asked:
                raise ValueError(f"informant_{j} ({scenario.informants[j].kind}) speaks between questions; the batched "
                                 f"trainer hears answers to questions only: train it with sar_pz.robot.env_trainer")
        import informants

        # seat index + 1 -> never speaks (index 0: nobody asked), so the trainer can skip those questions
        silent = informants.lookup("silent")
        self.mute = np.array([True] + [isinstance(script, silent) for script in self.scripts[0]])
        from sar_pz.observation import Grounder

        self.grounder = Grounder.for_trainers(scenario, language, extractor)
        n = scenario.n_informants
        self._asked = [[(None, 0)] * n for _ in self.seeds]  # per run and seat: (episode, questions so far)
        self._state = {seed: [(None, 0)] * n for seed in self.scripts}  # where each script stands
        self._answers: dict[tuple[int, int, int, int], tuple[str, list[dict]] | None] = {}
        self._grounded: dict[tuple[int, Any], list[dict]] = {}  # (seat, said or text) -> facts

    def muted(self, asked: np.ndarray) -> np.ndarray:
        """Per run, whether the seat it asked (``asked``: seat index + 1, 0 for none) never speaks."""
        return self.mute[asked]

    def answer(self, run: int, seat: int, episode: int, cycle: int) -> tuple[str, list[dict]] | None:
        """What seat `seat` answers run `run` asking it in `cycle` (1-based) of `episode`:
        ``(text, facts)``, or None when it says nothing."""
        seen, q = self._asked[run][seat]
        q = q if seen == episode else 0
        self._asked[run][seat] = (episode, q + 1)
        seed = 0 if episode < 0 else self.seeds[run]
        key = (seed, episode, seat, q)
        if key not in self._answers:
            self._answers[key] = self._ask(seed, seat, episode, q, cycle)
        return self._answers[key]

    def _ask(self, seed: int, seat: int, episode: int, q: int, cycle: int) -> tuple[str, list[dict]] | None:
        from sar_pz.wrappers import AskedEnv, InformantView, clean_utterance, episode_script_seed, script_seed

        script = self.scripts[seed][seat]
        at, done = self._state[seed][seat]
        if at != episode or done > q:  # scripts draw only when they speak: reset lazily, replay the earlier answers
            script.reset(seed=script_seed(0, seat) if episode < 0 else episode_script_seed(seed, episode, seat))
            at, done = episode, 0
        asked = AskedEnv(self.env, cycle - 1)
        for _ in range(done, q + 1):
            text = clean_utterance(script.act(InformantView(asked, seat)))
        self._state[seed][seat] = (at, q + 1)
        if not text:
            return None
        return text, self._ground(seat, text, script.said or [])

    def _ground(self, seat: int, text: str, said: list[dict]) -> list[dict]:
        oracle = self.grounder.language == "oracle"
        key = (seat, tuple((f.get("location"), tuple(f["cell"]), f["category"], f.get("confidence")) for f in said) if oracle else text)
        if key not in self._grounded:
            self._grounded[key] = self.grounder.ground(seat + 1, text, said)
        return self._grounded[key]


class VoiceBlocks:
    """Consecutive blocks of runs, each hearing its own `Voices` (its own scenario's informant
    scripts and seeds): block ``k`` holds runs ``offsets[k]:offsets[k + 1]``, which it knows as
    its runs ``0, 1, ...``. It lets one batch train several scenarios that share a world and
    differ only in their informants (see `sar_pz.robot.batched.train_batched`'s ``streams``)."""

    def __init__(self, blocks: Sequence[Voices]) -> None:
        if not blocks:
            raise ValueError("VoiceBlocks needs at least one Voices")
        self.blocks = list(blocks)
        self.env = self.blocks[0].env
        seats = {b.env.n_informants for b in self.blocks}
        if len(seats) != 1:
            raise ValueError(f"the blocks' scenarios have different numbers of informant seats: {sorted(seats)}")
        sizes = [len(b.seeds) for b in self.blocks]
        self.seeds = [s for b in self.blocks for s in b.seeds]
        self._block = np.repeat(np.arange(len(sizes)), sizes)
        self._local = np.concatenate([np.arange(n) for n in sizes])
        self._mute = np.vstack([np.broadcast_to(b.mute, (n, b.mute.size)) for b, n in zip(self.blocks, sizes)])
        self._rows = np.arange(len(self.seeds))

    def muted(self, asked: np.ndarray) -> np.ndarray:
        """As `Voices.muted`, each run by its own block's scripts."""
        return self._mute[self._rows, asked]

    def answer(self, run: int, seat: int, episode: int, cycle: int) -> tuple[str, list[dict]] | None:
        """As `Voices.answer`, from run `run`'s block."""
        return self.blocks[self._block[run]].answer(int(self._local[run]), seat, episode, cycle)


class BatchedHearing:
    """A `Hearing` per run of a batched learner (`attentions`, `trusts`: one per run), fed by
    `voices` (a `Voices` or `VoiceBlocks`); `greedy` (runs,) says which runs act greedily. Per step the trainer calls `step`;
    when episodes begin, `start`; when they end, `record`."""

    def __init__(self, learner: Any, attentions: Sequence[AttentionSpace], trusts: Sequence[Any], copy_of: np.ndarray,
                 voices: Voices | VoiceBlocks, reshape_delta: float = 0.05, episodes: int = 0) -> None:
        runs = learner.runs
        self.learner, self.voices = learner, voices
        world = learner.world
        potential = np.array([a.mode == "potential" for a in attentions])
        self.phi = np.zeros((runs, learner.n_states)) if potential.any() else None
        self.hearings = [Hearing(learner, attentions[r], trusts[r], run=r, copy=int(copy_of[r]),
                                 reshape_delta=reshape_delta, phi=self.phi[r] if potential[r] else None)
                         for r in range(runs)]
        self.greedy = np.zeros(runs, bool)
        self.has_trust = np.array([h.trust is not None for h in self.hearings])
        self.n_states = world.n_states
        self.episodes = episodes
        n_seats = voices.env.n_informants
        self._rel = np.full((runs, n_seats), np.nan)  # every trust run's reliability of each seat, now
        self._rel_history = np.full((runs, n_seats, episodes), np.nan) if self.has_trust.any() else None
        self.sensing = world.sensing_radius is not None and bool(self.has_trust.any())
        if self.sensing:
            cells = [world.sensed(c) for c in range(world.n_cells)]
            width = max(len(idx) for idx, _ in cells)
            self._near = np.full((world.n_cells, width), world.n_cells, np.int64)  # padded with a dummy cell
            for c, (idx, _) in enumerate(cells):
                self._near[c, :len(idx)] = idx
            self._pending = np.zeros((runs, world.n_cells + 1), bool)  # cells with an unchecked claim
            self._grids: dict[int, np.ndarray] = {}
        self._n_held = world.n_held

    # -- hooks of the training loop ---------------------------------------------------------------
    def start(self, runs: np.ndarray, episode: np.ndarray, states: np.ndarray, new_episode: bool = True) -> None:
        """Episodes begin for the runs in `runs` (bool), at world states `states` (the greedy
        episode: ``new_episode=False``, the trust clock stays)."""
        # Only trust runs, and runs greedy since they heard, can change here (see Hearing.start_episode).
        for r in np.flatnonzero(runs & (self.has_trust | self.greedy)):
            h = self.hearings[r]
            if new_episode:
                h.start_episode(int(episode[r]))
            if self.sensing and h.trust is not None and self._near_pending(r, int(states[r])):
                self._sense(r, int(states[r]))
                self._note_reliability(r)
            self.greedy[r] = h.settle()

    def step(self, asked: np.ndarray, states: np.ndarray, alive: np.ndarray, episode: np.ndarray | int,
             cycle: np.ndarray) -> None:
        """After a step: runs in `alive` that asked seat ``asked - 1`` hear its answer, then every
        trust run senses from its new world state (only runs near an unchecked claim are visited)."""
        asked = np.where(self.voices.muted(asked), 0, asked)
        hearers = np.flatnonzero(alive & (asked > 0))
        touched = set(hearers.tolist())
        if self.sensing:
            cells = (states % self.n_states) // self._n_held
            near = self._pending[np.arange(len(cells))[:, None], self._near[cells]].any(axis=1)
            touched.update(np.flatnonzero(near & alive & self.has_trust).tolist())
        scalar = np.ndim(episode) == 0
        for r in sorted(touched):
            h = self.hearings[r]
            ep = int(episode) if scalar else int(episode[r])
            if asked[r] > 0 and alive[r]:
                said = self.voices.answer(r, int(asked[r]) - 1, ep, int(cycle[r]))
                if said is not None:
                    h.hear(said[1], f"informant_{int(asked[r]) - 1}", ep)
            if h.trust is not None:
                if self.sensing:
                    self._sense(r, int(states[r]))
                self._note_reliability(r)
            self.greedy[r] = h.settle()

    def record(self, done: np.ndarray, episode: np.ndarray) -> None:
        """Episodes ended for the runs in `done`: note every trust run's reliabilities."""
        if self._rel_history is not None:
            idx = np.flatnonzero(done & self.has_trust)
            self._rel_history[idx, :, episode[idx]] = self._rel[idx]

    @property
    def reliability(self) -> list[dict[str, np.ndarray]]:
        """Per run: source -> its reliability at the end of every episode (NaN before it first
        spoke), for the sources the run's trust model has heard (as `EnvTrainingResult.reliability`)."""
        out = []
        for r, h in enumerate(self.hearings):
            out.append({} if h.trust is None else
                       {src: self._rel_history[r, int(src.rsplit("_", 1)[1])].copy() for src in h.trust.sources()})
        return out

    def _note_reliability(self, r: int) -> None:
        trust = self.hearings[r].trust
        for src in trust.counts:
            self._rel[r, int(src.rsplit("_", 1)[1])] = trust.reliability(src)

    def shaped_rewards(self, r: np.ndarray, x: np.ndarray, x2: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Learning rewards: `r` plus the potential-based term of the potential runs."""
        if self.phi is None:
            return r
        rows = np.arange(len(x))
        gamma = self.learner.hp.gamma
        return r + (gamma * np.where(terminated, 0.0, self.phi[rows, x2]) - self.phi[rows, x])

    # -- sensing ------------------------------------------------------------------------------------
    def _near_pending(self, r: int, state: int) -> bool:
        """Whether run `r` senses, from `state`, a cell with an unchecked claim (else sensing
        changes nothing)."""
        return bool(self._pending[r, self._near[(state % self.n_states) // self._n_held]].any())

    def _sense(self, r: int, state: int) -> None:
        h = self.hearings[r]
        cell = (state % self.n_states) // self._n_held
        grid = self._grids.get(cell)
        if grid is None:
            w = self.learner.world
            idx, codes = w.sensed(cell)
            grid = np.full(w.n_cells, -1, np.int8)
            grid[idx] = codes
            grid = self._grids[cell] = grid.reshape(w.rows, w.cols)
        h.sense(grid)
        pending = self._pending[r]
        pending[:] = False
        trust = h.trust
        cols = self.learner.world.cols
        for (source, cell2), rep in trust.reports.items():
            if (source, cell2, rep.category) not in trust.checked:
                pending[cell2[0] * cols + cell2[1]] = True
