"""ROS 2 recorder node: samples cameras, /joint_states and the robot's command topic at the dataset
fps and feeds synchronised frames to a `RecordingSession`; takes episode commands from a topic,
services and the terminal.

Interface (node name `recorder`):
  subscribes  robot.cameras[*].topic (sensor_msgs/Image or CompressedImage), robot.joint_state_topic
              (sensor_msgs/JointState → observation.state), robot.command_topic
              (std_msgs/Float64MultiArray → action), /task_description (std_msgs/String, optional),
              data_store.environment_state[*].topic (Float64MultiArray or PointStamped, optional:
              concatenated → observation.environment_state, e.g. the box pose and the goal)
              data_store.control_topic (std_msgs/String: start | save | discard | rerecord | stop)
              data_store.episode_info_topic (std_msgs/String, a JSON object from the robot/sim, optional:
              stored with the episode; "state": success | timeout | failure ends it)
  services    /recorder/start, /recorder/save, /recorder/discard, /recorder/rerecord, /recorder/stop
              (std_srvs/Trigger)
  calls       data_store.reset_service (std_srvs/Trigger, optional) before each episode starts
  publishes   /recorder/status (std_msgs/String, JSON: state, episode, frames, elapsed_s, dropped, saved)

SIGINT and SIGTERM are handled explicitly (also when the process started with SIGINT ignored, as
from a non-interactive shell): the open episode is saved or discarded per data_store.on_interrupt,
then the recorder exits; a second signal exits at once (the dataset stays valid: saves are atomic).

Sampling is sample-and-hold: each tick takes the newest message of every input. A tick whose
camera, joint state or environment state is older than data_store.max_input_age_ms (or missing), or that the clock
thread missed, is a dropped frame, counted with its reason.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import threading
import time

import numpy as np

from joshua.data.episodes import Frame
from joshua.data.recorder import Command, ProgressLine, RecordingSession, ResetError, SessionStats, State
from joshua.proto import joshua_pb2
from joshua.ros import transport
from joshua.ros.sim_process import SimProcess

log = logging.getLogger(__name__)

COMPRESSED_ENCODINGS = ("jpeg", "jpg", "png")
TASK_TOPIC = "/task_description"
INPUT_WAIT_S = 20.0  # auto_start waits this long for the first message of every input


class RecorderNode:
    """Owns an rclpy node; kept as a wrapper so this module imports without a ROS graph running."""

    def __init__(self, config: joshua_pb2.SystemConfig, session: RecordingSession, node_name: str = "recorder"):
        from geometry_msgs.msg import PointStamped
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CompressedImage, Image, JointState
        from std_msgs.msg import Float64MultiArray, String
        from std_srvs.srv import Trigger

        self.config = config
        self.session = session
        self.store = config.ai.data_store
        self.joint_names = [j.name for j in config.robot.joints]
        from joshua.ros.io import JointOrder

        self._joint_order = JointOrder(self.joint_names)
        self.node = Node(node_name)
        self._lock = threading.Lock()
        self._latest: dict[str, tuple[object, float]] = {}  # input key -> (message, monotonic receive time)
        self._task = self.store.metadata.get("task", "")
        self._stop = threading.Event()
        self.ticks = 0
        # monotonic time the robot answered the last reset: what arrived before it shows the old episode
        self._reset_at = float("-inf")
        self._topics = {f"camera:{c.name}": c.topic for c in config.robot.cameras}  # input key → topic
        self._topics["joint_states"] = config.robot.joint_state_topic
        self._topics.update({f"env:{i}": source.topic for i, source in enumerate(self.store.environment_state)})
        self._topics["command"] = config.robot.command_topic

        for cam in config.robot.cameras:
            compressed = cam.encoding.lower() in COMPRESSED_ENCODINGS
            self.node.create_subscription(
                CompressedImage if compressed else Image,
                cam.topic,
                lambda msg, key=f"camera:{cam.name}": self._store(key, msg),
                qos_profile_sensor_data,
            )
        self.node.create_subscription(
            JointState, config.robot.joint_state_topic, lambda m: self._store("joint_states", m), qos_profile_sensor_data
        )
        reliable = QoSProfile(depth=10)
        for i, source in enumerate(self.store.environment_state):
            msg_cls = PointStamped if source.msg_type == "geometry_msgs/PointStamped" else Float64MultiArray
            self.node.create_subscription(msg_cls, source.topic, lambda m, key=f"env:{i}": self._store(key, m),
                                          qos_profile_sensor_data)
        self.node.create_subscription(Float64MultiArray, config.robot.command_topic, lambda m: self._store("command", m), reliable)
        self.node.create_subscription(String, TASK_TOPIC, self._on_task, reliable)
        self.node.create_subscription(String, self.store.control_topic, self._on_control, reliable)
        if self.store.episode_info_topic:
            self.node.create_subscription(String, self.store.episode_info_topic, self._on_episode_info, reliable)
        self._reset_client = self.node.create_client(Trigger, self.store.reset_service) if self.store.reset_service else None
        for command in Command:
            self.node.create_service(Trigger, f"/{node_name}/{command.value}", lambda req, resp, c=command: self._on_service(c, resp))
        self._status_pub = self.node.create_publisher(String, f"/{node_name}/status", reliable)
        self.node.create_timer(0.5, self._publish_status)
        self._string = String
        self._compressed = {cam.name: cam.encoding.lower() in COMPRESSED_ENCODINGS for cam in config.robot.cameras}

    # -- callbacks (executor thread) --------------------------------------------------------------

    def _store(self, key: str, msg: object) -> None:
        with self._lock:
            self._latest[key] = (msg, time.monotonic())

    def _on_task(self, msg) -> None:
        self._task = msg.data

    def _on_control(self, msg) -> None:
        try:
            answer = self.session.command(msg.data)
        except ValueError as err:
            log.warning("%s", err)
            return
        log.info("control %r: %s", msg.data, answer)
        self._publish_status()

    def _on_episode_info(self, msg) -> None:
        try:
            info = json.loads(msg.data)
        except json.JSONDecodeError as err:
            log.warning("%s: not JSON (%s): %r", self.store.episode_info_topic, err, msg.data[:200])
            return
        if not isinstance(info, dict):
            log.warning("%s: expected a JSON object, got %r", self.store.episode_info_topic, msg.data[:200])
            return
        if self.session.report_episode_info(info):
            self._publish_status()

    def reset_robot(self) -> None:
        """Call data_store.reset_service and wait for its answer (from the writer thread: the executor
        thread must stay free to deliver the response). ResetError names the service and what failed."""
        from std_srvs.srv import Trigger

        name, timeout = self.store.reset_service, self.store.reset_timeout_s or 10.0
        where = f"ai.data_store.reset_service {name!r}"
        if not self._reset_client.wait_for_service(timeout_sec=timeout):
            raise ResetError(f"{where}: no such service after {timeout:g} s (is the robot/simulator offering episode resets?)")
        done = threading.Event()
        future = self._reset_client.call_async(Trigger.Request())
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            future.cancel()
            raise ResetError(f"{where}: no answer within reset_timeout_s = {timeout:g} s")
        result = future.result()
        if not result.success:
            raise ResetError(f"{where} refused the reset: {result.message or '(no message)'}")
        with self._lock:
            self._reset_at = time.monotonic()
        log.info("robot reset for the next episode: %s", result.message or "ok")

    def _on_service(self, command: Command, response):
        response.message = self.session.command(command)
        response.success = response.message.endswith(": ok")
        self._publish_status()
        return response

    def _publish_status(self) -> None:
        self._status_pub.publish(self._string(data=json.dumps(self.session.status())))

    # -- sampling (clock thread) ------------------------------------------------------------------

    def sample(self, now: float) -> tuple[Frame | None, str]:
        """One synchronised frame from the newest inputs, or (None, why not)."""
        from joshua.ros import io as rosio

        max_age = self.store.max_input_age_ms / 1000.0
        with self._lock:
            latest, reset_at = dict(self._latest), self._reset_at
        # after a reset, every input (the command too: the teleop's for the old episode is no label
        # for the new one) must have arrived since: until then the frame would show the old episode
        old = next((key for key, (_msg, at) in latest.items() if at < reset_at), None)
        if old is not None:
            return None, f"waiting for {self._topics.get(old, old)} after the robot's reset"
        images = {}
        for cam in self.config.robot.cameras:
            entry, why = self._fresh(latest, f"camera:{cam.name}", "image", now, max_age)
            if why:
                return None, why
            try:
                if self._compressed[cam.name]:
                    image = rosio.compressed_image_msg_to_array(entry[0])
                else:
                    image = rosio.image_msg_to_array(entry[0])
            except rosio.MessageError as err:
                return None, f"bad image on {cam.topic}: {err}"
            if image.ndim == 2:
                image = image[..., None]
            images[cam.name] = np.ascontiguousarray(image)
        entry = latest.get("joint_states")
        if entry is None:
            return None, "no joint state yet"
        if max_age and now - entry[1] > max_age:
            return None, "stale joint state"
        try:
            state = _positions(rosio.joint_state_to_arrays(entry[0], self._joint_order))
        except rosio.MessageError as err:
            return None, f"bad joint state: {err}"
        env_state, why = self._environment_state(latest, now, max_age)
        if why:
            return None, why
        entry = latest.get("command")
        if entry is None:
            return None, "no command yet (is the teleoperator running?)"
        try:
            action = rosio.float64_multiarray_to_array(entry[0], len(self.joint_names)).astype(np.float32)
        except rosio.MessageError as err:
            return None, f"bad command on {self.config.robot.command_topic}: {err}"
        return Frame(images=images, state=state, action=action, task=self._task or "default", stamp=time.time(),
                     env_state=env_state), ""

    def _fresh(self, latest: dict, key: str, what: str, now: float, max_age: float) -> tuple[tuple | None, str]:
        """The newest (message, receipt time) of input `key`, or (None, why): none yet, or stale."""
        entry = latest.get(key)
        if entry is None:
            return None, f"no {what} yet from {self._topics[key]}"
        if max_age and now - entry[1] > max_age:
            return None, f"stale {what} from {self._topics[key]}"
        return entry, ""

    def _environment_state(self, latest: dict, now: float, max_age: float) -> tuple[np.ndarray | None, str]:
        """data_store.environment_state's newest values, concatenated; (None, why) when one is missing,
        stale or unreadable (the frame is dropped, as for a camera)."""
        from joshua.ros import io as rosio

        sources = self.store.environment_state
        if not sources:
            return None, ""
        parts = []
        for i, source in enumerate(sources):
            entry, why = self._fresh(latest, f"env:{i}", "environment state", now, max_age)
            if why:
                return None, why
            try:
                if source.msg_type == "geometry_msgs/PointStamped":
                    values = rosio.point_msg_to_array(entry[0])
                else:
                    values = rosio.float64_multiarray_to_array(entry[0], len(source.names))
            except rosio.MessageError as err:
                return None, f"bad environment state on {source.topic}: {err}"
            if not np.all(np.isfinite(values)):
                return None, f"bad environment state on {source.topic}: non-finite values {values.tolist()}"
            parts.append(values)
        return np.concatenate(parts).astype(np.float32), ""

    def run_clock(self, progress: ProgressLine | None = None) -> None:
        """Tick at the dataset fps until stopped; missed ticks are dropped frames."""
        period = 1.0 / self.store.fps
        next_tick = time.perf_counter()
        while not self._stop.is_set() and not self.session.done.is_set():
            now = time.monotonic()
            self.session.poll(now)
            if self.session.state == State.RECORDING:
                frame, reason = self.sample(now)
                self.session.submit_frame(frame, reason)
            self.ticks += 1
            if progress is not None:
                progress.update()
            next_tick += period
            delay = next_tick - time.perf_counter()
            if delay < -period:  # the clock fell behind: those ticks are lost frames
                missed = int(-delay // period)
                for _ in range(missed):
                    self.session.submit_frame(None, "clock behind")
                next_tick += missed * period
                delay = next_tick - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)

    def missing_inputs(self) -> list[str]:
        """Topics that have not delivered a first message yet."""
        with self._lock:
            have = set(self._latest)
        return [topic for key, topic in self._topics.items() if key not in have]

    def wait_for_inputs(self, timeout_s: float) -> list[str]:
        """Wait until every input has a message (or timeout); returns what is still missing."""
        deadline = time.monotonic() + timeout_s
        while (missing := self.missing_inputs()) and time.monotonic() < deadline and not self._stop.is_set():
            time.sleep(0.05)
        return missing

    def stop(self) -> None:
        self._stop.set()

    def destroy(self) -> None:
        self.node.destroy_node()


def _positions(result) -> np.ndarray:
    """Joint positions (float32, robot order) from joshua.ros.io.joint_state_to_arrays."""
    return np.asarray(result.positions, dtype=np.float32)


def run_node(config: joshua_pb2.SystemConfig, session: RecordingSession) -> SessionStats:
    """Spin the recorder (and the teleoperator / simulated robot the config asks for) until the
    session stops, run.duration_s passes (the open episode is saved) or Ctrl-C / SIGTERM (it is not)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from joshua.ros.teleop import TerminalKeys, make_teleop

    started_rclpy = not rclpy.ok()
    if started_rclpy:
        transport.configure()
        rclpy.init()
    recorder = RecorderNode(config, session)
    # One thread is enough (every callback only stores a message or applies a command; sampling runs
    # in the clock thread), and rclpy's MultiThreadedExecutor busy-polls while a callback runs,
    # eating the GIL the writer thread needs to save an episode.
    executor = SingleThreadedExecutor()
    executor.add_node(recorder.node)
    teleop = make_teleop(config)
    if teleop is not None:
        executor.add_node(teleop.node)
    sim = SimProcess(config, video=False) if config.run.with_sim else None
    spinner = threading.Thread(target=executor.spin, name="joshua-ros", daemon=True)
    spinner.start()

    if recorder._reset_client is not None:
        session.before_start = recorder.reset_robot
    interrupted = _Interrupted()
    previous = _install_signal_handlers(interrupted)
    keys = TerminalKeys([teleop.handle_key] if teleop is not None and hasattr(teleop, "handle_key") else [])
    keys.add_handler(lambda key: _control_key(session, key))
    log.info(
        "recorder ready: %s episodes in %s (%s); %s",
        session.writer.num_episodes,
        session.writer.root,
        joshua_pb2.DataStoreConfig.Format.Name(config.ai.data_store.format),
        "recording" if config.ai.data_store.auto_start else f"send 'start' on {config.ai.data_store.control_topic} or press SPACE",
    )
    clock = threading.Thread(target=recorder.run_clock, args=(ProgressLine(session).__enter__(),), name="joshua-clock", daemon=True)
    try:
        with keys:
            clock.start()
            if config.ai.data_store.auto_start and session.state == State.IDLE:
                missing = recorder.wait_for_inputs(INPUT_WAIT_S)
                if missing:
                    log.warning("no message yet on %s after %.0f s; recording anyway (frames drop until they come)", missing, INPUT_WAIT_S)
                session.command(Command.START)
            deadline = time.monotonic() + config.run.duration_s if config.run.duration_s else float("inf")
            while not session.done.is_set() and not interrupted.is_set() and time.monotonic() < deadline:
                session.done.wait(0.1)
            if interrupted.is_set():
                log.info("%s: %s (data_store.on_interrupt = %s)", interrupted.name, session.interrupt(), config.ai.data_store.on_interrupt)
            elif time.monotonic() >= deadline and session.state == State.RECORDING:
                session.command(Command.SAVE)  # a timed run keeps its last episode
    finally:
        recorder.stop()
        clock.join(5)
        stats = session.close()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        executor.shutdown(timeout_sec=2)
        spinner.join(2)
        if sim is not None:
            sim.stop()
        if teleop is not None:
            teleop.node.destroy_node()
        recorder.destroy()
        if started_rclpy and rclpy.ok():
            rclpy.shutdown()
    return stats


class _Interrupted(threading.Event):
    name = ""


def _install_signal_handlers(interrupted: _Interrupted) -> dict[int, object]:
    """SIGINT and SIGTERM set `interrupted` (the run loop then saves or discards the open episode and
    exits). Installed explicitly: Python installs no SIGINT handler when SIGINT is ignored at start,
    and a recorder started so would otherwise never stop. A second signal exits at once."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    previous = {}

    def handler(signum, _frame):
        if interrupted.is_set():
            log.warning("second %s: exiting now", signal.Signals(signum).name)
            os._exit(128 + signum)
        interrupted.name = signal.Signals(signum).name
        interrupted.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        previous[signum] = signal.getsignal(signum)
        signal.signal(signum, handler)
    return previous


def _control_key(session: RecordingSession, key: str) -> bool:
    """SPACE start/save, x discard, z re-record, ESC stop."""
    if key == " ":
        command = Command.SAVE if session.state == State.RECORDING else Command.START
    elif key == "x":
        command = Command.DISCARD
    elif key == "z":
        command = Command.RERECORD
    elif key == "\x1b":
        command = Command.STOP
    else:
        return False
    log.info("key %r: %s", key, session.command(command))
    return True


