"""The sar-pz command line: exit codes, one-line errors, outputs."""

import json
import subprocess
import sys

import pytest
from PIL import Image

from sar_pz import scenarios
from sar_pz.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_validate_ok(capsys, tmp_path):
    path = tmp_path / "paper.json"
    path.write_text(scenarios.as_json(scenarios.load("paper")))
    code, out, _ = run(capsys, "validate", str(path))
    assert code == 0 and out.startswith("ok: paper (7 x 7")


@pytest.mark.parametrize("content, field", [
    ("", "file"),
    ("{not json", "file"),
    ('{"grid": [7, 7]}', "robots"),
    ("[1, 2]", "scenario"),
])
def test_validate_bad_files_exit_2_with_one_line(capsys, tmp_path, content, field):
    path = tmp_path / "bad.json"
    path.write_text(content)
    code, out, err = run(capsys, "validate", str(path))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and f"{field}:" in err and "Traceback" not in err


def test_validate_names_the_field(capsys, tmp_path):
    data = scenarios.load("paper").to_dict()
    data["ditches"].append([9, 2])
    path = tmp_path / "off.json"
    path.write_text(json.dumps(data))
    code, _, err = run(capsys, "validate", str(path))
    assert code == 2 and "ditches[13]" in err and "off the 7 x 7 grid" in err


def test_validate_unknown_informant_kind(capsys, tmp_path):
    data = scenarios.load("paper").to_dict()
    data["informants"][1]["kind"] = "gossip"
    path = tmp_path / "kind.json"
    path.write_text(json.dumps(data))
    code, _, err = run(capsys, "validate", str(path))
    assert code == 2 and "informants[1].kind" in err and "gossip" in err


