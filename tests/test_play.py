"""sar-pz play: a person's typed words reach the robot, are grounded, and change what it does."""

import io
import subprocess
import sys

import pytest

from sar_pz.language import make_extractor
from sar_pz.play import play


@pytest.fixture(scope="module")
def extractor():
    return make_extractor("embedded", knowledge="paper")


def session(lines, extractor, **kw):
    out = io.StringIO()
    report = play("paper", stdin=io.StringIO("".join(l + "\n" for l in lines)), stdout=out, extractor=extractor,
                  episodes=1500, **kw)
    return report, out.getvalue()


def test_silence_then_quit(extractor):
    report, text = session(["", "", "quit"], extractor)
    assert report.quit and report.said == [] and len(report.actions) == 3
    assert "you are informant_2" in text and "quit:" in text


def test_typed_warning_is_grounded_and_the_robot_avoids_it(extractor):
    # Without the seat's words the robot has learnt the short way through (5,6), (3,6), (2,5).
    deaf, _ = session([""] * 60, extractor)
    assert deaf.success and deaf.collisions == 3
    words = "There is a fire at the train station, the bakery and the petrol station."
    told, text = session([words] + [""] * 60, extractor)
    assert told.said == [words]
    assert "robot grounded: hazard at train station, hazard at bakery, hazard at petrol station" in text
    assert told.success and told.collisions == 0 and len(told.actions) == 26


def test_end_of_input_ends_the_session(extractor):
    report, _ = session(["fire at the bank"], extractor)
    assert report.quit and report.said == ["fire at the bank"]


def test_bad_seat_is_a_clear_error(extractor):
    with pytest.raises(ValueError, match="--seat must be in 0..2"):
        session([], extractor, seat=7)


def test_cli_reads_piped_input():
    res = subprocess.run([sys.executable, "-m", "sar_pz.cli", "play", "--seat", "9"], input="quit\n",
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "--seat must be in 0..2" in res.stderr
