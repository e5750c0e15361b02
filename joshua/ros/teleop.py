"""Teleoperators that drive the (simulated) robot so recording runs end to end without hardware.

`ScriptedTeleop` publishes smooth, deterministic joint targets (a sum of slow sines around each
joint's default position, inside its limits) on robot.command_topic at a fixed rate — the
"operator" of tests, benches and demos. `KeyboardTeleop` holds a target per joint that keys move
(1..N pick a joint for an N-joint robot, [ / ] step through them, +/- or w/s move it, 0 goes home),
shows the selected joint and the targets after every key, and publishes them at the same rate, as a
leader arm would. Both publish std_msgs/Float64MultiArray in robot.joints order.

Run beside a running robot, e.g. the simulated arm (`python -m joshua.ros.sim_robot`) or a recorder
that starts it (`python record.py ai.data_store.teleop=''`): `python -m joshua.ros.teleop keyboard`
(or `scripted`), optionally `--config preset.pbtxt` for another robot. Without a robot listening on
robot.command_topic the keys move nothing, and it says so.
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

from joshua.config.data_store import TELEOPS
from joshua.proto import joshua_pb2
from joshua.ros import transport
from joshua.ros.resets import episode_status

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

    def target(self, t: float) -> np.ndarray | None:
        """The joint targets to publish now; None publishes nothing this tick (the robot holds)."""
        raise NotImplementedError

    def _tick(self) -> None:
        t = self.node.get_clock().now().nanoseconds * 1e-9 - self._t0
        target = self.target(t)
        if target is None:
            return
        q = np.clip(target, self.lower, self.upper)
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
    """Keys move one joint at a time; the target is published continuously. Digits 1..9 pick one of
    the first nine joints, [ and ] step through all of them; every key that changes something logs
    the selected joint and the targets (`status()`), so the operator sees what a key did."""

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, step_fraction: float = 0.02):
        super().__init__(config, "keyboard_teleop", rate_hz)
        self.names = [j.name for j in config.robot.joints]
        self.q = self.home.copy()
        self.step = step_fraction * (self.upper - self.lower)
        self.joint = 0
        self._lock = threading.Lock()

    def help(self) -> str:
        n = len(self.q)
        pick = "1 picks the joint" if n == 1 else f"1-{min(n, 9)} pick a joint"
        return (f"keyboard teleop ({n} joints: {', '.join(f'{i + 1} {name}' for i, name in enumerate(self.names))}): "
                f"{pick}, [ / ] previous / next, +/w raise, -/s lower, 0 home")

    def status(self) -> str:
        """The selected joint and every target, the selected one in [brackets]."""
        with self._lock:
            i, q = self.joint, self.q.copy()
        targets = " ".join(f"[{v:+.3f}]" if k == i else f"{v:+.3f}" for k, v in enumerate(q))
        return (f"joint {i + 1}/{len(q)} {self.names[i]} {q[i]:+.3f} "
                f"(limits {self.lower[i]:+.3f}..{self.upper[i]:+.3f}) | targets {targets}")

    def target(self, t: float) -> np.ndarray:
        with self._lock:
            return self.q.copy()

    def handle_key(self, key: str) -> bool:
        with self._lock:
            n = len(self.q)
            if key.isdigit() and key != "0":
                if int(key) > n:  # taken (not left to other handlers) and said, not silently dropped
                    log.warning("key %s: this robot has %d joint%s (1-%d pick one)", key, n, "s" * (n > 1), min(n, 9))
                    return True
                self.joint = int(key) - 1
            elif key in ("[", "]"):
                self.joint = (self.joint + (1 if key == "]" else -1)) % n
            elif key in "+=w":
                self.q[self.joint] = min(self.upper[self.joint], self.q[self.joint] + self.step[self.joint])
            elif key in "-_s":
                self.q[self.joint] = max(self.lower[self.joint], self.q[self.joint] - self.step[self.joint])
            elif key == "0":
                self.q = self.home.copy()
            else:
                return False
        log.info("%s", self.status())
        return True


class _ArmState:
    """The newest joint state, box pose, goal and episode from the sim robot's topics."""

    def __init__(self, node, config: joshua_pb2.SystemConfig):
        from geometry_msgs.msg import PointStamped
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String

        from joshua.ros import io as rosio

        self.names = [j.name for j in config.robot.joints]
        self.q = self.box = self.goal = None
        self.episode = -1
        self.over = False  # the sim has judged the current episode (success / timeout)
        # messages of each input since the current episode's status: the first after it may still
        # have been sampled before the reset
        self.fresh = {"q": 0, "box": 0, "goal": 0}
        sim = config.robot.sim
        node.create_subscription(JointState, config.robot.joint_state_topic or "/joint_states",
                                 lambda m: self._set("q", rosio.joint_state_to_arrays(m, self.names).positions),
                                 qos_profile_sensor_data)
        if sim.object_topic:
            node.create_subscription(Float64MultiArray, sim.object_topic,
                                     lambda m: self._set("box", np.asarray(m.data, np.float64)), qos_profile_sensor_data)
        if sim.target_topic:
            node.create_subscription(PointStamped, sim.target_topic,
                                     lambda m: self._set("goal", rosio.point_msg_to_array(m)), qos_profile_sensor_data)
        if sim.episode_topic:
            node.create_subscription(String, sim.episode_topic, self._on_episode, 10)

    def _on_episode(self, msg) -> None:
        try:
            status = episode_status(msg.data)
        except ValueError as err:
            log.warning("unreadable episode status (%s): %r", err, msg.data[:200])
            return
        if status["episode"] != self.episode:
            self.fresh = dict.fromkeys(self.fresh, 0)
        self.episode, self.over = status["episode"], status.get("state", "running") != "running"

    def _set(self, name: str, value: np.ndarray) -> None:
        setattr(self, name, value)
        self.fresh[name] += 1

    def settled(self) -> bool:
        """Two messages of every input since the episode's status: the state shows this episode."""
        return min(self.fresh.values()) >= 2


