"""The inference node on a real rclpy graph (private domain, localhost discovery).

Each test builds its own SystemConfig under a unique topic prefix, runs an InferenceNode with a
scripted model beside a harness node that plays the robot, and checks what comes out.
"""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from tests.ros.conftest import wait_until

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from joshua.config import finalize  # noqa: E402
from joshua.models.base import ModelBase  # noqa: E402
from joshua.proto import joshua_pb2  # noqa: E402
from joshua.ros import io as rosio  # noqa: E402
from joshua.ros import qos as rosqos  # noqa: E402
from joshua.ros.inference_node import InferenceNode  # noqa: E402

pytestmark = pytest.mark.ros

JOINTS = [("j0", -1.0, 1.0), ("j1", -0.5, 0.5), ("j2", 0.0, 0.04)]
NAMES = [j[0] for j in JOINTS]
LOWER = np.array([j[1] for j in JOINTS])
UPPER = np.array([j[2] for j in JOINTS])
_ids = itertools.count()


class ScriptedModel(ModelBase):
    """forward(obs) = script(call_index, obs); every observation is kept for the test to inspect."""

    def __init__(self, script):
        super().__init__({"action_dim": len(JOINTS)})
        self.script = script
        self.calls = 0
        self.observations = []

    def handle_input(self, observation):
        self.observations.append(observation)
        return {"observation": observation}

    def preprocess_input(self, raw_input):
        return raw_input

    def inference(self, processed_input):
        self.calls += 1
        return self.script(self.calls, processed_input["observation"])

    def postprocess_output(self, raw_output):
        return raw_output


def constant(value):
    return lambda i, obs: {"actions": np.full(len(JOINTS), value, dtype=np.float64)}


def make_config(
    prefix: str,
    *,
    trigger: str = "timer",
    output: str = "std_msgs/Float64MultiArray",
    rate: float = 50.0,
    max_age_ms: float = 500.0,
    enable_control: bool = True,
    cameras: dict[str, str] | None = None,
) -> joshua_pb2.SystemConfig:
    config = joshua_pb2.SystemConfig(operation_mode=joshua_pb2.AI_INFERENCE)
    config.robot.name = "test_arm"
    config.robot.joint_state_topic = f"{prefix}/joint_states"
    for name, lower, upper in JOINTS:
        config.robot.joints.add(name=name, lower=lower, upper=upper)
    model = config.ai.model
    model.type = joshua_pb2.RANDOM_NOISE
    model.control_rate_hz = rate
    model.max_input_age_ms = max_age_ms
    model.enable_control = enable_control
    model.output_topic = f"{prefix}/commands"
    model.output_msg_type = output
    model.input_topics.add(name=f"{prefix}/joint_states", msg_type="sensor_msgs/JointState", required=True)
    model.input_topics.add(name=f"{prefix}/task", msg_type="std_msgs/String", required=False)
    for cam, msg_type in (cameras or {}).items():
        topic = f"{prefix}/{cam}/image"
        config.robot.cameras.add(name=cam, topic=topic, width=8, height=6)
        model.input_topics.add(name=topic, msg_type=msg_type, required=False)
    if trigger == "on_message":
        model.trigger = joshua_pb2.ModelConfig.ON_MESSAGE
        model.trigger_topic = f"{prefix}/joint_states"
    return finalize(config)


