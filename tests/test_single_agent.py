"""``sar_pz/SAR-v0``, the single-agent Gymnasium env: the checkers of Gymnasium and
Stable-Baselines3, the observation layout, and agreement of its fast path with the AEC env and
with `sar_pz.world.transition` applied to a NumPy batch."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest

import sar_pz  # noqa: F401  (registers sar_pz/SAR-v0)
from informants.base import Informant
from sar_pz import sar_v0
from sar_pz.scenarios import Scenario, generate, load
from sar_pz.single_agent import SAREnv
from sar_pz.world import EVENTS, World, episode_end, transition

U, D, L, R = 0, 1, 2, 3
CX, CY, CZ, SAVE, USE = 4, 5, 6, 10, 11
TO_Z = [R, R, R, CX, D, D, L, L, CY, R, R, R, U, CZ]
ROUTE_26 = TO_Z + [L, U, L, L, L, U, U, U, R, R, U, SAVE]
HAZARDS = {(5, 6), (6, 5), (3, 6), (2, 5)}
POIS = {(4, 1), (3, 0), (2, 0), (1, 2)}
HOSPITAL = (0, 3)

GENERATED = generate(9, 13, seed=21)  # one robot, 3 informants (witnesses with templated wording)
SCENARIOS = {"paper": "paper", "generated": GENERATED}


# -- checkers ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("language", ["none", "oracle"])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_gymnasium_check_env(name, language, capsys):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("sar_pz/SAR-v0", scenario=SCENARIOS[name], language=language)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped)  # with a spec, so every render mode is tried too
    env.close()


@pytest.mark.parametrize("language", ["none", "oracle"])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_sb3_check_env(name, language):
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(SAREnv(scenario=SCENARIOS[name], language=language), warn=True)


# -- observation layout ------------------------------------------------------------------------------

def layout(env: SAREnv, obs: np.ndarray):
    """Split an observation into (cell one-hot, info bits, victims saved, channels or None)."""
    sc = env.scenario
    n, k, v = sc.rows * sc.cols, len(sc.info_order), len(sc.victims)
    head = obs[:n], obs[n:n + k], obs[n + k:n + k + v]
    rest = obs[n + k + v:]
    return (*head, rest.reshape(3, sc.rows, sc.cols) if rest.size else None)


def cells_of(grid: np.ndarray) -> set:
    return {tuple(map(int, rc)) for rc in np.argwhere(grid)}


@pytest.mark.parametrize("language,size", [("none", 49 + 3 + 1), ("oracle", 49 + 3 + 1 + 3 * 49)])
def test_observation_layout_along_the_26_step_route(language, size):
    env = SAREnv(scenario="paper", language=language)
    assert env.observation_space.shape == (size,) and env.observation_space.dtype == np.float32
    obs, info = env.reset(seed=0)
    here = (4, 1)
    held = 0
    for k, a in enumerate(ROUTE_26):
        cell, info_bits, saved, channels = layout(env, obs)
        assert obs.dtype == np.float32 and env.observation_space.contains(obs)
        assert cell.sum() == 1 and cell[here[0] * 7 + here[1]] == 1
        assert list(info_bits) == [1] * held + [0] * (3 - held)
        assert list(saved) == [0]
        if language == "oracle":
            told = k > len(TO_Z) - 1
            if not told:
                assert not channels.any(), k
            else:
                assert cells_of(channels[0]) == HAZARDS
                assert cells_of(channels[1]) == POIS
                assert cells_of(channels[2]) == {HOSPITAL}
                assert set(np.unique(channels)) == {0.0, 1.0}
        else:
            assert channels is None
        obs, r, term, trunc, info = env.step(a)
        if a < 4:
            here = (here[0] + (-1, 1, 0, 0)[a], here[1] + (0, 0, -1, 1)[a])
        elif a in (CX, CY, CZ):
            held += 1
        if k == len(TO_Z) - 1:  # the collect-Z step: the answer arrives with its observation
            assert info["speaker"] == 3 and info["utterance"].startswith("Hey, there's a victim")
            (said,) = info["ground_truth"]
            assert said["speaker"] == "informant_2" and said["text"] == info["utterance"]
            assert len(said["facts"]) == 9
            if language == "oracle":  # info["facts"]: what the robot grounded (the said facts, confidence 1)
                assert [{k: f[k] for k in ("location", "cell", "category")} for f in info["facts"]] == said["facts"]
                assert all(f["confidence"] == 1.0 for f in info["facts"])
            else:
                assert info["facts"] == []
        else:
            assert info["speaker"] == 0 and info["utterance"] == "" and info["ground_truth"] == []
    assert term and not trunc and r == 99.0
    cell, info_bits, saved, channels = layout(env, obs)
    assert cell[0 * 7 + 3] == 1 and list(info_bits) == [1, 1, 1] and list(saved) == [1]
    if language == "oracle":  # still known at the end
        assert cells_of(channels[0]) == HAZARDS


class Retracting(Informant):
    """Says the bank is on fire (confidence 0.5) when asked, and next cycle that it is clear."""

    def reset(self, seed=None):
        super().reset(seed)
        self.stage = 0

    def act(self, observation):
        self.said = []
        if observation["asked"].any():
            self.stage = 1
            self.said = [{"location": "bank", "cell": [6, 5], "category": "hazard", "confidence": 0.5}]
            return "Maybe a fire at the bank."
        if self.stage == 1:
            self.stage = 2
            self.said = [{"location": "bank", "cell": [6, 5], "category": "clear"}]
            return "The bank is fine after all."
        return ""


def test_oracle_confidence_and_clear_with_a_custom_informant():
    env = SAREnv(scenario="paper", language="oracle", informants={"informant_2": Retracting()})
    env.reset(seed=0)
    for a in TO_Z:
        obs, *_ = env.step(a)
    channels = layout(env, obs)[3]
    assert channels[0, 6, 5] == 0.5 and channels.sum() == 0.5
    obs, _, _, _, info = env.step(USE)
    assert info["utterance"] == "The bank is fine after all." and info["facts"][0]["category"] == "clear"
    assert not layout(env, obs)[3].any()


# -- agreement of the fast path, the AEC env and the rules -------------------------------------------

def run_sar(env: SAREnv, seed: int, actions) -> list[tuple]:
    _, info = env.reset(seed=seed)
    traj = [("reset", info["state"], info["utterance"], info["speaker"])]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        pos = divmod(int(np.argmax(obs[:env._cells])), env.scenario.cols)
        traj.append((pos, r, term, trunc, info["event"], info["collisions"], info["hazard_entries"],
                     info["utterance"], info["speaker"], info["ground_truth"]))
        if term or trunc:
            break
    return traj


def run_aec(env, seed: int, actions) -> list[tuple]:
    env.reset(seed=seed)
    raw = env.unwrapped
    obs, r, term, trunc, info = env.last()
    traj = [("reset", raw.states[0], obs["utterance"], obs["speaker"])]
    for a in actions:
        env.step(int(a))
        obs, r, term, trunc, info = env.last()
        pos = (int(obs["position"][0]), int(obs["position"][1]))
        traj.append((pos, r, term, trunc, info["event"], info["collisions"], info["hazard_entries"],
                     obs["utterance"], obs["speaker"], info["ground_truth"]))
        if term or trunc:
            env.step(None)
            assert env.agents == []
            break
    return traj


def planned_route(sc) -> list[int]:
    """The deaf shortest-path robot's whole route (collects every type, saves every victim)."""
    from sar_pz.scripted_robot import ShortestPathRobot

    env = sar_v0.scripted_env(scenario=sc)
    env.reset(seed=0)
    robot = ShortestPathRobot(env.unwrapped.scenario, listen=False)
    actions = []
    for agent in env.agent_iter():
        obs, r, term, trunc, info = env.last()
        if term or trunc:
            env.step(None)
            continue
        actions.append(robot.act(obs))
        env.step(actions[-1])
    assert info["event"] == "save"
    return actions