def _arm_model(config: joshua_pb2.SystemConfig):
    import mujoco

    from joshua.envs.core import resolve_mjcf

    return mujoco.MjModel.from_xml_path(str(resolve_mjcf(config.robot.mjcf or "joshua/envs/assets/sim_arm.xml")))


class ExpertTeleop(_Teleop):
    """The scripted pick-and-place expert (joshua/control/expert.py) as a teleoperator: it reads the
    sim robot's joint state, box pose and goal, restarts with every new episode, and publishes its
    joint targets on robot.command_topic exactly as a person's teleop would."""

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, seed: int = 0):
        from joshua.control.expert import PickPlaceExpert

        super().__init__(config, "expert_teleop", rate_hz)
        if not (config.robot.sim.object_topic and config.robot.sim.target_topic):
            raise ValueError("the expert teleop needs robot.sim.object_topic and robot.sim.target_topic "
                             "(robot=sim_arm_pick_place)")
        self.state = _ArmState(self.node, config)
        self.expert = PickPlaceExpert(_arm_model(config), 1.0 / rate_hz)
        self.seed, self._episode = seed, None

    def target(self, t: float) -> np.ndarray | None:
        st = self.state
        if st.q is None or st.box is None or st.goal is None:
            return self.home
        if st.over:
            # judged: hold until the next episode starts, so no command of this plan, computed from
            # the next episode's reset state before its status arrives, lands in it
            return None
        if st.episode != self._episode:  # a new episode: a fresh plan (its noise seeded by the episode)
            if not st.settled():
                return None  # the plan starts from the arm as the reset left it, not as it was before
            self._episode = st.episode
            self.expert.reset(self.seed + max(st.episode, 0))
        return self.expert.act(st.q, st.box[:3], st.box[3:7], st.goal)


class EndEffectorTeleop(_Teleop):
    """Cartesian keyboard teleop: keys move the gripper in x/y/z and yaw, IK (joshua/control/ik.py)
    turns that into joint targets inside the joint limits, at most `max_joint_step` rad per key.
    The fingers point down; g/h close and open the gripper."""

    HELP = ("end-effector teleop: w/s +x/−x  a/d +y/−y  r/f up/down  q/e yaw  g close  h open  0 home  "
            "(steps of {step:.0f} mm / {yaw:.0f}°)")
    KEYS = {"w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "r": (2, 1), "f": (2, -1)}

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, step_m: float = 0.01,
                 yaw_step: float = 0.1, max_joint_step: float = 0.3):
        from joshua.control.ik import ArmIK

        super().__init__(config, "ee_teleop", rate_hz)
        names = [j.name for j in config.robot.joints]
        self.arm = [n for n in names if n != "gripper"]
        self.grip = names.index("gripper") if "gripper" in names else -1
        self.ik = ArmIK(_arm_model(config), self.arm)
        self.step_m, self.yaw_step, self.max_joint_step = step_m, yaw_step, max_joint_step
        self._lock = threading.Lock()
        self.q = self.home.copy()
        self.ee, rot = self.ik.site_pose(self.q[: len(self.arm)])
        self.yaw = float(np.arctan2(-rot[0, 1], rot[1, 1]))
        self.last_error = 0.0

    def help(self) -> str:
        return self.HELP.format(step=self.step_m * 1e3, yaw=np.degrees(self.yaw_step))

    def target(self, t: float) -> np.ndarray:
        with self._lock:
            return self.q.copy()

    def move(self, delta_xyz: np.ndarray, delta_yaw: float = 0.0) -> float:
        """Step the gripper by delta (m, world frame) and yaw (rad); returns the IK's remaining error."""
        from joshua.control.ik import down_rotation

        with self._lock:
            n = len(self.arm)
            goal, yaw = self.ee + np.asarray(delta_xyz, np.float64), self.yaw + delta_yaw
            q, err = self.ik.solve(self.q[:n], goal, down_rotation(yaw))
            step = np.clip(q - self.q[:n], -self.max_joint_step, self.max_joint_step)  # no jumps through a singularity
            self.q[:n] = np.clip(self.q[:n] + step, self.lower[:n], self.upper[:n])
            self.ee, _ = self.ik.site_pose(self.q[:n])
            self.yaw, self.last_error = yaw, float(np.linalg.norm(self.ee - goal))
            return self.last_error

    def set_gripper(self, closed: bool) -> None:
        if self.grip >= 0:
            with self._lock:
                self.q[self.grip] = self.lower[self.grip] if closed else self.upper[self.grip]

    def go_home(self) -> None:
        with self._lock:
            self.q = self.home.copy()
            self.ee, rot = self.ik.site_pose(self.q[: len(self.arm)])
            self.yaw = float(np.arctan2(-rot[0, 1], rot[1, 1]))

    def handle_key(self, key: str) -> bool:
        if key in self.KEYS:
            axis, sign = self.KEYS[key]
            delta = np.zeros(3)
            delta[axis] = sign * self.step_m
            self.move(delta)
        elif key in "qe":
            self.move(np.zeros(3), self.yaw_step if key == "q" else -self.yaw_step)
        elif key in "gh" and self.grip >= 0:
            self.set_gripper(closed=key == "g")
        elif key == "0":
            self.go_home()
        else:
            return False
        log.info("gripper at x %.3f y %.3f z %.3f yaw %+.0f°, %s", *self.ee, np.degrees(self.yaw),
                 "closed" if self.grip >= 0 and self.q[self.grip] <= self.lower[self.grip] else "open")
        return True