class Harness:
    """Plays the robot: joint states (optionally on a timer), task text, images; collects outputs."""

    def __init__(self, graph, config, output_cls=Float64MultiArray):
        self.graph = graph
        self.config = config
        self.node = graph.node(f"harness_{next(_ids)}")
        sensor = rosqos.sensor_publisher_qos(5)
        self.joints = self.node.create_publisher(JointState, config.robot.joint_state_topic, sensor)
        self.task = self.node.create_publisher(String, config.ai.model.input_topics[1].name, 10)
        self.cameras = {c.name: c.topic for c in config.robot.cameras}
        self.image_pubs = {}
        self.outputs = []
        self.output_times = []
        self.diagnostics = []
        self.node.create_subscription(
            output_cls, config.ai.model.output_topic, self._on_output, rosqos.command_qos()
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, 50)
        self.stamp_offset = 0.0
        self.names = list(NAMES)
        self.timer = None

    def _on_output(self, msg):
        self.outputs.append(msg)
        self.output_times.append(time.monotonic())

    def image_pub(self, camera, cls):
        if camera not in self.image_pubs:
            self.image_pubs[camera] = self.node.create_publisher(
                cls, self.cameras[camera], rosqos.sensor_publisher_qos(5)
            )
        return self.image_pubs[camera]

    def publish_joints(self, positions=(0.1, 0.2, 0.01)):
        self.joints.publish(
            rosio.arrays_to_joint_state(
                self.names, np.array(positions, dtype=float), stamp=time.time() + self.stamp_offset
            )
        )

    def stream_joints(self, hz=100.0):
        self.timer = self.node.create_timer(1.0 / hz, self.publish_joints)

    def wait_connected(self, node: InferenceNode, timeout=10.0):
        ok = wait_until(lambda: self.joints.get_subscription_count() >= 1, timeout)
        if node.enable_control:
            ok = ok and wait_until(
                lambda: self.node.count_publishers(self.config.ai.model.output_topic) >= 1, timeout
            )
        assert ok, "inference node not discovered"

    def close(self):
        self.graph.remove(self.node)


@pytest.fixture
def run(graph):
    """run(config, model) → (node, harness); everything is torn down after the test."""
    made = []

    def start(config, model, output_cls=Float64MultiArray, stream=True, hz=100.0):
        node = InferenceNode(config, model=model, context=graph.context, log_period_s=0.2)
        graph.add(node)
        harness = Harness(graph, config, output_cls)
        made.append((node, harness))
        harness.wait_connected(node)
        node.start()
        if stream:
            harness.stream_joints(hz)
        return node, harness

    yield start
    for node, harness in made:
        harness.close()
        node.stop()
        graph.remove(node)


def prefix() -> str:
    return f"/t{next(_ids)}"


# -------------------------------------------------------------------------------------------------


def test_float64_actions_in_robot_order_and_clipped_to_limits(run):
    config = make_config(prefix())
    node, h = run(config, ScriptedModel(lambda i, obs: {"actions": np.array([5.0, -5.0, 0.02])}))
    assert wait_until(lambda: len(h.outputs) >= 5)
    msg = h.outputs[-1]
    assert isinstance(msg, Float64MultiArray)
    assert list(msg.data) == [1.0, -0.5, 0.02]  # j0, j1 clipped to their limits, j2 inside
    assert node.stats.actions_published >= 5 and node.stats.model_errors == 0


def test_random_noise_stays_inside_joint_limits(run):
    from joshua.models.registry import build_model

    config = make_config(prefix())
    config.ai.model.random_noise.noise_lower_bound, config.ai.model.random_noise.noise_upper_bound = -3.0, 3.0
    _, h = run(config, build_model(config.ai.model))
    assert wait_until(lambda: len(h.outputs) >= 20)
    values = np.array([list(m.data) for m in h.outputs])
    assert values.shape[1] == len(JOINTS)
    assert np.all(values >= LOWER) and np.all(values <= UPPER)


def test_joint_trajectory_output_is_the_whole_chunk(run):
    chunk = np.linspace([0.0, 0.0, 0.0], [0.5, 0.25, 0.04], 4)
    config = make_config(prefix(), trigger="on_message", output="trajectory_msgs/JointTrajectory", rate=20.0)
    node, h = run(
        config,
        ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk}),
        JointTrajectory,
        hz=20,
    )
    assert wait_until(lambda: len(h.outputs) >= 3)
    msg = h.outputs[-1]
    assert list(msg.joint_names) == NAMES
    assert len(msg.points) == 4
    np.testing.assert_allclose([list(p.positions) for p in msg.points], chunk)
    assert [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points] == pytest.approx(
        [0.05, 0.1, 0.15, 0.2]
    )
    assert node.queue_length() == 0  # trajectories are not queued


def test_joint_state_output_names_the_joints(run):
    config = make_config(prefix(), output="sensor_msgs/JointState")
    _, h = run(config, ScriptedModel(constant(0.01)), JointState)
    assert wait_until(lambda: len(h.outputs) >= 3)
    assert list(h.outputs[-1].name) == NAMES
    assert list(h.outputs[-1].position) == [0.01, 0.01, 0.01]


