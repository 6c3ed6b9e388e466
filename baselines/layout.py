"""Where things are in a ``sar_pz/SAR-v0`` observation, so an agent can read its own input.

The layout is SAR-v0's (see `sar_pz.single_agent`): the robot's cell one-hot, the information
types held, the victims saved, then (with a language mode) three channels per cell: hazard,
point of interest, victim. `ObsLayout.of(env)` takes it from the env's scenario.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sar_pz.world import MOVE_DELTAS


@dataclass(frozen=True)
class ObsLayout:
    rows: int
    cols: int
    n_types: int  # K: information types in the order
    n_victims: int
    channels: bool  # the three told-fact channels are present

    @classmethod
    def of(cls, env: Any) -> "ObsLayout":
        u = env.unwrapped
        sc = u.scenario
        return cls(sc.rows, sc.cols, len(sc.info_order), len(sc.victims), u.language != "none")

    @property
    def cells(self) -> int:
        return self.rows * self.cols

    @property
    def head(self) -> int:
        return self.cells + self.n_types + self.n_victims

    def cell(self, obs: np.ndarray) -> int:
        return int(np.argmax(obs[: self.cells]))

    def held(self, obs: np.ndarray) -> int:
        return int(round(float(obs[self.cells:self.cells + self.n_types].sum())))

    def saved(self, obs: np.ndarray) -> int:
        bits = obs[self.cells + self.n_types:self.head] > 0.5
        return int(sum(1 << v for v in np.flatnonzero(bits)))

    def learner_state(self, obs: np.ndarray) -> int:
        """``saved_mask * n_states + cell * (K + 1) + held``, the tabular learner's state."""
        n_states = self.cells * (self.n_types + 1)
        return self.saved(obs) * n_states + self.cell(obs) * (self.n_types + 1) + self.held(obs)

    def told(self, obs: np.ndarray, channel: int) -> np.ndarray:
        """Channel 0 hazard, 1 point of interest, 2 victim: the confidence told per cell."""
        if not self.channels:
            raise ValueError("this observation has no fact channels (language 'none')")
        start = self.head + channel * self.cells
        return obs[start:start + self.cells]

    def move_targets(self, cell: int) -> list[int]:
        """The cell each move (up, down, left, right) leads to (the same cell at the border)."""
        r, c = divmod(cell, self.cols)
        out = []
        for dr, dc in MOVE_DELTAS:
            nr, nc = r + dr, c + dc
            out.append(nr * self.cols + nc if 0 <= nr < self.rows and 0 <= nc < self.cols else cell)
        return out
