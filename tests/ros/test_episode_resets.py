"""Episode resets on the inference node, on a real rclpy graph (private domain, localhost).

The harness plays a robot that runs episodes: it publishes joint states and, on a reset, moves
the measured position (the arm back at home) and announces the new episode on the episode topic, as
the sim robot does. Nothing the node held from the episode before may reach the wire afterwards:
its queued chunk, the step limit's last command, a model call in flight on the old inputs.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from tests.ros.conftest import wait_until

pytest.importorskip("rclpy")

from std_msgs.msg import String  # noqa: E402

from joshua.config import ConfigError, finalize  # noqa: E402
from joshua.config.compose import compose_system_config  # noqa: E402
from joshua.ros import qos as rosqos  # noqa: E402
from tests.ros import test_inference_node as _node_tests  # noqa: E402
from tests.ros.test_inference_node import JOINTS, ScriptedModel, make_config, prefix  # noqa: E402

run = _node_tests.run  # the node + harness fixture, shared with test_inference_node

pytestmark = pytest.mark.ros

RATE = 20.0
CHUNK = 50  # 2.5 s at 20 Hz: without the reset rule the old chunk would play long after the reset


def episode_config(**joint_vmax):
    config = make_config(prefix(), rate=RATE)
    for joint in config.robot.joints:
        joint.max_velocity = joint_vmax.get(joint.name, 0.0)
    config.ai.model.episode_topic = f"{config.ai.model.output_topic.rsplit('/', 1)[0]}/episode"
    config.ai.model.max_chunk_age_ms = 10_000.0  # only the reset may cut the chunk short here
    return finalize(config)


class Episodes:
    """The robot's side of a reset: new measured positions, then the announcement (the sim's order)."""

    def __init__(self, harness, node):
        self.h = harness
        self.pub = harness.node.create_publisher(String, node.resets.topic, rosqos.command_qos())
        self.position = np.array([0.1, 0.2, 0.01])
        harness.timer.cancel()
        harness.node.create_timer(0.01, lambda: harness.publish_joints(self.position))
        assert wait_until(lambda: self.pub.get_subscription_count() >= 1, 10)

    def reset(self, episode: int, position) -> tuple[float, int]:
        """(time of the announcement, outputs received before it)."""
        self.position = np.asarray(position, dtype=float)
        time.sleep(0.03)  # the new pose is on the wire before the announcement, as in the sim
        sent, n = time.monotonic(), len(self.h.outputs)
        self.pub.publish(String(data=json.dumps({"episode": episode, "state": "running", "t": 0.0})))
        return sent, n


def echo_chunk(i, obs):
    """A chunk whose every row is the observed j0: each command shows which episode it came from."""
    chunk = np.zeros((CHUNK, len(JOINTS)))
    chunk[:, 0] = obs.joint_positions[0]
    return {"actions": chunk[0], "action_chunk": chunk}


def test_a_reset_drops_the_queued_chunk_and_the_node_acts_on_the_new_episode(run):
    config = episode_config()
    model = ScriptedModel(echo_chunk)
    node, h = run(config, model)
    ep = Episodes(h, node)
    ep.reset(1, [0.1, 0.2, 0.01])
    # the reset right after a chunk began: ~2.4 s of it are still queued
    assert wait_until(lambda: model.calls >= 2, 10)
    sent, before = ep.reset(2, [-0.4, 0.0, 0.0])
    assert wait_until(lambda: any(m.data[0] == -0.4 for m in h.outputs[before:]), 5)
    after = [m.data[0] for m in h.outputs[before:]]
    first_new = after.index(-0.4)
    assert set(after[first_new:]) == {-0.4}, "a command from the old episode after one from the new"
    assert first_new <= 3, f"{first_new} commands of the old chunk after the reset (the chunk had ~48 left)"
    assert node.stats.episode_resets == 2
    assert node.stats.chunk_actions_discarded >= CHUNK - 10
    # the model's first call in episode 2 saw the new pose, never a frame cached before the reset
    assert all(o.joint_positions[0] in (0.1, -0.4) for o in model.observations)
    first_obs = next(i for i, o in enumerate(model.observations) if o.joint_positions[0] == -0.4)
    assert all(o.joint_positions[0] == 0.1 for o in model.observations[:first_obs])
    assert node.stats.summary()["episode_resets"] == 2


def test_after_a_reset_the_first_step_is_limited_from_the_measured_home_not_the_last_command(run):
    vmax = 0.5  # rad/s: 0.025 rad per 20 Hz command
    config = episode_config(j0=vmax)
    far = lambda i, obs: {"actions": np.array([0.9, 0.0, 0.0])}  # noqa: E731
    node, h = run(config, ScriptedModel(far))
    ep = Episodes(h, node)
    ep.reset(1, [0.1, 0.0, 0.0])
    assert wait_until(lambda: len(h.outputs) >= 1 and h.outputs[-1].data[0] > 0.5, 10)  # crept up from 0.1
    _, before = ep.reset(2, [-0.8, 0.0, 0.0])  # the arm is back at home, far from the last command
    assert wait_until(lambda: any(m.data[0] < 0.0 for m in h.outputs[before:]), 5)
    after = [m.data[0] for m in h.outputs[before:]]
    first_new = next(i for i, v in enumerate(after) if v < 0.0)
    assert all(v > 0.5 for v in after[:first_new])  # at most what was on the wire at the reset
    step = vmax / RATE
    assert after[first_new] == pytest.approx(-0.8 + step, abs=1e-9), after[first_new:first_new + 3]
    assert np.all(np.diff(after[first_new:]) <= step + 1e-9)


def test_a_result_computed_on_the_old_episode_is_discarded(run):
    config = episode_config()
    config.ai.model.max_input_age_ms = 2000.0  # the slow call must not be refused as stale instead
    config.ai.model.model_deadline_ms = 3000.0
    calls = []
    reset_seen = threading.Event()

    def slow_on_second(i, obs):
        calls.append(i)
        if i == 2:
            reset_seen.wait(3.0)  # returns only once the node has seen episode 2
        return echo_chunk(i, obs)

    model = ScriptedModel(slow_on_second)
    node, h = run(config, model)
    ep = Episodes(h, node)
    ep.reset(1, [0.1, 0.2, 0.01])
    assert wait_until(lambda: 2 in calls, 10)  # the second call is in flight, on episode 1's pose
    epoch = node.resets.epoch
    _, before = ep.reset(2, [-0.4, 0.0, 0.0])
    assert wait_until(lambda: node.resets.epoch > epoch, 5)
    reset_seen.set()
    assert wait_until(lambda: any(m.data[0] == -0.4 for m in h.outputs[before:]), 5)
    after = [m.data[0] for m in h.outputs[before:]]
    assert set(after) == {-0.4}, after[:5]
    assert node.stats.reset_discarded == 1


def test_the_episode_topic_defaults_to_the_sim_robots_and_can_be_turned_off():
    sim = compose_system_config("infer", ["robot=sim_arm_pick_place", "model=act"]).ai.model
    assert sim.episode_topic == "/sim/episode"
    assert compose_system_config("infer", ["model=act"]).ai.model.episode_topic == ""  # no episodes
    off = compose_system_config("infer", ["robot=sim_arm_pick_place", "model=act", "+ai.model.episode_topic="])
    assert off.ai.model.HasField("episode_topic") and off.ai.model.episode_topic == ""
    config = make_config(prefix())
    config.ai.model.episode_topic = config.ai.model.output_topic
    with pytest.raises(ConfigError, match="ai.model.episode_topic"):
        finalize(config)
