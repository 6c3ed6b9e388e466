"""``render_mode="human"``: where a frame is drawn, as PettingZoo's own envs draw it.

The env draws after ``reset`` and after every completed cycle (not on each agent's turn). A frame
goes to a pygame window when one can open: pygame and Pillow are installed (``sar-pz[plots]``) and
a display exists (``DISPLAY`` or ``WAYLAND_DISPLAY``, Windows or macOS, or an explicit
``SDL_VIDEODRIVER``). Otherwise, or when the window fails to open, the frame is printed to the
terminal (standard output) as the ANSI picture. The window paces itself at the env's
``render_fps``; closing it (or ``env.close()``) ends the drawing, and later frames go to the terminal.
"""

from __future__ import annotations

import importlib.util
import os
import sys
from typing import Any

import numpy as np


def display_available() -> bool:
    """Whether a pygame window can be expected to open here."""
    if importlib.util.find_spec("pygame") is None or importlib.util.find_spec("PIL") is None:
        return False
    env = os.environ
    return bool(env.get("SDL_VIDEODRIVER") or env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")
                or sys.platform in ("win32", "darwin"))


class HumanView:
    """Draws frames for one env: a window where a display exists, else the terminal."""

    def __init__(self, fps: int = 4, window: bool | None = None) -> None:
        self.fps = fps
        self.window = display_available() if window is None else window
        self._screen: Any = None
        self._clock: Any = None

    @property
    def target(self) -> str:
        """``"window"`` or ``"terminal"``: where the next frame goes."""
        return "window" if self.window else "terminal"

    def draw(self, frame: Any) -> None:
        from sar_pz import render

        if self.window:
            try:
                self._blit(render.render_rgb(frame))
                return
            except Exception as err:  # pygame.error and friends: no window after all
                import gymnasium

                gymnasium.logger.warn(f"render_mode='human': no window ({err}); drawing in the terminal instead")
                self.close()
                self.window = False
        print(render.render_ansi(frame), flush=True)

    def _blit(self, rgb: np.ndarray) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        height, width = rgb.shape[:2]
        if self._screen is None or self._screen.get_size() != (width, height):
            pygame.display.init()
            pygame.display.set_caption("sar-pz")
            self._screen = pygame.display.set_mode((width, height))
            self._clock = pygame.time.Clock()
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                raise RuntimeError("the window was closed")
        pygame.surfarray.blit_array(self._screen, np.ascontiguousarray(rgb.transpose(1, 0, 2)))
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None
