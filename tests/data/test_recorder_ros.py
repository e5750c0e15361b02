"""The recorder node on a real rclpy graph: synthetic cameras and joint states published by the test,
the scripted teleoperator driving the command topic, episodes controlled through the services and
the control topic. What lands on disk is exactly what was published."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest

from joshua.config.compose import compose_system_config
from joshua.data.recorder import build_session
from joshua.data.writers import read_episodes

pytestmark = pytest.mark.ros


def pattern(value: int, height: int, width: int) -> np.ndarray:
    """A camera image that encodes `value` (0..255) so the test can tell frames apart."""
    image = np.zeros((height, width, 3), np.uint8)
    image[..., 0] = value
    image[..., 1] = np.arange(width, dtype=np.uint8)[None, :]
    image[..., 2] = 255 - value
    return image


class FakeRobot:
    """Publishes both cameras and /joint_states (names shuffled) at 30 Hz; records the commands it gets."""

    def __init__(self, config):
        from rclpy.node import Node
        from sensor_msgs.msg import Image, JointState
        from std_msgs.msg import Float64MultiArray, String

        from joshua.ros import io as rosio

        self.rosio = rosio
        self.config = config
        self.node = Node("fake_robot")
        self.cams = [(c, self.node.create_publisher(Image, c.topic, 5)) for c in config.robot.cameras]
        self.js_pub = self.node.create_publisher(JointState, config.robot.joint_state_topic, 5)
        self.names = [j.name for j in config.robot.joints]
        self.commands: list[np.ndarray] = []
        self.node.create_subscription(Float64MultiArray, config.robot.command_topic, lambda m: self.commands.append(np.array(m.data, np.float32)), 50)
        self.statuses: list[dict] = []
        self.node.create_subscription(String, "/recorder/status", lambda m: self.statuses.append(json.loads(m.data)), 10)
        self.count = 0
        self.node.create_timer(1 / 30, self.tick)

    def state(self, count: int) -> np.ndarray:
        return np.linspace(-0.5, 0.5, len(self.names)) * np.sin(count / 10)

    def tick(self) -> None:
        self.count += 1
        value = self.count % 256
        for cam, pub in self.cams:
            pub.publish(self.rosio.array_to_image_msg(pattern(value, cam.height, cam.width), "rgb8"))
        order = list(reversed(range(len(self.names))))  # joint order differs from the robot's
        q = self.state(self.count)
        self.js_pub.publish(self.rosio.arrays_to_joint_state([self.names[i] for i in order], q[order]))


def call(node, name: str, timeout: float = 10.0) -> str:
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, name)
    assert client.wait_for_service(timeout), f"service {name} not available"
    future = client.call_async(Trigger.Request())
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert future.done(), f"{name} did not answer"
    return future.result().message


def wait_for(predicate, timeout: float = 15.0, session=None) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    detail = f": {session.status()}, drops {dict(session.stats.drop_reasons)}" if session is not None else ""
    raise AssertionError(f"timed out{detail}")


@pytest.fixture
def own_domain(monkeypatch):
    """A ROS domain of this test's own (other suites here publish the same topic names)."""
    import random

    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.SystemRandom().randint(101, 200)))


