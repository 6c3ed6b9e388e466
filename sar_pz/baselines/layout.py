"""Read an agent's own ``sar_pz/SAR-v0`` observation: which cell, how many information types held,
which victims saved, what was told about each cell.

The offsets come from the env's own builder (`sar_pz.observation.VectorLayout`, the table in
`sar_pz.env`), so this module never re-derives the layout: `ObsLayout.of(env)`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from sar_pz.world import MOVE_DELTAS


@dataclass(frozen=True)
class ObsLayout:
    rows: int
    cols: int
    blocks: Mapping[str, tuple[int, int]]  # block name -> (start, stop), as `VectorLayout.blocks`

    @classmethod
    def of(cls, env: Any) -> "ObsLayout":
        layout = env.unwrapped.layout
        return cls(layout.world.rows, layout.world.cols, dict(layout.blocks))

    @property
    def channels(self) -> bool:
        """Whether the three told-fact channels are present (a language mode other than none)."""
        return "told" in self.blocks

    @property
    def cells(self) -> int:
        return self.rows * self.cols

    @property
    def n_types(self) -> int:
        """K, the information types in the order."""
        return self.blocks["held"][1] - self.blocks["held"][0]

    def _block(self, obs: np.ndarray, name: str) -> np.ndarray:
        start, stop = self.blocks[name]
        return obs[start:stop]

    def cell(self, obs: np.ndarray) -> int:
        return int(np.argmax(self._block(obs, "cell")))

    def held(self, obs: np.ndarray) -> int:
        return int(round(float(self._block(obs, "held").sum())))

    def saved(self, obs: np.ndarray) -> int:
        bits = self._block(obs, "saved") > 0.5
        return int(sum(1 << v for v in np.flatnonzero(bits)))

    def learner_state(self, obs: np.ndarray) -> int:
        """``saved_mask * n_states + cell * (K + 1) + held``, the tabular learner's state."""
        return (self.saved(obs) * self.cells + self.cell(obs)) * (self.n_types + 1) + self.held(obs)

    def told(self, obs: np.ndarray, channel: int) -> np.ndarray:
        """Channel 0 hazard, 1 point of interest, 2 victim: the confidence told per cell."""
        if not self.channels:
            raise ValueError("this observation has no fact channels (language 'none')")
        start = self.blocks["told"][0] + channel * self.cells
        return obs[start:start + self.cells]

    def move_targets(self, cell: int) -> list[int]:
        """The cell each move (up, down, left, right) leads to (the same cell at the border)."""
        r, c = divmod(cell, self.cols)
        out = []
        for dr, dc in MOVE_DELTAS:
            nr, nc = r + dr, c + dc
            out.append(nr * self.cols + nc if 0 <= nr < self.rows and 0 <= nc < self.cols else cell)
        return out