@pytest.mark.parametrize("reward", ["dense", "sparse"])
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_fast_path_agrees_with_aec(name, reward):
    sc = SCENARIOS[name]
    fast = SAREnv(scenario=sc, reward=reward, language="oracle")
    aec = sar_v0.scripted_env(scenario=sc, reward=reward)
    limit = fast.world_env.max_cycles
    route = planned_route(sc)
    rng = np.random.default_rng([len(name), len(reward)])
    lengths, spoke, saves = [], 0, 0
    for episode in range(200):
        seed = int(rng.integers(2**31))
        # a random prefix of the planned route (so informants get asked and victims saved), then
        # random actions, biased towards moves so that episodes get somewhere
        k = int(rng.integers(len(route) + 1)) if episode % 2 else 0
        tail = np.where(rng.random(limit) < 0.5, rng.integers(0, 4, limit), rng.integers(0, 14, limit))
        actions = np.concatenate([np.array(route[:k], np.int64), tail])[:limit]
        a, b = run_sar(fast, seed, actions), run_aec(aec, seed, actions)
        assert a == b, f"episode {episode} (seed {seed}) differs"
        lengths.append(len(a) - 1)
        spoke += sum(1 for step in a[1:] if step[7])
        saves += a[-1][4] == "save"
    assert max(lengths) == limit  # some ran into the step limit
    assert min(lengths) < limit  # some ended otherwise
    assert spoke > 0 and saves > 0


