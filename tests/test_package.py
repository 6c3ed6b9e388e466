"""The distribution as a stranger gets it: ``python -m build`` makes an sdist and a wheel that pass
``twine check``; the wheel claims only the project's own import names and carries every data file
the code reads; installed into fresh venvs outside the repository, the core alone runs the
environment without torch, ``[language]`` runs ``sar-pz demo`` from an empty folder, and
``[benchmarl]`` (which cannot share a venv with ``interop``) runs the BenchMARL recipe.

The venvs install from the package index (pip's cache makes a second run quick); torch is
installed first, as the README says, so that pip takes the CPU build. Those two tests take minutes:
they are marked ``package`` and run by ``make test-package`` (and in CI), not by ``make test``."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TORCH = "torch==2.13.0"


def run(cmd: list[str], cwd: Path, timeout: float = 900, check: bool = True) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("VIRTUAL_ENV", "PYTHON"))}
    env.update(HF_HUB_OFFLINE="1", PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1")
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    if check and res.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} exited {res.returncode}:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}")
    return res


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    run([sys.executable, "-m", "build", "--outdir", str(out), str(ROOT)], cwd=out)
    return out


def wheel_of(dist: Path) -> Path:
    (whl,) = dist.glob("*.whl")
    return whl


def venv(where: Path) -> Path:
    run([sys.executable, "-m", "venv", str(where)], cwd=where.parent)
    return where / "bin" / "python"


def test_sdist_and_wheel_pass_twine_check(dist):
    assert len(list(dist.glob("*.tar.gz"))) == 1
    res = run([sys.executable, "-m", "twine", "check", "--strict", *map(str, dist.iterdir())], cwd=dist)
    assert res.stdout.count("PASSED") == 2


def test_wheel_claims_only_its_own_names_and_carries_its_data(dist):
    names = zipfile.ZipFile(wheel_of(dist)).namelist()
    assert {n.split("/")[0] for n in names if not n.startswith("sar_pz-")} == {"sar_pz", "informants"}
    # every data file the code reads
    for needed in ("sar_pz/scenarios/paper.json", "sar_pz/language/data/category_head.npz",
                   "sar_pz/language/data/category_head.json", "sar_pz/language/data/mentions.npz",
                   "sar_pz/language/data/mentions.json", "sar_pz/language/data/IDRISI-ATTRIBUTION.md",
                   "sar_pz/baselines/hyperparams.yml",
                   "sar_pz/bench/data/real/messages.jsonl", "sar_pz/bench/data/town.json"):
        assert needed in names, needed
    # the hyperparameters are the repository's file (the package holds a link to it)
    packed = zipfile.ZipFile(wheel_of(dist)).read("sar_pz/baselines/hyperparams.yml")
    assert packed == (ROOT / "baselines" / "hyperparams.yml").read_bytes()


CORE_SCRIPT = r"""
import importlib.util, sys
import gymnasium, pettingzoo
import sar_pz
from sar_pz import sar_v0
from sar_pz.extras import MissingExtra

assert sar_pz.__version__ == "{version}", sar_pz.__version__
env = sar_v0.env()
env.reset(seed=0)
for agent in env.agent_iter(max_iter=60):
    obs, r, term, trunc, info = env.last()
    env.step(None if term or trunc else (env.action_space(agent).sample() if agent.startswith("robot") else ""))
for language in ("none", "oracle"):
    for make in (sar_v0.scripted_env, sar_v0.scripted_parallel_env):
        e = make(language=language, render_mode="ansi")
        e.reset(seed=1)
    e = sar_v0.scripted_env(language=language, render_mode="ansi")
    e.reset(seed=0)
    assert "robot" in e.render()
    g = gymnasium.make("sar_pz/SAR-v0", language=language)
    g.reset(seed=0)
    g.step(g.action_space.sample())
pettingzoo.make("parallel", "sar_pz/SAR-scripted-v0").reset(seed=0)
try:
    sar_v0.scripted_env(language="embedded").reset(seed=0)
except MissingExtra as err:
    assert "pip install 'sar-pz[language]'" in str(err), err
else:
    raise AssertionError("language='embedded' ran without the language extra")
try:
    sar_v0.scripted_env(observation="vector", language="tokens")
except MissingExtra as err:
    assert "pip install 'sar-pz[language]'" in str(err), err
else:
    raise AssertionError("language='tokens' ran without the language extra")
