"""The README's Python examples run as written (the SB3 one with a tiny budget)."""

import re
from pathlib import Path

import pytest

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_the_readme_has_examples():
    assert len(BLOCKS) >= 4


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_example_runs(index):
    code = BLOCKS[index].replace(".learn(20_000)", ".learn(64)")
    exec(compile(code, f"README example {index}", "exec"), {"__name__": f"readme_{index}"})
