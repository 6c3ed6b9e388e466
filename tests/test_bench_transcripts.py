"""`sar-pz bench paper --transcripts DIR`: the people's lines of served sessions replace their
seats' scripted answers, one condition per transcript, in the same table."""

import json

import pytest

from sar_pz.bench.paper import run
from sar_pz.serve.transcripts import TranscriptWriter

FIRE = "There is a fire at the train station."


def served_transcript(directory, session, lines, seats=("informant_2",)):
    """A transcript as sar-pz serve writes it (the writer the server uses)."""
    writer = TranscriptWriter(directory, session)
    for step, speaker, text, human in lines:
        writer.write({"step": step, "speaker": speaker, "text": text, "asked_by": ["robot_0"], "grounded": [],
                      "latency_s": 1.5, "t": 2.0, "human": human})
    writer.close({"outcome": "all victims saved", "route": [[4, 1]], "collisions": 0, "cycles": 1,
                  "session": session, "scenario": "paper", "seats": list(seats), "t": 3.0})


def test_people_lines_replace_the_scripted_answers(tmp_path):
    served_transcript(tmp_path, "s1", [(13, "informant_2", FIRE, True)])
    served_transcript(tmp_path, "s2", [], seats=("informant_2",))  # a person who said nothing
    doc = run(["hrl-att"], "dense", runs=2, episodes=40, json_path=str(tmp_path / "out" / "paper.json"),
              language="embedded", progress=False, log=lambda _m: None, transcripts=str(tmp_path))
    scripted_facts = 9
    s1, s2 = doc["human"]
    assert (s1["session"], s2["session"]) == ("s1", "s2")
    assert s1["lines"] == {"informant_2": [FIRE]} and s2["lines"] == {"informant_2": []}
    assert [(f["category"], f["cell"]) for f in s1["facts"][2]] == [("hazard", [5, 6])]
    assert s2["facts"][2] == [] and sum(map(len, s1["facts"])) < scripted_facts
    for h in (s1, s2):
        assert [(r["arm"], r["reward"], r["runs"]) for r in h["rows"]] == [("hrl-att", "dense", 2)]
    assert doc["table"].count("| model | reward |") == 3 and "### s1: people at informant_2" in doc["table"]
    assert json.loads((tmp_path / "out" / "paper.json").read_text())["human"][0]["session"] == "s1"


def test_transcript_mistakes_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="no transcript"):
        run(["hrl-att"], "dense", runs=1, episodes=5, language="embedded", transcripts=str(tmp_path), log=lambda _m: None)
    (tmp_path / "bad.jsonl").write_text('{"step": 0, "text": "hi"}\n{"step": -1, "text": "x"}\n')
    with pytest.raises(ValueError, match=r"bad.jsonl, line 2: step must be an integer >= 0"):
        run(["hrl-att"], "dense", runs=1, episodes=5, language="embedded", transcripts=str(tmp_path), log=lambda _m: None)
    with pytest.raises(ValueError, match="not --language oracle"):
        run(["hrl-att"], "dense", runs=1, episodes=5, language="oracle", transcripts=str(tmp_path), log=lambda _m: None)
    with pytest.raises(ValueError, match="tabular arms; drop ppo"):
        run(["hrl-att", "ppo"], "dense", runs=1, episodes=5, language="embedded", transcripts=str(tmp_path),
            log=lambda _m: None)


def test_cli_defaults_to_the_embedded_extractor_with_transcripts(tmp_path, capsys):
    from sar_pz.cli import main

    assert main(["bench", "paper", "--transcripts", str(tmp_path), "--language", "oracle"]) == 2
    assert "not --language oracle" in capsys.readouterr().err
