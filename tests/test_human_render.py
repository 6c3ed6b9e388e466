"""``render_mode="human"`` draws as PettingZoo's envs do: after reset and after each completed
cycle, in the terminal (stdout) without a display, in a pygame window with one."""

from __future__ import annotations

import re

import gymnasium
import numpy as np
import pytest

import sar_pz  # noqa: F401  (registers the ids)
from sar_pz import human, render, sar_v0

RIGHT = 3


def frames_printed(text: str) -> list[int]:
    """The cycle numbers of the frames printed (each frame's status line "cycle N/M")."""
    return [int(n) for n in re.findall(r"^cycle (\d+)/\d+", text, flags=re.M)]


@pytest.fixture
def no_display(monkeypatch):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)


def test_aec_draws_at_reset_and_once_per_cycle_in_the_terminal(no_display, capsys):
    env = sar_v0.env(render_mode="human")
    env.reset(seed=0)
    assert frames_printed(capsys.readouterr().out) == [0]
    for cycle in range(1, 4):
        for agent in env.agents[:-1]:  # every turn but the cycle's last draws nothing
            env.step(RIGHT if agent == "robot_0" else "")
            assert capsys.readouterr().out == ""
        env.step("")
        assert frames_printed(capsys.readouterr().out) == [cycle]
    env.close()


@pytest.mark.parametrize("factory", [sar_v0.parallel_env, sar_v0.scripted_parallel_env])
def test_parallel_forms_draw_each_cycle(no_display, capsys, factory):
    env = factory(render_mode="human")
    env.reset(seed=0)
    for _ in range(3):
        env.step({a: (RIGHT if a.startswith("robot") else "") for a in env.agents})
    out = capsys.readouterr().out
    assert frames_printed(out) == [0, 1, 2, 3]
    assert "R" in out and "legend:" in out


def test_scripted_aec_and_gymnasium_env_draw_while_they_play(no_display, capsys):
    env = sar_v0.scripted_env(render_mode="human")
    env.reset(seed=0)
    env.step(RIGHT)
    env.step(RIGHT)
    assert frames_printed(capsys.readouterr().out) == [0, 1, 2]
    single = gymnasium.make("sar_pz/SAR-v0", render_mode="human")
    single.reset(seed=0)
    single.step(RIGHT)
    assert frames_printed(capsys.readouterr().out) == [0, 1]
    single.close()


def test_a_window_where_a_display_exists(monkeypatch, capsys):
    pytest.importorskip("pygame")
    pytest.importorskip("PIL")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # a real SDL display, in memory
    import pygame

    env = sar_v0.parallel_env(render_mode="human")
    env.reset(seed=0)
    view = env.unwrapped._human
    assert view.target == "window"
    env.step({a: (RIGHT if a == "robot_0" else "") for a in env.agents})
    assert capsys.readouterr().out == ""  # nothing in the terminal
    screen = pygame.display.get_surface()
    shown = pygame.surfarray.array3d(screen).transpose(1, 0, 2)
    assert np.array_equal(shown, render.render_rgb(env.unwrapped.frame()))
    assert env.render() is None
    env.close()
    assert not pygame.display.get_init()


def test_a_window_that_cannot_open_falls_back_to_the_terminal(monkeypatch, capsys):
    pytest.importorskip("pygame")
    pytest.importorskip("PIL")
    monkeypatch.setenv("SDL_VIDEODRIVER", "no-such-driver")
    env = sar_v0.env(render_mode="human")
    with pytest.warns(UserWarning, match="no window"):
        env.reset(seed=0)
    assert frames_printed(capsys.readouterr().out) == [0]
    assert env.unwrapped._human.target == "terminal"


def test_display_detection(monkeypatch, no_display):
    assert human.display_available() is (human.sys.platform in ("win32", "darwin"))
    monkeypatch.setenv("DISPLAY", ":0")
    assert human.display_available() is (human.importlib.util.find_spec("pygame") is not None
                                         and human.importlib.util.find_spec("PIL") is not None)