def test_nan_actions_are_dropped_and_counted(run):
    def script(i, obs):
        return {"actions": np.array([np.nan if i % 2 else 0.1, 0.1, 0.01])}

    config = make_config(prefix())
    node, h = run(config, ScriptedModel(script))
    assert wait_until(lambda: node.stats.dropped_nonfinite >= 5 and len(h.outputs) >= 5)
    assert all(np.all(np.isfinite(m.data)) for m in h.outputs)
    assert node.stats.skip_reasons.get("non-finite action (NaN/inf)", 0) == node.stats.dropped_nonfinite
    assert node.stats.actions_published <= node.stats.cycles - node.stats.dropped_nonfinite


def test_stale_input_skips_the_cycle_publishes_nothing_and_reports_why(run):
    config = make_config(prefix(), max_age_ms=200.0)
    node, h = run(config, ScriptedModel(constant(0.0)), stream=False)
    h.stamp_offset = -2.0  # the robot's joint states are 2 s old when they arrive
    h.stream_joints(50)
    reason = f"stale input on {config.robot.joint_state_topic} (older than 200 ms)"
    assert wait_until(lambda: node.stats.skip_reasons.get(reason, 0) >= 5)
    assert h.outputs == [] and node.stats.actions_published == 0
    assert wait_until(
        lambda: any(
            s.level == DiagnosticStatus.WARN
            and "stale input" in s.message
            and s.name.startswith(node.get_name())
            for d in h.diagnostics
            for s in d.status
        )
    )
    h.stamp_offset = 0.0  # fresh again: motion resumes
    assert wait_until(lambda: len(h.outputs) >= 3)


def test_no_input_yet_means_no_motion(run):
    config = make_config(prefix())
    node, h = run(config, ScriptedModel(constant(0.0)), stream=False)
    assert wait_until(lambda: node.stats.skipped >= 3)
    assert f"no message yet on {config.robot.joint_state_topic}" in node.stats.skip_reasons
    assert node.stats.cycles == 0 and h.outputs == []


def test_model_exception_is_counted_and_the_node_keeps_running(run):
    def script(i, obs):
        if i <= 3:
            raise RuntimeError(f"boom {i}")
        return {"actions": np.zeros(len(JOINTS))}

    config = make_config(prefix())
    node, h = run(config, ScriptedModel(script))
    assert wait_until(lambda: len(h.outputs) >= 5)
    assert node.stats.model_errors == 3
    assert node.scheduler.thread.is_alive()


def test_chunk_queue_drains_one_action_per_tick(run):
    chunk = np.array([[k * 0.1, 0.0, 0.0] for k in range(5)])
    config = make_config(prefix(), rate=50.0)
    model = ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk})
    node, h = run(config, model, stream=False)
    sent_at = []
    send = node.commands.send
    node.commands.send = lambda msg, action: (sent_at.append(time.monotonic()), send(msg, action))
    h.stream_joints(100)
    assert wait_until(lambda: len(h.outputs) >= 12)
    first = [m.data[0] for m in h.outputs[:10]]
    assert first == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4] * 2)
    # one model call per chunk, drained at the control rate (timed where the node publishes: the
    # harness may receive them in bursts on a busy machine)
    assert node.stats.cycles <= len(h.outputs) // 5 + 2
    gaps = np.diff(sent_at[:10])
    assert np.median(gaps) == pytest.approx(1 / 50.0, abs=0.01)
    assert node.stats.chunk_actions_discarded == 0


def test_on_message_new_chunk_replaces_the_queue(run):
    chunk = np.array([[k * 0.01, 0.0, 0.0] for k in range(50)])
    config = make_config(prefix(), trigger="on_message", rate=100.0)
    model = ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk})
    node, h = run(config, model, hz=10)  # a trigger every 100 ms, a 0.5 s chunk
    assert wait_until(lambda: model.calls >= 4)
    restarts = sum(1 for m in h.outputs if m.data[0] == 0.0)
    assert restarts >= 3  # each new chunk starts over from its first action
    # replaced long before its 50 actions ran out (the median chunk: on a busy box one trigger can
    # come late and let a chunk run on)
    peaks, peak = [], 0.0
    for value in (m.data[0] for m in h.outputs):
        if value == 0.0 and peak > 0.0:  # a new chunk: the last one got this far
            peaks.append(peak)
        peak = 0.0 if value == 0.0 else max(peak, value)
    assert peaks and np.median(peaks) < 0.4, peaks
    assert node.stats.chunk_actions_discarded > 0


