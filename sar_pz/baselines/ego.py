"""The robot's vector re-centred on the robot: the egocentric view the deep level arms read.

A robot's ``observation="vector"`` (`sar_pz.observation.VectorLayout`) places everything by
absolute cell: a one-hot of the robot's cell, then map-shaped blocks (the map's channels, the told
facts, the other robots). An MLP on that vector has to learn, for each of the map's cells apart,
that "the victim one cell left of me" means *left*; it fits the training maps and does not carry
to new ones (the dated report of 2026-12-22 measured behaviour cloning at 98% of the expert's
training actions and 0% success on the test maps). `Egocentric` is the usual remedy (Minigrid's
agent-centred view): it shifts every map-shaped block so that the robot's cell is the centre of a
``(2 rows - 1) x (2 cols - 1)`` canvas, adds a channel that is 1 off the map, and keeps the
non-spatial blocks (``held``, ``saved``) as they are. What lies at a given offset from the robot
is then one input, whichever cell the robot is in.

>>> import torch
>>> from sar_pz import levels
>>> envs = levels.vector_env("Rescue", 4, size=7)
>>> ego = Egocentric.of(envs)
>>> obs, _ = envs.reset(seed=0)
>>> ego(torch.from_numpy(obs)).shape == (4, ego.out_features)
True

`network(view, spec, n_actions, hidden)` is the MLP every deep level arm uses (PPO's actor and
critic, behaviour cloning), on the flat vector (``view="flat"``), on this view (``"ego"``) or,
for ``language="tokens"``, on `sar_pz.baselines.reader.Reader` (``"reader"``: the words grounded
per cell, then this view).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import torch
from torch import nn

GRID_BLOCKS = ("told", "others", "sensed", "map")  # blocks of whole map-shaped channels, re-centred
FLAT_BLOCKS = ("held", "saved")  # blocks kept as they are
VIEWS = ("flat", "ego", "reader")  # "reader": sar_pz.baselines.reader (language="tokens")


def spec_of(env: Any) -> dict[str, Any]:
    """``{"n_obs", "rows", "cols", "blocks"}`` of an env's vector layout (any form with a
    ``layout``: the native vector envs, ``SAR-v0``)."""
    layout = getattr(env, "layout", None) or env.unwrapped.layout
    return {"n_obs": int(layout.size), "rows": layout.world.rows, "cols": layout.world.cols,
            "blocks": {k: [int(a), int(b)] for k, (a, b) in layout.blocks.items()}}


class Egocentric(nn.Module):
    """Flat robot vectors ``(B, n)`` -> egocentric features ``(B, out_features)`` (see the module
    docstring). `blocks` is the layout's block table; a block this view cannot place is an error."""

    def __init__(self, rows: int, cols: int, blocks: Mapping[str, tuple[int, int]] | Mapping[str, list[int]]) -> None:
        super().__init__()
        C = rows * cols
        unknown = sorted(set(blocks) - {"cell", *GRID_BLOCKS, *FLAT_BLOCKS})
        if unknown:
            raise ValueError(f"the egocentric view cannot read the block(s) {', '.join(unknown)}")
        a, b = blocks["cell"]
        if b - a != C:
            raise ValueError(f"the cell block has {b - a} entries, not rows x cols = {C}")
        self.cell = (int(a), int(b))
        grid = []
        for name in GRID_BLOCKS:
            if name in blocks:
                a, b = blocks[name]
                if (b - a) % C:
                    raise ValueError(f"block {name!r} ({b - a} entries) is not whole channels of {C} cells")
                grid.extend(range(a, b))
        flat = [i for name in FLAT_BLOCKS if name in blocks for i in range(*blocks[name])]
        self.channels = len(grid) // C
        self.register_buffer("grid_index", torch.tensor(grid, dtype=torch.long), persistent=False)
        self.register_buffer("flat_index", torch.tensor(flat, dtype=torch.long), persistent=False)
        # source[p, q]: the cell shown at canvas position q when the robot is at cell p (C: off the map)
        H, W = 2 * rows - 1, 2 * cols - 1
        dr, dc = np.meshgrid(np.arange(H) - (rows - 1), np.arange(W) - (cols - 1), indexing="ij")
        pr, pc = np.divmod(np.arange(C), cols)
        r, c = pr[:, None] + dr.reshape(1, -1), pc[:, None] + dc.reshape(1, -1)
        inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        source = np.where(inside, r * cols + c, C)
        self.register_buffer("source", torch.from_numpy(source), persistent=False)
        self.register_buffer("off_map", torch.from_numpy((~inside).astype(np.float32)), persistent=False)
        self.canvas = H * W
        self.out_features = (self.channels + 1) * self.canvas + len(flat)

    @classmethod
    def of(cls, env: Any) -> "Egocentric":
        spec = spec_of(env)
        return cls(spec["rows"], spec["cols"], spec["blocks"])

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        B = obs.shape[0]
        at = obs[:, self.cell[0]:self.cell[1]].argmax(1)
        grid = obs[:, self.grid_index].reshape(B, self.channels, -1)
        grid = nn.functional.pad(grid, (0, 1))  # a zero column for the cells off the map
        source = self.source[at].unsqueeze(1).expand(B, self.channels, self.canvas)
        view = torch.gather(grid, 2, source).reshape(B, -1)
        return torch.cat([view, self.off_map[at], obs[:, self.flat_index]], 1)


def _layer(i: int, o: int, std: float = float(np.sqrt(2))) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


def network(view: str, spec: Mapping[str, Any], n_out: int, hidden: int = 64, out_std: float = 0.01) -> nn.Sequential:
    """The MLP of the deep level arms: [the egocentric view,] Linear-Tanh-Linear-Tanh-Linear with
    orthogonal init (CleanRL's), `n_out` outputs (logits, or 1 for a critic with ``out_std=1``).
    `spec` is `spec_of`'s dict; with ``view="flat"`` only its ``"n_obs"`` is read."""
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(map(repr, VIEWS))}, got {view!r}")
    head: list[nn.Module] = []
    if view == "ego":
        ego = Egocentric(spec["rows"], spec["cols"], spec["blocks"])
        head, n_in = [ego], ego.out_features
    elif view == "reader":
        from sar_pz.baselines.reader import Reader

        reader = Reader(spec)
        head, n_in = [reader], reader.out_features
    else:
        n_in = int(spec["n_obs"])
    return nn.Sequential(*head, _layer(n_in, hidden), nn.Tanh(), _layer(hidden, hidden), nn.Tanh(),
                         _layer(hidden, n_out, out_std))
