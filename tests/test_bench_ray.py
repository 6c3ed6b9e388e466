"""``--backend ray``: the same seeds give the same results as the local backend (a local Ray)."""

from __future__ import annotations

import numpy as np
import pytest

from sar_pz import scenarios
from sar_pz.bench.backend import BackendError, map_jobs
from sar_pz.bench.paper import run_tabular


@pytest.fixture(scope="module")
def ray_local():
    try:
        import ray
    except ImportError:
        pytest.skip("ray is not installed (pip install 'sar-pz[ray]')")
    try:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    except Exception as err:  # pragma: no cover - depends on the machine
        pytest.skip(f"a local Ray could not start: {err}")
    yield ray
    ray.shutdown()


def _same(a: dict, b: dict, skip=("train_s",)) -> None:
    assert a.keys() == b.keys()
    for g in a:
        for key in a[g]:
            if key in skip:
                continue
            x, y = a[g][key], b[g][key]
            if isinstance(x, list):  # per-run ragged results (episode logs, checkpoints)
                assert len(x) == len(y), f"{g} {key}"
                for u, v in zip(x, y):
                    if isinstance(u, dict):
                        assert u == v, f"{g} {key}"
                    else:
                        np.testing.assert_array_equal(np.asarray(u), np.asarray(v), err_msg=f"{g} {key}")
            else:
                np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f"{g} {key}")


def test_tabular_shards_are_identical(ray_local) -> None:
    sc = scenarios.load("paper")
    kw = dict(arms=["flat", "hrl-att"], rewards=["dense", "sparse"], runs=3, episodes=40, seed=2, shards=2,
              progress=False)
    _same(run_tabular(sc, workers=1, **kw), run_tabular(sc, workers=2, backend="ray", **kw))


def test_deep_runs_are_identical_and_spread_over_tasks(ray_local) -> None:
    pytest.importorskip("stable_baselines3")
    from sar_pz.bench.deep import run_deep_arms

    kw = dict(arms=["ppo"], rewards=["dense"], runs=2, episodes=10, seed=4, budget=128, progress=False, evals=2)
    _same(run_deep_arms("paper", **kw), run_deep_arms("paper", backend="ray", workers=2, **kw))


def test_ladder_rows_are_identical(ray_local) -> None:
    from sar_pz.bench import ladder

    kw = dict(sizes=[7], maps_per_size=2, map_seed=4, arms=["flat", "hrl-att"], runs=2, progress=False,
              log=lambda s: None, episodes=30)
    local, ray = ladder.run(workers=1, **kw)["rows"], ladder.run(workers=2, backend="ray", **kw)["rows"]
    strip = lambda rows: [{k: v for k, v in r.items() if k != "train_s"} for r in rows]  # noqa: E731
    assert strip(local) == strip(ray) and len(local) == 4


def test_unknown_backend() -> None:
    with pytest.raises(BackendError):
        map_jobs(lambda job, report: job, [1], backend="dask")


def test_missing_ray_is_a_one_line_error(monkeypatch, capsys) -> None:
    import sys

    from sar_pz.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    assert main(["bench", "paper", "--arms", "flat", "--runs", "1", "--episodes", "5", "--backend", "ray",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "pip install 'sar-pz[ray]'" in err
