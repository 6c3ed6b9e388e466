"""The strategic decision engine (the manager): which option runs, EXPLORE, COLLECT or OPERATE.

* `rule_options`: the paper's rule-based switching, compiled into a table over learner states:
  COLLECT on the next information point, OPERATE on an unsaved victim once every type is held,
  EXPLORE everywhere else.
* `option_ends`: where an option hands control back to a learned (SMDP) manager: EXPLORE ends on
  any information point or victim cell, COLLECT and OPERATE after one step.

Options own slices of the 14 primitive actions: EXPLORE 0-3, COLLECT 4-9, OPERATE 10-13.
"""

from __future__ import annotations

import numpy as np

from sar_pz.world import World

EXPLORE, COLLECT, OPERATE = 0, 1, 2
OPTION_ACTIONS = ((0, 4), (4, 10), (10, 14))  # [start, stop) of each option's primitive actions
OPTION_MASK = np.zeros((3, 14), bool)
for _o, (_a, _b) in enumerate(OPTION_ACTIONS):
    OPTION_MASK[_o, _a:_b] = True


def _cells_and_masks(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n_masks = 1 << world.n_victims
    x = np.arange(n_masks * world.n_states)
    mask, s = np.divmod(x, world.n_states)
    cell, held = np.divmod(s, world.n_held)
    return mask, cell, held


def rule_options(world: World) -> np.ndarray:
    """The paper's manager as a table: option of every learner state."""
    sc = world.scenario
    mask, cell, held = _cells_and_masks(world)
    K = world.n_held - 1
    option = np.full(mask.shape, EXPLORE, np.int64)
    for k, kind in enumerate(sc.info_order):
        r, c = sc.info_points[kind]
        option[(held == k) & (cell == r * world.cols + c)] = COLLECT
    for v, (r, c) in enumerate(sc.victims):
        option[(held == K) & (cell == r * world.cols + c) & ((mask >> v) & 1 == 0)] = OPERATE
    return option


def option_ends(world: World) -> np.ndarray:
    """(learner state, option) -> True where that option terminates on arriving in the state."""
    sc = world.scenario
    _, cell, _ = _cells_and_masks(world)
    special = np.zeros(world.n_cells, bool)
    for r, c in list(sc.info_points.values()) + list(sc.victims):
        special[r * world.cols + c] = True
    ends = np.ones((cell.size, 3), bool)
    ends[:, EXPLORE] = special[cell]
    return ends
