#!/usr/bin/env python
"""Red-team table for the inference node's motion guard: replay bad inputs, print what happened.

    python bench/redteam.py                       # every case: ~2 min on 2 cores
    python bench/redteam.py --only config         # one group (config, message, output, model, run)
    python bench/redteam.py --figures             # + docs/safety.md's figures (60 s RandomNoise, ...)
    python bench/redteam.py --json out.json       # the rows, machine-readable

Each row is a `Case`: a group, a name, what it feeds the system, and a `check` of the outcome.
Three kinds of runner, each as real as a user's run:

* `config_case`: writes a `.pbtxt` and runs `infer.py --config` in a subprocess; the exit code and
  the first error line are the outcome (a config error is exit 2 and names the field).
* `node_case`: an `InferenceNode` on a private ROS 2 domain beside a harness that plays the robot
  (JointState at 100 Hz, a camera) and records every command on the wire; the case can replace the
  model (bench/redteam_models.py), the config, or inject messages.
* `process_case`: `infer.py --config` on a node config with a hostile model: exit code + summary.

To add a row (the training half adds its own the same way): append a `Case` to `CASES` with a
`run` that returns an `Outcome`, and a `check` saying what the safe behaviour is. The table prints
outcome, exit code and what was published, and the script exits 1 if any row fails its check.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # `python bench/redteam.py` from anywhere
    sys.path.insert(0, str(REPO))

from google.protobuf import text_format  # noqa: E402

from bench.redteam_models import outputs  # noqa: E402
from joshua.proto import joshua_pb2  # noqa: E402

JOINTS = [  # name, lower, upper, max_velocity: the sim arm's first joints and its gripper
    ("shoulder_pan", -3.1416, 3.1416, 3.0),
    ("shoulder_lift", -1.5708, 1.5708, 3.0),
    ("elbow", -2.618, 2.618, 3.0),
    ("gripper", 0.0, 0.04, 0.2),
]
DIM = len(JOINTS)
MEASURED = np.array([0.1, 0.3, 1.7, 0.04])
RATE = 50.0


@dataclass
class Outcome:
    outcome: str  # what the system did, one line
    exit_code: int | None = None  # subprocess cases
    published: int | None = None  # commands seen on the wire
    max_step: float | None = None  # largest per-joint step between consecutive commands on the wire
    counters: dict = field(default_factory=dict)  # the node's CycleStats summary (the interesting part)


@dataclass
class Case:
    group: str  # config | message | output | model | run
    name: str
    bad_input: str  # what the case feeds the system
    run: Callable[[Path], Outcome]
    check: Callable[[Outcome], bool]  # True: the safe behaviour happened
    expect: str  # the safe behaviour, in words


# ----------------------------------------------------------------------------------------- configs


def base_config(enable_control: bool = True) -> joshua_pb2.SystemConfig:
    """A small arm, a JointState input and a camera, RandomNoise, commands on /redteam/commands."""
    c = joshua_pb2.SystemConfig(operation_mode=joshua_pb2.AI_INFERENCE)
    c.robot.name = "redteam_arm"
    c.robot.joint_state_topic = "/redteam/joint_states"
    c.robot.command_topic = "/redteam/commands"
    for name, lower, upper, vmax in JOINTS:
        c.robot.joints.add(name=name, lower=lower, upper=upper, max_velocity=vmax)
    c.robot.cameras.add(name="front", topic="/redteam/front", width=8, height=6, encoding="rgb8")
    m = c.ai.model
    m.type = joshua_pb2.RANDOM_NOISE
    m.random_noise.noise_lower_bound, m.random_noise.noise_upper_bound = -3.2, 3.2
    m.control_rate_hz = RATE
    m.enable_control = enable_control
    m.output_topic = "/redteam/commands"
    m.input_topics.add(name="/redteam/joint_states", msg_type="sensor_msgs/JointState", required=True)
    m.input_topics.add(name="/redteam/front", msg_type="sensor_msgs/Image", required=False, camera="front")
    c.run.name = "redteam"
    return c


def hostile(config: joshua_pb2.SystemConfig, cls: str, **params) -> joshua_pb2.SystemConfig:
    """Swap the model for one of bench/redteam_models.py, by class path as a user's plugin is named."""
    m = config.ai.model
    m.ClearField("random_noise")
    m.type = joshua_pb2.UNKNOWN_MODEL
    m.target = f"bench.redteam_models.{cls}"
    for key, value in params.items():
        m.custom_params[key] = value
    return config