def test_recorder_node_records_what_was_published(tmp_path, own_domain):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from joshua.ros.recorder_node import run_node

    root = tmp_path / "ds"
    config = compose_system_config(
        "record",
        [
            "data_store=jsonl",
            f"ai.data_store.base_path={root}",
            "run.with_sim=false",
            "ai.data_store.auto_start=false",
            "ai.data_store.episode_time_s=0",
            "ai.data_store.num_episodes=0",
            "ai.data_store.teleop=scripted",
            "ai.data_store.metadata.task=pick the cube",
        ],
    )
    rclpy.init()
    robot = FakeRobot(config)
    executor = SingleThreadedExecutor()
    executor.add_node(robot.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    session = build_session(config)
    session.open()
    result = {}
    runner = threading.Thread(target=lambda: result.setdefault("stats", run_node(config, session)), daemon=True)
    runner.start()
    control = robot.node.create_publisher(String, config.ai.data_store.control_topic, 10)
    try:
        wait_for(lambda: len(robot.commands) > 5)  # the scripted teleoperator is driving
        assert call(robot.node, "/recorder/start") == "start: ok"
        wait_for(lambda: session.status()["frames"] >= 20, session=session)
        assert call(robot.node, "/recorder/save") == "save: ok"
        # episode 1: started, thrown away, re-recorded through the control topic
        control.publish(String(data="start"))
        wait_for(lambda: session.status()["state"] == "recording" and session.status()["frames"] >= 5, session=session)
        control.publish(String(data="rerecord"))
        wait_for(lambda: session.stats.episodes_discarded == 1, session=session)
        wait_for(lambda: session.status()["frames"] >= 10, session=session)
        assert call(robot.node, "/recorder/save") == "save: ok"
        assert "not recording" in call(robot.node, "/recorder/discard")
        control.publish(String(data="stop"))
        runner.join(30)
        assert not runner.is_alive()
    finally:
        executor.shutdown(timeout_sec=2)
        robot.node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()

    stats = result["stats"]
    assert stats.episodes_saved == 2 and stats.episodes_discarded == 1 and not stats.errors
    assert any(s["state"] == "recording" for s in robot.statuses)  # /recorder/status was published
    episodes = read_episodes(root, config.ai.data_store.format)
    assert [e.index for e in episodes] == [0, 1] and len(episodes[0]) >= 20 and len(episodes[1]) >= 10
    lower = np.array([j.lower for j in config.robot.joints], np.float32)
    upper = np.array([j.upper for j in config.robot.joints], np.float32)
    commands = np.stack(robot.commands)
    published_states = np.stack([robot.state(c) for c in range(1, robot.count + 1)]).astype(np.float32)
    for ep in episodes:
        assert set(ep.task) == {"pick the cube"}
        for t in range(len(ep)):
            front = ep.images["front"][t]
            value = int(front[0, 0, 0])
            np.testing.assert_array_equal(front, pattern(value, *front.shape[:2]))  # a published image, intact
            # the state is one the robot published, mapped back to the robot's joint order
            assert np.min(np.abs(published_states - ep.state[t]).max(axis=1)) < 1e-6
            # the action is one the teleoperator commanded, inside the joint limits
            assert np.min(np.abs(commands - ep.action[t]).max(axis=1)) < 1e-6
            assert np.all(ep.action[t] >= lower - 1e-6) and np.all(ep.action[t] <= upper + 1e-6)
    # drops (a loaded machine starves the fake robot's timer now and then) are counted, each with its reason
    known = ("clock behind", "stale image from", "stale joint state", "no image yet", "no joint state yet", "no command yet")
    assert sum(stats.drop_reasons.values()) == stats.frames_dropped
    assert all(reason.startswith(known) for reason in stats.drop_reasons), stats.drop_reasons


def test_keyboard_teleop_moves_one_joint_inside_its_limits(own_domain):
    import rclpy

    from joshua.ros.teleop import KeyboardTeleop

    config = compose_system_config("record", [])
    rclpy.init()
    try:
        teleop = KeyboardTeleop(config)
        home = teleop.target(0.0)
        assert teleop.handle_key("2") and teleop.handle_key("+")
        moved = teleop.target(0.0)
        assert moved[1] > home[1] and np.all(np.delete(moved, 1) == np.delete(home, 1))
        for _ in range(500):
            teleop.handle_key("-")
        assert teleop.target(0.0)[1] == pytest.approx(config.robot.joints[1].lower)
        assert teleop.handle_key("0") and np.all(teleop.target(0.0) == home)
        assert not teleop.handle_key("x")  # not a teleop key: left for the recorder's controls
        teleop.node.destroy_node()
    finally:
        rclpy.shutdown()


class FakeSim:
    """The sim side of a scripted expert's episodes: a std_srvs/Trigger reset server and a JSON episode
    info topic that says "running" and, `episode_s` after each reset, the episode's outcome."""

    def __init__(self, outcomes: list[dict], episode_s: float = 1.0, refuse: bool = False):
        from rclpy.node import Node
        from std_msgs.msg import String
        from std_srvs.srv import Trigger

        self.node = Node("fake_sim")
        self.outcomes, self.episode_s, self.refuse = outcomes, episode_s, refuse
        self.resets: list[float] = []  # wall time of each reset
        self.node.create_service(Trigger, "/sim/reset_episode", self._reset)
        self.pub = self.node.create_publisher(String, "/sim/episode_info", 10)
        self.node.create_timer(0.05, self._tick)
        self._string = String

    def _reset(self, _request, response):
        if self.refuse:
            response.success, response.message = False, "arm not homed"
            return response
        self.resets.append(time.time())
        response.success, response.message = True, f"episode {len(self.resets) - 1} seed {100 + len(self.resets) - 1}"
        return response

    def _tick(self) -> None:
        if not self.resets:
            return
        k = len(self.resets) - 1
        info = {"episode": k, "seed": 100 + k, "state": "running", "success": None}
        if time.time() - self.resets[-1] > self.episode_s and k < len(self.outcomes):
            info.update(self.outcomes[k], time_to_success_s=round(self.episode_s, 2))  # published until the next reset
        self.pub.publish(self._string(data=json.dumps(info)))


def _run_recorder(tmp_path, sim: FakeSim, *overrides: str):
    from rclpy.executors import SingleThreadedExecutor

    from joshua.ros.recorder_node import run_node

    config = compose_system_config(
        "record",
        [
            "data_store=jsonl",
            f"ai.data_store.base_path={tmp_path / 'ds'}",
            "run.with_sim=false",
            "ai.data_store.teleop=scripted",
            "ai.data_store.episode_time_s=0",  # episodes end when the sim says so
            "ai.data_store.reset_time_s=0.2",
            "ai.data_store.episode_info_topic=/sim/episode_info",
            "ai.data_store.reset_service=/sim/reset_episode",
            "ai.data_store.reset_timeout_s=5",
            *overrides,
        ],
    )
    robot = FakeRobot(config)
    executor = SingleThreadedExecutor()
    executor.add_node(robot.node)
    executor.add_node(sim.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    session = build_session(config)
    session.open(start=False)
    try:
        result = {}
        runner = threading.Thread(target=lambda: result.setdefault("stats", run_node(config, session)), daemon=True)
        runner.start()
        runner.join(90)
        assert not runner.is_alive(), f"recorder still running: {session.status()}"
    finally:
        executor.shutdown(timeout_sec=2)
        spinner.join(5)
        robot.node.destroy_node()
        sim.node.destroy_node()
    return config, session, result["stats"]


def test_episodes_start_after_the_sims_reset_and_end_when_it_reports_the_outcome(tmp_path, own_domain):
    import rclpy

    from joshua.data.writers import read_episode_meta

    rclpy.init()
    try:
        outcomes = [{"success": True, "state": "success"}, {"success": False, "state": "failure"}, {"success": True, "state": "success"}]
        sim = FakeSim(outcomes)
        config, session, stats = _run_recorder(
            tmp_path, sim, "ai.data_store.num_episodes=2", "ai.data_store.discard_failed=true", "ai.data_store.auto_start=true"
        )
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    assert session.fatal is None and not stats.errors
    assert len(sim.resets) == 3  # one reset before each episode, the discarded failure included
    assert (stats.episodes_saved, stats.failed_discarded) == (2, 1)
    rows = read_episode_meta(tmp_path / "ds", config.ai.data_store.format)
    assert [r["info"]["seed"] for r in rows] == [100, 102] and all(r["success"] is True for r in rows)
    assert all(r["info"]["state"] == "success" and r["info"]["time_to_success_s"] == 1.0 for r in rows)
    episodes = read_episodes(tmp_path / "ds", config.ai.data_store.format)
    for ep, reset in zip(episodes, (sim.resets[0], sim.resets[2]), strict=True):
        assert ep.capture_time[0] > reset  # no frame of the previous episode leaks into this one
        assert 0.5 < ep.capture_time[-1] - reset < 3.0  # it ended when the sim said so (1 s), not later


def test_a_refused_reset_stops_the_recorder_with_the_service_named(tmp_path, own_domain):
    import rclpy

    rclpy.init()
    try:
        sim = FakeSim([], refuse=True)
        _config, session, stats = _run_recorder(tmp_path, sim, "ai.data_store.auto_start=true")
    finally:
        if rclpy.ok():
            rclpy.shutdown()
    assert stats.episodes_saved == 0
    assert "ai.data_store.reset_service '/sim/reset_episode' refused the reset: arm not homed" in str(session.fatal)
