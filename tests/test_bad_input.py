"""Bad input (issue 7): malformed scenario and knowledge files, env misuse, broken checkpoints,
and LLM replies that are off the map. Every failure is a clear, one-line error of the right type,
never a traceback or a fact outside the grid.

The scenario fuzz mutates the paper (and town) scenario dicts with hypothesis: dropped keys,
values of the wrong JSON type, huge and negative numbers, NaN and infinities, deep nesting,
unicode garbage, cells off the grid, duplicates. `Scenario.from_dict` must return a scenario
(that then compiles and steps) or raise `ScenarioError`, nothing else. Byte-level garbage files go
through ``sar-pz validate``, ``sar-pz scenario show``, ``sar-pz extract --knowledge`` and the env
constructors.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sar_pz import cli, sar_v0, scenarios
from sar_pz.env import raw_env
from sar_pz.language.knowledge import KnowledgeBase, KnowledgeError
from sar_pz.scenarios import Scenario, ScenarioError
from sar_pz.world import World

ROOT = Path(__file__).resolve().parent.parent
TOWN = ROOT / "sar_pz" / "bench" / "data" / "town.json"
PAPER = scenarios.load("paper")
BASES = {"paper": PAPER.to_dict(), "town": scenarios.load(str(TOWN)).to_dict()}
FUZZ = settings(max_examples=400, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


# -- scenario dict mutations -------------------------------------------------------------------

def paths(obj, prefix=()):
    """Every (path, value) inside a JSON-like value down to depth 8, the root excluded."""
    out = []
    if len(prefix) >= 8:
        return out
    if isinstance(obj, dict):
        items = list(obj.items())
    elif isinstance(obj, list):
        items = list(enumerate(obj))
    else:
        return out
    for k, v in items:
        out.append((prefix + (k,), v))
        out.extend(paths(v, prefix + (k,)))
    return out


def parent_of(root, path):
    node = root
    for k in path[:-1]:
        node = node[k]
    return node


json_scalars = st.one_of(
    st.none(), st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 1, 2, 255, 256, 257, 10**6, 10**6 + 1, 2**31, 2**63, -(2**63), 10**400]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 5e-324, 0.5, -0.0]),
    st.text(max_size=30),
    st.sampled_from(["", " ", "\x00", "\ud7ff\ufffd", "\U0001F525" * 50, "bank", "hospital", "X", "Z", "dense",
                     "a" * 5000, "\u202e", "null", "[1, 2]"]),
)
json_values = st.recursive(json_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)), max_leaves=10)


def deep(depth: int, kind: str):
    v: object = 0
    for _ in range(depth):
        v = [v] if kind == "list" else {"a": v}
    return v


@st.composite
def mutated(draw):
    base_name = draw(st.sampled_from(sorted(BASES)))
    d = copy.deepcopy(BASES[base_name])
    rows, cols = d["grid"]
    for _ in range(draw(st.integers(1, 3))):
        ps = paths(d)
        if not ps:
            break
        path, value = ps[draw(st.integers(0, len(ps) - 1))]
        parent = parent_of(d, path)
        key = path[-1]
        op = draw(st.sampled_from(["drop", "value", "number", "deep", "garbage", "offgrid", "dup", "type_swap"]))
        if op == "drop":
            del parent[key]
        elif op == "value":
            parent[key] = draw(json_values)
        elif op == "number":
            parent[key] = draw(st.sampled_from([-1, -(10**9), 10**9, 10**100, 2**63, float("nan"), float("inf"),
                                                1e308, -0.5, 0, 256, 257, 1_000_001, True]))
        elif op == "deep":
            parent[key] = deep(draw(st.sampled_from([10, 100, 300])), draw(st.sampled_from(["list", "dict"])))
        elif op == "garbage":
            parent[key] = draw(st.text(min_size=0, max_size=300))
        elif op == "offgrid":
            parent[key] = draw(st.sampled_from([[rows, 0], [0, cols], [-1, 0], [0, -1], [rows + 10**6, cols],
                                                [10**30, 0], [0.5, 1], [1, 2, 3], [], "nowhere"]))
        elif op == "dup":
            if isinstance(value, list) and value:
                value.append(value[0])
            elif isinstance(value, dict) and value:
                k0 = next(iter(value))
                if isinstance(k0, str):
                    value[k0.upper() if k0.upper() != k0 else k0 + " "] = value[k0]
        else:  # a value of another JSON type carrying the same content
            parent[key] = {"value": value} if not isinstance(value, dict) else list(value.values())
    return d


def check_scenario_or_error(data) -> Scenario | None:
    try:
        sc = Scenario.from_dict(data)
    except ScenarioError as err:
        msg = str(err)
        assert "\n" not in msg and msg, repr(msg)
        assert err.field is not None
        return None
    # accepted: it must be usable as is
    assert 1 <= sc.rows <= scenarios.model.MAX_SIDE and 1 <= sc.cols <= scenarios.model.MAX_SIDE
    for r, c in (*sc.starts, *sc.ditches, *sc.victims, *sc.info_points.values(), *(h.cell for h in sc.hazards)):
        assert 0 <= r < sc.rows and 0 <= c < sc.cols
    sc.fingerprint()
    Scenario.from_dict(json.loads(json.dumps(sc.to_dict())))  # round trip
    for mode in sc.rewards:
        w = World(sc, mode)
        assert np.isfinite(w.tables.reward).all() or not np.isfinite(sc.hazard_penalty)
    env = raw_env(scenario=sc, reward=sorted(sc.rewards)[0])
    env.reset(seed=0)
    for a in (0, 1, 2, 3, 4, 10):
        if not env.agents:
            break
        agent = env.agent_selection
        dead = env.terminations[agent] or env.truncations[agent]
        env.step(None if dead else (a if agent.startswith("robot") else "fire at the bank"))
    return sc


@FUZZ
@given(mutated())
def test_mutated_scenario_dicts_give_a_scenario_or_a_scenario_error(data):
    check_scenario_or_error(data)


@settings(max_examples=200, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(json_values)
def test_any_json_value_is_a_scenario_error(value):
    with pytest.raises(ScenarioError):
        Scenario.from_dict(value)


@pytest.mark.parametrize("key", ["params", "knowledge", "meaning", "description"])
def test_deep_nesting_inside_free_form_fields(key):
    d = copy.deepcopy(BASES["paper"])
    nested = deep(5000, "dict")
    if key == "params":
        d["informants"][0]["params"] = {"x": nested}
    elif key == "meaning":
        d["information"]["meaning"] = {"X": nested}
    else:
        d[key] = nested
    check_scenario_or_error(d)


@pytest.mark.parametrize("depth", [900, 5000, 100_000])
@pytest.mark.parametrize("kind", ["list", "dict"])
def test_deeply_nested_values_anywhere(depth, kind):
    import sys as _sys

    for key in ("grid", "robots", "landmarks", "rewards", "information", "informants"):
        d = copy.deepcopy(BASES["paper"])
        d[key] = deep(min(depth, _sys.getrecursionlimit() // 2), kind)
        check_scenario_or_error(d)


# -- garbage files through every loader -------------------------------------------------------

PAPER_TEXT = (Path(scenarios.__file__).parent / "paper.json").read_text()


def garbage_files(tmp: Path) -> dict[str, Path]:
    """Broken scenario files: bytes that are not JSON, JSON that is not a scenario, odd encodings."""
    rng = np.random.default_rng(7)
    valid = json.dumps(BASES["paper"])
    cases: dict[str, bytes] = {
        "empty": b"",
        "whitespace": b" \n\t\r\n ",
        "random_bytes": rng.integers(0, 256, 4096, dtype=np.uint8).tobytes(),
        "random_ascii": bytes(rng.integers(32, 127, 2048, dtype=np.uint8)),
        "nul_bytes": b"\x00" * 1000,
        "nul_in_json": valid[:100].encode() + b"\x00" + valid[100:].encode(),
        "truncated_10": valid[:10].encode(),
        "truncated_half": valid[: len(valid) // 2].encode(),
        "truncated_last": valid[:-1].encode(),
        "utf8_bom": b"\xef\xbb\xbf" + valid.encode(),
        "utf16": valid.encode("utf-16"),
        "utf16_le_nobom": valid.encode("utf-16-le"),
        "latin1_name": valid.replace('"paper"', '"caf\u00e9"').encode("latin-1"),
        "open_brackets_1mb": b"[" * 1_000_000,
        "open_braces_1mb": b'{"a":' * 200_000,
        "closed_nesting": b"[" * 50_000 + b"]" * 50_000,
        "null": b"null",
        "list": b"[]",
        "string": b'"paper"',
        "number": b"42",
        "inf_literal": b"Infinity",
        "nan_values": valid.replace('"max_cycles": 50', '"max_cycles": NaN').encode(),
        "huge_exponent": valid.replace('"max_cycles": 50', '"max_cycles": 1e999').encode(),
        "huge_int_digits": valid.replace('"max_cycles": 50', '"max_cycles": ' + "9" * 5000).encode(),
        "huge_grid": valid.replace('"grid": [7, 7]', '"grid": [100000, 100000]').encode(),
        "negative_grid": valid.replace('"grid": [7, 7]', '"grid": [-7, 7]').encode(),
        "float_grid": valid.replace('"grid": [7, 7]', '"grid": [7.0, 7]').encode(),
        "cell_off_grid": valid.replace('"robots": [[4, 1]]', '"robots": [[4, 99]]').encode(),
        "lone_surrogate_key": valid.replace('"name"', '"\\ud800"', 1).encode(),
        "lone_surrogate_landmark": valid.replace('"bank"', '"b\\udc00nk"').encode(),
        "duplicate_keys": valid.replace('"grid": [7, 7]', '"grid": [7, 7], "grid": "x"').encode(),
        "binary_png": b"\x89PNG\r\n\x1a\n" + rng.integers(0, 256, 512, dtype=np.uint8).tobytes(),
        "gzip": b"\x1f\x8b\x08\x00" + rng.integers(0, 256, 512, dtype=np.uint8).tobytes(),
        "crlf_only": b"\r\n" * 100,
        "comment_json": b"// a scenario\n" + valid.encode(),
        "trailing_garbage": valid.encode() + b" }",
    }
    tmp.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, data in cases.items():
        p = tmp / f"{name}.json"
        p.write_bytes(data)
        out[name] = p
    big = tmp / "too_big.json"
    with open(big, "wb") as fh:  # sparse: 17 MB of NULs without writing them
        fh.truncate(scenarios.MAX_FILE_BYTES + 1)
    out["too_big"] = big
    out["directory"] = tmp / "a_directory.json"
    out["directory"].mkdir(exist_ok=True)
    out["missing"] = tmp / "does_not_exist.json"
    return out


def run_cli(monkeypatch, argv) -> tuple[int, str, str]:
    """`sar-pz ARGV` in process, with standard streams that encode as the real ones do (UTF-8;
    stdout strict, stderr backslashreplace), so an unprintable name fails here as it would."""
    import io

    out_b, err_b = io.BytesIO(), io.BytesIO()
    out = io.TextIOWrapper(out_b, encoding="utf-8", errors="strict", write_through=True)
    err = io.TextIOWrapper(err_b, encoding="utf-8", errors="backslashreplace", write_through=True)
    monkeypatch.setattr(sys, "stdout", out)
    monkeypatch.setattr(sys, "stderr", err)
    try:
        code = cli.main(argv)
    finally:
        monkeypatch.undo()
    return code, out_b.getvalue().decode("utf-8", "replace"), err_b.getvalue().decode("utf-8", "replace")


@pytest.fixture(scope="module")
def garbage(tmp_path_factory):
    return garbage_files(tmp_path_factory.mktemp("garbage"))


def assert_one_line_error(code, out, err, what):
    assert code == 2, (what, code, out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("sar-pz: error: "), (what, err)
    assert "Traceback" not in err and len(lines[0]) < 2000, (what, err[:300])


def test_validate_and_show_refuse_every_garbage_file(garbage, monkeypatch):
    for name, path in garbage.items():
        for argv in (["validate", str(path)], ["scenario", "show", str(path)],
                     ["scenario", "show", str(path), "--format", "json"]):
            code, out, err = run_cli(monkeypatch, argv)
            assert_one_line_error(code, out, err, (name, argv))
            if argv[0] == "validate":
                assert str(path) in err, (name, err)


def test_env_constructors_raise_scenario_error_on_garbage(garbage):
    import gymnasium as gym

    import sar_pz  # noqa: F401  (registers SAR-v0)

    for name, path in garbage.items():
        for make in (lambda p: sar_v0.env(scenario=p), lambda p: sar_v0.parallel_env(scenario=p),
                     lambda p: sar_v0.scripted_env(scenario=p), lambda p: raw_env(scenario=str(p)),
                     lambda p: gym.make("sar_pz/SAR-v0", scenario=str(p))):
            with pytest.raises(ScenarioError) as info:
                make(path)
            assert isinstance(info.value, ValueError)
            assert "\n" not in str(info.value), (name, str(info.value)[:200])


def test_load_rejects_non_scenarios():
    for spec in (None, 42, 3.5, b"paper", ["paper"], object(), "no-such-builtin", "", " "):
        with pytest.raises(ScenarioError):
            scenarios.load(spec)


def test_cli_subprocess_never_prints_a_traceback(garbage):
    """The real console entry point, for a few files: exit 2, one line, no traceback."""
    for name in ("random_bytes", "open_brackets_1mb", "utf16", "lone_surrogate_key"):
        path = str(garbage[name])
        for argv in (["validate", path], ["extract", "--knowledge", path, "fire at the bank"]):
            res = subprocess.run([sys.executable, "-m", "sar_pz.cli", *argv], capture_output=True, text=True,
                                 timeout=120, cwd=ROOT)
            assert res.returncode == 2, (name, argv, res.stderr)
            assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, (name, res.stderr)


# -- knowledge files ---------------------------------------------------------------------------

KNOWLEDGE = json.loads((ROOT / "sar_pz" / "bench" / "data" / "haiti_knowledge.json").read_text())
LOC = "locations_in_the_map_and_the_corresponding_coordinates"


@st.composite
def mutated_knowledge(draw):
    d = copy.deepcopy(KNOWLEDGE)
    for _ in range(draw(st.integers(1, 3))):
        ps = paths(d)
        path, value = ps[draw(st.integers(0, len(ps) - 1))]
        parent = parent_of(d, path)
        op = draw(st.sampled_from(["drop", "value", "number", "garbage", "rename"]))
        if op == "drop":
            del parent[path[-1]]
        elif op == "value":
            parent[path[-1]] = draw(json_values)
        elif op == "number":
            parent[path[-1]] = draw(st.sampled_from([-1, 10**9, 10**100, float("nan"), 0, True, 100_000, 100_001]))
        elif op == "garbage":
            parent[path[-1]] = draw(st.text(max_size=200))
        elif isinstance(parent, dict):  # a key of garbage (place names included)
            parent[draw(st.text(max_size=40))] = parent.pop(path[-1])
    return d


@settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(mutated_knowledge(), st.sampled_from(["fire at the {p}", "people trapped in {p} and {p}", "{p}", "row 1 col 1 fire"]))
def test_mutated_knowledge_gives_a_base_or_a_knowledge_error(data, template):
    from sar_pz.language.embedded import EmbeddedExtractor

    try:
        kb = KnowledgeBase.from_dict(data)
    except KnowledgeError as err:
        assert "\n" not in str(err)
        return
    ex = EmbeddedExtractor(kb, semantic=False)  # lexical only: no index per random base
    names = sorted(kb.places) or ["bank"]
    for p in names[:3]:
        for f in ex.extract(template.replace("{p}", p)):
            assert kb.on_grid(f["cell"]) and f["category"] in ("hazard", "victim", "poi", "clear")
            assert f["location"] is None or f["location"] in kb.places


def test_extract_refuses_every_garbage_knowledge_file(garbage, tmp_path, monkeypatch):
    extra = {
        "no_locations": {"keywords_for_danger_or_hazard": ["fire"]},
        "locations_list": {LOC: [["bank", 1, 2]]},
        "negative_cell": {LOC: {"bank": [-1, 2]}},
        "float_cell": {LOC: {"bank": [1.5, 2]}},
        "off_grid": {LOC: {"bank": [9, 2]}, "grid": [3, 3]},
        "huge_grid": {LOC: {"bank": [1, 2]}, "grid": [10**9, 10**9]},
        "bad_aliases": {LOC: {"bank": [1, 2]}, "aliases": {"mall": ["x"]}},
        "alias_not_list": {LOC: {"bank": [1, 2]}, "aliases": {"bank": "the bank"}},
        "keywords_not_strings": {LOC: {"bank": [1, 2]}, "keywords_for_victims": [1, 2]},
        "surrogate_place": {LOC: {"b\ud800nk": [1, 2]}},
        "empty_name": {LOC: {"  ": [1, 2]}},
    }
    files = dict(garbage)
    for name, data in extra.items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(data))
        files[name] = p
    for name, path in files.items():
        code, out, err = run_cli(monkeypatch, ["extract", "--knowledge", str(path), "fire at the bank"])
        assert_one_line_error(code, out, err, name)
        with pytest.raises(KnowledgeError):
            KnowledgeBase.from_file(path)


def test_extract_bad_grid_option(monkeypatch, tmp_path):
    p = tmp_path / "k.json"
    p.write_text(json.dumps({LOC: {"bank": [1, 2]}}))
    for grid in (["0", "5"], ["-3", "5"], ["100001", "2"], ["x", "2"], ["1e9", "2"]):
        code, out, err = run_cli(monkeypatch, ["extract", "--knowledge", str(p), "--grid", *grid, "fire at the bank"])
        assert_one_line_error(code, out, err, grid)
    code, out, err = run_cli(monkeypatch, ["extract", "--knowledge", str(p), "--grid", "1", "2", "fire at the bank"])
    assert code == 2 and "off the 1 x 2 grid" in err


# -- env misuse --------------------------------------------------------------------------------

def finished(env):
    """`env` (AEC, all agents) reset and run to its end: the robot walks into the ditch at (5, 1)."""
    env.reset(seed=0)
    env.step(1)
    while env.agents:
        agent = env.agent_selection
        env.step(None if env.terminations[agent] or env.truncations[agent] else "")
    return env


def test_aec_step_after_the_end_warns_like_pettingzoo(caplog, capsys):
    env = finished(sar_v0.env())
    env.step(0)  # PettingZoo's order-enforcing wrapper: a warning, no effect
    captured = capsys.readouterr().err + caplog.text
    assert "step() called after all agents are terminated or truncated" in captured
    assert env.agents == []


def test_raw_env_step_after_the_end_or_before_reset_is_a_runtime_error():
    env = finished(raw_env())
    for action in (0, None, ""):
        with pytest.raises(RuntimeError, match="no agents left.*reset"):
            env.step(action)
    with pytest.raises(RuntimeError, match="reset"):
        raw_env().step(0)
    env.reset(seed=1)  # and the env still works
    env.step(3)
    assert env.robot_position(0) == (4, 2)


def test_parallel_step_after_the_end_warns(caplog, capsys):
    par = sar_v0.parallel_env()
    par.reset(seed=0)
    acts = {"robot_0": 1, "informant_0": "", "informant_1": "", "informant_2": ""}
    par.step(acts)
    assert par.agents == []
    out = par.step(acts)
    assert out[0] == {} and "step() called after all agents" in capsys.readouterr().err + caplog.text


@pytest.mark.parametrize("bad", [
    {"robot_0": 99}, {"robot_0": -1}, {"robot_0": 1.0}, {"robot_0": "3"}, {"robot_0": None},
    {"informant_1": "\x00"}, {"informant_2": "a" * 5000}, {"informant_0": 5}, {"informant_0": b"fire"},
])
def test_parallel_bad_action_leaves_the_cycle_untouched(bad):
    par = sar_v0.parallel_env()
    par.reset(seed=0)
    acts = {"robot_0": 3, "informant_0": "", "informant_1": "", "informant_2": "", **bad}
    with pytest.raises((ValueError, TypeError)):
        par.step(acts)
    env = par.unwrapped
    assert env.robot_position(0) == (4, 1) and env.cycle == 0  # nothing was applied
    obs, rew, term, trunc, info = par.step({"robot_0": 3, "informant_0": "", "informant_1": "", "informant_2": ""})
    assert list(obs["robot_0"]["position"]) == [4, 2]


def test_parallel_missing_or_unknown_agent_is_a_clear_key_error():
    par = sar_v0.parallel_env()
    par.reset(seed=0)
    with pytest.raises(KeyError, match="no action for informant_0"):
        par.step({"robot_0": 3})
    with pytest.raises(KeyError, match="unknown agent"):
        par.step({"robot_0": 3, "informant_0": "", "informant_1": "", "informant_2": "", "robot_7": 0})
    with pytest.raises(TypeError, match="dict"):
        par.step([3, "", "", ""])
    assert par.unwrapped.cycle == 0
    spar = sar_v0.scripted_parallel_env()
    spar.reset(seed=0)
    with pytest.raises(ValueError, match="outside Discrete"):
        spar.step({"robot_0": 14})
    assert spar.unwrapped.cycle == 0


def test_single_agent_misuse():
    import gymnasium as gym

    import sar_pz  # noqa: F401

    env = gym.make("sar_pz/SAR-v0")
    with pytest.raises(Exception, match="reset"):
        env.step(0)
    env.reset(seed=0)
    for bad, err in ((14, ValueError), (-1, ValueError), (1.5, TypeError), ("up", TypeError), (None, TypeError)):
        with pytest.raises(err):
            env.step(bad)
    _, _, terminated, _, _ = env.step(1)  # into the ditch
    assert terminated
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    raw = sar_pz.single_agent.SAREnv()
    with pytest.raises(RuntimeError, match="reset"):
        raw.step(0)


# -- checkpoints -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def saved_checkpoint(tmp_path_factory):
    from sar_pz.robot import checkpoint
    from sar_pz.robot.learner import TabularLearner

    learner = TabularLearner(World(PAPER, "dense"), "hrl", 1)
    return checkpoint.save(tmp_path_factory.mktemp("ckpt") / "robot", learner, "dense")


def test_checkpoint_from_another_scenario_names_both(saved_checkpoint):
    from sar_pz.robot import checkpoint

    other = scenarios.generate(7, 7, seed=2)
    with pytest.raises(checkpoint.CheckpointError) as info:
        checkpoint.load(saved_checkpoint, other)
    msg = str(info.value)
    assert "'paper'" in msg and repr(other.name) in msg and PAPER.fingerprint() in msg and other.fingerprint() in msg


def _rewrite(src, dst, meta=None, arrays=None):
    with np.load(src) as z:
        a = {k: z[k] for k in z.files}
    m = json.loads(str(a["meta"]))
    a["meta"] = np.array(json.dumps(meta(m) if meta else m))
    if arrays:
        a = arrays(a)
    np.savez(dst, **a)
    return dst


def test_corrupt_checkpoints_are_checkpoint_errors(saved_checkpoint, tmp_path):
    from sar_pz.robot import checkpoint

    raw = saved_checkpoint.read_bytes()
    files = {}
    for cut in (0, 10, 100, len(raw) // 2, len(raw) - 1):
        files[f"truncated_{cut}"] = raw[:cut]
    files["flipped"] = raw[:200] + bytes([raw[200] ^ 0xFF]) + raw[201:]
    files["random"] = np.random.default_rng(0).integers(0, 256, 2000, dtype=np.uint8).tobytes()
    paths_ = []
    for name, data in files.items():
        p = tmp_path / f"{name}.npz"
        p.write_bytes(data)
        paths_.append(p)
    edits = {
        "meta_list": dict(meta=lambda m: [1]), "meta_string": dict(meta=lambda m: "x"),
        "no_reward": dict(meta=lambda m: {k: v for k, v in m.items() if k != "reward"}),
        "bad_reward": dict(meta=lambda m: {**m, "reward": "nope"}),
        "no_hyperparameters": dict(meta=lambda m: {k: v for k, v in m.items() if k != "hyperparameters"}),
        "bad_hyperparameters": dict(meta=lambda m: {**m, "hyperparameters": {"zzz": 1}}),
        "hyperparameters_list": dict(meta=lambda m: {**m, "hyperparameters": [1]}),
        "arms_string": dict(meta=lambda m: {**m, "arms": "hrl"}),
        "arms_nested": dict(meta=lambda m: {**m, "arms": [[1]]}),
        "no_arms": dict(meta=lambda m: {k: v for k, v in m.items() if k != "arms"}),
        "copies_text": dict(meta=lambda m: {**m, "copies": "many"}),
        "copies_zero": dict(meta=lambda m: {**m, "copies": 0}),
        "epsilon_shape": dict(arrays=lambda a: {**a, "epsilon": np.zeros(99)}),
        "q_strings": dict(arrays=lambda a: {**a, "q": np.full(a["q"].shape, "a")}),
        "q_shape": dict(arrays=lambda a: {**a, "q": np.zeros((1, 3, 14))}),
        "no_q": dict(arrays=lambda a: {k: v for k, v in a.items() if k != "q"}),
    }
    for name, kw in edits.items():
        paths_.append(_rewrite(saved_checkpoint, tmp_path / f"{name}.npz", **kw))
    paths_.append(tmp_path / "missing.npz")
    paths_.append(tmp_path)  # a directory
    for p in paths_:
        with pytest.raises(checkpoint.CheckpointError) as info:
            checkpoint.load(p, PAPER)
        assert "\n" not in str(info.value) and str(p) in str(info.value), str(info.value)
    learner, meta = checkpoint.load(saved_checkpoint, PAPER)  # the good one still loads
    assert meta["scenario"] == "paper"


# -- LLM failures ------------------------------------------------------------------------------

HOSTILE_REPLIES = {
    "hallucinated_places": {"facts": [
        {"location": "Eiffel Tower", "cell": [2, 2], "category": "hazard", "confidence": 0.9},
        {"location": "Atlantis", "cell": None, "category": "victim", "confidence": 0.9},
        {"location": "bank of the moon", "cell": [6, 5], "category": "hazard", "confidence": 0.9}]},
    "huge_cells": {"facts": [
        {"location": None, "cell": [1e308, -1], "category": "hazard", "confidence": 0.9},
        {"location": None, "cell": [10**30, 2], "category": "victim", "confidence": 0.9},
        {"location": None, "cell": [float("inf"), 0], "category": "poi", "confidence": 0.9}]},
    "string_cells": {"facts": [
        {"location": None, "cell": ["6", "5"], "category": "hazard", "confidence": 0.9},
        {"location": None, "cell": "6, 5", "category": "hazard", "confidence": 0.9},
        {"location": None, "cell": [True, False], "category": "hazard", "confidence": 0.9}]},
    "bad_confidence": {"facts": [
        {"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 1e308},
        {"location": "school", "cell": [3, 0], "category": "victim", "confidence": "very"},
        {"location": "mall", "cell": [4, 1], "category": "poi", "confidence": -5}]},
    "huge_reply": "{\"facts\": [" + ", ".join(
        [json.dumps({"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 0.9})] * 3000) + "]}",
    "not_a_list": {"facts": {"location": "bank"}},
    "wrong_top_level": [1, 2, 3],
    "nested_deep": "{\"facts\": " + "[" * 5000 + "]" * 5000 + "}",
    "prose": "I cannot help with that. " * 200,
    "binaryish": "\x00\x01\x02\ufffd" * 100,
}


@pytest.mark.parametrize("name", sorted(HOSTILE_REPLIES))
def test_hostile_llm_replies_never_leave_the_map(name):
    pytest.importorskip("langchain_ollama")
    pytest.importorskip("langchain_chroma")
    sys.path.insert(0, str(ROOT / "tests"))
    from ollama_loopback import LoopbackOllama

    from sar_pz.language import Extractor, load_knowledge
    from sar_pz.language.ollama import OllamaExtractor

    kb = load_knowledge("paper")

    class Stub(Extractor):
        backend = "stub"

        def __init__(self):
            super().__init__(kb)
            self.calls = 0

        def extract(self, text):
            self.calls += 1
            return [{"location": "school", "cell": [3, 0], "category": "victim", "confidence": 0.5},
                    {"location": None, "cell": [99, 99], "category": "hazard", "confidence": 0.5}]  # repaired away

    reply = HOSTILE_REPLIES[name]
    with LoopbackOllama(mode="good", facts=lambda text: reply) as server:
        stub = Stub()
        ex = OllamaExtractor(kb, host=server.host, timeout=5.0, retries=1, fallback=stub)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            facts = ex.extract("fire at the bank and (6, 5), people at the school, Eiffel Tower")
    for f in facts:
        assert kb.on_grid(f["cell"]) and f["category"] in ("hazard", "victim", "poi", "clear")
        assert f["location"] is None or (f["location"] in kb.places and list(kb.places[f["location"]]) == f["cell"])
        assert isinstance(f["confidence"], float) and 0.0 <= f["confidence"] <= 1.0
    assert [99, 99] not in [f["cell"] for f in facts]
    if ex.stats["fallbacks"]:
        assert stub.calls == 1
        assert any(issubclass(w.category, RuntimeWarning) and "embedded extractor instead" in str(w.message)
                   for w in caught), [str(w.message) for w in caught]
    else:
        assert stub.calls == 0
    if name == "hallucinated_places":
        assert all(f["location"] not in ("Eiffel Tower", "Atlantis") for f in facts)
