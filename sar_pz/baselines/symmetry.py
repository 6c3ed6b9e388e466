"""The eight symmetries of a square map (rotations and reflections), acting on robot vectors and
actions: the data augmentation of behaviour cloning.

A level's dynamics do not change when the whole map is rotated or mirrored: moves at the border
still stay put, and collecting or saving does not depend on direction. So an expert step
``(obs, action, mask)`` seen on one map is also a correct step on the map's seven images, with the
moves renamed (a quarter turn makes *up* into *right*). `Dihedral` holds, for each of the eight,
the index permutation of the vector (every map-shaped block of `sar_pz.observation.VectorLayout`
moved cell by cell; ``held`` and ``saved`` unchanged) and of the 14 actions. A block it does not
know is an error, not left unmoved: the words of ``language="tokens"`` among them, since an
informant's "just north of the bank" or "row 2, column 5" does not turn with the map.

>>> import numpy as np
>>> d = Dihedral(3, 3, {"cell": [0, 9], "held": [9, 10]})
>>> obs = np.zeros(10, np.float32); obs[0] = 1  # the robot in the top-left corner
>>> int(d.apply_obs(obs[None], np.array([1]))[0, :9].argmax())  # a quarter turn clockwise: top-right
2
>>> [int(a) for a in d.actions[1, :4]]  # up, down, left, right become right, left, up, down
[3, 2, 0, 1]
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from sar_pz.baselines.ego import FLAT_BLOCKS, GRID_BLOCKS as MAP_BLOCKS
from sar_pz.world import MOVE_DELTAS, N_ACTIONS

GRID_BLOCKS = ("cell", *MAP_BLOCKS)  # whole channels of C cells each: the robot's cell and the view's blocks
KEPT_BLOCKS = FLAT_BLOCKS  # nothing spatial in them


def _maps(n: int) -> list:
    """The eight maps of cell (r, c) on an n x n grid; the first is the identity, the second a
    quarter turn clockwise."""
    m = n - 1
    return [lambda r, c: (r, c), lambda r, c: (c, m - r), lambda r, c: (m - r, m - c), lambda r, c: (m - c, r),
            lambda r, c: (r, m - c), lambda r, c: (m - r, c), lambda r, c: (c, r), lambda r, c: (m - c, m - r)]


class Dihedral:
    """The eight symmetries of a ``rows x rows`` map on vectors of the layout `blocks` (see the
    module docstring): ``obs_index[k]`` (8, n_obs) with ``new[j] = old[obs_index[k, j]]``, and
    ``actions[k]`` (8, 14), the name of action ``a`` in image ``k``."""

    def __init__(self, rows: int, cols: int, blocks: Mapping[str, Sequence[int]]) -> None:
        if rows != cols:
            raise ValueError(f"a {rows} x {cols} map has no quarter turns: the symmetries need a square map")
        C = rows * cols
        unknown = sorted(set(blocks) - {*GRID_BLOCKS, *KEPT_BLOCKS})
        if unknown:
            raise ValueError(f"the map's symmetries cannot move the block(s) {', '.join(unknown)} "
                             "(behaviour cloning: augment=False, --no-augment)")
        n_obs = max(int(b) for _, b in blocks.values())
        maps = _maps(rows)
        self.obs_index = np.tile(np.arange(n_obs), (8, 1))
        self.actions = np.tile(np.arange(N_ACTIONS), (8, 1))
        for k, f in enumerate(maps):
            for name in GRID_BLOCKS:
                if name not in blocks:
                    continue
                a, b = map(int, blocks[name])
                for channel in range(a, b, C):
                    for p in range(C):
                        r, c = f(*divmod(p, cols))
                        self.obs_index[k, channel + r * cols + c] = channel + p
            centre = rows // 2
            for move, (dr, dc) in enumerate(MOVE_DELTAS):
                r0, c0 = f(centre, centre)
                r1, c1 = f(centre + dr, centre + dc)
                self.actions[k, move] = MOVE_DELTAS.index((r1 - r0, c1 - c0))
        self.inverse_actions = np.argsort(self.actions, axis=1)

    def apply_obs(self, obs: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Each row of `obs` (B, n_obs) in its image ``k[i]``."""
        return np.take_along_axis(obs, self.obs_index[k], axis=1)

    def apply_actions(self, actions: np.ndarray, k: np.ndarray) -> np.ndarray:
        return self.actions[k, actions]

    def apply_masks(self, masks: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Action masks (B, 14): ``new[:, a'] = old[:, a]`` where a' is a's name in the image."""
        return np.take_along_axis(masks, self.inverse_actions[k], axis=1)
