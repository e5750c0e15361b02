"""The motion guard inside the inference node, on a real rclpy graph (private domain, localhost).

Same harness as test_inference_node.py: a scripted model, a harness node playing the robot; each
test checks what reaches the wire, the counters, and /diagnostics.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np
import pytest

from tests.ros.conftest import wait_until

pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from bench.redteam_models import ThreadKiller, outputs  # noqa: E402
from joshua.config import finalize  # noqa: E402
from joshua.ros import io as rosio  # noqa: E402
from tests.ros import test_inference_node as _node_tests  # noqa: E402
from tests.ros.test_inference_node import (  # noqa: E402
    JOINTS,
    ScriptedModel,
    constant,
    make_config,
    prefix,
)

run = _node_tests.run  # the node + harness fixture, shared with test_inference_node

pytestmark = pytest.mark.ros


VMAX = np.array([1.0, 0.5, 0.05])
MEASURED = np.array([0.1, 0.2, 0.01])  # what the harness publishes as the joint state


def limited_config(rate=50.0, **kwargs):
    config = make_config(prefix(), rate=rate, **kwargs)
    for joint, vmax in zip(config.robot.joints, VMAX, strict=True):
        joint.max_velocity = vmax
    return finalize(config)


def bang_bang(i, obs):
    """A saturated policy: every joint to the opposite limit on every call."""
    return {"actions": np.array([5.0, -5.0, 5.0]) * (1 if i % 2 else -1)}


def positions(msgs):
    return np.array([list(m.data if hasattr(m, "data") else m.position) for m in msgs])


def diag_values(h, node):
    for d in reversed(h.diagnostics):
        for s in d.status:
            if s.name.startswith(node.get_name()):
                return s, {kv.key: kv.value for kv in s.values}
    return None, {}


@pytest.mark.parametrize("output", ["std_msgs/Float64MultiArray", "sensor_msgs/JointState"])
def test_every_command_steps_at_most_max_velocity_dt_from_the_measured_then_last_command(run, output):
    config = limited_config(output=output)
    node, h = run(config, ScriptedModel(bang_bang), JointState if output == "sensor_msgs/JointState" else Float64MultiArray)
    assert wait_until(lambda: len(h.outputs) >= 25)
    sent = positions(h.outputs)
    dt = 1 / 50.0
    assert np.all(np.abs(sent[0] - MEASURED) <= VMAX * dt + 1e-9), "first command not limited from measured"
    steps = np.abs(np.diff(sent, axis=0))
    assert np.all(steps <= VMAX * dt + 1e-9), steps.max(axis=0)
    stats = node.stats
    assert stats.step_limited >= len(h.outputs) - 1 and stats.position_clipped >= len(h.outputs) - 1
    assert 0 < stats.max_step <= VMAX.max() * dt + 1e-9
    assert wait_until(lambda: int(diag_values(h, node)[1].get("step_limited", 0)) > 0, 3)
    assert int(diag_values(h, node)[1]["position_clipped"]) > 0


def test_every_trajectory_point_is_limited_over_its_time_from_start(run):
    chunk = np.array([[1.0, -0.5, 0.04], [-1.0, 0.5, 0.0], [1.0, -0.5, 0.04], [-1.0, 0.5, 0.0]])
    config = limited_config(rate=20.0, trigger="on_message", output="trajectory_msgs/JointTrajectory")
    node, h = run(config, ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk}), JointTrajectory, hz=20)
    assert wait_until(lambda: len(h.outputs) >= 4)
    first = h.outputs[0]
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in first.points])
    points = np.array([list(p.positions) for p in first.points])
    assert times == pytest.approx([0.05, 0.1, 0.15, 0.2])
    path = np.vstack([MEASURED, points])
    budget = np.diff(np.concatenate([[0.0], times]))[:, None] * VMAX
    assert np.all(np.abs(np.diff(path, axis=0)) <= budget + 1e-9)
    for msg in h.outputs[1:]:
        pts = np.array([list(p.positions) for p in msg.points])
        assert np.all(np.abs(np.diff(pts, axis=0)) <= 0.05 * VMAX + 1e-9)
    assert node.stats.step_limited >= len(h.outputs)


def test_after_a_stale_period_the_first_command_steps_from_the_measured_position(run):
    config = limited_config(max_age_ms=150.0)
    node, h = run(config, ScriptedModel(constant(0.9)))  # j0 crawls toward 0.9 at 1 rad/s
    assert wait_until(lambda: len(h.outputs) >= 10)
    h.node.destroy_timer(h.timer)  # the robot goes silent ...
    assert wait_until(lambda: node.stats.stale_inputs >= 3)
    assert wait_until(lambda: len(h.outputs) >= node.stats.actions_published)  # what was on the wire arrived
    count = len(h.outputs)
    moved = (-0.6, -0.3, 0.0)  # ... and is moved by hand meanwhile
    h.timer = h.node.create_timer(0.01, lambda: h.publish_joints(moved))
    assert wait_until(lambda: len(h.outputs) >= count + 2)
    after = np.array(h.outputs[count].data)
    assert np.all(np.abs(after - np.array(moved)) <= VMAX / 50.0 + 1e-9), after


def test_freshness_is_on_by_default_and_inputs_stopping_stops_the_commands(run):
    config = make_config(prefix())
    config.ai.model.ClearField("max_input_age_ms")  # a .pbtxt that never mentions it
    config = finalize(config)
    assert config.ai.model.max_input_age_ms == 500.0
    node, h = run(config, ScriptedModel(constant(0.0)))
    sent_at = []  # when the node sent each command (the harness's receipt could lag on a busy machine)
    send = node.commands.send
    node.commands.send = lambda msg, action: (sent_at.append(time.monotonic()), send(msg, action))
    assert wait_until(lambda: len(h.outputs) >= 5)
    h.node.destroy_timer(h.timer)
    stopped = time.monotonic()
    assert wait_until(lambda: node.stats.stale_inputs >= 3, 5)
    late = [t for t in sent_at if t > stopped + 0.5 + 0.1]  # the window (stamps), and a few 30 Hz cycles
    assert late == [], f"{len(late)} commands after the freshness window"


def test_zero_max_input_age_is_an_explicit_opt_out_and_warned(run, caplog):
    config = make_config(prefix(), max_age_ms=0.0)
    assert config.ai.model.HasField("max_input_age_ms")
    with caplog.at_level(logging.WARNING, logger="joshua.ros.inference"):
        node, h = run(config, ScriptedModel(constant(0.0)))
    assert any("max_input_age_ms = 0" in r.getMessage() for r in caplog.records)
    assert wait_until(lambda: diag_values(h, node)[1].get("max_input_age_ms") == "off", 3)


def test_inputs_are_checked_again_after_a_slow_model_returns(run):
    def slow(i, obs):
        time.sleep(0.6)
        return {"actions": np.zeros(len(JOINTS))}

    config = make_config(prefix(), max_age_ms=300.0)
    model = ScriptedModel(slow)
    node, h = run(config, model)
    assert wait_until(lambda: model.calls >= 4, 10)
    assert h.outputs == [] and node.stats.actions_published == 0
    assert node.stats.stale_after_inference >= 3
    assert any("stale after inference" in r for r in node.stats.skip_reasons)


def test_queued_chunk_actions_stop_when_their_observation_is_older_than_max_chunk_age(run):
    chunk = np.zeros((50, len(JOINTS)))
    chunk[:, 0] = np.arange(50) * 0.001
    config = make_config(prefix(), rate=50.0)
    config.ai.model.max_chunk_age_ms = 200.0
    node, h = run(config, ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk}))
    # the model runs again instead of replaying an old plan
    assert wait_until(lambda: node.stats.cycles >= 3 and node.stats.chunk_actions_expired >= 60, 10)
    # one chunk = 1 s at 50 Hz; only ~200 ms of it may go out: row index <= 0.2 s × 50 Hz + slack
    assert max(m.data[0] for m in h.outputs) <= 0.001 * 12 + 1e-9


def test_a_trajectory_ends_where_its_observation_passes_max_chunk_age(run):
    chunk = np.zeros((50, len(JOINTS)))  # 1 s of points at 50 Hz
    config = make_config(prefix(), rate=50.0, trigger="on_message", output="trajectory_msgs/JointTrajectory")
    config.ai.model.max_chunk_age_ms = 200.0
    node, h = run(config, ScriptedModel(lambda i, obs: {"actions": chunk[0], "action_chunk": chunk}), JointTrajectory, hz=20)
    assert wait_until(lambda: len(h.outputs) >= 3)
    last = [p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in h.outputs[-1].points]
    assert 1 <= len(last) <= 10 and last[-1] <= 0.2 + 1e-9  # nothing the controller would play after 200 ms
    assert node.stats.chunk_actions_expired >= 3 * 40


def test_malformed_model_outputs_are_counted_and_skipped_never_published(run):
    bad = outputs(len(JOINTS))
    names = sorted(bad)

    def script(i, obs):
        return bad[names[(i - 1) % len(names)]] if i <= 2 * len(names) else {"actions": np.zeros(len(JOINTS))}

    config = make_config(prefix())
    model = ScriptedModel(script)
    node, h = run(config, model)
    assert wait_until(lambda: len(h.outputs) >= 3, 10)
    assert node.scheduler.thread.is_alive() and model.calls > 2 * len(names)
    assert all(len(m.data) == len(JOINTS) and np.all(np.isfinite(m.data)) for m in h.outputs)
    assert node.stats.bad_outputs == 2 * len(names) and node.stats.model_errors == 0 and not node.stats.fatal
    assert any("actions shape (3, 3)" in r for r in node.stats.skip_reasons)


def test_a_hung_model_turns_diagnostics_error_and_nothing_is_commanded(run):
    release = threading.Event()

    def script(i, obs):
        if i == 5:
            release.wait(30)  # until the test has seen what a hung call does (30 s: never in the way)
        return {"actions": np.zeros(len(JOINTS))}

    config = make_config(prefix())
    config.ai.model.model_deadline_ms = 300.0
    node, h = run(config, ScriptedModel(script))
    assert wait_until(lambda: node.watchdog.hung, 5)
    hung_at = len(h.outputs)
    assert wait_until(
        lambda: any(
            s.level == DiagnosticStatus.ERROR and "model hung" in s.message
            for d in h.diagnostics for s in d.status if s.name.startswith(node.get_name())
        ),
        3,
    )
    time.sleep(0.3)
    assert len(h.outputs) == hung_at  # nothing while the call is in flight
    release.set()
    assert wait_until(lambda: len(h.outputs) >= hung_at + 3, 5)  # recovers with fresh cycles
    assert node.stats.model_timeouts == 1
    assert any("past its deadline" in r for r in node.stats.skip_reasons)


@pytest.mark.parametrize("trigger", ["timer", "on_message"])
def test_a_crashed_inference_thread_is_fatal_and_reported_as_error(run, trigger):
    def script(i, obs):
        if i == 3:
            raise ThreadKiller("boom")
        return {"actions": np.zeros(len(JOINTS))}

    config = make_config(prefix(), trigger=trigger)
    node, h = run(config, ScriptedModel(script), hz=30)
    assert wait_until(node.done.is_set, 5)
    assert "inference thread crashed: ThreadKiller: boom" in node.stats.fatal
    assert wait_until(
        lambda: any(
            s.level == DiagnosticStatus.ERROR and "crashed" in s.message
            for d in h.diagnostics for s in d.status if s.name.startswith(node.get_name())
        ),
        3,
    )


def test_nan_joint_velocities_are_rejected_like_nan_positions(run):
    config = make_config(prefix())
    model = ScriptedModel(constant(0.0))
    node, h = run(config, model, stream=False)
    assert wait_until(lambda: h.joints.get_subscription_count() >= 1)
    msg = rosio.arrays_to_joint_state(list(h.names), MEASURED, velocities=np.array([0.0, np.nan, 0.0]), stamp=time.time())
    for _ in range(5):
        h.joints.publish(msg)
        time.sleep(0.02)
    assert wait_until(lambda: node.stats.rejected_messages >= 1)
    assert node.cache.get(config.robot.joint_state_topic) is None and model.observations == []
    assert node.stats.stale_inputs >= 1  # and the summary tells the two apart


@pytest.mark.parametrize("policy", ["REJECT", "RESIZE"])
def test_images_that_differ_from_the_configured_camera(run, policy):
    config = make_config(prefix(), cameras={"front": "sensor_msgs/Image"})
    config.robot.cameras[0].encoding = "rgb8"
    config.ai.model.image_mismatch = getattr(type(config.ai.model), policy)
    model = ScriptedModel(constant(0.0))
    node, h = run(config, model)
    front = h.image_pub("front", Image)
    assert wait_until(lambda: front.get_subscription_count() >= 1)
    big = np.zeros((12, 16, 3), np.uint8)
    front.publish(rosio.array_to_image_msg(big, "rgb8", stamp=time.time()))
    # the camera subscription keeps only the newest sample: the second image goes once the first was taken
    if policy == "REJECT":
        assert wait_until(lambda: node.stats.rejected_messages >= 1)
    else:
        assert wait_until(lambda: model.observations and "front" in model.observations[-1].images)
        assert model.observations[-1].images["front"].shape == (6, 8, 3)
    front.publish(rosio.array_to_image_msg(np.zeros((6, 8, 3), np.uint8), "bgr8", stamp=time.time()))
    if policy == "REJECT":
        assert wait_until(lambda: node.stats.rejected_messages >= 2)
        assert node.cache.get(config.robot.cameras[0].topic) is None
    else:
        assert wait_until(lambda: node.stats.rejected_messages >= 1)  # the encoding still must match


def test_control_rate_caps_an_on_message_trigger_flood(run):
    config = make_config(prefix(), trigger="on_message", rate=20.0)
    node, h = run(config, ScriptedModel(constant(0.0)), stream=False)
    assert wait_until(lambda: h.joints.get_subscription_count() >= 1)
    start = time.monotonic()
    while time.monotonic() - start < 2.0:  # as fast as Python publishes: kHz
        h.publish_joints()
    time.sleep(0.2)
    assert len(h.outputs) <= 2.2 * 20 + 3, f"{len(h.outputs)} commands in 2 s at control_rate_hz 20"
    assert len(h.outputs) >= 20  # still cycling at the control rate
    assert node.stats.rate_capped > 0
