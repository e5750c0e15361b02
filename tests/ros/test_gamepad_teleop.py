"""teleop=gamepad: a pad's sticks and buttons move the sim arm's gripper in Cartesian space through
the same IK and limits as the end-effector keys. The pad is a real SDL joystick: SDL's virtual
joystick (SDL_JoystickAttachVirtual, in the SDL2 library pygame ships), which SDL reads exactly as
a USB pad."""

from __future__ import annotations

import ctypes
import glob
import os

import numpy as np
import pytest

pygame = pytest.importorskip("pygame")
pytest.importorskip("rclpy")
pytest.importorskip("mujoco")

pytestmark = pytest.mark.ros

AXIS_MAX, AXIS_MIN = 32767, -32768


class VirtualPad:
    """An SDL virtual game controller (6 axes, 11 buttons in SDL's GameController order)."""

    def __init__(self):
        libs = glob.glob(os.path.join(os.path.dirname(pygame.__file__), "..", "pygame.libs", "libSDL2-2*.so*"))
        if not libs:
            pytest.skip("pygame without its bundled SDL2 library")
        self.sdl = ctypes.CDLL(libs[0])
        self.sdl.SDL_JoystickOpen.restype = ctypes.c_void_p
        self.sdl.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
        self.sdl.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
        self.sdl.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        pygame.display.init()
        pygame.joystick.init()
        self.index = self.sdl.SDL_JoystickAttachVirtual(1, 6, 11, 1)   # SDL_JOYSTICK_TYPE_GAMECONTROLLER
        assert self.index >= 0
        self.handle = self.sdl.SDL_JoystickOpen(self.index)

    def axis(self, axis: int, value: int) -> None:
        self.sdl.SDL_JoystickSetVirtualAxis(self.handle, axis, value)

    def button(self, button: int, down: bool) -> None:
        self.sdl.SDL_JoystickSetVirtualButton(self.handle, button, int(down))

    def detach(self) -> None:
        self.sdl.SDL_JoystickClose(self.handle)
        self.sdl.SDL_JoystickDetachVirtual(self.index)
        pygame.event.pump()


def test_stick_deflection_is_speed_with_a_dead_zone():
    from joshua.control.gamepad import pad_command

    rest = pad_command([0.1, -0.1, 0.05, 0.0, 1.0, 1.0], [0] * 11, dt=0.1)   # pressed triggers move nothing
    assert not np.any(rest.delta_xyz) and rest.delta_yaw == 0 and rest.gripper is None and not rest.home
    full = pad_command([0, -1.0, 0, -1.0, 0, 0], [1, 0, 0, 0, 0, 0, 0], dt=0.1, max_speed=0.2)
    np.testing.assert_allclose(full.delta_xyz, [0.02, 0, 0.02])   # stick up = +x, right stick up = up
    assert full.gripper == "close"
    left = pad_command([-1.0, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0, 1], dt=0.1, max_speed=0.2)
    np.testing.assert_allclose(left.delta_xyz, [0, 0.02, 0])      # stick left = +y
    assert left.gripper == "open" and left.home


def test_the_pad_moves_the_gripper_and_no_pad_is_a_clear_error():
    import rclpy

    from joshua.config.compose import compose_system_config
    from joshua.control.gamepad import Gamepad
    from joshua.ros.teleop import GamepadTeleop

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pygame.display.init()
    pygame.joystick.init()
    if pygame.joystick.get_count() == 0:   # nothing plugged into this machine: the error a user sees
        with pytest.raises(RuntimeError, match=r"no gamepad 0 \(SDL sees 0\).*teleop=ee_keyboard"):
            Gamepad()
    pad = VirtualPad()
    config = compose_system_config("record", ["robot=sim_arm_pick_place"])
    rclpy.init()
    teleop = GamepadTeleop(config, rate_hz=10.0, pad=Gamepad(pad.index), max_speed=0.1)
    try:
        start = teleop.ee.copy()
        pad.axis(1, AXIS_MIN)          # left stick fully up: +x at 0.1 m/s
        for _ in range(5):             # 5 ticks of 0.1 s
            teleop.poll()
        pad.axis(1, 0)
        pad.axis(3, AXIS_MIN)          # right stick up: +z
        for _ in range(3):
            teleop.poll()
        pad.axis(3, 0)
        pos, rot = teleop.ik.site_pose(teleop.target(0.0)[:6])
        np.testing.assert_allclose(pos - start, [0.05, 0.0, 0.03], atol=2e-3)
        np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=0.02)   # fingers still point down
        teleop.poll()                  # sticks at rest: nothing moves
        np.testing.assert_allclose(teleop.ik.site_pose(teleop.target(0.0)[:6])[0], pos, atol=1e-9)
        pad.button(0, True)            # A closes the gripper
        teleop.poll()
        assert teleop.target(0.0)[6] == teleop.lower[6]
        pad.button(0, False)
        pad.button(6, True)            # Start: home
        teleop.poll()
        np.testing.assert_allclose(teleop.target(0.0), teleop.home)
        pad.button(6, False)
        pad.axis(0, AXIS_MAX)          # far out of reach to −y: joints stay in their limits, no jumps
        before = teleop.target(0.0)
        for _ in range(60):
            teleop.poll()
            q = teleop.target(0.0)
            assert np.all(q >= teleop.lower) and np.all(q <= teleop.upper)
            assert np.abs(q - before).max() <= teleop.max_joint_step + 1e-9
            before = q
        assert "Virtual" in teleop.help() or teleop.pad.name in teleop.help()
    finally:
        teleop.node.destroy_node()
        rclpy.shutdown()
        pad.detach()


def test_record_without_a_pad_stops_before_any_dataset_exists(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    pygame.display.init()
    pygame.joystick.init()
    if pygame.joystick.get_count():
        pytest.skip("a gamepad is plugged into this machine")
    root = tmp_path / "demos"
    proc = subprocess.run([sys.executable, "record.py", "ai.data_store.teleop=gamepad", f"ai.data_store.base_path={root}",
                           f"hydra.run.dir={tmp_path / 'run'}"], cwd=Path(__file__).resolve().parents[2],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr.strip().splitlines()[-1] == (
        "config error: ai.data_store.teleop: teleop=gamepad: no gamepad 0 (SDL sees 0); plug one in, or use "
        "ai.data_store.teleop=ee_keyboard")
    assert not root.exists()