def test_validate_reads_a_name_as_every_command_does(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text("{}")  # a file named like the built-in: the name is the built-in
    code, out, _ = run(capsys, "validate", "paper")
    assert code == 0 and out.startswith("ok: paper (7 x 7")
    code, _, err = run(capsys, "validate", "./paper")  # a path is the file
    assert code == 2 and "grid: missing" in err


def test_validate_missing_file_and_bad_options(capsys, tmp_path):
    code, _, err = run(capsys, "validate", str(tmp_path / "missing.json"))
    assert code == 2 and "cannot read" in err
    code, _, err = run(capsys, "scenario", "show", "paper", "--format", "svg")
    assert code == 2 and err.count("\n") == 1
    code, _, err = run(capsys, "frobnicate")
    assert code == 2


def test_show_json_round_trips(capsys):
    code, out, _ = run(capsys, "scenario", "show", "paper", "--format", "json")
    assert code == 0
    assert scenarios.Scenario.from_dict(json.loads(out)) == scenarios.load("paper")


def test_show_ansi_and_png(capsys, tmp_path):
    code, out, _ = run(capsys, "scenario", "show", "paper", "--format", "ansi")
    assert code == 0 and "hospital" in out and "#" in out
    png = tmp_path / "map.png"
    code, _, _ = run(capsys, "scenario", "show", "paper", "--format", "png", "--out", str(png))
    assert code == 0 and Image.open(png).size[0] > 100


def test_show_png_without_the_plots_extra_names_the_install(capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "PIL", None)
    code, _, err = run(capsys, "scenario", "show", "paper", "--format", "png", "--out", str(tmp_path / "m.png"))
    assert code == 2 and err.count("\n") == 1 and "pip install 'sar-pz[plots]'" in err


def test_show_unknown_scenario(capsys):
    code, _, err = run(capsys, "scenario", "show", "atlantis")
    assert code == 2 and "atlantis" in err


def test_generate_writes_a_valid_scenario(capsys, tmp_path):
    path = tmp_path / "g.json"
    code, _, _ = run(capsys, "scenario", "generate", "12", "10", "--seed", "4", "--victims", "2", "--out", str(path))
    assert code == 0
    sc = scenarios.load_file(path)
    assert (sc.rows, sc.cols, len(sc.victims)) == (12, 10, 2)
    code, _, err = run(capsys, "scenario", "generate", "0", "10")
    assert code == 2 and err.count("\n") == 1


def test_demo_trains_through_the_env_and_reports(capsys, tmp_path):
    code, out, _ = run(capsys, "demo", "--episodes", "150", "--language", "oracle", "--out", str(tmp_path))
    assert code == 0
    assert "heard informant_2" in out and "grounded: hazard train station   (5, 6)" in out
    assert "== hrl-att: trained" in out and "== hrl: trained" in out
    table = out.split("curve mean")[1]
    assert "hrl-att" in table and "hrl " in table
    assert (tmp_path / "curves.png").stat().st_size > 1000
    assert Image.open(tmp_path / "greedy_hrl-att.gif").n_frames >= 2
    from sar_pz.robot import checkpoint

    learner, meta = checkpoint.load(tmp_path / "hrl-att.npz", scenarios.load("paper"))
    assert meta["arms"] == ["hrl-att"] and meta["trained_by"] == "sar-pz demo"


def test_demo_rejects_bad_options(capsys):
    code, _, err = run(capsys, "demo", "--reward", "medium")
    assert code == 2 and "medium" in err
    code, _, err = run(capsys, "demo", "--episodes", "0")
    assert code == 2


def test_console_script_is_installed():
    res = subprocess.run([sys.executable, "-m", "sar_pz.cli", "validate", "/nonexistent.json"],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.startswith("sar-pz: error:")


def test_bench_fuzz_runs_from_the_cli(capsys):
    code, out, _ = run(capsys, "bench", "fuzz", "--n", "60", "--no-internal")
    assert code == 0 and "exceptions 0, invalid facts 0" in out
    code, _, err = run(capsys, "bench", "fuzz", "--n", "0")
    assert code == 2 and err.count("\n") == 1


def test_unwritable_output_paths_exit_2_before_any_work(capsys, tmp_path):
    a_dir, a_file = tmp_path / "d", tmp_path / "f.txt"
    a_dir.mkdir()
    a_file.write_text("x")
    for argv in (["scenario", "show", "paper", "--out", str(a_dir)],
                 ["scenario", "show", "paper", "--format", "png", "--out", str(tmp_path / "no" / "x.png")],
                 ["scenario", "generate", "5", "5", "--out", str(a_dir)],
                 ["bench", "paper", "--quick", "--out", str(a_file)],
                 ["bench", "paper", "--quick", "--json", str(a_dir)],
                 ["bench", "trust", "--quick", "--json", str(a_dir)]):
        code, _, err = run(capsys, *argv)
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, argv


@pytest.mark.parametrize("bench, bad, message", [
    (bench, ["--address", "127.0.0.1:1"], "--address needs --backend ray") for bench in ("paper", "scale", "ladder", "all")
] + [(bench, ["--arms", " , "], "--arms needs at least one arm") for bench in ("paper", "scale", "ladder")]
  + [(bench, [option, "0"], f"{option} must be at least 1") for bench in ("paper", "scale", "all")
     for option in ("--sb3-runs", "--sb3-steps")])
def test_bench_option_errors_are_one_line(capsys, tmp_path, bench, bad, message):
    """The benchmarks share their --backend/--address, --arms and SB3 budget checks."""
    out = ["--out", str(tmp_path)] if bench == "all" else []
    assert main(["bench", bench, "--quick", *out, *bad]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"sar-pz: error: {message}"


def test_a_missing_extra_crosses_processes_and_names_its_install():
    import pickle

    from sar_pz.extras import MissingExtra, missing_extra

    err = pickle.loads(pickle.dumps(MissingExtra("bench", "scipy")))  # as a worker process sends it back
    assert isinstance(err, MissingExtra) and str(err).endswith("pip install 'sar-pz[bench]'")
    assert "pip install torch (the build you want), then pip install 'sar-pz[sb3]'" in str(MissingExtra("sb3", "torch"))
    found = missing_extra(ModuleNotFoundError("No module named 'pydantic.main'", name="pydantic.main"))
    assert found is not None and found.extra == "language" and found.module == "pydantic"
    assert missing_extra(ModuleNotFoundError("No module named 'nosuch'", name="nosuch")) is None
    assert missing_extra(ValueError("x")) is None


def test_an_unforeseen_missing_module_still_names_the_extra(capsys, monkeypatch):
    import sar_pz.cli as cli

    def needs_pydantic(args):
        raise ModuleNotFoundError("No module named 'pydantic'", name="pydantic")

    def fails(args):
        raise RuntimeError("an internal error")

    monkeypatch.setattr(cli, "cmd_validate", needs_pydantic)  # the parser takes it when main builds it
    assert main(["validate", "paper"]) == 2
    assert capsys.readouterr().err.strip() == ("sar-pz: error: the embedded and Ollama extractors: pydantic is not "
                                               "installed; pip install 'sar-pz[language]'")
    monkeypatch.setattr(cli, "cmd_validate", fails)
    assert main(["validate", "paper"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "an internal error (SAR_PZ_DEBUG=1 shows the traceback)" in err
    monkeypatch.setenv("SAR_PZ_DEBUG", "1")
    assert main(["validate", "paper"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().endswith("sar-pz: error: an internal error")
    monkeypatch.setenv("SAR_PZ_DEBUG", "0")
    assert main(["validate", "paper"]) == 1
    assert "Traceback" not in capsys.readouterr().err