def test_fast_path_agrees_with_aec_along_informed_routes():
    """Routes that do make the informants speak, with templated (seeded) wording."""
    sc = GENERATED
    fast, aec = SAREnv(scenario=sc, language="oracle"), sar_v0.scripted_env(scenario=sc)
    actions = planned_route(sc)
    for seed in range(10):
        a, b = run_sar(fast, seed, actions), run_aec(aec, seed, actions)
        assert a == b
        assert a[-1][2] is True and a[-1][4] == "save"
        assert sum(1 for step in a[1:] if step[7]) == len(sc.info_order)  # every witness answered


def batched_rollout(world: World, actions: np.ndarray):
    """Run every row of `actions` through `transition` / `episode_end` at once (NumPy tables)."""
    t = world.tables
    n, limit = actions.shape
    (start,) = world.start_states()
    s = np.full(n, start, np.int64)
    saved = np.zeros(n, np.int64)
    live = np.ones(n, bool)
    out = {k: np.zeros((n, limit), np.float64 if k == "reward" else np.int64)
           for k in ("state", "reward", "event", "terminated", "truncated", "collision", "entered")}
    out["live"] = np.zeros((n, limit), bool)
    for c in range(limit):
        s2, ev, r, saved2, entered, collided, _asked = transition(t, s, actions[:, c], saved)
        term, trunc = episode_end(t, ev, saved2, c + 1)
        r = r + trunc * t.timeout_reward
        out["live"][:, c] = live
        for k, v in (("state", s2), ("reward", r), ("event", ev), ("terminated", term), ("truncated", trunc),
                     ("collision", collided), ("entered", entered)):
            out[k][:, c] = v
        s = np.where(live, s2, s)
        saved = np.where(live, saved2, saved)
        live = live & ~(term.astype(bool) | trunc.astype(bool))
    assert not live.any()
    return out


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_fast_path_and_aec_agree_with_batched_rules(name):
    sc = SCENARIOS[name]
    fast = SAREnv(scenario=sc, language="none")
    aec = sar_v0.scripted_env(scenario=sc)
    world = fast.world_env.world
    limit = world.max_cycles
    rng = np.random.default_rng(7)
    n = 256
    actions = np.where(rng.random((n, limit)) < 0.6, rng.integers(0, 4, (n, limit)), rng.integers(0, 14, (n, limit)))
    batch = batched_rollout(world, actions)
    ends = {"ditch": 0, "save": 0, "limit": 0}
    for i in range(n):
        _, info = fast.reset(seed=i)
        aec.reset(seed=i)
        raw = aec.unwrapped
        collisions = entries = 0
        for c in range(limit):
            assert batch["live"][i, c]
            obs, r, term, trunc, info = fast.step(int(actions[i, c]))
            aec.step(int(actions[i, c]))
            _, r2, term2, trunc2, info2 = aec.last()
            collisions += batch["collision"][i, c]
            entries += batch["entered"][i, c]
            expected = (int(batch["state"][i, c]), float(batch["reward"][i, c]), bool(batch["terminated"][i, c]),
                        bool(batch["truncated"][i, c]), EVENTS[batch["event"][i, c]], collisions, entries)
            assert (info["state"], r, term, trunc, info["event"], info["collisions"], info["hazard_entries"]) \
                == expected, (i, c)
            assert (raw.states[0], r2, term2, trunc2, info2["event"], info2["collisions"],
                    info2["hazard_entries"]) == expected, (i, c)
            assert int(np.argmax(obs[:world.n_cells])) == int(batch["state"][i, c]) // world.n_held
            if term or trunc:
                ends["ditch" if info["event"] == "ditch" else "save" if term else "limit"] += 1
                aec.step(None)
                break
        if c + 1 < limit:
            assert not batch["live"][i, c + 1]
    assert ends["ditch"] > 0 and ends["limit"] > 0


