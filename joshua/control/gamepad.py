"""A gamepad as an end-effector velocity command, read through SDL (pygame's game-controller and
joystick modules).

Layout (Xbox names; SDL's controller database maps every pad it knows onto them, and a pad it does
not know is read in Linux's xpad joystick layout):

| control | motion |
| --- | --- |
| left stick up / down | gripper +x / −x (away from / towards the robot base) |
| left stick left / right | +y / −y |
| right stick up / down | up / down |
| right stick left / right | yaw + / − |
| A / B | close / open the gripper |
| Start | home |

Stick deflection is speed: full deflection moves `max_speed` m/s (and `yaw_speed` rad/s); a dead
zone keeps a resting stick still. SDL needs no window for joysticks, so this runs headless.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass

import numpy as np

# SDL's GameController order, which SDL's mapping database gives every known pad (axes in [-1, 1],
# y down; triggers rest at 0); pads SDL has no mapping for are read in the xpad joystick layout.
AXES = {"left_x": 0, "left_y": 1, "right_x": 2, "right_y": 3}
BUTTONS = {"a": 0, "b": 1, "start": 6}
XPAD_AXES = (0, 1, 3, 4, 2, 5)                        # joystick axis per GameController axis
XPAD_BUTTONS = (0, 1, 2, 3, 6, 8, 7, 9, 10, 4, 5)     # joystick button per GameController button
DEAD_ZONE = 0.15


@dataclass
class PadCommand:
    delta_xyz: np.ndarray      # m, world frame, for this tick
    delta_yaw: float           # rad, for this tick
    gripper: str | None        # "close", "open" or None
    home: bool


def shaped(value: float, dead_zone: float = DEAD_ZONE) -> float:
    """Stick value in [-1, 1] → speed fraction: 0 inside the dead zone, rising linearly to ±1."""
    magnitude = abs(value)
    if magnitude <= dead_zone:
        return 0.0
    return float(np.sign(value) * min(1.0, (magnitude - dead_zone) / (1.0 - dead_zone)))


def pad_command(axes: list[float], buttons: list[int], dt: float, max_speed: float = 0.15,
                yaw_speed: float = 1.0) -> PadCommand:
    """One tick's end-effector motion from the pad's axes (SDL's [-1, 1], y down) and buttons."""
    def axis(name: str) -> float:
        index = AXES[name]
        return shaped(axes[index]) if index < len(axes) else 0.0

    def pressed(name: str) -> bool:
        index = BUTTONS[name]
        return index < len(buttons) and bool(buttons[index])

    step = max_speed * dt
    delta = np.array([-axis("left_y"), -axis("left_x"), -axis("right_y")]) * step
    gripper = "close" if pressed("a") else "open" if pressed("b") else None
    return PadCommand(delta, -axis("right_x") * yaw_speed * dt, gripper, pressed("start"))


class Gamepad:
    """The first (or `index`-th) pad SDL sees. Raises RuntimeError naming what to do when none is."""

    def __init__(self, index: int = 0):
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")   # joystick events need SDL's event loop, not a window
        try:
            with warnings.catch_warnings():   # pygame's own import of the deprecated pkg_resources
                warnings.simplefilter("ignore", UserWarning)
                import pygame
                from pygame._sdl2 import controller
        except ImportError as err:
            raise RuntimeError("teleop=gamepad needs pygame (pip install 'joshua[teleop]')") from err
        self._pygame = pygame
        pygame.display.init()
        pygame.joystick.init()
        controller.init()
        pygame.event.pump()
        count = pygame.joystick.get_count()
        if index >= count:
            raise RuntimeError(f"teleop=gamepad: no gamepad {index} (SDL sees {count}); plug one in, or use "
                               "ai.data_store.teleop=ee_keyboard")
        self.controller = controller.Controller(index) if controller.is_controller(index) else None
        self.joystick = None if self.controller else pygame.joystick.Joystick(index)
        self.name = self.controller.name if self.controller else self.joystick.get_name()

    def read(self) -> tuple[list[float], list[int]]:
        """Axes in [-1, 1] and buttons, both in SDL's GameController order."""
        self._pygame.event.pump()
        if self.controller is not None:
            pad = self.controller
            return [pad.get_axis(i) / 32767.0 for i in range(6)], [int(pad.get_button(i)) for i in range(11)]
        js = self.joystick
        axes = [js.get_axis(i) if i < js.get_numaxes() else 0.0 for i in XPAD_AXES]
        buttons = [js.get_button(i) if i < js.get_numbuttons() else 0 for i in XPAD_BUTTONS]
        return axes, buttons

    def close(self) -> None:
        (self.controller or self.joystick).quit()
