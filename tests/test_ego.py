"""`sar_pz.baselines.ego`: the egocentric view re-centres every map-shaped block on the robot,
so the same surroundings give the same features wherever the robot stands."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from sar_pz import levels  # noqa: E402
from sar_pz.baselines.ego import Egocentric, network, spec_of  # noqa: E402


def _view(spec: dict) -> Egocentric:
    return Egocentric(spec["rows"], spec["cols"], spec["blocks"])


def test_the_robots_cell_is_the_centre_and_off_map_is_marked() -> None:
    envs = levels.vector_env("Ordered", 16, size=7)
    spec = spec_of(envs)
    ego = _view(spec)
    obs, _ = envs.reset(seed=3)
    feats = ego(torch.from_numpy(obs)).numpy()
    R, C = spec["rows"], spec["cols"]
    H, W = 2 * R - 1, 2 * C - 1
    a, b = spec["blocks"]["map"]
    for i in range(len(obs)):
        cell = int(obs[i, slice(*spec["blocks"]["cell"])].argmax())
        r, c = divmod(cell, C)
        canvas = feats[i, :ego.channels * H * W].reshape(ego.channels, H, W)
        grid = obs[i, a:b].reshape(-1, R, C)
        # the map block's channels are the view's last channels; the map sits at (R-1-r, C-1-c)
        shown = canvas[-grid.shape[0]:, R - 1 - r:2 * R - 1 - r, C - 1 - c:2 * C - 1 - c]
        np.testing.assert_array_equal(shown, grid)
        off = feats[i, ego.channels * H * W:(ego.channels + 1) * H * W].reshape(H, W)
        assert off.sum() == H * W - R * C and off[R - 1, C - 1] == 0
        held = slice(*spec["blocks"]["held"])
        np.testing.assert_array_equal(feats[i, -(held.stop - held.start) - 1:-1], obs[i, held])


def test_shifting_the_robot_and_the_map_together_leaves_the_view_unchanged() -> None:
    envs = levels.vector_env("Collect", 1, size=7)
    spec = spec_of(envs)
    ego = _view(spec)
    obs, _ = envs.reset(seed=0)
    R, C = spec["rows"], spec["cols"]
    a, b = spec["blocks"]["map"]
    one = np.zeros_like(obs[0])
    one[slice(*spec["blocks"]["cell"])][2 * C + 2] = 1  # robot at (2, 2), a victim at (3, 4), X at (1, 1)
    grid = np.zeros(((b - a) // (R * C), R, C), np.float32)
    grid[1, 3, 4] = 1
    grid[2, 1, 1] = 1
    one[a:b] = grid.reshape(-1)
    two = np.zeros_like(one)
    two[slice(*spec["blocks"]["cell"])][3 * C + 3] = 1  # everything one cell down and right
    two[a:b] = np.roll(grid, (1, 1), axis=(1, 2)).reshape(-1)
    f1, f2 = ego(torch.from_numpy(np.stack([one, two]))).numpy()
    ch = ego.channels * (2 * R - 1) * (2 * C - 1)
    np.testing.assert_array_equal(f1[:ch], f2[:ch])  # the map channels; only the off-map border moves
    assert not np.array_equal(f1[ch:], f2[ch:])


def test_blocks_it_cannot_place_are_refused() -> None:
    spec = spec_of(levels.vector_env("Rescue", 1, size=7))
    with pytest.raises(ValueError, match="cannot read the block"):
        Egocentric(spec["rows"], spec["cols"], {**spec["blocks"], "utterance": [0, 4]})
    with pytest.raises(ValueError, match="view must be one of"):
        network("cnn", spec, 14)


def test_the_network_takes_the_env_vectors_of_both_views() -> None:
    envs = levels.vector_env("Hazards", 4, size=10)
    spec = spec_of(envs)
    obs, _ = envs.reset(seed=1)
    for view in ("flat", "ego"):
        net = network(view, spec, 14, hidden=32)
        assert net(torch.from_numpy(obs)).shape == (4, 14)


def _image(sc, f):
    """The scenario `sc` with every cell moved by the map `f` (what the language-free vector shows)."""
    import dataclasses

    cell = lambda p: tuple(f(*p))  # noqa: E731
    return dataclasses.replace(
        sc, starts=tuple(cell(p) for p in sc.starts), ditches=frozenset(cell(p) for p in sc.ditches),
        victims=tuple(cell(p) for p in sc.victims), info_points={t: cell(p) for t, p in sc.info_points.items()},
        landmarks={k: dataclasses.replace(v, cell=cell(v.cell)) for k, v in sc.landmarks.items()},
        hazards=tuple(dataclasses.replace(h, cell=cell(h.cell)) for h in sc.hazards),
        safe_places=tuple(dataclasses.replace(s, cell=cell(s.cell)) for s in sc.safe_places))


@pytest.mark.parametrize("k", range(8))
def test_each_symmetry_maps_an_expert_episode_onto_the_mirrored_maps_episode(k: int) -> None:
    from sar_pz.baselines.symmetry import Dihedral, _maps
    from sar_pz.single_agent import SAREnv

    sc = levels.get("Ordered").scenario(7, map_seed=11)
    env, img = SAREnv(scenario=sc, expert_advice=True), SAREnv(scenario=_image(sc, _maps(7)[k]))
    d = Dihedral(7, 7, {n: list(b) for n, b in env.layout.blocks.items()})
    obs, info = env.reset(seed=0)
    o2, info2 = img.reset(seed=0)
    K = np.array([k])
    done = False
    while not done:
        np.testing.assert_array_equal(d.apply_obs(obs[None], K)[0], o2)
        np.testing.assert_array_equal(d.apply_masks(info["action_mask"][None], K)[0], info2["action_mask"])
        a = int(info["expert_action"])
        obs, r, term, trunc, info = env.step(a)
        o2, r2, term2, trunc2, info2 = img.step(int(d.apply_actions(np.array([a]), K)[0]))
        assert (r, term, trunc) == (r2, term2, trunc2)
        done = term or trunc
    assert term and r > 0  # the expert's episode, and its image, end in the rescue


def test_symmetries_refuse_blocks_they_cannot_move() -> None:
    from sar_pz.baselines.symmetry import Dihedral

    with pytest.raises(ValueError, match="cannot move the block"):
        Dihedral(3, 3, {"cell": [0, 9], "utterance": [9, 41]})  # "north of the bank" does not turn