def open_gamepad():
    """The first gamepad SDL sees; none (or no pygame) is a ConfigError naming the field and what to do."""
    from joshua.config.errors import ConfigError
    from joshua.control.gamepad import Gamepad

    try:
        return Gamepad()
    except RuntimeError as err:
        raise ConfigError(f"ai.data_store.teleop: {err}") from err


class GamepadTeleop(EndEffectorTeleop):
    """The end-effector teleop driven by a gamepad (joshua/control/gamepad.py, read through SDL):
    stick deflection is gripper speed, A/B close/open, Start homes. Same IK and limits as the keys."""

    HELP = ("gamepad teleop ({name}): left stick x/y  right stick up/down and yaw  A close  B open  Start home  "
            "(full stick {speed:.0f} mm/s)")

    def __init__(self, config: joshua_pb2.SystemConfig, rate_hz: float = DEFAULT_RATE_HZ, pad=None,
                 max_speed: float = 0.15):
        self.pad = pad if pad is not None else open_gamepad()   # before the node: no pad, no node
        self.max_speed, self.dt = max_speed, 1.0 / rate_hz
        super().__init__(config, rate_hz)

    def help(self) -> str:
        return self.HELP.format(name=self.pad.name, speed=self.max_speed * 1e3)

    def poll(self) -> None:
        """Apply one tick of the pad's state."""
        from joshua.control.gamepad import pad_command

        axes, buttons = self.pad.read()
        command = pad_command(axes, buttons, self.dt, self.max_speed)
        if command.home:
            self.go_home()
        elif np.any(command.delta_xyz) or command.delta_yaw:
            self.move(command.delta_xyz, command.delta_yaw)
        if command.gripper:
            self.set_gripper(closed=command.gripper == "close")

    def _tick(self) -> None:
        self.poll()
        super()._tick()


def make_teleop(config: joshua_pb2.SystemConfig) -> _Teleop | None:
    """The teleoperator data_store.teleop names ("" = an external one: nothing started here)."""
    kind = config.ai.data_store.teleop
    rate = config.ai.data_store.fps or DEFAULT_RATE_HZ
    if kind == "scripted":
        return ScriptedTeleop(config, rate)
    if kind == "keyboard":
        teleop = KeyboardTeleop(config, rate)
        log.info(teleop.help())
        log.info("%s", teleop.status())
        return teleop
    if kind == "ee_keyboard":
        teleop = EndEffectorTeleop(config, rate)
        log.info(teleop.help())
        return teleop
    if kind == "gamepad":
        teleop = GamepadTeleop(config, rate)
        log.info(teleop.help())
        return teleop
    if kind == "expert":
        return ExpertTeleop(config, rate)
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


def _warn_without_robot(teleop: _Teleop, topic: str, after_s: float = 2.0) -> None:
    """Once, `after_s` in: a warning when nothing subscribes to the command topic (no robot runs)."""
    def check() -> None:
        timer.cancel()
        if teleop._pub.get_subscription_count() == 0:
            log.warning("nothing listens on %s: the keys move no robot. Start one first, e.g. the simulated "
                        "arm: python -m joshua.ros.sim_robot (or python record.py ai.data_store.teleop='')", topic)

    timer = teleop.node.create_timer(after_s, check)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Drive the robot from a script or the keyboard.")
    parser.add_argument("kind", choices=[t for t in TELEOPS if t])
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
    config.ai.data_store.teleop = args.kind
    config.ai.data_store.fps = args.rate
    teleop = make_teleop(config)
    _warn_without_robot(teleop, config.robot.command_topic)
    keys = TerminalKeys([teleop.handle_key] if hasattr(teleop, "handle_key") else [])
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
