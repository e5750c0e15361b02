"""Teleoperators that drive the (simulated) robot so recording runs end to end without hardware.

`ScriptedTeleop` publishes smooth, deterministic joint targets (a sum of slow sines around each
joint's default position, inside its limits) on robot.command_topic at a fixed rate — the
"operator" of tests, benches and demos. `KeyboardTeleop` holds a target per joint that keys move
(1–7 pick a joint, +/- or w/s move it, 0 goes home) and publishes it at the same rate, as a leader
arm would. Both publish std_msgs/Float64MultiArray in robot.joints order.

Run beside a recorder: `python -m joshua.ros.teleop scripted` (or `keyboard`), optionally
`--config preset.pbtxt` for another robot.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import threading
from collections.abc import Callable

import numpy as np

from joshua.proto import joshua_pb2
from joshua.ros import transport

log = logging.getLogger(__name__)

DEFAULT_RATE_HZ = 30.0


class _Teleop:
    """A node that publishes a joint target vector on robot.command_topic at `rate_hz`."""

    def __init__(self, config: joshua_pb2.SystemConfig, node_name: str, rate_hz: float = DEFAULT_RATE_HZ):
        from rclpy.node import Node
        from rclpy.qos import QoSProfile
        from std_msgs.msg import Float64MultiArray

        joints = config.robot.joints
        if not len(joints) or not config.robot.command_topic:
            raise ValueError("teleop needs robot.joints and robot.command_topic")
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.home = np.clip(np.array([j.default_position for j in joints]), self.lower, self.upper)
        self.node = Node(node_name)
        self._msg = Float64MultiArray
        self._pub = self.node.create_publisher(Float64MultiArray, config.robot.command_topic, QoSProfile(depth=10))
        self._t0 = self.node.get_clock().now().nanoseconds * 1e-9
        self.published = 0
        self.node.create_timer(1.0 / rate_hz, self._tick)

    def target(self, t: float) -> np.ndarray:
        raise NotImplementedError

    def _tick(self) -> None:
        t = self.node.get_clock().now().nanoseconds * 1e-9 - self._t0
        q = np.clip(self.target(t), self.lower, self.upper)
        self._pub.publish(self._msg(data=[float(x) for x in q]))
        self.published += 1


class ScriptedTeleop(_Teleop):
    """Deterministic smooth motion: joint i follows home + a_i (sin(w_i t + p_i) + 0.5 sin(2.3 w_i t))."""

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, seed: int = 0):
        super().__init__(config, "scripted_teleop", rate_hz)
        rng = np.random.default_rng(seed)
        n = len(self.home)
        span = np.minimum(self.upper - self.home, self.home - self.lower)
        self.amplitude = 0.4 * np.maximum(span, 0.0) / 1.5
        self.omega = 2 * math.pi * rng.uniform(0.1, 0.35, size=n)
        self.phase = rng.uniform(0, 2 * math.pi, size=n)

    def target(self, t: float) -> np.ndarray:
        wave = np.sin(self.omega * t + self.phase) + 0.5 * np.sin(2.3 * self.omega * t)
        return self.home + self.amplitude * wave


class KeyboardTeleop(_Teleop):
    """Keys move one joint at a time; the target is published continuously."""

    HELP = "teleop keys: 1-9 pick joint, +/w raise, -/s lower, 0 home"

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, step_fraction: float = 0.02):
        super().__init__(config, "keyboard_teleop", rate_hz)
        self.q = self.home.copy()
        self.step = step_fraction * (self.upper - self.lower)
        self.joint = 0
        self._lock = threading.Lock()

    def target(self, t: float) -> np.ndarray:
        with self._lock:
            return self.q.copy()

    def handle_key(self, key: str) -> bool:
        with self._lock:
            if key.isdigit() and key != "0" and int(key) <= len(self.q):
                self.joint = int(key) - 1
            elif key in "+=w":
                self.q[self.joint] = min(self.upper[self.joint], self.q[self.joint] + self.step[self.joint])
            elif key in "-_s":
                self.q[self.joint] = max(self.lower[self.joint], self.q[self.joint] - self.step[self.joint])
            elif key == "0":
                self.q = self.home.copy()
            else:
                return False
        return True


def make_teleop(config: joshua_pb2.SystemConfig) -> _Teleop | None:
    """The teleoperator data_store.teleop names ("" = an external one: nothing started here)."""
    kind = config.ai.data_store.teleop
    rate = config.ai.data_store.fps or DEFAULT_RATE_HZ
    if kind == "scripted":
        return ScriptedTeleop(config, rate)
    if kind == "keyboard":
        log.info(KeyboardTeleop.HELP)
        return KeyboardTeleop(config, rate)
    return None


class TerminalKeys:
    """Read single keys from a terminal (cbreak mode) in a thread and offer each to the handlers
    in order until one takes it. Does nothing when stdin is not a terminal (tests, services)."""

    def __init__(self, handlers: list[Callable[[str], bool]] | None = None):
        self.handlers = list(handlers or [])
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved = None

    def add_handler(self, handler: Callable[[str], bool]) -> None:
        self.handlers.append(handler)

    def __enter__(self) -> TerminalKeys:
        if not sys.stdin.isatty():
            return self
        import termios
        import tty

        fd = sys.stdin.fileno()
        self._saved = termios.tcgetattr(fd)
        tty.setcbreak(fd)
        self._thread = threading.Thread(target=self._read, args=(fd,), name="joshua-keys", daemon=True)
        self._thread.start()
        return self

    def _read(self, fd: int) -> None:
        import select

        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                continue
            key = os.read(fd, 1).decode(errors="ignore")
            for handler in self.handlers:
                if handler(key):
                    break

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1)
        if self._saved is not None:
            import termios

            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self._saved)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Drive the robot from a script or the keyboard.")
    parser.add_argument("kind", choices=["scripted", "keyboard"])
    parser.add_argument("--config", help="SystemConfig .pbtxt (default: conf/record.yaml's robot)")
    parser.add_argument("--rate", type=float, default=DEFAULT_RATE_HZ, help="publish rate (Hz)")
    parser.add_argument("--duration", type=float, default=0.0, help="seconds to run (0 = until Ctrl-C)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")

    import rclpy

    if args.config:
        from joshua.config import load_pbtxt

        config = load_pbtxt(args.config)
    else:
        from joshua.config.compose import compose_system_config

        config = compose_system_config("record")
    transport.configure()
    rclpy.init()
    teleop = ScriptedTeleop(config, args.rate) if args.kind == "scripted" else KeyboardTeleop(config, args.rate)
    if args.kind == "keyboard":
        log.info(KeyboardTeleop.HELP)
    keys = TerminalKeys([teleop.handle_key] if isinstance(teleop, KeyboardTeleop) else [])
    try:
        with keys:
            if args.duration:
                end = teleop.node.get_clock().now().nanoseconds * 1e-9 + args.duration
                while rclpy.ok() and teleop.node.get_clock().now().nanoseconds * 1e-9 < end:
                    rclpy.spin_once(teleop.node, timeout_sec=0.1)
            else:
                rclpy.spin(teleop.node)
    except KeyboardInterrupt:
        pass
    finally:
        teleop.node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