def test_task_text_reaches_the_model(run):
    config = make_config(prefix())
    model = ScriptedModel(constant(0.0))
    node, h = run(config, model)
    assert wait_until(lambda: h.task.get_subscription_count() >= 1)
    h.task.publish(String(data="pick up the red box"))
    assert wait_until(lambda: model.observations and model.observations[-1].task == "pick up the red box")
    obs = model.observations[-1]
    assert obs.joint_names == NAMES
    np.testing.assert_allclose(obs.joint_positions, [0.1, 0.2, 0.01])


def test_images_reach_the_model_decoded(run):
    from sensor_msgs.msg import CompressedImage

    config = make_config(
        prefix(), cameras={"front": "sensor_msgs/Image", "wrist": "sensor_msgs/CompressedImage"}
    )
    model = ScriptedModel(constant(0.0))
    node, h = run(config, model)
    rgb = np.random.default_rng(1).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    front = h.image_pub("front", Image)
    wrist = h.image_pub("wrist", CompressedImage)
    assert wait_until(lambda: front.get_subscription_count() >= 1 and wrist.get_subscription_count() >= 1)
    front.publish(rosio.array_to_image_msg(rgb, "bgr8", stamp=time.time()))
    wrist.publish(rosio.array_to_compressed_image_msg(rgb, "png", stamp=time.time()))
    assert wait_until(
        lambda: model.observations and {"front", "wrist"} <= model.observations[-1].images.keys()
    )
    images = model.observations[-1].images
    np.testing.assert_array_equal(images["front"], rgb)
    np.testing.assert_array_equal(images["wrist"], rgb)


def test_malformed_messages_are_rejected_and_do_not_crash(run):
    config = make_config(prefix(), cameras={"front": "sensor_msgs/Image"})
    node, h = run(config, ScriptedModel(constant(0.0)))
    assert wait_until(lambda: len(h.outputs) >= 2)
    front = h.image_pub("front", Image)
    assert wait_until(lambda: front.get_subscription_count() >= 1)
    bad = Image(height=6, width=8, encoding="rgb8", step=10)  # step < width * 3
    bad.data = bytes(60)
    front.publish(bad)
    unknown = Image(height=6, width=8, encoding="yuv422", step=16)
    unknown.data = bytes(96)
    front.publish(unknown)
    h.names = ["j0", "j1", "elbow"]  # a joint-name mismatch on the required topic
    assert wait_until(lambda: node.stats.rejected_messages >= 3)
    assert node.cache.rejected().get(config.robot.joint_state_topic, 0) >= 1
    assert node.cache.get(config.robot.cameras[0].topic) is None  # nothing bad reached the cache
    h.names = list(NAMES)
    count = len(h.outputs)
    assert wait_until(lambda: len(h.outputs) >= count + 3)  # still cycling
    assert node.scheduler.thread.is_alive()


def test_enable_control_false_computes_but_publishes_nothing(run):
    config = make_config(prefix(), enable_control=False)
    node, h = run(config, ScriptedModel(constant(0.0)))
    assert wait_until(lambda: node.stats.cycles >= 10)
    assert h.node.count_publishers(config.ai.model.output_topic) == 0
    assert h.outputs == [] and node.stats.actions_published == 0


def test_on_message_runs_one_cycle_per_trigger(run):
    config = make_config(prefix(), trigger="on_message", rate=30.0)
    node, h = run(config, ScriptedModel(constant(0.0)), stream=False)
    assert wait_until(lambda: h.joints.get_subscription_count() >= 1)
    for k in range(1, 6):  # the trigger keeps only its newest sample: each one once the last has run,
        h.publish_joints()  # and more than 1/control_rate_hz after it (faster ones are rate-capped)
        assert wait_until(lambda k=k: len(h.outputs) >= k)
        time.sleep(0.05)
    assert wait_until(lambda: len(h.outputs) == 5)
    time.sleep(0.2)
    assert len(h.outputs) == 5 and node.stats.cycles == 5
    assert len(node.stats.input_latencies) == 5
