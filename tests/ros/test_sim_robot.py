"""The simulated MuJoCo arm on ROS 2: joint states and cameras out, position commands in."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.ros.conftest import wait_until

pytest.importorskip("rclpy")
pytest.importorskip("mujoco")

from sensor_msgs.msg import Image, JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from joshua.config.compose import compose_system_config  # noqa: E402
from joshua.ros import io as rosio  # noqa: E402
from joshua.ros import qos as rosqos  # noqa: E402
from joshua.ros.sim_robot import SimRobot, SimRobotNode  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def config():
    config = compose_system_config("infer")
    for cam in config.robot.cameras:  # small and slow: this is about wiring, not pictures
        cam.width, cam.height, cam.fps = 48, 32, 10
    return config


@pytest.fixture(scope="module")
def sim(graph, config):
    node = SimRobotNode(config, context=graph.context, node_name="test_sim_robot")
    graph.add(node)
    yield node
    graph.remove(node)


@pytest.fixture(scope="module")
def probe(graph, config):
    """Listens to the sim's joint states and cameras; publishes commands."""
    node = graph.node("sim_probe")
    seen = {"joints": [], "images": {c.name: [] for c in config.robot.cameras}}
    node.create_subscription(
        JointState, config.robot.joint_state_topic, seen["joints"].append, rosqos.sensor_publisher_qos(5)
    )
    for cam in config.robot.cameras:
        node.create_subscription(
            Image, cam.topic, seen["images"][cam.name].append, rosqos.sensor_publisher_qos(2)
        )
    commands = node.create_publisher(Float64MultiArray, config.robot.command_topic, rosqos.command_qos())
    trajectories = node.create_publisher(
        JointTrajectory, "/test_sim_robot/joint_trajectory", rosqos.command_qos()
    )
    yield node, seen, commands, trajectories
    graph.remove(node)


def latest_positions(seen, names):
    return rosio.joint_state_to_arrays(seen["joints"][-1], names).positions


def test_sim_robot_without_ros_tracks_targets():
    names = [j.name for j in compose_system_config("infer").robot.joints]
    robot = SimRobot("joshua/envs/assets/sim_arm.xml", names)
    home = robot.positions()
    target = home + np.array([0.3, -0.2, 0.2, 0.0, 0.3, 0.0, -0.02])
    applied = robot.set_targets(target)
    robot.step(int(1.5 / robot.timestep))
    assert np.abs(robot.positions() - applied).max() < 0.05
    with pytest.raises(ValueError, match="NaN"):
        robot.set_targets(np.full(len(names), np.nan))
    clipped = robot.set_targets(np.full(len(names), 10.0))
    assert clipped[-1] == pytest.approx(0.04)  # gripper ctrlrange


def test_publishes_joint_states_in_robot_order_and_cameras(sim, probe, config):
    _, seen, _, _ = probe
    names = [j.name for j in config.robot.joints]
    assert wait_until(lambda: len(seen["joints"]) >= 10, 10)
    msg = seen["joints"][-1]
    assert list(msg.name) == names and len(msg.position) == len(msg.velocity) == len(msg.effort) == len(names)
    assert abs(rosio.stamp_to_sec(msg.header.stamp) - time.time()) < 1.0
    assert wait_until(lambda: all(len(v) >= 2 for v in seen["images"].values()), 10)
    for cam in config.robot.cameras:
        image = rosio.image_msg_to_array(seen["images"][cam.name][-1])
        assert image.shape == (cam.height, cam.width, 3) and image.std() > 1.0  # a rendered scene, not blank


def test_moves_toward_commanded_positions(sim, probe, config):
    _, seen, commands, _ = probe
    names = [j.name for j in config.robot.joints]
    assert wait_until(lambda: commands.get_subscription_count() >= 1 and len(seen["joints"]) > 0, 10)
    start = latest_positions(seen, names)
    target = start + np.array([0.4, -0.3, -0.3, 0.2, 0.3, -0.4, -0.03])
    before = np.abs(start - target)
    commands.publish(rosio.array_to_float64_multiarray(target))
    assert wait_until(lambda: sim.commands_received >= 1, 5)
    assert wait_until(lambda: np.abs(latest_positions(seen, names) - target).max() < 0.05, 5)
    after = np.abs(latest_positions(seen, names) - target)
    assert np.all(after < before)
    commands.publish(Float64MultiArray(data=[0.0, 1.0]))  # wrong length: ignored, counted
    assert wait_until(lambda: sim.commands_rejected >= 1, 5)


def test_follows_a_joint_trajectory(sim, probe, config):
    _, seen, _, trajectories = probe
    names = [j.name for j in config.robot.joints]
    assert wait_until(lambda: trajectories.get_subscription_count() >= 1, 10)
    start = latest_positions(seen, names)
    goal = start + np.array([-0.3, 0.2, 0.2, -0.2, 0.0, 0.3, 0.0])
    points = np.linspace(start, goal, 5)[1:]
    # joint names in another order than the robot's: the sim maps them by name
    trajectories.publish(rosio.chunk_to_joint_trajectory(points[:, ::-1], list(reversed(names)), dt=0.1))
    assert wait_until(lambda: np.abs(latest_positions(seen, names) - goal).max() < 0.05, 5)
