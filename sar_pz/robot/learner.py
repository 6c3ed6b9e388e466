"""Tabular Q-learners, vectorised over independent runs (one Q-table per run).

Arms (the paper's four, and a learned manager):

=============  ============  =========  ==========================================
arm            hierarchical  attention  manager
=============  ============  =========  ==========================================
``flat``       no            no         one Q-table over all 14 actions
``flat-att``   no            yes
``hrl``        yes           no         rule-based (the paper's switching)
``hrl-att``    yes           yes        rule-based
``hrl-smdp``   yes           no         learned, SMDP Q-learning over the 3 options
``hrl-smdp-att`` yes         yes        learned
=============  ============  =========  ==========================================

Workers are one Q-learner per option over its slice of primitive actions (kept as slices of one
(runs, states, 14) array; a worker bootstraps from its own slice, as in the paper's code).
Exploration follows the paper: epsilon starts at 1.0 and falls by ``decay_rate / episodes`` per
episode while above 0.1, then stays at 0.01; an attention arm acts greedily for the rest of an
episode once it has heard the verbal input, and after such an episode epsilon is 0.01.
The same learner drives the batched trainer (many runs at once) and the env trainer (one run
through the PettingZoo env).

Two opt-in changes (the ``scaled`` preset; off in ``paper``, whose results stay exact) make the
hierarchy learn on worlds larger than the paper's:

* ``bootstrap="next"``, credit across options: a worker's target at the next state is the value
  of the option the manager runs *there* (the rule manager's option; for a learned manager, the
  running option, or every action where it ends). With ``"option"`` (the paper) a worker bootstraps
  from its own slice, so EXPLORE never sees what reaching a subgoal is worth: the point's EXPLORE
  values stay 0, as good as any untried cell, and the collect's and save's rewards never reach it.
* ``intra_option=True``: a move is the same move whatever the robot holds and whichever victims
  are saved, so each move the EXPLORE worker makes also updates it at every other level (held
  types x saved mask) where the manager would run EXPLORE (intra-option learning, Sutton, Precup
  and Singh 1998): the worker learns the way to the victim while it still looks for X. Attention's
  warnings are pinned against these updates (`TabularLearner.attend`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sar_pz.robot.manager import COLLECT, EXPLORE, OPERATE, OPTION_ACTIONS, OPTION_MASK, option_ends, rule_options
from sar_pz.world import N_ACTIONS, World


@dataclass(frozen=True)
class Hyperparameters:
    """Learning settings; the defaults are the paper's."""

    episodes: int = 1500
    alpha: float = 0.1
    gamma: float = 0.98
    epsilon_start: float = 1.0
    epsilon_floor: float = 0.1
    epsilon_min: float = 0.01
    decay_rate: float = 2.0
    bootstrap: str = "option"  # "option": a worker bootstraps from its own slice (the paper); "next": see above
    intra_option: bool = False  # a move updates the EXPLORE worker at every level (see above)

    def __post_init__(self) -> None:
        if self.bootstrap not in ("option", "next"):
            raise ValueError(f"bootstrap must be 'option' or 'next', got {self.bootstrap!r}")

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def preset(cls, name: str = "paper", **overrides) -> "Hyperparameters":
        """A named preset (`PRESETS`: ``paper``, ``scaled``), with optional overrides."""
        if name not in PRESETS:
            raise ValueError(f"unknown hyperparameter preset {name!r} (known: {', '.join(PRESETS)})")
        return cls(**{**PRESETS[name], **overrides})


# ``paper``: the paper's code, exactly. ``scaled``: what the hierarchy needs beyond the paper's map
# (see sar_pz/bench/ladder.py): workers bootstrap across option boundaries, the
# EXPLORE worker learns every move at every level (intra-option), a larger step size (the world is
# deterministic), and less random exploration at the start (zero-initialised Q with a step cost
# already steers toward untried actions).
PRESETS: dict[str, dict] = {
    "paper": {},
    "scaled": {"bootstrap": "next", "intra_option": True, "alpha": 0.5, "epsilon_start": 0.3},
}


@dataclass(frozen=True)
class Arm:
    """One kind of learner."""

    name: str
    hierarchical: bool
    attention: bool
    manager: str = "rule"  # "rule" or "smdp"


ARMS = {a.name: a for a in (
    Arm("flat", False, False), Arm("flat-att", False, True),
    Arm("hrl", True, False), Arm("hrl-att", True, True),
    Arm("hrl-smdp", True, False, "smdp"), Arm("hrl-smdp-att", True, True, "smdp"),
)}


# Row o + 1: 0 for the actions of option o, -inf for the others; row 0 (flat): all allowed.
_PENALTY = np.vstack([np.zeros(N_ACTIONS), np.where(OPTION_MASK, 0.0, -np.inf)])


