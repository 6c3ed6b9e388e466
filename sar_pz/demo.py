"""The main job of ``make demo``: HRL with attention trained on the paper scenario through the
PettingZoo env, the scripted informants speaking and the offline extractor grounding what the
robot hears, next to HRL without attention; a results table, a learning-curve PNG, a GIF of
each greedy episode and a checkpoint of each trained robot (for ``sar-pz play --checkpoint``)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from sar_pz.extras import MissingExtra, require
from sar_pz.robot import checkpoint
from sar_pz.robot.env_trainer import EnvTrainingResult, train_in_env
from sar_pz.robot.learner import Hyperparameters
from sar_pz.scenarios import Scenario


def run_demo(scenario: Scenario, reward: str = "dense", out: Path = Path("out/demo"), episodes: int = 1500,
             language: str = "embedded", seed: int = 0, arms: tuple[str, ...] = ("hrl-att", "hrl")) -> dict[str, EnvTrainingResult]:
    """Train the arms through the env, print what they heard and how they did, save pictures
    (with the 'plots' extra; without it, the rest runs and one line says what to install)."""
    from sar_pz.render import save_gif

    out.mkdir(parents=True, exist_ok=True)
    try:
        require("plots", "PIL", "matplotlib")
        pictures = True
    except MissingExtra as err:
        pictures = False
        print(f"no GIFs or curves.png: {err}")
    print(f"scenario {scenario.name}: {scenario.rows} x {scenario.cols}, information order "
          f"{' -> '.join(scenario.info_order)}, {len(scenario.victims)} victim(s); reward {reward}; "
          f"{episodes} episodes per arm; language: {language}")
    extractor = None
    if language not in ("none", "oracle"):
        from sar_pz.language import make_extractor

        t0 = time.perf_counter()
        extractor = make_extractor(language, knowledge=scenario)
        extractor.extract("warm up: the bank")
        print(f"extractor ready in {time.perf_counter() - t0:.1f} s")
    results: dict[str, EnvTrainingResult] = {}
    for arm in arms:
        t0 = time.perf_counter()
        res = train_in_env(scenario, arm, reward, hp=Hyperparameters(episodes=episodes), seed=seed, language=language,
                           extractor=extractor, record_frames=pictures)
        results[arm] = res
        print(f"\n== {arm}: trained in {time.perf_counter() - t0:.1f} s ==")
        for h in res.heard:
            print(f"  heard {h.speaker} (first in episode {h.episode}): {h.text!r}")
            for f in h.facts:
                print(f"    grounded: {f['category']:<6} {f.get('location') or '-':<15} {tuple(f['cell'])} "
                      f"confidence {f.get('confidence', 1.0):.2f}")
        g = res.greedy
        if pictures:
            gif = out / f"greedy_{arm}.gif"
            save_gif(g.frames, gif)
        ckpt = checkpoint.save(out / arm, res.learner, reward, extra={"language": language, "trained_by": "sar-pz demo"})
        print(f"  saved the trained robot: {ckpt} (try: sar-pz play --checkpoint {ckpt})")
        print(f"  greedy route ({g.steps} steps): " + " ".join(f"{r},{c}" for r, c in g.route))
        print(f"  return {g.reward:+.0f}, collisions {g.collisions}, {'victims saved' if g.success else 'FAILED'}"
              + (f"; GIF: {gif}" if pictures else ""))
    curve_png = out / "curves.png"
    if pictures:
        _plot(results, curve_png)
    print(f"\n{'arm':<9} {'curve mean':>10} {'last 100':>9} {'steps':>6} {'collisions':>10} {'success':>8}")
    for arm, res in results.items():
        g = res.greedy
        print(f"{arm:<9} {res.curve.mean():>10.2f} {res.curve[-100:].mean():>9.1f} {g.steps:>6} "
              f"{g.collisions:>10} {str(g.success):>8}")
    print("(curve mean / last 100: mean training return per episode, over all episodes / the last 100; steps,"
          " collisions, success: the greedy episode after training. A collision is entering a hazard the robot"
          " had been told of; the paper's reward table does not price it, so compare collisions, not only return.)")
    if pictures:
        print(f"\nlearning curves: {curve_png}")
    return results


def _plot(results: dict[str, EnvTrainingResult], path: Path, window: int = 20) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for arm, res in results.items():
        c = res.curve
        smooth = np.convolve(c, np.ones(window) / window, mode="valid") if c.size >= window else c
        ax.plot(np.arange(smooth.size) + 1, smooth, label=arm, lw=1.4)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"return (moving average of {window})")
    ax.set_title("HRL with and without attention, trained through the PettingZoo env")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
