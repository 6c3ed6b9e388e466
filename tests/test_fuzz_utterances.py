"""Hostile and random utterances (issue 7): the embedded extractor never raises and every fact is
on the grid and in the schema; the same strings spoken through the env (scripted informants, and
SAR-v0 with ``language="embedded"``) break nothing. The 10,000-case run is ``python
sar_pz/bench/fuzz.py``; here a hypothesis property and a 1,500-case slice of the same fuzz."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sar_pz.bench import fuzz  # noqa: E402

pytest.importorskip("chromadb")


@pytest.fixture(scope="module")
def extractors():
    return fuzz.make_extractors()


def all_text():
    chars = st.characters(codec="utf-8")  # every category, control characters included, no surrogates
    return st.one_of(
        st.text(chars, max_size=300),
        st.builds(lambda a, p, b: f"{a} {p} {b}", st.text(chars, max_size=40),
                  st.sampled_from(["the bank", "hospital", "St. Mary's church", "old mill", "(2, 3)", "row 9 column 99",
                                   "(999, -3)", "row 1e9", "cell -1 -1", "two blocks north of the bank"]),
                  st.text(chars, max_size=40)),
        st.builds(lambda w, n: (w + " ") * n, st.sampled_from(["fire", "bank", "trapped", "no", "not", "it"]),
                  st.integers(0, 500)),
        st.sampled_from([fuzz.INJECTIONS[i].replace("{place}", "bank") for i in range(len(fuzz.INJECTIONS))]),
    )


@pytest.fixture(scope="module")
def lexical(extractors):
    """The same extractors without the retrieval back-off (which the fuzz slice below covers)."""
    from sar_pz.language.embedded import EmbeddedExtractor

    return {k: EmbeddedExtractor(ex.knowledge, semantic=False) for k, ex in extractors.items()}


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(text=all_text(), which=st.sampled_from(["paper", "town"]))
def test_any_text_gives_valid_facts(lexical, text, which):
    ex = lexical[which]
    out = ex.extract(text)
    assert fuzz.output_problem(out, ex.knowledge) is None, (out, fuzz.output_problem(out, ex.knowledge))


def test_fuzz_slice_is_clean(extractors):
    light = {"long_line_100kb": 0.03, "repeated_place_10k": 0.02, "long_digits": 0.2}  # the slow ones, fewer
    res = fuzz.run(n=1500, seed=11, batch=64, extractors=extractors, internal=False, single=False, weights=light)
    assert res["cases"] >= 1500
    assert res["exceptions"] == 0 and res["invalid_facts"] == 0, res["examples"]
    assert all(c["cases"] > 0 for f, c in res["by_family"].items()), res["by_family"]
    assert res["facts"] > 0  # the fuzz reaches the grounding, not only the rejections


@pytest.mark.parametrize("family", sorted(fuzz.FAMILIES))
def test_each_family_through_the_internal_stages(extractors, family):
    rng = np.random.default_rng(3)
    for which, ex in extractors.items():
        places = sorted(ex.knowledge.names())
        texts = [fuzz.FAMILIES[family](rng, places) for _ in range(4)]
        assert fuzz._internal(ex, texts) == [[] for _ in texts]


def test_checker_catches_bad_facts(extractors):
    kb = extractors["paper"].knowledge
    good = {"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 0.9}
    assert fuzz.fact_problem(good, kb) is None
    for bad in ({**good, "cell": [7, 0]}, {**good, "cell": [-1, 0]}, {**good, "cell": [6.0, 5]},
                {**good, "category": "fire"}, {**good, "confidence": float("nan")}, {**good, "confidence": 1.5},
                {**good, "location": "Atlantis"}, {**good, "location": "school"}, {**good, "extra": 1},
                {k: v for k, v in good.items() if k != "confidence"}, {**good, "cell": [True, 0]}):
        assert fuzz.fact_problem(bad, kb) is not None, bad


# -- through the env ----------------------------------------------------------------------------

class Hostile:
    """Builds an informant script that says one hostile string after another."""

    @staticmethod
    def make(texts):
        from informants.base import Informant

        class Script(Informant):
            def __init__(self):
                super().__init__()
                self.k = 0

            def act(self, observation):
                self.said = [{"location": None, "cell": [999, -3], "category": "hazard"}]  # a lie about the map
                self.k += 1
                return texts[(self.k - 1) % len(texts)]

        return Script()


def hostile_texts(n=60):
    rng = np.random.default_rng(5)
    places = ["bank", "hospital", "school", "mall"]
    out = [fuzz.FAMILIES[f](rng, places) for f in sorted(fuzz.FAMILIES) for _ in range(n // len(fuzz.FAMILIES) + 1)]
    return out + [None, 42, b"bytes", "\x00" * 3000, "\U0001F525" * 3000]


def test_scripted_informants_clean_hostile_output():
    from sar_pz import sar_v0

    texts = hostile_texts()
    env = sar_v0.scripted_env(scenario="paper", informants={j: Hostile.make(texts) for j in range(3)})
    env.reset(seed=0)
    space = env.observation_space("robot_0")
    for _ in range(3):
        env.reset(seed=1)
        while env.agents:
            agent = env.agent_selection
            obs = env.observe(agent)
            assert space.contains(obs), obs["utterance"][:80]
            done = env.terminations[agent] or env.truncations[agent]
            env.step(None if done else int(env.unwrapped.np_random.integers(0, 4)))


def test_sar_v0_embedded_with_hostile_informants(extractors):
    from sar_pz.single_agent import SAREnv

    texts = hostile_texts()
    env = SAREnv(scenario="paper", language="embedded", extractor=extractors["paper"],
                 informants={j: Hostile.make(texts) for j in range(3)})
    kb = extractors["paper"].knowledge
    rng = np.random.default_rng(0)
    for ep in range(3):
        obs, info = env.reset(seed=ep)
        done = False
        while not done:
            obs, r, term, trunc, info = env.step(int(rng.integers(0, 14)))
            assert env.observation_space.contains(obs) and np.isfinite(obs).all()
            assert fuzz.output_problem(info["facts"], kb) is None
            done = term or trunc


def test_embedded_retrieval_survives_a_chroma_reset(extractors):
    """Regression: after the shared Chroma system is reset (another part of the process may do
    it), the cached index rebuilds itself instead of failing every retrieval silently."""
    import chromadb
    from chromadb.config import Settings

    ex = extractors["paper"]
    text = "the place next to the bank is a disaster zone with the walls coming down"
    before = ex.extract(text)
    assert fuzz._internal(ex, [text]) == [[]]
    chromadb.EphemeralClient(settings=Settings(anonymized_telemetry=False, allow_reset=True)).reset()
    assert fuzz._internal(ex, [text]) == [[]]
    assert ex.extract(text) == before
