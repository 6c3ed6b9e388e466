"""`sar-pz validate` checks each informant seat's kind and parameters."""

import json

import pytest

from sar_pz import scenarios
from sar_pz.cli import main


def validate(capsys, tmp_path, data):
    path = tmp_path / "world.json"
    path.write_text(json.dumps(data))
    code = main(["validate", str(path)])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("kind, params, words", [
    ("unreliable", {"p_wrong": 1.5}, "p_wrong must be a number in [0, 1]"),
    ("late", {"k": 0}, "k must be an integer >= 1"),
    ("witness", {"loud": True}, "unexpected keyword argument 'loud'"),
    ("replay", {"path": "/nonexistent/transcript.jsonl"}, "cannot read transcript"),
    ("replay", {}, "needs a path"),
    ("llm", {"timeout": -1}, "timeout must be a number > 0"),
])
def test_validate_rejects_bad_params_in_one_line(capsys, tmp_path, kind, params, words):
    data = scenarios.load("paper").to_dict()
    data["informants"][2]["kind"] = kind
    data["informants"][2]["params"] = params
    code, out, err = validate(capsys, tmp_path, data)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "informants[2].params:" in err and words in err, err


def test_validate_accepts_good_params_and_every_builtin_kind(capsys, tmp_path):
    transcript = tmp_path / "t.jsonl"
    transcript.write_text('{"step": 1, "speaker": "informant_0", "text": "hello"}\n')
    data = scenarios.load("paper").to_dict()
    data["informants"][0].update(kind="replay", params={"path": str(transcript)})
    data["informants"][1].update(kind="llm", params={"model": "mistral", "timeout": 5})
    data["informants"][2].update(kind="unreliable", params={"p_wrong": 0.2, "verbatim": False,
                                                            "proactive_radius": 2})
    code, out, err = validate(capsys, tmp_path, data)
    assert code == 0 and out.startswith("ok: paper"), err
    for kind, params in [("liar", {"decoys": False}), ("late", {"k": 2, "t": 5}), ("silent", {}),
                         ("human", {"when": "always"}), ("witness", {"references": ["name", "coords"]})]:
        data["informants"][2].update(kind=kind, params=params)
        code, _, err = validate(capsys, tmp_path, data)
        assert code == 0, err


def test_validate_checks_clear_knowledge(capsys, tmp_path):
    data = scenarios.load("paper").to_dict()
    data["informants"][2]["knows"].append({"category": "clear", "location": "bank"})
    code, _, err = validate(capsys, tmp_path, data)
    assert code == 2 and "informants[2].knows[9]" in err and "hazard or a victim" in err
    data["informants"][2]["knows"][-1] = {"category": "clear", "location": "school"}
    code, out, err = validate(capsys, tmp_path, data)
    assert code == 0, err
