"""Real people's words: the labelled real-text set, the new synthetic held-out set, discourse and
place forms, the learned category head and its training script, the ollama evaluation command
(against the loopback server: no Ollama server runs here) and one-line CLI warnings."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from repo_scripts import repo_script

from sar_pz.bench import extraction as bench
from sar_pz.language import make_extractor

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def exs():
    return bench.extractors("embedded")


def got(ex, text):
    return {(tuple(f["cell"]), f["category"]) for f in ex.extract(text)}


def test_real_set_is_split_by_its_rule_and_on_its_maps():
    import hashlib

    items = bench.load_set(bench.REAL)
    assert len(items) >= 120
    for it in items:
        h = int(hashlib.sha256(f"sar-pz-real-v1:{it['id']}".encode()).hexdigest()[:8], 16) % 10
        assert it["split"] == ("train" if h < 3 else "dev" if h < 5 else "test")
        kb = make_extractor("embedded", knowledge=bench.MAPS[it["map"]], semantic=False).knowledge
        for f in it["facts"]:
            assert tuple(kb.places[f["location"]]) == tuple(f["cell"])
    assert len({it["id"] for it in items}) == len(items)
    assert sum(it["split"] == "test" for it in items) >= 60


def test_synthetic_heldout_and_real_floors(exs):
    sets = bench.load_sets(("synthetic", bench.TUNED_ONLY))
    synth, _ = bench.evaluate(exs, sets["synthetic"])
    assert synth["overall"]["f1"] >= 0.97, synth["overall"]
    for kind in ("typo", "negation", "multi"):
        assert synth[kind]["f1"] >= 0.95, (kind, synth[kind])
    tuned, _ = bench.evaluate(exs, sets["real_tuned"])
    assert tuned["overall"]["f1"] >= 0.93, tuned["overall"]
    # The held-out test part is scored by `sar-pz bench extraction --set real` only: a pass/fail
    # floor on it here would feed back into every change, which a held-out part must not do.


@pytest.mark.parametrize("map_name, text, expected", [
    ("paper", "We are at the school. We have no food, no water.", {((3, 0), "victim")}),
    ("paper", "Two people are alive under the rubble. We live near the bakery.", {((3, 6), "victim")}),
    ("paper", "Please help us. We are in the mall.", {((4, 1), "victim")}),
    ("paper", "We left the bank. Now we are at the school and we need water.", {((3, 0), "victim")}),
    ("paper", "We are waiting for you at the shop.", {((1, 2), "victim")}),
    ("paper", "Emergency, food, water at the restaurant.", {((2, 0), "victim")}),
    ("paper", "The hospital is ready to receive the injured.", {((0, 3), "poi")}),
    ("paper", "The bank has not received any aid from the distribution.", {((6, 5), "victim")}),
    ("paper", "The bridge at the bakery is a big risk.", {((3, 6), "hazard")}),
    ("paper", "Tear down the building in front of the bank.", {((6, 5), "hazard")}),
    ("paper", "The train station is largely destroyed.", {((5, 6), "hazard")}),
    ("town", "The fire station (firehouse) is flooded.", {((3, 3), "hazard")}),
    ("town", "A man is lying across from the post office.", {((9, 8), "victim")}),
    ("real_haiti", "We need help on Makaya street.", {((75, 70), "victim")}),
    ("real_haiti", "We are at Rte 9, we have no water.", {((78, 71), "victim")}),
    ("real_haiti", "Families who left Leogane came to Jacmel. They are hungry.", {((89, 68), "victim")}),
    # a place said to lie in a far town is another place of that name; a distance makes a reference point
    ("real_haiti", "Address is the Champ de Mars in Dessalines. We need help.", {((40, 68), "victim")}),
    ("real_haiti", "We are at Thomassin, 12 km east of Port-au-Prince. We need water.", {((76, 75), "victim")}),
    # street forms: the distinctive part of "Route de Freres", "blvd", a name split by a comma, a cut-short name
    ("real_haiti", "There is shooting on the way to Freres since last night.", {((75, 77), "hazard")}),
    ("real_haiti", "We need food, our address is 12 blvd 15 octobre.", {((73, 81), "victim")}),
    ("real_haiti", "We are in Zone Bertin,Titus. We need water.", {((74, 71), "victim")}),
    ("real_haiti", "We are at Mariani ( near of Bolos ), please help us.", {((74, 74), "victim"), ((75, 71), "victim")}),
    ("real_haiti", "We are in the area of the airport. They forgot us.", set()),  # "airport" alone is not Airport Road
    # discourse: a pronoun before any place, a need said sentences away, an origin named twice
    ("real_haiti", "There is no security in this city. The people of Les Cayes are overwhelmed.",
     {((91, 26), "hazard"), ((91, 26), "victim")}),
    ("real_haiti", "We live in Martissant. My name is Jean, I am a teacher. Nobody has come, we have no food.",
     {((74, 73), "victim")}),
    ("real_haiti", "We left Leogane and we have nothing. It would be better to go back to Leogane.", set()),
    # a destination is not where the writer is; "refugees from X" names an origin
    ("real_haiti", "I want to go to Jacmel, we need help.", set()),
    ("real_haiti", "How can I get to Jacmel? We need food.", set()),
    ("real_haiti", "We are in Leogane and want to go to Jacmel, we need food.", {((76, 64), "victim")}),
    ("real_haiti", "We are refugees from Jacmel, we need tents.", set()),
    ("real_haiti", "We have not yet received any aid in Gressier.", {((74, 68), "victim")}),
    # real needs and offers, and what is neither
    ("real_haiti", "The people of Pernier have no electricity.", {((75, 78), "victim")}),
    ("real_pakistan", "Flood victims in Sukkur have no shelter.", {((13, 19), "victim")}),
    ("real_haiti", "The cyber cafe in Carrefour is functioning.", set()),
    ("real_haiti", "I am going to have a baby, I live in Hinche.", set()),
    ("real_sandy", "Would like to bring some clothes and food to donate at Barclay 's Center.", {((17, 23), "poi")}),
])
def test_discourse_and_place_forms(exs, map_name, text, expected):
    assert got(exs[map_name], text) == expected


@pytest.mark.parametrize("text, victims", [
    # one typo: a letter changed, two swapped, dropped (also from a five-letter name), a name's number kept
    ("We need water in Jacmul.", {"Jacmel"}),
    ("We need water in Gaboyn.", {"Gabyon"}),
    ("We need food in Sano 15.", {"Santo 15"}),
    # English words are no typos of a name ("buyer" is not Boyer, "santa" is not Santo)
    ("The buyer needs water.", set()),
    ("Santa needs water.", set()),
    ("The quakes left us hungry, we need food.", set()),  # an inflection of a word: not Les Cayes
    ("The corals and the borers need help.", set()),  # not Corail, not Boyer
    ("We need food and water for de ma family.", set()),  # "de ma" is not Delma(s)
    ("Titus said Bertin is fine, we need food.", set()),  # a verb between: not Bertin Titus
    ("We are in Delmas 33 and 2 of my children are hurt.", {"Delmas 33"}),
    ("We are in Delmas - 33 people died, we need help.", {"Delmas"}),
    # numbered names: '#', 'no.', '-' before the number, and lists of numbers
    ("We need help in Delmas #33.", {"Delmas 33"}),
    ("We need help in Delmas no. 41 and 60.", {"Delmas 41", "Delmas 60"}),
    ("We need help at Santo-15.", {"Santo 15"}),
    ("We are 33 people in Delmas 33 and 2 children need food.", {"Delmas 33"}),  # a count, not Delmas 2
    # a singular form, a name glued to a word, words in another order or with a word between
    ("We need help in Carrefour-Feuille.", {"Carrefour-Feuilles"}),
    ("We need food incarrefour.", {"Carrefour"}),
    ("We are in Jacmelplease help.", {"Jacmel"}),
    ("We need help in Magloire ave. Ambroise.", {"Magloire Ambroise Avenue"}),
    ("We need help in Titus Bertin.", {"Bertin Titus"}),
    # sound-alike (Kreyol) spellings
    ("We need help in Matisan.", {"Martissant"}),
    ("Help us at Leyogann.", {"Leogane"}),
])
def test_place_spellings(exs, text, victims):
    ex = exs["real_haiti"]
    assert got(ex, text) == {(tuple(ex.knowledge.places[n]), "victim") for n in victims}


@pytest.mark.parametrize("map_name, text", [
    ("paper", "Many schoolchildren are trapped, please help."),  # glued English compounds are no names
    ("paper", "The stationmaster is hurt."),
    ("town", "The millstone fell on a man, he is injured."),
    ("town", "A man is trapped under the bridgehead."),
    ("town", "The town has no water, the people need help."),  # another word: no typo of Town Hall
    ("town", "The power stations are down, we need help."),  # nor of the police station
])
def test_english_words_are_no_misspelled_names(exs, map_name, text):
    assert got(exs[map_name], text) == set()


def test_alias_of_a_knowledge_file(exs):
    assert got(exs["real_haiti"], "We need food in Kwadebouke.") == {((73, 78), "victim")}


def test_category_head_is_shipped_with_its_attribution():
    from sar_pz.language.classifier import HEADS, WEIGHTS, head
    from sar_pz.language.index import ENCODER

    h = head()
    assert WEIGHTS.stat().st_size < 500_000 and h.W.shape == (384, len(HEADS))
    assert "Creative Commons Attribution 4.0" in h.meta["attribution"] and "Munro" in h.meta["attribution"]
    assert h.meta["examples"]["excluded"] >= 120  # the labelled real-text messages are not trained on
    p = h.probabilities(ENCODER.encode(["we have no food and no water at the place, please help us",
                                        "the place is burning and the walls are collapsing"]))
    assert p[0].argmax() == HEADS.index("victim") and p[1].argmax() == HEADS.index("hazard")


def test_training_script_is_reproducible(tmp_path, capsys):
    from sar_pz.language import train
    from sar_pz.language.classifier import CategoryHead

    cols = ["id", "split", "message", "original", "genre", "event", "request", "aid_related", "fire", "floods"]
    rows = [("1", "We need food and water in Carrefour please", "direct", "haiti_earthquake", "1", "1", "0", "0"),
            ("2", "Fire destroyed the market in Jacmel", "news", "NULL", "0", "0", "1", "0"),
            ("3", "The river flooded the town of Mehar", "news", "NULL", "0", "0", "0", "1"),
            ("4", "Thank you for the radio show", "direct", "haiti_earthquake", "0", "0", "0", "0"),
            ("5", "We have warm clothing and hot food to give", "direct", "usa_sandy", "0", "1", "0", "0")] * 4
    data = tmp_path / "corpus.csv"
    with open(data, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for i, (rid, msg, genre, event, req, aid, fire, flood) in enumerate(rows):
            w.writerow([str(i), "validation", msg, "", genre, event, req, aid, fire, flood])
    humaid = tmp_path / "idrisi" / "some_flood"  # a tiny IDRISI-R-like folder: its HumAID classes join the examples
    humaid.mkdir(parents=True)
    tweets = [{"text": "Families evacuated from Houston need shelter", "humAID_class": "displaced_people_and_evacuations",
               "location_mentions": [{"start_offset": 24, "end_offset": 31}]},
              {"text": "Bridge collapsed in Mehar", "humAID_class": "infrastructure_and_utility_damage",
               "location_mentions": []}]
    (humaid / "train.jsonl").write_text("".join(json.dumps(t) + "\n" for t in tweets))
    outs = []
    for k in range(2):
        out = tmp_path / f"head{k}.npz"
        assert train.main(["--data", str(data), "--exclude", "--out", str(out), "--cache", str(tmp_path / "c"),
                           "--humaid", str(humaid.parent)]) == 0
        outs.append(CategoryHead.load(out))
    assert train.humaid_examples(humaid.parent) == (["Families evacuated from the place need shelter",
                                                     "Bridge collapsed in Mehar"], [[1, 0, 0], [0, 1, 0]])
    printed = capsys.readouterr().out
    assert "held-out 20%" in printed and "victim" in printed and "AUC" in printed
    assert (outs[0].W == outs[1].W).all() and (outs[0].b == outs[1].b).all()
    assert json.loads((tmp_path / "head0.json").read_text())["attribution"].startswith("Trained on")
    assert train.main(["--data", str(tmp_path / "missing.csv")]) == 2


def test_ollama_real_evaluation_command_against_the_loopback(tmp_path, capsys):
    pytest.importorskip("langchain_ollama")
    from ollama_loopback import LoopbackOllama

    from sar_pz.language.facts import CATEGORY_DEFINITIONS
    from sar_pz.language.ollama_schema import clean_text

    gold = {clean_text(it["text"]): [dict(f, confidence=0.9) for f in it["facts"]] for it in bench.load_set(bench.REAL)}
    with LoopbackOllama(mode="good", facts=lambda text: gold.get(text, [])) as server:
        out = tmp_path / "ollama.json"
        rc = bench.main(["--backend", "ollama", "--set", "real", "--host", server.host, "--json", str(out)])
        bodies = server.chat_bodies()
    assert rc == 0
    res = json.loads(out.read_text())
    assert res["backend"] == "ollama" and res["real_sizes"]["real_test"] >= 60
    sizes = res["real_sizes"]  # the test part, and apart: the first labelled batch and the fresh second one
    assert sizes["real_test_v1"] == 83 and sizes["real_test_fresh"] >= 20
    assert sizes["real_test_v1"] + sizes["real_test_fresh"] == sizes["real_test"]
    assert res["real_test_fresh"]["overall"]["n"] == sizes["real_test_fresh"] and not res["errors"]["real_test"]
    # an oracle model: every fact it gives is gold; the backend's grounding keeps nearly all
    for part in ("real_test", "real_tuned"):
        assert res[part]["overall"]["precision"] == 1.0 and res[part]["overall"]["recall"] >= 0.9, res[part]["overall"]
    system = next(m["content"] for m in bodies[0]["messages"] if m["role"] == "system")
    for cat, definition in CATEGORY_DEFINITIONS.items():
        assert f"- {cat}: {definition}" in system
    assert len(bodies) >= res["real_sizes"]["real_test"] + res["real_sizes"]["real_tuned"]
    assert "real test (held out)" in capsys.readouterr().out


def test_ollama_evaluation_without_a_server_says_no_figure(capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert bench.main(["--backend", "ollama", "--set", "real", "--host", f"http://127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("sar-pz: error:") and "no figure was measured" in err[0]


def test_cli_fallback_warning_is_one_line(capsys, monkeypatch):
    import socket

    from sar_pz import cli

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("OLLAMA_HOST", f"http://127.0.0.1:{port}")
    assert cli.main(["extract", "--backend", "ollama", "There is a fire at the bank."]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out.strip())[0]["category"] == "hazard"
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("sar-pz: warning: ") for ln in lines), err
    assert "Warning" not in err and ".py:" not in err


def test_quick_benchmark_leaves_the_test_part_alone(monkeypatch):
    """CI runs ``sar-pz bench all --quick``: the held-out real test part is not scored there."""
    seen = {}

    def spy(which):
        seen["which"] = which
        raise RuntimeError("stop here")

    monkeypatch.setattr(bench, "load_sets", spy)
    with pytest.raises(RuntimeError):
        bench.run(quick=True)
    assert "real" not in seen["which"] and bench.TUNED_ONLY in seen["which"]
    with pytest.raises(RuntimeError):
        bench.run(quick=True, sets=("real",))  # asked for by name, it is scored
    assert seen["which"] == ("real",)


def test_spelling_stress_quick_form(monkeypatch):
    spelling = repo_script("spelling")

    loaded = []
    real_load = bench.load_sets
    monkeypatch.setattr(spelling, "load_sets", lambda which: loaded.extend(which) or real_load(which))
    res = spelling.run(quick=True, seed=1)
    assert loaded == [bench.TUNED_ONLY]  # the tuned parts only: the held-out test part is never loaded
    for part in ("train+dev", "extra"):
        r = res["parts"][part]
        assert r["messages"] == 20 and r["cases"] > 20 and 0.0 <= r["retained"] <= 1.0
        assert set(r["kinds"]) <= set(spelling.KINDS)
    assert "kreyol" in spelling.table(res)
    rng = __import__("random").Random(0)
    assert spelling.misspellings("carrefour", rng)["kreyol"] == "karrefour"


@pytest.mark.parametrize("text, expected", [
    # needs said the way real writers say them, carried to the writer's place in another sentence
    ("I am in Jacmel. We are desperate for food and water.", {"victim"}),
    ("I am in Jacmel. Please, we'll be happy to recieve some water.", {"victim"}),  # "we'll" is not a water well
    ("I am in Jacmel. What I need is: food, tent.", {"victim"}),
    ("I am in Jacmel. Here is what I'm asking for: tent, shelter, food.", {"victim"}),
    ("I am in Jacmel. We need TENTE, food, everything.", {"victim"}),
    ("I am in Jacmel. We did not get Tant.", {"victim"}),
    ("I am in Jacmel. We need potable water and medecine for flu.", {"victim"}),  # a need, not a water point
    ("I am in Jacmel. We've gotten no help here.", {"victim"}),  # no help is a need, not a retraction
    ("I am in Jacmel. What we had to eat is all done.", {"victim"}),
    ("I am in Jacmel. My house crashed while the earthquake.", {"victim"}),
    ("I am in Jacmel. My house is destroyed and I need aid.", {"victim", "hazard"}),  # homeless; the damage stays
    ("I am in Jacmel. The government has not provided any sort of help.", {"victim"}),
    # what is no need at the writer's place
    ("I am in Jacmel. Please send me some minutes for my phone.", set()),
    ("I am in Jacmel. I lost my birth certificate, what can I do.", set()),  # a missing document, not a person
    ("I am in Jacmel. I'd like to know which artist died.", set()),  # a request for information
    ("I am in Jacmel. I need to go to school.", set()),  # a weak cue does not travel to another sentence
    ("I am in Jacmel. What can I do so that I can't get sore eyes", set()),
    ("I'll be in Jacmel tomorrow.", set()),  # "I'll" is not "ill"
])
def test_need_wording_of_real_writers(exs, text, expected):
    ex = exs["real_haiti"]
    assert {cat for cell, cat in got(ex, text) if cell == tuple(ex.knowledge.places["Jacmel"])} == expected


def test_need_wording_stress_quick_form():
    needs = repo_script("needs")

    cases = needs.load_cases()
    labelled = {str(it["id"]) for it in bench.load_set(bench.REAL) + bench.load_set(bench.REAL_EXTRA)}
    assert cases and not {c["id"] for c in cases} & labelled  # no labelled message is reused
    assert {c["part"] for c in cases} == {"tune", "hold"} and {c["kind"] for c in cases} == set(needs.KINDS)
    assert all(c["part"] == needs.part_of(c["id"]) for c in cases)
    assert all(needs.part_of(i) == "hold" for i in needs.SEEN_BEFORE_SPLIT)  # hold-unseen = hold minus these
    res = needs.run(quick=True, parts=("tune",))
    assert res["rows"] and {r["part"] for r in res["rows"]} == {"tune"}
    for r in res["rows"]:
        assert r["n"] > 0 and 0.0 <= r["share"] <= 1.0
    assert "| tune |" in needs.render(res)
    assert needs.main(["--corpus", "/nonexistent.csv"]) == 2



@pytest.mark.parametrize("map_name, text, category", [
    # from two reviews of the need rules: orders to the robot, what is at a destination, offers and
    # warnings keep their facts; only the writer's own need is not at a destination
    ('paper', 'You need to go to the school, people are trapped there.', 'victim'),
    ('paper', 'You have to go to the hospital, there is a fire.', 'hazard'),
    ('paper', 'The robot has to go to the bank, two people are injured.', 'victim'),
    ('paper', 'Rescuers need to get to the mall, a child is trapped under the rubble.', 'victim'),
    ('paper', 'Someone has to go to the bank, there is a gas leak.', 'hazard'),
    ('paper', 'How can I get to the school? My daughter is trapped there.', 'victim'),
    ('paper', 'I am trying to get to the bank, my mother is stuck inside.', 'victim'),
    ('paper', 'I want to go to the bakery but there is a fire there.', 'hazard'),
    ('paper', 'How do we get to the hospital? It is the only one open.', 'poi'),
    ('real_haiti', 'How can I get to Jacmel? My family there has no food.', 'victim'),
    ('real_haiti', 'I need to go to Leogane, my children are under the rubble there.', 'victim'),
    ('real_haiti', 'We had to flee to Jacmel, there is no food there.', 'victim'),
    ('real_haiti', 'We had to run to Carrefour, we have nothing to eat.', 'victim'),
    ('paper', 'We were going to the school when it collapsed.', 'hazard'),
    ('paper', 'We are going to the school, it is a safe shelter.', 'poi'),
    ('paper', 'We are on our way to the hospital, it is open and receiving injured people.', 'poi'),
    ('real_haiti', 'I will go to Jacmel tomorrow.', ''),
    ('paper', 'Everyone needs water at the school.', 'victim'),
    ('paper', 'At the school, everybody needs medicine.', 'victim'),
    ('real_haiti', 'Everybody needs help in Leogane.', 'victim'),
    ('real_haiti', 'We are in Carrefour, all need tents.', 'victim'),
    ('paper', 'There are 20 families at the school, all need food.', 'victim'),
    ('paper', 'We want people to know the school is a safe place.', 'poi'),
    ('real_haiti', 'We want the people of Carrefour to stay calm.', ''),
    ('real_haiti', 'We want someone to repair the road in Leogane.', ''),
    ('paper', 'We would be happy to receive people at the school, we have beds.', 'poi'),
    ('paper', 'We are happy to have doctors at the hospital now.', 'poi'),
    ('paper', 'Ask for water at the mall, they distribute it.', 'poi'),
    ('paper', 'The food is over there, at the school.', ''),
    ('paper', 'My house is down the street from the bank, there is a fire at the bank.', 'hazard'),
    ('real_haiti', 'My house is down the hill from Petion-Ville.', ''),
    ('real_haiti', 'My house in Delmas 33 is destroyed.', 'victim'),
    ('paper', 'The bakery has no bread.', ''),
    ('paper', 'The shop has no rice left.', ''),
    ('paper', 'I lost my leg, I am at the school.', 'victim'),
    ('paper', 'I lost my 3 children at the school.', 'victim'),
    ('paper', "The ambulance can't get here, we are at the school.", 'hazard'),
    ('paper', 'We are at the school. We took refuge with 50 families.', 'poi'),
    ('paper', 'I am at the school. Be careful, the roof is cracking.', 'hazard'),
    ('real_haiti', 'We are going to Jacmel, please send us food there.', 'victim'),
    ('paper', 'We are heading to the bank, we need help there.', 'victim'),
    ('real_haiti', 'I want to return to Leogane, my house there is destroyed, we need tents.', 'victim'),
    ('paper', 'Please send me information about the school.', ''),
    ('paper', 'I am at the school. Please send me minutes for my phone.', ''),
    ('real_haiti', 'I am in Jacmel. Please send me the list of the dead.', ''),
    ('paper', 'I beg you to go to the hospital, it is the safest place.', 'poi'),
    ('paper', 'I am begging you to be careful at the mall, the floor is cracking.', 'hazard'),
    ('paper', 'Here is what I want you to do: check the mall, it is on fire.', 'hazard'),
    ('paper', 'What we want is the truth about the mall.', ''),
    ('paper', 'There is a gas leak at the mall, the situation is getting critical.', 'hazard'),
    ('paper', 'Anyone who would like water can come to the school, we distribute it.', 'poi'),
    ('paper', 'Anyone who needs a bed should go to the hospital.', 'poi'),
    ('real_haiti', 'I live in Leogane. My house is damaged but we are all fine.', 'hazard'),
    ('paper', 'We are at the school. Our house was broken into last night.', ''),
    ('paper', 'I lost my mum at the school.', 'victim'),
    ('real_haiti', 'I lost my 2 nieces in Leogane.', 'victim'),
    ('paper', 'I lost my eye glasses at the bank.', ''),
    ('paper', 'The money is gone from the bank.', ''),
    ('paper', "The old lady at the bank can't get up.", 'victim'),
])
def test_need_rules_keep_what_the_scenario_says(exs, map_name, text, category):
    """From a review of the need rules: each sentence gives a fact of `category` ("" for none)."""
    cats = {cat for _, cat in got(exs[map_name], text)}
    assert (category in cats) if category else not cats, cats