def epsilon_schedule(hp: Hyperparameters) -> np.ndarray:
    """Epsilon at the start of every episode, for a learner that never hears the verbal input."""
    eps = np.empty(hp.episodes)
    e = hp.epsilon_start
    for i in range(hp.episodes):
        eps[i] = e
        e = e - hp.decay_rate / hp.episodes if e > hp.epsilon_floor else hp.epsilon_min
    return eps


class TabularLearner:
    """`runs` independent learners on one world; each run has its own arm (`arms`: one arm for
    all, or a list with one per run). With ``copies=W`` the learner states cover W stacked
    reward modes of the world (see `sar_pz.world.stack_worlds`)."""

    def __init__(self, world: World, arms: Arm | str | list, runs: int, hp: Hyperparameters | None = None,
                 rng: np.random.Generator | None = None, copies: int = 1) -> None:
        self.world = world
        if isinstance(arms, (str, Arm)):
            arms = [arms] * runs
        self.arms = [ARMS[a] if isinstance(a, str) else a for a in arms]
        if len(self.arms) != runs:
            raise ValueError(f"{len(self.arms)} arms for {runs} runs")
        self.hp = hp or Hyperparameters()
        self.runs = runs
        self.rng = rng if rng is not None else np.random.default_rng()
        self.copies = copies
        self.n_masks = 1 << world.n_victims
        self.block = copies * world.n_states  # learner state = mask * block + stacked world state
        self.n_states = self.n_masks * self.block
        self.q = np.zeros((runs, self.n_states, N_ACTIONS))
        self.epsilon = np.full(runs, self.hp.epsilon_start)
        self.hier = np.array([a.hierarchical for a in self.arms])
        self.att = np.array([a.attention for a in self.arms])
        self.smdp = np.array([a.manager == "smdp" for a in self.arms])
        self.options = self._tile(rule_options(world))
        # The option at learner state x of run k is _option_at[x + _option_base[k]] (-1: a flat run).
        self._option_at = np.concatenate([self.options, np.full(self.n_states, -1, self.options.dtype)])
        self._option_base = np.where(self.hier, 0, self.n_states)
        self._rows = np.arange(runs)
        self._lo = np.array([0] + [a for a, _ in OPTION_ACTIONS])  # by option + 1 (0: flat)
        self._width = np.array([N_ACTIONS] + [b - a for a, b in OPTION_ACTIONS])
        self._row_starts = self._rows * N_ACTIONS
        self._penalty_of: np.ndarray | None = None
        self._penalty_rows = np.zeros((runs, N_ACTIONS))
        self.option = np.full(runs, -1)  # the learned manager's running option (-1: choose anew)
        self._any_smdp = bool(self.smdp.any())
        self._any_hier = bool(self.hier.any())
        self._flat_index = self._rows * self.n_states  # row offsets into q viewed as (runs * states, 14)
        self._pinned: np.ndarray | None = None  # entries shaped by attention (intra-option learning only)
        if self._any_smdp:
            self.q_manager = np.zeros((runs, self.n_states, 3))
            self._ends = np.stack([self._tile(e) for e in option_ends(self.world).T], axis=1)
            self._opt_start = np.zeros(runs, np.int64)
            self._opt_return = np.zeros(runs)
            self._opt_discount = np.ones(runs)

    def take(self, run: int) -> "TabularLearner":
        """A one-run learner holding a copy of run `run` (its arm, Q-tables and epsilon)."""
        one = TabularLearner(self.world, [self.arms[run]], 1, self.hp, self.rng, self.copies)
        one.q[0] = self.q[run]
        one.epsilon[0] = self.epsilon[run]
        if self._any_smdp and one._any_smdp:
            one.q_manager[0] = self.q_manager[run]
        if self._pinned is not None:
            one._pinned = self._pinned[run:run + 1].copy()
        return one

    def state_of(self, observation: dict) -> int:
        """The learner state of a robot observation of `sar_pz.env` (first stacked copy)."""
        r, c = int(observation["position"][0]), int(observation["position"][1])
        held = int(observation["information"].sum())
        saved = int(sum(int(b) << v for v, b in enumerate(observation["victims_saved"])))
        return saved * self.block + self.world.encode(r, c, held)

    def _tile(self, per_state: np.ndarray) -> np.ndarray:
        """A table over (mask, world state) repeated for the stacked copies."""
        by_mask = per_state.reshape(self.n_masks, self.world.n_states)
        return np.tile(by_mask, (1, self.copies)).reshape(-1)

    def lift(self, x: np.ndarray, copy: int) -> np.ndarray:
        """Learner states of a single world (``mask * n_states + s``) in stacked copy `copy`."""
        mask, s = np.divmod(np.asarray(x), self.world.n_states)
        return mask * self.block + copy * self.world.n_states + s

    # -- acting --------------------------------------------------------------------------
    def current_options(self, x: np.ndarray, greedy_only: np.ndarray | None = None) -> np.ndarray:
        """The option each run is in (-1 for flat runs); a learned manager picks a new one where
        the last has ended, greedily for the runs in `greedy_only`."""
        options = self._option_at.take(x + self._option_base) if self._any_hier else np.full(self.runs, -1)
        if self._any_smdp:
            need = self.smdp & (self.option < 0)
            if need.any():
                greedy = self.q_manager[self._rows, x].argmax(axis=1)
                eps = self.epsilon if greedy_only is None else np.where(greedy_only, 0.0, self.epsilon)
                explore = self.rng.random(self.runs) < eps
                chosen = np.where(explore, self.rng.integers(0, 3, self.runs), greedy)
                self.option = np.where(need, chosen, self.option)
                self._opt_start = np.where(need, x, self._opt_start)
                self._opt_return = np.where(need, 0.0, self._opt_return)
                self._opt_discount = np.where(need, 1.0, self._opt_discount)
            options = np.where(self.smdp, self.option, options)
        return options

    def allowed(self, options: np.ndarray) -> np.ndarray:
        """(runs, 14) bool: the primitive actions each run's current worker chooses among."""
        return _PENALTY[options + 1] == 0

    def choose(self, x: np.ndarray, greedy_only: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Epsilon-greedy actions for learner states `x`; runs in `greedy_only` act greedily.
        Returns (actions, options)."""
        options = self.current_options(x, greedy_only)
        scores = self.q.reshape(-1, N_ACTIONS).take(self._flat_index + x, axis=0)
        if self._any_hier:
            scores += self._penalty(options)
        greedy = scores.argmax(axis=1)
        eps = self.epsilon if greedy_only is None else np.where(greedy_only, 0.0, self.epsilon)
        explore = self.rng.random(self.runs) < eps
        u = self.rng.random(self.runs)
        slot = options + 1  # 0: flat (all 14 actions), o + 1: option o's slice
        random_a = self._lo.take(slot) + (u * self._width.take(slot)).astype(np.int64)
        return np.where(explore, random_a, greedy), options

    def _penalty(self, options: np.ndarray) -> np.ndarray:
        """(runs, 14): 0 for the actions of each run's option, -inf for the others (computed
        once per step: `learn` reuses what `choose` computed for the same options)."""
        if options is not self._penalty_of:
            self._penalty_of, self._penalty_rows = options, _PENALTY.take(options + 1, axis=0)
        return self._penalty_rows

    def _row_max(self, scores: np.ndarray) -> np.ndarray:
        """``scores.max(axis=1)`` of a (runs, 14) array (the same values, read at the argmax:
        faster than NumPy's reduction over a short last axis)."""
        return scores.reshape(-1).take(scores.argmax(axis=1) + self._row_starts)

    def greedy(self, x: np.ndarray) -> np.ndarray:
        """Greedy actions (no exploration), for evaluation and play. A learned manager's option
        ends here where the robot has arrived (during training `learn` does that)."""
        self.end_options(x)
        return self.choose(x, greedy_only=np.ones(self.runs, bool))[0]

    def end_options(self, x: np.ndarray) -> None:
        """Hand control back to the learned manager where the running option ends in `x`."""
        if self._any_smdp:
            opt = np.maximum(self.option, 0)
            self.option = np.where((self.option >= 0) & self._ends[x, opt], -1, self.option)

    def attend(self, attention, entries, runs: np.ndarray | None = None) -> None:
        """Shape the Q-tables of the runs selected by `runs` with attention `entries` (see
        `sar_pz.robot.attention.AttentionSpace.apply`). With intra-option learning the warnings
        (negative entries: moves into reported hazards) are pinned against it: a move made at
        another level, before the robot was told, must not wash the warning out (the move at its
        own level still learns, as in the paper). Positive advice is left to learning."""
        attention.apply(self.q, entries, runs)
        warn = entries[2] < 0
        if self.hp.intra_option and warn.any():
            if self._pinned is None:
                self._pinned = np.zeros(self.q.shape, bool)
            idx = np.arange(self.runs) if runs is None else np.flatnonzero(runs)
            self._pinned[idx[:, None], entries[0][warn][None, :], entries[1][warn][None, :]] = True

    # -- learning ------------------------------------------------------------------------
    def learn(self, x, a, r, x2, terminated, active, options) -> None:
        """One Q-learning update per active run; workers bootstrap from their own slice (or, with
        ``bootstrap="next"``, from the option that runs at `x2`)."""
        q_next = self.q.reshape(-1, N_ACTIONS).take(self._flat_index + x2, axis=0)
        if self._any_hier and self.hp.bootstrap == "next":
            nxt = np.where(self.hier & ~self.smdp, self.options[x2], -1)
            if self._any_smdp:
                running = np.maximum(self.option, 0)
                nxt = np.where(self.smdp & ~self._ends[x2, running], self.option, nxt)
            q_next += _PENALTY.take(nxt + 1, axis=0)
        elif self._any_hier:
            q_next += self._penalty(options)
        q2 = self._row_max(q_next)
        target = r + self.hp.gamma * np.where(terminated, 0.0, q2)
        flat = self.q.reshape(-1)
        i = (self._flat_index + x) * N_ACTIONS + a
        old = flat.take(i)
        flat[i] = np.where(active, old + self.hp.alpha * (target - old), old)
        if self.hp.intra_option and self._any_hier:
            self._learn_levels(x, a, r, x2, terminated, active)
        if self._any_smdp:
            self._learn_manager(r, x2, terminated, active & self.smdp)

    def _learn_levels(self, x, a, r, x2, terminated, active) -> None:
        """Intra-option updates: the move of every hierarchical run that moved, at every other
        (saved mask, held) level of the same reward copy where its EXPLORE worker would act."""
        move = active & self.hier & (a < 4)
        if not move.any():
            return
        rows = np.flatnonzero(move)
        H = self.world.n_held
        nlev = self.n_masks - 1 if self.n_masks > 1 else 1
        lev = (np.arange(nlev)[:, None] * self.block + np.arange(H)[None, :]).reshape(-1)
        xr, x2r = x[rows], x2[rows]
        strip = lambda v: v - (v // self.block) * self.block - (v % H)  # noqa: E731
        xs = strip(xr)[:, None] + lev[None, :]
        xs2 = strip(x2r)[:, None] + lev[None, :]
        smdp = self.smdp[rows][:, None]
        ok = (xs != xr[:, None]) & (smdp | (self.options[xs] == EXPLORE))
        if self.hp.bootstrap == "next":
            nxt = np.where(smdp, np.where(self._ends[xs2, EXPLORE] if self._any_smdp else False, -1, EXPLORE),
                           self.options[xs2])
        else:
            nxt = np.full(xs.shape, EXPLORE)
        base = self._flat_index[rows][:, None]
        qf = self.q.reshape(-1, N_ACTIONS)
        q2 = (qf[base + xs2] + _PENALTY[nxt + 1]).max(axis=2)
        target = r[rows][:, None] + self.hp.gamma * np.where(terminated[rows][:, None], 0.0, q2)
        flat = self.q.reshape(-1)
        i = (base + xs) * N_ACTIONS + a[rows][:, None]
        old = flat[i]
        if self._pinned is not None:
            ok &= ~self._pinned.reshape(-1)[i]
        flat[i] = np.where(ok, old + self.hp.alpha * (target - old), old)

    def _learn_manager(self, r, x2, terminated, active) -> None:
        self._opt_return = self._opt_return + self._opt_discount * r
        self._opt_discount = self._opt_discount * self.hp.gamma
        opt = np.maximum(self.option, 0)
        ends = (self._ends[x2, opt] | terminated) & active & (self.option >= 0)
        if ends.any():
            rows = self._rows
            future = np.where(terminated, 0.0, self.q_manager[rows, x2].max(axis=1))
            target = self._opt_return + self._opt_discount * future
            old = self.q_manager[rows, self._opt_start, opt]
            self.q_manager[rows, self._opt_start, opt] = np.where(ends, old + self.hp.alpha * (target - old), old)
            self.option = np.where(ends, -1, self.option)

    def end_episodes(self, done: np.ndarray, heard: np.ndarray, idx: np.ndarray | None = None) -> None:
        """Advance epsilon for the runs whose episode ended (`done`, whose indices `idx` a caller
        may pass); `heard`: runs that heard the verbal input during it (attention arms then keep
        epsilon at its minimum)."""
        hp = self.hp
        if idx is None:
            idx = done.nonzero()[0]
        eps = self.epsilon.take(idx)
        decayed = np.where(eps > hp.epsilon_floor, eps - hp.decay_rate / hp.episodes, hp.epsilon_min)
        self.epsilon[idx] = np.where(self.att.take(idx) & heard.take(idx), hp.epsilon_min, decayed)
        if self._any_smdp:  # only learned managers run options of their own
            self.option[idx] = -1


__all__ = ["ARMS", "Arm", "COLLECT", "EXPLORE", "Hyperparameters", "OPERATE", "TabularLearner", "epsilon_schedule"]
