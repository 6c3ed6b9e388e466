"""The informants package API: base class, registry, built-in kinds, entry points."""

import sys
import textwrap

import numpy as np
import pytest

import informants
from informants import Informant
from sar_pz import sar_v0, scenarios

PAPER_TEXT = (
    "Hey, there's a victim at the hospital. A fire was reported at the train station. There is a fire at "
    "the bank. A safe area is the mall. You must go to the access route in the school. Another access route "
    "at the restaurant. And there is a shelter in the shop. There are also reports of significant instances "
    "of heat at the bakery. Police told us that no access allowed around the petrol station."
)


def observation(asked: bool, n_robots: int = 1) -> dict:
    return {"asked": np.array([1 if asked else 0] * n_robots, np.int8), "time": np.array([3])}


def test_builtins_are_available():
    assert {"witness", "silent"} <= set(informants.available())


def test_base_defaults():
    inf = Informant()
    inf.reset(seed=1)
    assert inf.act(observation(True)) == ""
    assert inf.said == []


def test_witness_says_the_paper_text_when_asked_and_said_matches():
    sc = scenarios.load("paper")
    w = informants.create("witness")
    w.attach(sc, 2)
    w.reset(seed=0)
    assert w.act(observation(False)) == ""
    assert w.said == []
    assert w.act(observation(True)) == PAPER_TEXT
    cats = sorted(f["category"] for f in w.said)
    assert cats == ["hazard"] * 4 + ["poi"] * 4 + ["victim"]
    for fact in w.said:  # every fact it claims to have said is literally named in the text
        assert fact["location"] in PAPER_TEXT
        assert tuple(fact["cell"]) == sc.landmarks[fact["location"]].cell


def test_witness_without_reports_phrases_each_fact_and_names_it():
    sc = scenarios.generate(12, 12, seed=3)
    seat = next(j for j, s in enumerate(sc.informants) if s.knows)
    w = informants.create("witness")
    w.attach(sc, seat)
    w.reset(seed=5)
    text = w.act(observation(True))
    assert text and len(w.said) == len(sc.informants[seat].knows)
    for fact in w.said:  # named by its landmark, or (location None) by coordinates or a direction
        if fact["location"] is not None:
            assert any(n in text for n in (fact["location"], *sc.landmarks[fact["location"]].aliases))
        else:
            r, c = fact["cell"]
            assert f"row {r}, column {c}" in text or " of the " in text
    w2 = informants.create("witness")
    w2.attach(sc, seat)
    w2.reset(seed=5)
    assert w2.act(observation(True)) == text  # seeded: repeats exactly


def test_silent_never_speaks():
    s = informants.create("silent")
    s.reset()
    assert s.act(observation(True)) == "" and s.said == []


def test_register_create_and_a_subclass_that_only_overrides_act():
    @informants.register("test-echo-time")
    class EchoTime(Informant):
        def act(self, observation):
            return f"time {int(observation['time'][0])}"

    assert "test-echo-time" in informants.available()
    inf = informants.create("test-echo-time")
    inf.reset(seed=0)
    assert inf.act(observation(False)) == "time 3" and inf.said == []

    # it plays an informant seat in the env
    env = sar_v0.scripted_env(informants={0: informants.create("test-echo-time")})
    env.reset(seed=0)
    env.step(0)
    obs, *_ = env.last()
    assert obs["utterance"] == "time 0" and obs["speaker"] == 1


def test_registry_errors():
    with pytest.raises(KeyError, match="unknown informant kind 'nope'"):
        informants.create("nope")
    with pytest.raises(TypeError):
        informants.register("bad")(int)
    with pytest.raises(ValueError):
        informants.register("")
    with pytest.raises(ValueError, match="already registered"):
        @informants.register("witness")
        class Other(Informant):
            pass
    with pytest.raises(TypeError, match="bad parameters"):
        informants.create("silent", bogus=1)


def test_entry_point_from_an_installed_distribution(tmp_path, monkeypatch):
    pkg = tmp_path / "sar_pz_extra_informants"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        from informants import Informant

        class Parrot(Informant):
            def act(self, observation):
                self.said = []
                return "squawk" if observation["asked"].any() else ""
    """))
    dist = tmp_path / "sar_pz_extra_informants-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: sar-pz-extra-informants\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[sar_pz.informants]\nparrot = sar_pz_extra_informants:Parrot\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "parrot" in informants.available()
    parrot = informants.create("parrot")
    assert parrot.act(observation(True)) == "squawk"
    sys.modules.pop("sar_pz_extra_informants", None)


def test_scenario_with_unknown_kind_is_a_clear_error():
    data = scenarios.load("paper").to_dict()
    data["informants"][0]["kind"] = "no-such-kind"
    with pytest.raises(ValueError, match=r"informants\[0\]\.kind: unknown informant kind"):
        sar_v0.scripted_env(scenario=scenarios.Scenario.from_dict(data))


def test_informants_overrides_must_be_a_mapping_of_seats():
    with pytest.raises(TypeError, match="informants= takes a mapping"):
        sar_v0.scripted_parallel_env(informants="liar")
    with pytest.raises(KeyError, match="no informant seat"):
        sar_v0.scripted_env(informants={7: informants.create("silent")})


def test_a_trainer_asks_a_script_without_touching_the_env():
    from sar_pz.wrappers import AskedEnv, InformantView

    env = sar_v0.raw_env()
    env.reset(seed=0)
    view = InformantView(AskedEnv(env, 3), 2)
    assert view["asked"].tolist() == [1] and view["time"].tolist() == [3]
    assert (view["hazards"] == env.observe("informant_2")["hazards"]).all()
    own = env.observe("informant_2")
    assert own["asked"].tolist() == [0] and own["time"].tolist() == [0] and env.cycle == 0
