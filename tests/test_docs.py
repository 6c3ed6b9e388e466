"""The README and the docs say only what is true: every Python block runs, every command they
show parses with the real CLI (every option exists), every ``pip install`` extra and ``make``
target exists, and the README's environment card matches the env's spaces."""

from __future__ import annotations

import importlib.util
import re
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.M | re.S)


def blocks(lang: str) -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for m in FENCE.finditer(page.read_text()):
            if m.group(1) == lang:
                out.append((f"{page.relative_to(ROOT)}:{page.read_text()[:m.start()].count(chr(10)) + 1}", m.group(2)))
    return out


def commands() -> list[tuple[str, str]]:
    """Shell lines of ``bash``/``console`` blocks, and inline ```sar-pz ...``` spans."""
    out = []
    for where, text in blocks("bash") + blocks("console"):
        for line in text.splitlines():
            line = line.split(" #")[0].strip().removeprefix("$ ")
            if line and not line.startswith("#"):
                out.append((where, line))
    for page in PAGES:
        for span in re.findall(r"`(sar-pz [^`]+)`", page.read_text()):
            out.append((str(page.relative_to(ROOT)), span))
    return out


def test_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200


BENCHMARL_PYTHON = ROOT / ".venv-benchmarl" / "bin" / "python"  # the benchmarl extra's own venv (make setup-benchmarl)


def uses_benchmarl(code: str) -> bool:
    """Whether a Python block imports BenchMARL (its test id ends in ``-benchmarl``)."""
    return re.search(r"^\s*(from|import) benchmarl", code, re.M) is not None


def python_for(code: str) -> str:
    """The interpreter of a block: the benchmarl extra's venv for BenchMARL blocks (that extra
    cannot share the suite's venv: docs/installation.md), the suite's own for the others."""
    if uses_benchmarl(code) and importlib.util.find_spec("benchmarl") is None:
        if not BENCHMARL_PYTHON.exists():
            pytest.skip("a BenchMARL block: make setup-benchmarl builds the venv it runs in")
        return str(BENCHMARL_PYTHON)
    return sys.executable


@pytest.mark.parametrize("where, code", blocks("python"),
                         ids=[f"{w}-benchmarl" if uses_benchmarl(c) else w for w, c in blocks("python")])
def test_python_blocks_run(where, code, tmp_path):
    res = subprocess.run([python_for(code), "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={"HF_HUB_OFFLINE": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
                              "PYTHONPATH": str(ROOT)})  # this checkout's sar_pz, as test_minilm runs it
    assert res.returncode == 0, f"{where}:\n{res.stderr[-2000:]}"


def test_marl_page_opens_with_the_benchmarl_recipe():
    """The MARL page's first recipe trains MAPPO through BenchMARL, in a Python block that
    `test_python_blocks_run` runs (in the benchmarl venv: ``make test-benchmarl``)."""
    text = (ROOT / "docs" / "marl.md").read_text()
    first = re.search(r"^## (.+)$", text, re.M)
    assert first and first.group(1) == "Train MAPPO on sar-pz with BenchMARL"
    section = text[first.end():].split("\n## ", 1)[0]
    code = next(m.group(2) for m in FENCE.finditer(section) if m.group(1) == "python")
    assert uses_benchmarl(code) and "MappoConfig" in code and "experiment.run()" in code


def _extras() -> set[str]:
    return set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])


def _targets() -> set[str]:
    return set(re.findall(r"^([\w-]+):", (ROOT / "Makefile").read_text(), re.M))


def check_command(line: str) -> None:
    from sar_pz.cli import build_parser

    words = shlex.split(line)
    if words[0] == "sar-pz":
        if "--help" not in words and "-h" not in words:
            build_parser().parse_args(words[1:])  # raises UsageError on an unknown command or option
    elif words[:2] == ["pip", "install"]:
        for w in words[2:]:
            m = re.fullmatch(r"sar-pz\[([\w,]+)\]", w)
            if m:
                assert set(m.group(1).split(",")) <= _extras(), w
    elif words[0] == "make":
        assert set(words[1:]) <= _targets(), line
    elif words[0] == "python":
        if words[1] == "-m":
            assert words[2] == "pytest" or __import__("importlib.util").util.find_spec(words[2]), line
        else:
            assert (ROOT / words[1]).is_file(), line
    else:
        raise AssertionError(f"a command the docs test cannot check: {line!r}")


@pytest.mark.parametrize("where, line", commands())
def test_commands_exist(where, line):
    check_command(line)


def test_readme_card_matches_the_env():
    import gymnasium as gym

    from sar_pz import sar_v0

    text = (ROOT / "README.md").read_text()
    env = sar_v0.env()
    env.reset(seed=0)
    assert f"agents = {env.agents}" in text and env.action_space("robot_0").n == 14
    for language, n in (("none", 53), ("oracle", 200)):
        vec = sar_v0.scripted_env(observation="vector", language=language)
        vec.reset(seed=0)
        assert vec.observation_space("robot_0")["observation"].shape == (n,)
        assert gym.make("sar_pz/SAR-v0", language=language).observation_space.shape == (n,)
        assert f"({n},)" in text
