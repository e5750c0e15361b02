"""The simulated robot on ROS 2: a MuJoCo arm stepping in real time, driven like a real one.

    python -m joshua.ros.sim_robot                          # conf/infer.yaml's robot (sim_arm)
    python -m joshua.ros.sim_robot --config run/system_config.pbtxt --video front.mp4

* Loads `robot.mjcf` (joshua/envs/assets/sim_arm.xml: the arm the MJX reach / pick_place tasks
  train on), starts at its `home` keyframe (else the joints' default_position).
* Publishes `robot.joint_state_topic` (sensor_msgs/JointState in robot.joints order: position,
  velocity, actuator effort) at `joint_state_rate_hz` (100 Hz), and every camera in
  `robot.cameras` (an MJCF camera of the same name) rendered at its width×height and fps, as
  sensor_msgs/Image (rgb8/bgr8/rgba8/mono8) or sensor_msgs/CompressedImage (jpeg/png encodings).
* Takes position targets on `robot.command_topic`: std_msgs/Float64MultiArray in robot.joints
  order (ros2_control's forward_command_controller convention; the teleop node and the inference
  node's default output). When the config's model publishes another type to that topic
  (trajectory_msgs/JointTrajectory or sensor_msgs/JointState), the sim subscribes with that type
  there instead. JointTrajectory is also always accepted on `~/joint_trajectory`
  (`/sim_robot/joint_trajectory`): its points are interpolated linearly over time_from_start.
  Targets are clipped to the actuators' ctrlrange; the MJCF's position actuators track them.

Physics and rendering run in the node's own thread (`sim-physics`), in real time against the wall
clock (if a step falls behind by more than 0.1 s the sim drops the backlog and counts it as lag
instead of racing). Rendering uses `MUJOCO_GL=egl` (software EGL works on a CPU-only machine);
shadows and multisampling are off by default because in software GL they dominate a frame
(128×128 front view: ~35 ms with both, ~3 ms without); `--shadows` turns both back on.

`SimRobotNode(config)` is a plain rclpy Node: add it to any executor (the recorder runs it in its
own); `destroy_node()` stops the physics thread.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from joshua.proto import joshua_pb2
from joshua.ros import io as rosio
from joshua.ros import qos as rosqos
from joshua.ros import transport

log = logging.getLogger("joshua.ros.sim_robot")
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_MJCF = "joshua/envs/assets/sim_arm.xml"
COMPRESSED_ENCODINGS = ("jpeg", "jpg", "png")

try:
    from rclpy.node import Node as _Node
except ImportError:  # pragma: no cover
    _Node = object  # type: ignore[assignment,misc]


def resolve_mjcf(path: str) -> Path:
    """Absolute, relative to the working directory or the repository root, or `pkg:rel/path`."""
    path = path or DEFAULT_MJCF
    for candidate in (Path(path), REPO_ROOT / path):
        if candidate.exists():
            return candidate.resolve()
    if ":" in path:
        package, rel = path.split(":", 1)
        candidate = Path(str(resources.files(package) / rel))
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"robot.mjcf: {path!r} not found (looked in {Path.cwd()} and {REPO_ROOT})")


GOAL_BODY = "target"  # the mocap body sim_arm.xml draws as the goal marker


class SimRobot:
    """The MuJoCo side, no ROS: joints/actuators/cameras by name, position targets, rendering."""

    def __init__(
        self,
        mjcf: str,
        joint_names: list[str],
        *,
        default_positions: list[float] | None = None,
        keyframe: str = "home",
        shadows: bool = False,
    ):
        import mujoco

        self.mujoco = mujoco
        self.path = resolve_mjcf(mjcf)
        self.model = mujoco.MjModel.from_xml_path(str(self.path))
        if not shadows:  # software GL: shadows (~40 ms) and 4x MSAA (~20 ms) dominate a frame
            self.model.vis.quality.shadowsize = 0
            self.model.vis.quality.offsamples = 0
        self.data = mujoco.MjData(self.model)
        self.joint_names = list(joint_names)
        m = self.model
        self.qpos_adr, self.dof_adr, self.actuators = [], [], []
        for name in self.joint_names:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ValueError(f"{self.path.name}: robot joint {name!r} is not a joint of the MJCF")
            self.qpos_adr.append(int(m.jnt_qposadr[jid]))
            self.dof_adr.append(int(m.jnt_dofadr[jid]))
            aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if aid < 0:  # fall back to the actuator that drives this joint
                matches = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == jid]
                aid = matches[0] if matches else -1
            if aid < 0:
                raise ValueError(f"{self.path.name}: no actuator drives joint {name!r}")
            self.actuators.append(aid)
        self.qpos_adr = np.array(self.qpos_adr)
        self.dof_adr = np.array(self.dof_adr)
        self.actuators = np.array(self.actuators)
        limited = m.actuator_ctrllimited[self.actuators].astype(bool)
        ranges = m.actuator_ctrlrange[self.actuators]
        self.ctrl_lower = np.where(limited, ranges[:, 0], -np.inf)
        self.ctrl_upper = np.where(limited, ranges[:, 1], np.inf)
        self.keyframe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, keyframe) if keyframe else -1
        self.default_positions = (
            None if default_positions is None else np.asarray(default_positions, dtype=np.float64)
        )
        self.reset()

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def reset(self) -> None:
        mujoco = self.mujoco
        if self.keyframe >= 0:
            mujoco.mj_resetDataKeyframe(self.model, self.data, self.keyframe)
        else:
            mujoco.mj_resetData(self.model, self.data)
            if self.default_positions is not None:
                self.data.qpos[self.qpos_adr] = self.default_positions
        self.data.ctrl[self.actuators] = np.clip(
            self.data.qpos[self.qpos_adr], self.ctrl_lower, self.ctrl_upper
        )
        mujoco.mj_forward(self.model, self.data)

    def set_targets(self, positions: np.ndarray) -> np.ndarray:
        """Clip to the actuators' ctrlrange and apply; returns what was applied."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (len(self.joint_names),):
            raise ValueError(f"target has shape {positions.shape}, robot has {len(self.joint_names)} joints")
        if not np.all(np.isfinite(positions)):
            raise ValueError("target contains NaN/inf")
        clipped = np.clip(positions, self.ctrl_lower, self.ctrl_upper)
        self.data.ctrl[self.actuators] = clipped
        return clipped

    def targets(self) -> np.ndarray:
        return np.array(self.data.ctrl[self.actuators])

    def _goal_mocap(self) -> int:
        mujoco = self.mujoco
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, GOAL_BODY)
        mocap = int(self.model.body_mocapid[body]) if body >= 0 else -1
        if mocap < 0:
            raise ValueError(f"{self.path.name}: no mocap body {GOAL_BODY!r} to use as the goal marker")
        return mocap

    def goal(self) -> np.ndarray:
        """The goal marker's position (the MJCF's mocap body "target"), world frame."""
        return np.array(self.data.mocap_pos[self._goal_mocap()])

    def end_effector(self) -> np.ndarray | None:
        """The MJCF's `end_effector` site (the grasp point), world frame; None when it has none."""
        site = self.mujoco.mj_name2id(self.model, self.mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        return None if site < 0 else np.array(self.data.site_xpos[site])

    def set_goal(self, xyz: np.ndarray) -> None:
        self.data.mocap_pos[self._goal_mocap()] = np.asarray(xyz, dtype=np.float64)

    def step(self, n: int = 1) -> None:
        self.mujoco.mj_step(self.model, self.data, nstep=n) if n > 1 else self.mujoco.mj_step(
            self.model, self.data
        )

    def positions(self) -> np.ndarray:
        return np.array(self.data.qpos[self.qpos_adr])

    def velocities(self) -> np.ndarray:
        return np.array(self.data.qvel[self.dof_adr])

    def efforts(self) -> np.ndarray:
        return np.array(self.data.actuator_force[self.actuators])

    def make_renderer(self, width: int, height: int):
        """A Renderer in the calling thread (its GL context belongs to that thread)."""
        vis = self.model.vis.global_
        vis.offwidth, vis.offheight = max(vis.offwidth, width), max(vis.offheight, height)
        return self.mujoco.Renderer(self.model, height=height, width=width)

    def camera_id(self, name: str) -> int:
        cid = self.mujoco.mj_name2id(self.model, self.mujoco.mjtObj.mjOBJ_CAMERA, name)
        if cid < 0:
            raise ValueError(f"{self.path.name}: no camera named {name!r}")
        return cid

    def render(self, renderer: Any, camera: str | int) -> np.ndarray:
        renderer.update_scene(self.data, camera=camera)
        return renderer.render()


class _Trajectory:
    """Piecewise-linear position targets over time (JointTrajectory), starting at `start`."""

    def __init__(self, start_time: float, start: np.ndarray, times: np.ndarray, points: np.ndarray):
        self.t0 = start_time
        self.times = np.concatenate([[0.0], times])
        self.points = np.vstack([start[None], points])

    def at(self, now: float) -> tuple[np.ndarray, bool]:
        """(target, finished)."""
        t = now - self.t0
        if t >= self.times[-1]:
            return self.points[-1], True
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        i = max(0, min(i, len(self.times) - 2))
        span = self.times[i + 1] - self.times[i]
        w = 0.0 if span <= 0 else (t - self.times[i]) / span
        return self.points[i] + w * (self.points[i + 1] - self.points[i]), False


GOAL_SAMPLE_S = 0.5  # how often the goal distance is sampled for the summary
VIDEO_PREROLL_S = 1.0  # a video that starts at the first command keeps this much before it


class _VideoWriter:
    """Front-camera frames → mp4 (PyAV, H.264), for at most `seconds` (0: no limit).

    With `wait_for_command`, frames before the robot's first command only fill a `preroll_s` ring
    buffer: a model that takes half a minute to load would otherwise fill the video with an idle
    arm. The first command flushes the buffer and records from there to the end; a run that never
    commands anything still gets its last `preroll_s` seconds.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float, seconds: float,
                 wait_for_command: bool = False, preroll_s: float = VIDEO_PREROLL_S):
        import collections

        import av

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(self.path), mode="w")
        codec = "libx264" if "libx264" in av.codecs_available else "mpeg4"
        self.stream = self.container.add_stream(codec, rate=int(round(fps)) or 30)
        self.stream.width, self.stream.height = width - width % 2, height - height % 2
        self.stream.pix_fmt = "yuv420p"
        self.max_frames = int(seconds * (fps or 30)) if seconds > 0 else None
        self.frames = 0
        self.wait_for_command = wait_for_command
        self.recording = not wait_for_command
        self.started_at_s: float | None = 0.0 if self.recording else None
        self._preroll: collections.deque[np.ndarray] = collections.deque(maxlen=max(1, int(preroll_s * (fps or 30))))
        self._av = av

    def add(self, rgb: np.ndarray, *, commanded: bool = False, t_s: float = 0.0) -> None:
        if not self.recording:
            if not commanded:
                self._preroll.append(np.array(rgb, copy=True))
                return
            self.recording, self.started_at_s = True, t_s
            self._flush_preroll()
        self._write(rgb)

    def _flush_preroll(self) -> None:
        while self._preroll:
            self._write(self._preroll.popleft())

    def _write(self, rgb: np.ndarray) -> None:
        if self.max_frames is not None and self.frames >= self.max_frames:
            return
        rgb = rgb[: self.stream.height, : self.stream.width]
        frame = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def describe(self) -> str:
        if not self.wait_for_command:
            return "from the start"
        if self.started_at_s is None:
            return "no command came: the last frames only"
        return f"from the first command, {self.started_at_s:.1f} s after the sim started, to the end"

    def close(self) -> None:
        if not self.recording:
            self._flush_preroll()
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()


def command_msg_type(config: joshua_pb2.SystemConfig) -> str:
    """The type the sim takes on robot.command_topic: the inference node's when it publishes there."""
    model = config.ai.model
    if (
        config.operation_mode == joshua_pb2.AI_INFERENCE
        and model.output_topic == config.robot.command_topic
        and model.output_msg_type
    ):
        return model.output_msg_type
    return "std_msgs/Float64MultiArray"


class SimRobotNode(_Node):
    """rclpy node around SimRobot: command subscriptions, joint states and cameras out."""

    def __init__(
        self,
        config: joshua_pb2.SystemConfig,
        *,
        context: Any = None,
        node_name: str = "sim_robot",
        joint_state_rate_hz: float = 100.0,
        render: bool = True,
        video_path: str | Path | None = None,
        video_seconds: float = 20.0,
        video_from_first_command: bool = False,
        shadows: bool = False,
        start: bool = True,
    ):
        super().__init__(node_name, context=context)
        robot = config.robot
        self.config = config
        self.joint_names = [j.name for j in robot.joints]
        if not self.joint_names:
            raise ValueError("robot.joints is empty: the sim robot needs the joint names")
        self.sim = SimRobot(
            robot.mjcf or DEFAULT_MJCF,
            self.joint_names,
            default_positions=[j.default_position for j in robot.joints],
            shadows=shadows,
        )
        self.rate_hz = joint_state_rate_hz
        self.render_enabled = render
        self.video_path = video_path
        self.video_seconds = video_seconds
        self.video_from_first_command = video_from_first_command
        self.cameras = list(robot.cameras) if render else []
        for cam in self.cameras:
            self.sim.camera_id(cam.name)  # fail now, not in the thread
        self._lock = threading.Lock()
        self._trajectory: _Trajectory | None = None
        self._stop = threading.Event()
        self.ready = threading.Event()  # set after the first joint state is published
        self.commands_received = 0
        self.commands_rejected = 0
        self.frames_published = 0
        self.lag_events = 0
        # Task progress for the run's summary: (sim-start seconds, metres) every GOAL_SAMPLE_S, the
        # end effector to the goal marker (reach) or, with task episodes, the box to its goal.
        self.goal_distances: list[tuple[float, float]] = []
        self.first_command_s: float | None = None
        self._throttle_last = 0.0

        from sensor_msgs.msg import CompressedImage, Image, JointState
        from trajectory_msgs.msg import JointTrajectory

        self._joint_pub = self.create_publisher(
            JointState, robot.joint_state_topic or "/joint_states", rosqos.sensor_publisher_qos(5)
        )
        self._camera_pubs = {}
        for cam in self.cameras:
            compressed = (cam.encoding or "rgb8").lower() in COMPRESSED_ENCODINGS
            self._camera_pubs[cam.name] = self.create_publisher(
                CompressedImage if compressed else Image, cam.topic, rosqos.sensor_publisher_qos(2)
            )
        self.command_type = command_msg_type(config)
        command_topic = robot.command_topic or "/position_commands"
        self.create_subscription(
            rosio.message_class(self.command_type), command_topic, self._on_command, rosqos.command_qos()
        )
        self.create_subscription(
            JointTrajectory, "~/joint_trajectory", self._on_trajectory, rosqos.command_qos()
        )
        log.info(
            "sim robot %s: %s, %d joints, cameras %s, commands %s on %s",
            robot.name,
            self.sim.path.name,
            len(self.joint_names),
            [f"{c.name}:{c.width}x{c.height}@{c.fps:g}" for c in self.cameras],
            self.command_type,
            command_topic,
        )
        self._goal_pub = None
        sim_cfg = robot.sim
        if sim_cfg.target_topic:
            from geometry_msgs.msg import PointStamped

            self.sim.goal()  # fail now if the MJCF has no goal marker
            self._goal_pub = self.create_publisher(PointStamped, sim_cfg.target_topic, rosqos.sensor_publisher_qos(1))
            self._goal_rng = np.random.default_rng(sim_cfg.seed)
            self._goal_period = float(sim_cfg.target_period_s)
            self._goal_box = (np.asarray(sim_cfg.target_low, np.float64), np.asarray(sim_cfg.target_high, np.float64))
            if self._goal_period and not (self._goal_box[0].shape == self._goal_box[1].shape == (3,)):
                raise ValueError("robot.sim.target_low / target_high need 3 values each (x, y, z) to move the goal")
            log.info("goal marker on %s%s", sim_cfg.target_topic,
                     f", moved every {self._goal_period:g} s" if self._goal_period else "")
        self.goals_set = 0
        self.episodes = None
        self._sim_time = 0.0
        if sim_cfg.episode_task:
            self._start_episodes(sim_cfg)
        self._thread = threading.Thread(target=self._run, name="sim-physics", daemon=True)
        if start:
            self._thread.start()

    # -- task episodes (pick_place): box + goal per episode, success judged by the task's rule --

    def _start_episodes(self, sim_cfg: joshua_pb2.SimConfig) -> None:
        import json

        from std_msgs.msg import Float64MultiArray, String
        from std_srvs.srv import Trigger

        from joshua.control.episodes import TaskEpisodes

        self.episodes = TaskEpisodes(self.sim, sim_cfg.episode_task, seed=int(sim_cfg.seed), episode_s=sim_cfg.episode_s)
        self._object_pub = (self.create_publisher(Float64MultiArray, sim_cfg.object_topic, rosqos.sensor_publisher_qos(1))
                            if sim_cfg.object_topic else None)
        self._episode_pub = (self.create_publisher(String, sim_cfg.episode_topic, rosqos.status_qos())
                             if sim_cfg.episode_topic else None)
        self._episode_msg, self._json = String, json
        self._last_state = None
        if sim_cfg.reset_service:
            self.create_service(Trigger, sim_cfg.reset_service, self._on_reset)
        with self._lock:
            self._publish_episode(self.episodes.reset(self._sim_time))
        log.info("episodes of %s: %.1f s each, box on %s, status on %s, reset by %s", sim_cfg.episode_task,
                 self.episodes.episode_s, sim_cfg.object_topic or "-", sim_cfg.episode_topic or "-",
                 sim_cfg.reset_service or "-")

    def _on_reset(self, request: Any, response: Any) -> Any:
        with self._lock:
            self._trajectory = None
            status = self.episodes.reset(self._sim_time)
        self._publish_episode(status)
        response.success, response.message = True, self._json.dumps(status.as_dict())
        return response

    def _publish_episode(self, status: Any) -> None:
        if self._episode_pub is not None and status is not None:
            self._episode_pub.publish(self._episode_msg(data=self._json.dumps(status.as_dict())))
            self._last_state = (status.episode, status.state)

    # -- commands (executor thread) ------------------------------------------------------------

    def _reject(self, reason: str) -> None:
        self.commands_rejected += 1
        now = time.monotonic()
        if now - self._throttle_last > 2.0:
            self._throttle_last = now
            log.warning("sim robot: ignored a command: %s", reason)

    def _on_command(self, msg: Any) -> None:
        try:
            if self.command_type == "trajectory_msgs/JointTrajectory":
                self._on_trajectory(msg)
                return
            if self.command_type == "sensor_msgs/JointState":
                target = rosio.joint_state_to_arrays(msg, self.joint_names).positions
            else:
                target = rosio.float64_multiarray_to_array(msg, expected=len(self.joint_names))
            with self._lock:
                self._trajectory = None
                self.sim.set_targets(target)
            self.commands_received += 1
        except (rosio.MessageError, ValueError) as err:
            self._reject(str(err))

    def _on_trajectory(self, msg: Any) -> None:
        try:
            times, points = rosio.joint_trajectory_to_arrays(msg, self.joint_names)
            if not np.all(np.isfinite(points)):
                raise ValueError("trajectory contains NaN/inf")
            stamp = rosio.header_stamp(msg)
            start_time = time.time() if stamp is None else stamp
            points = np.clip(points, self.sim.ctrl_lower, self.sim.ctrl_upper)
            with self._lock:
                self._trajectory = _Trajectory(start_time, self.sim.targets(), times, points)
            self.commands_received += 1
        except (rosio.MessageError, ValueError) as err:
            self._reject(str(err))

    # -- physics + rendering thread ------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except Exception:
            log.exception("sim robot thread crashed")

    def _loop(self) -> None:
        sim = self.sim
        dt = sim.timestep
        period = 1.0 / self.rate_hz
        renderers, next_frame = {}, {}
        video = None
        try:
            for cam in self.cameras:
                renderers[cam.name] = sim.make_renderer(cam.width or 128, cam.height or 128)
                sim.render(renderers[cam.name], cam.name)  # the first frame compiles shaders (~0.1 s)
                next_frame[cam.name] = 0.0
        except Exception as err:  # no GL here: keep the robot running, without cameras
            log.error(
                "rendering unavailable (%s: %s; MUJOCO_GL=%s): publishing joint states only",
                type(err).__name__,
                err,
                os.environ.get("MUJOCO_GL", "unset"),
            )
            self.cameras = []
        front = next(
            (c for c in self.cameras if c.name == "front"), self.cameras[0] if self.cameras else None
        )
        if self.video_path and front is not None:
            try:
                video = _VideoWriter(
                    self.video_path,
                    front.width or 128,
                    front.height or 128,
                    front.fps or 30,
                    self.video_seconds,
                    wait_for_command=self.video_from_first_command,
                )
            except Exception as err:
                log.warning("no video: %s", err)
        start = time.monotonic()
        steps = 0
        next_publish = start
        next_goal = start
        next_sample = start
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                wanted = int((now - start) / dt)
                backlog = max(1, int(0.1 / dt))
                if wanted - steps > backlog:  # more than 0.1 s behind: drop what is older than 0.1 s
                    # (sim time then runs slower than the wall clock, but by 0.1 s per loop at most)
                    self.lag_events += 1
                    steps = wanted - backlog
                with self._lock:
                    if self._goal_pub is not None and self._goal_period and now >= next_goal:
                        self.sim.set_goal(self._goal_rng.uniform(*self._goal_box))
                        self.goals_set += 1
                        next_goal = now + self._goal_period
                    if self._trajectory is not None:
                        target, finished = self._trajectory.at(time.time())
                        sim.data.ctrl[sim.actuators] = target
                        if finished:
                            self._trajectory = None
                    n = wanted - steps
                    if n > 0:
                        sim.step(n)
                        steps += n
                    self._sim_time = steps * dt
                    episode = self.episodes.update(self._sim_time) if self.episodes is not None else None
                    box = self.episodes.box() if episode is not None else None
                    positions, velocities, efforts = sim.positions(), sim.velocities(), sim.efforts()
                    # stamped with the state under the lock: a reset (the service, under the lock too)
                    # is then either before the stamp or after everything stamped with it
                    stamp = time.time()
                    goal = sim.goal() if self._goal_pub is not None else None
                    if self.first_command_s is None and self.commands_received:
                        self.first_command_s = now - start
                        next_sample = now  # the first sample is where the policy starts from
                    if now >= next_sample:
                        next_sample = now + GOAL_SAMPLE_S
                        self._sample_goal_distance(now - start, episode, goal)
                self._joint_pub.publish(
                    rosio.arrays_to_joint_state(self.joint_names, positions, velocities, efforts, stamp=stamp)
                )
                if goal is not None:
                    self._goal_pub.publish(rosio.array_to_point_msg(goal, stamp=stamp))
                if box is not None:
                    if self._object_pub is not None:
                        from std_msgs.msg import Float64MultiArray

                        self._object_pub.publish(Float64MultiArray(data=box.tolist()))
                    if (episode.episode, episode.state) != self._last_state:  # a verdict: published once
                        self._publish_episode(episode)
                self.ready.set()
                for cam in self.cameras:
                    if now < next_frame[cam.name]:
                        continue
                    fps = cam.fps or 30.0
                    next_frame[cam.name] = max(next_frame[cam.name] + 1.0 / fps, now)
                    with self._lock:
                        image = sim.render(renderers[cam.name], cam.name)
                    self._publish_image(cam, image, stamp)
                    if video is not None and cam is front:
                        video.add(image, commanded=self.commands_received > 0, t_s=now - start)
                next_publish += period
                delay = next_publish - time.monotonic()
                if delay < -period:
                    next_publish = time.monotonic()
                elif delay > 0:
                    self._stop.wait(delay)
        finally:
            for renderer in renderers.values():
                renderer.close()
            if video is not None:
                video.close()
                log.info("front camera video: %s (%d frames, %s)", video.path, video.frames, video.describe())

    def _sample_goal_distance(self, t_s: float, episode: Any, goal: np.ndarray | None) -> None:
        if episode is not None:
            distance = float(episode.distance)
        elif goal is not None and (tip := self.sim.end_effector()) is not None:
            distance = float(np.linalg.norm(tip - goal))
        else:
            return
        if np.isfinite(distance):
            self.goal_distances.append((round(t_s, 3), round(distance, 5)))

    def task_metrics(self) -> dict[str, Any]:
        """What the run's summary shows of the task (joshua.inference.task_metrics reads it back)."""
        return {"first_command_s": self.first_command_s, "goal_distance": self.goal_distances,
                "goals_set": self.goals_set}

    def _publish_image(self, cam: joshua_pb2.CameraConfig, image: np.ndarray, stamp: float) -> None:
        encoding = (cam.encoding or "rgb8").lower()
        frame_id = f"{cam.name}_camera"
        if encoding in COMPRESSED_ENCODINGS:
            msg = rosio.array_to_compressed_image_msg(image, encoding, stamp=stamp, frame_id=frame_id)
        else:
            if encoding == "mono8":
                image = (image.astype(np.float32) @ np.array([0.299, 0.587, 0.114], dtype=np.float32)).astype(
                    np.uint8
                )
            msg = rosio.array_to_image_msg(image, cam.encoding or "rgb8", stamp=stamp, frame_id=frame_id)
        self._camera_pubs[cam.name].publish(msg)
        self.frames_published += 1

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> None:
        if not self._thread.is_alive():
            self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout_s)

    def close(self) -> None:
        self.destroy_node()

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()

    def positions(self) -> np.ndarray:
        with self._lock:
            return self.sim.positions()

    def targets(self) -> np.ndarray:
        with self._lock:
            return self.sim.targets()