def test_batched_rules_reproduce_the_paper_routes():
    world = World(load("paper"), "dense")
    route_24 = TO_Z + [R, U, U, U, L, U, L, L, U, SAVE]
    padded = np.array([route_24 + [USE] * 26, ROUTE_26 + [USE] * 24])
    out = batched_rollout(world, padded)
    returns = (out["reward"] * out["live"]).sum(axis=1)
    assert list(returns) == [106.0, 104.0]
    assert list((out["collision"] * out["live"]).sum(axis=1)) == [3, 0]
    assert list(out["live"].sum(axis=1)) == [24, 26]


# -- misuse and helpers ------------------------------------------------------------------------------

def test_bad_language():
    with pytest.raises(ValueError, match="language"):
        SAREnv(language="bogus")
    with pytest.raises(ValueError, match="language"):
        gymnasium.make("sar_pz/SAR-v0", language="bogus")


def test_several_robots_are_refused():
    with pytest.raises(ValueError, match="sar_v0"):
        SAREnv(scenario=generate(8, 8, seed=1, n_robots=2))


def test_step_outside_an_episode():
    env = SAREnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)  # before the first reset
    env.reset(seed=0)
    _, r, term, trunc, _ = env.step(D)  # into the ditch at (5, 1)
    assert (r, term, trunc) == (-31.0, True, False)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    env.step(0)  # fine again


def test_render_before_reset():
    with pytest.raises(RuntimeError, match="reset"):
        SAREnv(render_mode="ansi").render()


def test_reset_without_seed_after_a_seeded_one_is_reproducible():
    """Unseeded resets continue a seeded one's sequence: same starts, same (templated) words."""
    route = planned_route(GENERATED)

    def episodes(env):
        out = []
        for k in range(4):
            env.reset(seed=3) if k == 0 else env.reset()
            said = []
            for a in route:
                obs, r, term, trunc, info = env.step(a)
                said.append(info["utterance"])
            out.append((tuple(said), term))
        return out

    a, b = episodes(SAREnv(scenario=GENERATED)), episodes(SAREnv(scenario=GENERATED))
    assert a == b
    assert all(term for _, term in a)
    assert sum(1 for said, _ in a for u in said if u) == 4 * len(GENERATED.info_order)


def test_action_masks():
    env = SAREnv()
    env.reset(seed=0)
    mask = env.action_masks()
    assert mask.shape == (14,) and mask.dtype == bool and mask.all()
    _, _, _, _, info = env.step(R)
    assert np.array_equal(env.action_masks(), info["action_mask"].astype(bool))

    useful = Scenario.from_dict(dict(load("paper").to_dict(), action_mask="useful"))
    env = SAREnv(scenario=useful)
    env.reset(seed=0)
    mask = env.action_masks()
    assert mask.shape == (14,) and mask.dtype == bool
    assert list(np.flatnonzero(mask)) == [0, 1, 2, 3]  # only moves (even the fatal one) at the start
    for a in [R, R, R]:
        env.step(a)
    assert list(np.flatnonzero(env.action_masks())) == [0, 1, 2, 3, CX]


def test_embedded_language_puts_the_extracted_facts_into_the_channels():
    """SAR-v0 with the real offline extractor: after collect Z the channels hold the paper's
    grounding (4 hazards, 4 points of interest, the victim), weighted by confidence."""
    env = SAREnv(scenario="paper", language="embedded")
    obs, _ = env.reset(seed=0)
    for a in TO_Z:
        obs, r, term, trunc, info = env.step(a)
    assert info["speaker"] == 3 and {tuple(f["cell"]) for f in info["facts"]} == HAZARDS | POIS | {HOSPITAL}
    _, _, _, channels = layout(env, obs)
    assert cells_of(channels[0]) == HAZARDS and cells_of(channels[1]) == POIS and cells_of(channels[2]) == {HOSPITAL}
    assert 0.5 < channels.max() <= 1.0 and env.observation_space.contains(obs)