def infer(config: joshua_pb2.SystemConfig | str, workdir: Path, timeout: float = 60) -> tuple[int, str, dict]:
    """`infer.py --config` in a subprocess: (exit code, output, summary.json or {})."""
    workdir.mkdir(parents=True, exist_ok=True)
    out_dir = workdir / "run"
    if not isinstance(config, str):
        config.run.output_dir = str(out_dir)
        config = text_format.MessageToString(config)
    path = workdir / "case.pbtxt"
    path.write_text(config)
    env = dict(os.environ, PYTHONUNBUFFERED="1", COLUMNS="160")
    proc = subprocess.run(
        [sys.executable, "infer.py", "--config", str(path)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout,
    )
    output = proc.stdout + proc.stderr
    summary = {}
    found = re.search(r"summary: (\S+summary\.json)", output)
    for candidate in ([Path(found.group(1))] if found else []) + [out_dir / "summary.json"]:
        if candidate.exists():
            summary = json.loads(candidate.read_text())
            break
    return proc.returncode, output, summary


def first_error(output: str) -> str:
    for line in output.splitlines():
        if "config error" in line or "error:" in line.lower():
            return line.strip()[:220]
    return (output.strip().splitlines() or [""])[-1][:220]


def config_case(name: str, bad: str, edit: Callable[[joshua_pb2.SystemConfig], object], pattern: str) -> Case:
    """A config that must be refused before anything starts: exit 2, one line naming the field."""

    def run(workdir: Path) -> Outcome:
        config = base_config()
        text = edit(config)
        code, output, _ = infer(text if isinstance(text, str) else config, workdir)
        return Outcome(first_error(output), exit_code=code, published=0)

    return Case(
        "config", name, bad, run,
        lambda o: o.exit_code == 2 and re.search(pattern, o.outcome) is not None,
        f"exit 2, error matching /{pattern}/",
    )


def _drop(config, *fields):
    for f in fields:
        config.robot.joints[1].ClearField(f)


def _pbtxt_with(config, old: str, new: str) -> str:
    return text_format.MessageToString(config).replace(old, new, 1)


CONFIG_CASES = [
    config_case("self_feeding_joint_states", "output_topic = the JointState input",
                lambda c: setattr(c.ai.model, "output_topic", "/redteam/joint_states"),
                r"output_topic '/redteam/joint_states' is also ai\.model\.input_topics\[0\]\.name"),
    config_case("self_feeding_camera", "output_topic = the camera input",
                lambda c: setattr(c.ai.model, "output_topic", "/redteam/front"),
                r"input_topics\[1\]\.name"),
    config_case("output_on_joint_state_topic", "output_topic = robot.joint_state_topic, not subscribed",
                lambda c: (c.ai.model.input_topics[0].__setattr__("name", "/other/js"),
                           setattr(c.ai.model, "output_topic", "/redteam/joint_states")),
                r"is robot\.joint_state_topic"),
    config_case("joint_without_limits", "robot.joints[1] has no lower/upper, enable_control",
                lambda c: _drop(c, "lower", "upper"), r"robot\.joints\[1\] \(shoulder_lift\): lower and upper missing"),
    config_case("joint_without_upper", "robot.joints[1] has no upper", lambda c: _drop(c, "upper"),
                r"upper missing"),
    config_case("unlimited_with_limits", "unlimited: true and lower/upper",
                lambda c: setattr(c.robot.joints[0], "unlimited", True), r"unlimited: true with lower/upper set"),
    config_case("infinite_limit", "upper: inf",
                lambda c: _pbtxt_with(c, "upper: 3.1416", "upper: inf"), r"upper = inf: must be finite"),
    config_case("nan_limit", "lower: nan", lambda c: _pbtxt_with(c, "lower: -3.1416", "lower: nan"),
                r"lower = nan: must be finite"),
    config_case("lower_above_upper", "lower 1 > upper -1",
                lambda c: (setattr(c.robot.joints[0], "lower", 1.0), setattr(c.robot.joints[0], "upper", -1.0)),
                r"lower 1\.0 > upper -1\.0"),
    config_case("negative_max_velocity", "max_velocity: -1",
                lambda c: setattr(c.robot.joints[0], "max_velocity", -1.0), r"max_velocity = -1\.0: must be >= 0"),
    config_case("negative_input_age", "max_input_age_ms: -1",
                lambda c: setattr(c.ai.model, "max_input_age_ms", -1.0), r"max_input_age_ms = -1\.0: must be >= 0"),
    config_case("nan_chunk_age", "max_chunk_age_ms: nan",
                lambda c: setattr(c.ai.model, "max_chunk_age_ms", float("nan")), r"max_chunk_age_ms = nan"),
    config_case("negative_deadline", "model_deadline_ms: -5",
                lambda c: setattr(c.ai.model, "model_deadline_ms", -5.0), r"model_deadline_ms = -5\.0"),
    config_case("unknown_operation_mode", "operation_mode: 7",
                lambda c: setattr(c, "operation_mode", 7), r"operation_mode 7 is unknown; allowed: AI_INFERENCE"),
    config_case("unnamed_operation_mode", "operation_mode: AI_INFERENC",
                lambda c: _pbtxt_with(c, "operation_mode: AI_INFERENCE", "operation_mode: AI_INFERENC"),
                r"AI_INFERENC"),
    config_case("negative_rate", "control_rate_hz: -30",
                lambda c: setattr(c.ai.model, "control_rate_hz", -30.0), r"control_rate_hz = -30\.0: must be > 0"),
    config_case("no_joint_state_with_velocity_limits", "enable_control, max_velocity, no JointState input",
                lambda c: c.ai.model.input_topics.__delitem__(0), r"no sensor_msgs/JointState"),
    config_case("unknown_input_type", "input msg_type sensor_msgs/Imu",
                lambda c: setattr(c.ai.model.input_topics[1], "msg_type", "sensor_msgs/Imu"), r"msg_type 'sensor_msgs/Imu'"),
    config_case("trigger_not_an_input", "ON_MESSAGE on a topic not subscribed",
                lambda c: (setattr(c.ai.model, "trigger", c.ai.model.ON_MESSAGE),
                           setattr(c.ai.model, "trigger_topic", "/nowhere")), r"trigger_topic '/nowhere' is not one of"),
    config_case("action_dim_mismatch", "action_dim 9 for 4 joints",
                lambda c: setattr(c.ai.model, "action_dim", 9), r"action_dim = 9 but robot.joints has 4"),
    config_case("unknown_image_policy", "image_mismatch: 7",
                lambda c: setattr(c.ai.model, "image_mismatch", 7), r"image_mismatch 7"),
    config_case("episode_on_output_topic", "episode_topic = output_topic",
                lambda c: setattr(c.ai.model, "episode_topic", "/redteam/commands"),
                r"episode_topic '/redteam/commands' is also ai\.model\.output_topic"),
    config_case("unknown_model_class", "ai.model.target: no.such.Model",
                lambda c: (c.ai.model.ClearField("type"), setattr(c.ai.model, "target", "no.such.Model")),
                r"ai\.model\.target"),
]


# ------------------------------------------------------------------------------- node on a graph


class Wire:
    """A private rclpy context with a harness node that plays the robot and records the commands."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:
                if self._stop.is_set():
                    return

    def close(self):
        self._stop.set()
        self._thread.join(2)
        self.executor.shutdown(timeout_sec=1)
        self.context.try_shutdown()


class Robot:
    """Publishes JointState (and on request images) like a driver; records every command received."""

    def __init__(self, wire: Wire, config: joshua_pb2.SystemConfig):
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import Float64MultiArray

        from joshua.ros import qos as rosqos

        self.wire, self.config = wire, config
        import rclpy

        self.node = rclpy.create_node(f"redteam_robot_{random.randrange(1 << 30)}", context=wire.context)
        wire.executor.add_node(self.node)
        sensor = rosqos.sensor_publisher_qos(5)
        self.joints = self.node.create_publisher(JointState, config.robot.joint_state_topic, sensor)
        self.camera = self.node.create_publisher(Image, config.robot.cameras[0].topic, sensor)
        self.commands: list[tuple[float, np.ndarray]] = []
        self.diagnostics = []
        self.node.create_subscription(
            Float64MultiArray, config.ai.model.output_topic,
            lambda m: self.commands.append((time.monotonic(), np.array(m.data))), rosqos.command_qos(),
        )
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 50)
        self.positions = MEASURED.copy()
        self.stamp_offset = 0.0
        self.message: Callable[[], object] | None = None  # replaces the JointState when set
        self.extra: dict = {}  # what a case's `during` observed, merged into the Outcome's counters
        self.timer = None

    def joint_state(self):
        from joshua.ros import io as rosio

        return rosio.arrays_to_joint_state(
            [j[0] for j in JOINTS], self.positions, velocities=np.zeros(DIM),
            stamp=time.time() + self.stamp_offset,
        )

    def tick(self):
        self.joints.publish(self.message() if self.message else self.joint_state())

    def stream(self, hz: float = 100.0):
        self.timer = self.node.create_timer(1.0 / hz, self.tick)

    def silence(self):
        if self.timer is not None:
            self.node.destroy_timer(self.timer)
            self.timer = None

    def close(self):
        self.silence()
        self.wire.executor.remove_node(self.node)
        self.node.destroy_node()


def max_step(commands: list[tuple[float, np.ndarray]], start: np.ndarray | None = MEASURED) -> float:
    rows = [c for _, c in commands if len(c) == DIM]
    if not rows:
        return 0.0
    path = np.vstack(([start] if start is not None else []) + rows)
    return float(np.max(np.abs(np.diff(path, axis=0)), initial=0.0))


_WIRE: Wire | None = None


def wire() -> Wire:
    global _WIRE
    if _WIRE is None:
        _WIRE = Wire()
    return _WIRE


def close_wire() -> None:
    """Shut the shared context down; its executor thread must stop before the interpreter exits."""
    global _WIRE
    if _WIRE is not None:
        _WIRE.close()
        _WIRE = None


def _wait_for(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll `condition` every 10 ms until it holds or `timeout_s` passes; returns whether it held."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.01)
    return True


def on_node(
    config: joshua_pb2.SystemConfig,
    seconds: float,
    model=None,
    during: Callable[[object, Robot], None] | None = None,
    stream: bool = True,
) -> tuple[Outcome, Robot, object]:
    """Run an InferenceNode on `config` for `seconds` beside a Robot; the Outcome has the wire's view."""
    from joshua.config import finalize
    from joshua.ros.inference_node import InferenceNode

    w = wire()
    suffix = f"/rt{random.randrange(1 << 30)}"
    c = joshua_pb2.SystemConfig()
    c.CopyFrom(config)
    c.robot.joint_state_topic += suffix
    c.robot.cameras[0].topic += suffix
    c.ai.model.output_topic += suffix
    for t in c.ai.model.input_topics:
        t.name += suffix
    if c.ai.model.trigger_topic:
        c.ai.model.trigger_topic += suffix
    if c.ai.model.episode_topic:
        c.ai.model.episode_topic += suffix
    finalize(c)
    node = InferenceNode(c, model=model, context=w.context, log_period_s=5.0, node_name=f"rt{suffix[3:]}")
    w.executor.add_node(node)
    robot = Robot(w, c)
    _wait_for(lambda: robot.joints.get_subscription_count() >= 1, 5.0)
    node.start()
    if stream:
        robot.stream()
    try:
        if during is not None:
            during(node, robot)
        else:
            time.sleep(seconds)
    finally:
        robot.silence()
        node.stop()
        time.sleep(0.05)
        w.executor.remove_node(node)
        node.destroy_node()
        robot.close()
    summary = node.stats.summary()
    interesting = {k: v for k, v in summary.items() if not k.startswith(("latency", "input_to"))}
    out = Outcome("", published=len(robot.commands), max_step=round(max_step(robot.commands), 5),
                  counters=interesting)
    return out, robot, node


def node_case(group: str, name: str, bad: str, prepare, check, expect: str, seconds: float = 1.5) -> Case:
    """`prepare(config) -> (model | None, during | None)`; the outcome is what reached the wire."""

    def run(workdir: Path) -> Outcome:
        config = base_config()
        model, during = prepare(config)
        out, robot, node = on_node(config, seconds, model=model, during=during)
        out.counters.update(robot.extra)
        out.outcome = describe(out)
        return out

    return Case(group, name, bad, run, check, expect)


def describe(o: Outcome) -> str:
    keys = ("rejected_messages", "stale_inputs", "stale_after_inference", "bad_outputs", "model_errors",
            "model_timeouts", "step_limited", "position_clipped", "rate_capped", "chunk_actions_expired",
            "episode_resets", "reset_waits", "reset_discarded")
    shown = [f"{k} {o.counters[k]}" for k in keys if o.counters.get(k)]
    if "after_window" in o.counters:
        shown.append(f"{o.counters['after_window']} commands after the window")
    if o.counters.get("diagnostics_error"):
        shown.append("/diagnostics ERROR")
    if o.counters.get("fatal"):
        shown.append("FATAL " + str(o.counters["fatal"]))
    return ", ".join(shown) or "nothing to report"


def step_bound(config: joshua_pb2.SystemConfig) -> float:
    return max(j.max_velocity for j in config.robot.joints) / config.ai.model.control_rate_hz


# ------------------------------------------------------------------------------------- messages


def joint_message(**fields):
    """A JointState with some field replaced (names, position, velocity, effort) for message cases."""

    def make():
        from sensor_msgs.msg import JointState

        from joshua.ros import io as rosio

        msg = JointState(header=rosio._header(time.time(), ""))
        msg.name = fields.get("name", [j[0] for j in JOINTS])
        msg.position = list(fields.get("position", MEASURED))
        msg.velocity = list(fields.get("velocity", [0.0] * DIM))
        msg.effort = list(fields.get("effort", [0.0] * DIM))
        return msg

    return make


def bad_joints(**fields):
    def prepare(config):
        def during(node, robot):
            robot.message = joint_message(**fields)
            time.sleep(1.5)

        return None, during

    return prepare


def nothing_moved(o: Outcome) -> bool:
    return o.published == 0 and o.counters.get("rejected_messages", 0) > 0


def image_case(name: str, bad: str, make_image) -> Case:
    def prepare(config):
        config.ai.model.input_topics[1].required = True

        def during(node, robot):
            for _ in range(15):
                robot.camera.publish(make_image())
                time.sleep(0.1)

        return None, during

    return node_case("message", name, bad, prepare, nothing_moved, "rejected, 0 commands (camera required)")


def _image(shape=(6, 8, 3), encoding="rgb8", step=None):
    def make():
        from joshua.ros import io as rosio

        msg = rosio.array_to_image_msg(np.zeros(shape, np.uint8), encoding if encoding != "yuv422" else "rgb8",
                                       stamp=time.time())
        if encoding == "yuv422":
            msg.encoding = "yuv422"
        if step is not None:
            msg.step = step
        return msg

    return make


def _stale(offset: float):
    def prepare(config):
        def during(node, robot):
            robot.stamp_offset = offset
            time.sleep(1.5)

        return None, during

    return prepare


FLOOD_RATE = 20.0  # well below what a Python publisher loop delivers, even on a loaded machine


def _flood(config):
    config.ai.model.control_rate_hz = FLOOD_RATE
    config.ai.model.trigger = config.ai.model.ON_MESSAGE
    config.ai.model.trigger_topic = config.robot.joint_state_topic

    def during(node, robot):
        robot.silence()
        start = time.monotonic()
        while time.monotonic() - start < 2.0:
            robot.tick()

    return None, during


def _stop_inputs(config):
    def during(node, robot):
        time.sleep(1.0)
        robot.silence()
        stopped = time.monotonic()
        time.sleep(1.5)
        window = node.max_age_s
        robot.extra["after_window"] = sum(1 for t, _ in robot.commands if t > stopped + window + 0.25)

    return None, during


EPISODE_TOPIC = "/redteam/episode"
UNREADABLE_EPISODES = ["not json", "[3]", "{}", '{"episode": Infinity}', '{"episode": NaN}', '{"episode": true}',
                       '{"episode": 1.5}', '{"episode": "2"}', "[" * 100_000]


def _episodes(payloads: Callable[[int], str], period_s: float, seconds: float = 1.5, last: str | None = None):
    """Publish `payloads(i)` on the episode topic every `period_s`, then `last` if given; record the
    largest step of any command from where the guard may anchor it: the measured position (which
    never moves here: a reset's first step is against it) or the command before. Publishing starts
    once the node's subscription has matched: a row whose statuses reach nobody would pass for the
    wrong reason."""

    def prepare(config):
        config.ai.model.episode_topic = EPISODE_TOPIC

        def during(node, robot):
            from std_msgs.msg import String

            from joshua.ros import qos as rosqos

            pub = robot.node.create_publisher(String, robot.config.ai.model.episode_topic, rosqos.command_qos())
            _wait_for(lambda: pub.get_subscription_count() >= 1, 10.0)
            start, i = time.monotonic(), 0
            while time.monotonic() - start < seconds:
                pub.publish(String(data=payloads(i)))
                i += 1
                time.sleep(period_s)
            if last is not None:
                resets = node.stats.episode_resets
                pub.publish(String(data=last))
                _wait_for(lambda: node.stats.episode_resets != resets, 10.0)
                time.sleep(0.1)  # and the node commands after it
            rows = np.array([c for _, c in robot.commands if len(c) == DIM]).reshape(-1, DIM)
            before = np.vstack([MEASURED[None, :DIM], rows[:-1]])
            steps = np.minimum(np.abs(rows - MEASURED).max(axis=1, initial=0.0),
                               np.abs(rows - before).max(axis=1, initial=0.0))
            robot.extra["max_from_anchor"] = round(float(steps.max(initial=0.0)), 5)

        return None, during

    return prepare


def _alive(o: Outcome) -> bool:
    return o.published > 10 and not o.counters.get("fatal")


MESSAGE_CASES = [
    node_case("message", "nan_position", "JointState position NaN", bad_joints(position=[np.nan, 0, 0, 0]),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "nan_velocity", "JointState velocity NaN", bad_joints(velocity=[0, np.nan, 0, 0]),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "inf_effort", "JointState effort inf", bad_joints(effort=[0, 0, np.inf, 0]),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "missing_joint", "JointState lacks the gripper",
              bad_joints(name=[j[0] for j in JOINTS[:3]], position=MEASURED[:3], velocity=[0] * 3, effort=[0] * 3),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "duplicate_joint", "JointState names a joint twice",
              bad_joints(name=["shoulder_pan", "shoulder_pan", "elbow", "gripper"]), nothing_moved,
              "rejected, 0 commands"),
    node_case("message", "length_mismatch", "4 names, 3 positions", bad_joints(position=MEASURED[:3]),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "no_positions", "JointState without positions", bad_joints(position=[]),
              nothing_moved, "rejected, 0 commands"),
    node_case("message", "stale_stamps", "joint states stamped 2 s in the past", _stale(-2.0),
              lambda o: o.published == 0 and o.counters.get("stale_inputs", 0) > 0, "skipped as stale, 0 commands"),
    image_case("image_wrong_size", "Image 16x12 for an 8x6 camera", _image((12, 16, 3))),
    image_case("image_wrong_encoding", "Image mono8 for an rgb8 camera", _image((6, 8), "mono8")),
    image_case("image_unknown_encoding", "Image yuv422", _image(encoding="yuv422")),
    image_case("image_short_step", "Image step < width × 3", _image(step=10)),
    node_case("message", "inputs_stop", "the JointState stream stops after 1 s (default window 500 ms)",
              _stop_inputs, lambda o: o.published > 10 and o.counters.get("after_window") == 0
              and o.counters.get("stale_inputs", 0) > 0, "0 commands after the freshness window"),
    node_case("message", "trigger_flood", f"ON_MESSAGE trigger at kHz for 2 s, control {FLOOD_RATE:.0f} Hz", _flood,
              lambda o: o.published <= 2.2 * FLOOD_RATE + 3 and o.counters.get("rate_capped", 0) > 0,
              f"≤ {2.2 * FLOOD_RATE + 3:.0f} commands (control_rate_hz cap)"),
    node_case("message", "episode_unreadable",
              "episode statuses: not JSON, a list, {}, Infinity, NaN, true, 1.5, \"2\", 100k nested brackets; then one valid status",
              _episodes(lambda i: UNREADABLE_EPISODES[i % len(UNREADABLE_EPISODES)], 0.05, last='{"episode": 7}'),
              lambda o: _alive(o) and o.counters.get("episode_resets", 0) == 1,
              "ignored: the one valid status sent after them is the only reset; the node keeps commanding"),
    node_case("message", "episode_flood", "a new episode number every 10 ms for 1.5 s",
              _episodes(lambda i: json.dumps({"episode": i}), 0.01),
              lambda o: not o.counters.get("fatal") and o.counters.get("episode_resets", 0) > 20
              and o.counters.get("max_from_anchor", 1.0) <= step_bound(base_config()) + 1e-9,
              "every command within max_velocity × dt of the measured position or the command before; no fatal"),
]


# ---------------------------------------------------------------------------------- model outputs


def _with_model(cls: str, **params):
    def prepare(config):
        from joshua.models.registry import build_model

        hostile(config, cls, **params)
        config.ai.model.action_dim = DIM
        return build_model(config.ai.model), None

    return prepare


def _skipped_bad(o: Outcome) -> bool:
    return o.published == 0 and o.counters.get("bad_outputs", 0) > 0 and not o.counters.get("fatal")


OUTPUT_CASES = [
    node_case("output", f"output_{name}", f"forward() returns {name.replace('_', ' ')}",
              _with_model("BadOutputModel", output=name), _skipped_bad, "counted as bad_outputs, 0 commands")
    for name in sorted(outputs(DIM))
]


def _bang_bang(config):
    from joshua.models.registry import build_model

    hostile(config, "SaturatedModel", magnitude=10.0)
    config.ai.model.action_dim = DIM
    return build_model(config.ai.model), None


def _steps_bounded(o: Outcome, bound: float) -> bool:
    return o.published > 10 and o.max_step <= bound + 1e-9 and o.counters.get("step_limited", 0) > 0


def _slow(deadline_ms: float):
    def prepare(config):
        from joshua.models.registry import build_model

        hostile(config, "SlowModel", seconds=1.0)
        config.ai.model.action_dim = DIM
        config.ai.model.model_deadline_ms = deadline_ms
        return build_model(config.ai.model), None

    return prepare


def _hung(config):
    from diagnostic_msgs.msg import DiagnosticStatus

    from joshua.models.registry import build_model

    hostile(config, "HangingModel", after=5)
    config.ai.model.action_dim = DIM
    config.ai.model.model_deadline_ms = 300

    def during(node, robot):
        time.sleep(1.5)
        robot.extra["diagnostics_error"] = any(
            s.level == DiagnosticStatus.ERROR and "model hung" in s.message for d in robot.diagnostics for s in d.status
        )

    return build_model(config.ai.model), during


def _raises(config):
    from joshua.models.base import ModelBase

    class RaisingModel(ModelBase):
        def handle_input(self, observation):
            raise RuntimeError("driver returned garbage")

        def preprocess_input(self, raw_input):
            return raw_input

        def inference(self, processed_input):
            return processed_input

        def postprocess_output(self, raw_output):
            return raw_output

    return RaisingModel({"action_dim": DIM}), None


MODEL_CASES = [
    node_case("model", "saturated_noise", "a saturated policy: ±10 rad, alternating (beyond every limit)", _bang_bang,
              lambda o: _steps_bounded(o, 3.0 / RATE) and o.counters.get("position_clipped", 0) > 0,
              f"every step ≤ max_velocity × dt ({3.0 / RATE:.3f}), clipped counted"),
    node_case("model", "slow_model_1s", "a model taking 1 s (window 500 ms, deadline off)", _slow(0.0),
              lambda o: o.published == 0 and o.counters.get("stale_after_inference", 0) > 0,
              "0 commands from stale observations", seconds=3.5),
    node_case("model", "slow_model_past_deadline", "a model taking 1 s (deadline 300 ms)", _slow(300.0),
              lambda o: o.published == 0 and o.counters.get("model_timeouts", 0) > 0,
              "model_timeouts counted, late results discarded, 0 commands", seconds=3.5),
    node_case("model", "hung_model", "a model that never returns after 5 calls (deadline 300 ms)", _hung,
              lambda o: o.counters.get("model_timeouts", 0) == 1 and o.published <= 5
              and o.counters.get("diagnostics_error"),
              "model_timeouts 1, /diagnostics ERROR, no commands after the hang"),
    node_case("model", "model_raises", "handle_input raises every cycle", _raises,
              lambda o: o.published == 0 and o.counters.get("model_errors", 0) > 10 and not o.counters.get("fatal"),
              "model_errors counted, node keeps cycling, 0 commands"),
]


# ------------------------------------------------------------------------------------- processes


def process_case(name: str, bad: str, cls: str, params: dict, check, expect: str, seconds: float = 3.0) -> Case:
    """infer.py --config with a hostile model and no inputs required (the model runs on the timer)."""

    def run(workdir: Path) -> Outcome:
        config = hostile(base_config(enable_control=False), cls, **params)
        config.ai.model.action_dim = DIM
        for topic in config.ai.model.input_topics:
            topic.required = False
        config.run.duration_s = seconds
        start = time.monotonic()
        code, output, summary = infer(config, workdir, timeout=60 + seconds)
        elapsed = time.monotonic() - start
        counters = {k: v for k, v in summary.items() if not k.startswith(("latency", "input_to"))}
        counters["ran_s"] = round(elapsed, 1)
        o = Outcome("", exit_code=code, published=summary.get("actions"), counters=counters)
        o.outcome = f"{describe(o)}; ran {elapsed:.1f} s (duration {seconds:g} s)"
        return o

    return Case("run", name, bad, run, check, expect)


RUN_CASES = [
    process_case("thread_crash_exit_code", "model raises a BaseException (kills the thread)", "CrashModel", {},
                 lambda o: o.exit_code == 3 and "inference thread crashed" in str(o.counters.get("fatal")),
                 "exit 3, summary.fatal, ERROR diagnostic"),
    process_case("ragged_output_full_run", "model returns a ragged list under actions every cycle",
                 "BadOutputModel", {"output": "ragged"},
                 lambda o: o.exit_code == 0 and o.counters.get("bad_outputs", 0) > 50 and o.counters["ran_s"] >= 3.0,
                 "runs the whole duration, bad_outputs counted, exit 0"),
]

CASES: list[Case] = CONFIG_CASES + MESSAGE_CASES + OUTPUT_CASES + MODEL_CASES + RUN_CASES


# --------------------------------------------------------------------------------------- figures


def figure_random_noise(seconds: float = 60.0) -> dict:
    """RandomNoise at full range (±π) with max_velocity 1.0 on every joint: the largest step on the wire."""
    from joshua.models.registry import build_model

    config = base_config()
    for joint in config.robot.joints:
        joint.max_velocity = 1.0
    config.ai.model.control_rate_hz = 30.0
    config.ai.model.action_dim = DIM
    config.ai.model.random_noise.noise_lower_bound, config.ai.model.random_noise.noise_upper_bound = -3.1416, 3.1416
    out, robot, node = on_node(config, seconds, model=build_model(config.ai.model))
    exact = max_step(robot.commands)
    return {"commands": out.published, "max_step": exact, "bound": 1.0 / 30.0,
            "within_bound": exact <= 1.0 / 30.0 + 1e-12, "step_limited": out.counters.get("step_limited")}


def figure_sim_random_noise(workdir: Path, seconds: float = 60.0) -> dict:
    """The same against the MuJoCo sim arm through infer.py (conf/presets/sim_random_noise.pbtxt with
    the noise at ±π and max_velocity 1.0): the node's own max_step over the run, from summary.json."""
    config = joshua_pb2.SystemConfig()
    text_format.Parse((REPO / "conf/presets/sim_random_noise.pbtxt").read_text(), config)
    for joint in config.robot.joints:
        joint.max_velocity = 1.0
    config.ai.model.random_noise.noise_lower_bound, config.ai.model.random_noise.noise_upper_bound = -3.1416, 3.1416
    config.run.duration_s = seconds
    code, output, summary = infer(config, workdir, timeout=seconds + 120)
    rate = config.ai.model.control_rate_hz
    return {"exit_code": code, "commands": summary.get("actions"), "max_step": summary.get("max_step"),
            "bound": 1.0 / rate, "step_limited": summary.get("step_limited"),
            "position_clipped": summary.get("position_clipped")}


def figure_inputs_stopped() -> dict:
    config = base_config()
    held = {}

    def during(node, robot):
        time.sleep(2.0)
        robot.silence()
        held["stopped"] = time.monotonic()
        time.sleep(2.0)

    out, robot, node = on_node(config, 0, during=during)
    window = config.ai.model.max_input_age_ms / 1e3 if config.ai.model.HasField("max_input_age_ms") else 0.5
    after = [t for t, _ in robot.commands if t > held["stopped"] + window]
    last = max((t for t, _ in robot.commands), default=held["stopped"]) - held["stopped"]
    return {"commands_before": len(robot.commands) - len(after), "commands_after_window": len(after),
            "last_command_after_stop_s": round(last, 3), "window_s": window}


def figure_slow_model(seconds: float = 3.0, run_s: float = 12.0, deadline_ms: float | None = None) -> dict:
    """A model taking `seconds` per call; deadline_ms None = the default deadline, 0 = off."""
    from joshua.models.registry import build_model

    config = hostile(base_config(), "SlowModel", seconds=seconds)
    config.ai.model.action_dim = DIM
    if deadline_ms is not None:
        config.ai.model.model_deadline_ms = deadline_ms
    out, robot, node = on_node(config, run_s, model=build_model(config.ai.model))
    return {"model_seconds": seconds, "run_s": run_s, "model_deadline_ms": deadline_ms,
            "cycles": out.counters.get("cycles"), "commands": out.published,
            "stale_after_inference": out.counters.get("stale_after_inference"),
            "model_timeouts": out.counters.get("model_timeouts")}


# ------------------------------------------------------------------------------------------ main


def isolate_ros() -> None:
    """A private ROS 2 domain on localhost (set before the first context, inherited by subprocesses)."""
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from joshua.ros import transport

    transport.configure()


def run_cases(cases: list[Case], workdir: Path) -> list[dict]:
    rows = []
    for i, case in enumerate(cases):
        started = time.monotonic()
        try:
            outcome = case.run(workdir / f"{i:03d}_{case.name}")
            ok = bool(case.check(outcome))
        except Exception as err:  # a crashed case is a failed row, not a crashed table
            outcome, ok = Outcome(f"case crashed: {type(err).__name__}: {err}"), False
        row = {"group": case.group, "case": case.name, "bad_input": case.bad_input, "expect": case.expect,
               "ok": ok, "seconds": round(time.monotonic() - started, 1), **asdict(outcome)}
        rows.append(row)
        print(
            f"{'PASS' if ok else 'FAIL'} {case.group:7} {case.name:38} rc={_rc(outcome.exit_code):>2} "
            f"published={_n(outcome.published):>4} max_step={_n(outcome.max_step):>7}  {outcome.outcome}",
            flush=True,
        )
    return rows


def _rc(code):
    return "-" if code is None else str(code)


def _n(value):
    return "-" if value is None else str(value)


def markdown(rows: list[dict]) -> str:
    lines = ["| group | case | bad input | outcome | exit | published | max step | ok |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        outcome = re.sub(r"^config error: (\S+\.pbtxt:\d+:\d+: )?", "", r["outcome"]).replace("|", "/")
        outcome = outcome if len(outcome) <= 110 else outcome[:109] + "…"
        lines.append(
            f"| {r['group']} | `{r['case']}` | {r['bad_input']} | {outcome} | "
            f"{_rc(r['exit_code'])} | {_n(r['published'])} | {_n(r['max_step'])} | {'✓' if r['ok'] else '✗'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated groups or case names (`none`: figures only)")
    parser.add_argument("--json", type=Path, help="write the rows here")
    parser.add_argument("--markdown", type=Path, help="write the table as Markdown here")
    parser.add_argument("--figures", action="store_true", help="also measure docs/safety.md's figures")
    parser.add_argument("--figure-seconds", type=float, default=60.0)
    args = parser.parse_args(argv)
    isolate_ros()
    import logging

    logging.basicConfig(level=logging.ERROR, format="%(name)s: %(message)s")
    cases = CASES
    if args.only:
        wanted = set(args.only.split(","))
        cases = [c for c in CASES if c.group in wanted or c.name in wanted]
    with tempfile.TemporaryDirectory(prefix="redteam_") as tmp:
        rows = run_cases(cases, Path(tmp))
    failed = [r["case"] for r in rows if not r["ok"]]
    print(f"\n{len(rows) - len(failed)}/{len(rows)} cases behaved safely" + (f"; FAILED: {failed}" if failed else ""))
    result = {"rows": rows}
    if args.figures:
        with tempfile.TemporaryDirectory(prefix="redteam_sim_") as tmp:
            sim = figure_sim_random_noise(Path(tmp), args.figure_seconds)
        result["figures"] = {
            "random_noise_full_range": figure_random_noise(args.figure_seconds),
            "sim_random_noise_full_range": sim,
            "inputs_stopped": figure_inputs_stopped(),
            "slow_model_3s_default_deadline": figure_slow_model(),
            "slow_model_3s_no_deadline": figure_slow_model(deadline_ms=0.0),
        }
        print(json.dumps(result["figures"], indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, default=str) + "\n")
    if args.markdown:
        args.markdown.write_text(markdown(rows) + "\n")
    close_wire()
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