def _load_config(args: argparse.Namespace) -> joshua_pb2.SystemConfig:
    if args.config:
        from joshua.config import finalize, load_pbtxt

        return finalize(load_pbtxt(args.config))
    from joshua.config.compose import compose_system_config

    return compose_system_config("infer", args.overrides)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="The simulated MuJoCo robot on ROS 2.")
    parser.add_argument("--config", help="SystemConfig .pbtxt (default: conf/infer.yaml + overrides)")
    parser.add_argument(
        "--duration", type=float, default=0.0, help="seconds to run (0 = until Ctrl-C / SIGTERM)"
    )
    parser.add_argument("--rate", type=float, default=100.0, help="joint state rate (Hz)")
    parser.add_argument("--video", help="write the front camera to this mp4")
    parser.add_argument("--video-seconds", type=float, default=20.0, help="longest video (s; 0 = no limit)")
    parser.add_argument("--video-from-first-command", action="store_true",
                        help="start the video at the first command (with 1 s before it), not at start-up")
    parser.add_argument("--metrics", help="write the task metrics (goal distance over time) here, as JSON")
    parser.add_argument("--no-render", action="store_true", help="joint states only, no cameras")
    parser.add_argument(
        "--shadows", action="store_true", help="render shadows and 4x multisampling (slow in software GL)"
    )
    parser.add_argument("--parent-pid", type=int, default=0, help="exit when this process is gone")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides (without --config)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    config = _load_config(args)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    transport.configure()
    context = rclpy.Context()
    rclpy.init(context=context)
    node = SimRobotNode(
        config,
        context=context,
        joint_state_rate_hz=args.rate,
        render=not args.no_render,
        video_path=args.video,
        video_seconds=args.video_seconds,
        video_from_first_command=args.video_from_first_command,
        shadows=args.shadows,
    )
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name="sim-ros", daemon=True)
    spinner.start()
    deadline = time.monotonic() + args.duration if args.duration else float("inf")
    try:
        while not stop.is_set() and time.monotonic() < deadline:
            stop.wait(0.1)
            if args.parent_pid and os.getppid() != args.parent_pid:
                log.warning("parent process %d is gone: stopping", args.parent_pid)
                break
    finally:
        log.info(
            "sim robot stopping: %d commands (%d ignored), %d camera frames, %d lag events",
            node.commands_received,
            node.commands_rejected,
            node.frames_published,
            node.lag_events,
        )
        node.stop()
        if args.metrics:
            import json

            Path(args.metrics).write_text(json.dumps(node.task_metrics()) + "\n")
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