assert importlib.util.find_spec("torch") is None
assert not [m for m in sys.modules if m.split(".")[0] in ("torch", "chromadb", "langchain_core")]
print("core ok")
"""


@pytest.mark.package
def test_core_install_runs_the_environment_without_torch(dist, tmp_path):
    py = venv(tmp_path / "core")
    run([str(py), "-m", "pip", "install", "--quiet", str(wheel_of(dist))], cwd=tmp_path)
    run([str(py), "-m", "pip", "check"], cwd=tmp_path)
    from sar_pz import __version__

    work = tmp_path / "empty"
    work.mkdir()
    assert "core ok" in run([str(py), "-c", CORE_SCRIPT.replace("{version}", __version__)], cwd=work).stdout
    cli = tmp_path / "core" / "bin" / "sar-pz"
    assert run([str(cli), "validate", "paper"], cwd=work).stdout.startswith("ok: paper")
    for cmd in (["demo", "--episodes", "1"], ["bench", "paper", "--quick"], ["extract", "a fire at the bank"]):
        res = run([str(cli), *cmd], cwd=work, check=False)
        assert res.returncode == 2, (cmd, res.stdout, res.stderr)
        err = res.stderr.strip().splitlines()
        assert len(err) == 1 and "pip install 'sar-pz[" in err[0] and "Traceback" not in res.stderr, res.stderr


@pytest.mark.package
def test_language_install_runs_the_demo_from_an_empty_folder(dist, tmp_path):
    py = venv(tmp_path / "language")
    run([str(py), "-m", "pip", "install", "--quiet", TORCH], cwd=tmp_path)
    run([str(py), "-m", "pip", "install", "--quiet", f"{wheel_of(dist)}[language]"], cwd=tmp_path)
    run([str(py), "-m", "pip", "check"], cwd=tmp_path)
    work = tmp_path / "empty"
    work.mkdir()
    res = run([str(tmp_path / "language" / "bin" / "sar-pz"), "demo", "--episodes", "300"], cwd=work)
    assert "grounded: hazard" in res.stdout and "hrl-att" in res.stdout
    assert "pip install 'sar-pz[plots]'" in res.stdout  # no pictures without the plots extra, and it says so
    assert (work / "out" / "demo" / "hrl-att.npz").exists()
    # with the benchmarks' extra too, the benchmarks run from the wheel, outside the repository
    run([str(py), "-m", "pip", "install", "--quiet", f"{wheel_of(dist)}[language,bench]"], cwd=tmp_path)
    run([str(py), "-m", "pip", "check"], cwd=tmp_path)
    cli = str(tmp_path / "language" / "bin" / "sar-pz")
    for cmd in (["bench", "paper", "--quick", "--no-progress", "--json", "paper.json"],
                ["bench", "extraction", "--quick", "--set", "synthetic"],
                ["bench", "fuzz", "--n", "200"],
                ["bench", "explore", "--episodes", "500"],
                ["bench", "trust", "--quick", "--workers", "1"]):
        res = run([cli, *cmd], cwd=work)
        assert "Traceback" not in res.stderr, (cmd, res.stderr)
    assert '"meta"' in (work / "paper.json").read_text()


@pytest.mark.package
@pytest.mark.benchmarl
def test_benchmarl_install_runs_the_docs_recipe(dist, tmp_path):
    """``sar-pz[benchmarl]`` in a fresh venv (torch first) resolves beside torch 2.13.0 with no broken
    requirement, keeps that torch, and runs the MARL page's BenchMARL recipe and ``bench marl --quick``
    from an empty folder, BenchMARL unchanged."""
    import re

    py = venv(tmp_path / "benchmarl")
    run([str(py), "-m", "pip", "install", "--quiet", TORCH], cwd=tmp_path)
    run([str(py), "-m", "pip", "install", "--quiet", f"{wheel_of(dist)}[benchmarl]"], cwd=tmp_path)
    run([str(py), "-m", "pip", "check"], cwd=tmp_path)
    res = run([str(py), "-c", "import torch, torchrl, benchmarl; print(torch.__version__, torchrl.__version__, "
                              "benchmarl.__version__)"], cwd=tmp_path)
    assert res.stdout.split()[0].startswith("2.13.0") and res.stdout.split()[1:] == ["0.11.1", "1.5.2"]
    page = (ROOT / "docs" / "marl.md").read_text()
    recipe = re.search(r"## Train MAPPO on sar-pz with BenchMARL.*?```python\n(.*?)```", page, re.S).group(1)
    work = tmp_path / "empty"
    work.mkdir()
    assert "frames" in run([str(py), "-c", recipe], cwd=work).stdout
    res = run([str(tmp_path / "benchmarl" / "bin" / "sar-pz"), "bench", "marl", "--quick", "--no-progress"], cwd=work)
    assert "| RESCUE_2 | mappo | 1 |" in res.stdout
