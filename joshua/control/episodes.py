"""Task episodes on the MuJoCo C sim (no ROS): draw the box and goal of a pick_place episode from
the same reset terms the MJX task trains on (conf/task/<task>.yaml: randomize_object,
randomize_target, success_threshold, hold_s, episode_length × control_dt), and judge it by the
same rule — at the end the box has been within the threshold of the goal for the last hold_s.

The sim robot (joshua/ros/sim_robot.py) owns one of these when `robot.sim.episode_task` is set;
the evaluation (joshua/evaluate.py) and the recorder reset it per episode and read its verdict.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from joshua.config.errors import ConfigError

REPO_ROOT = Path(__file__).resolve().parents[2]


def task_episode_settings(task: str) -> dict[str, Any]:
    """The episode-relevant part of conf/task/<task>.yaml (the workspace and the success rule)."""
    from omegaconf import OmegaConf

    path = REPO_ROOT / "conf" / "task" / f"{task}.yaml"
    if not path.exists():
        names = sorted(p.stem for p in (REPO_ROOT / "conf" / "task").glob("*.yaml"))
        raise ConfigError(f"robot.sim.episode_task: no task {task!r} (conf/task has {', '.join(names)})")
    cfg = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    resets = {r["name"]: r.get("params", {}) for r in cfg.get("resets", [])}
    if "randomize_object" not in resets or "randomize_target" not in resets:
        raise ConfigError(f"{path}: an episode task needs randomize_object and randomize_target resets")
    params = cfg.get("params", {})
    return {
        "object": resets["randomize_object"],
        "target": resets["randomize_target"],
        "success_threshold": float(params.get("success_threshold", 0.03)),
        "hold_s": float(params.get("hold_s", 0.5)),
        "episode_s": float(cfg["episode_length"]) * float(cfg["control_dt"]),
    }


@dataclass
class EpisodeStatus:
    episode: int
    seed: int
    state: str                      # running | success | timeout
    t: float                        # sim seconds since the episode started
    box: list[float] = field(default_factory=list)
    goal: list[float] = field(default_factory=list)
    distance: float = float("nan")  # box centre to goal (m)
    time_to_success_s: float | None = None   # first time the box was at the goal for hold_s

    @property
    def over(self) -> bool:
        return self.state != "running"

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["success"] = self.state == "success"
        return d


class TaskEpisodes:
    """Episode bookkeeping over a `SimRobot` (joshua.ros.sim_robot.SimRobot or any object with
    `model`, `data`, `reset()` and `set_goal()`)."""

    def __init__(self, sim: Any, task: str, seed: int = 0, episode_s: float = 0.0):
        import mujoco

        self.sim = sim
        self.settings = task_episode_settings(task)
        self.episode_s = float(episode_s or self.settings["episode_s"])
        self.base_seed = int(seed)
        body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, self.settings["object"].get("body", "object"))
        if body < 0:
            raise ConfigError(f"robot.sim.episode_task: the MJCF has no body 'object' ({task})")
        self.body = body
        self.adr = int(sim.model.jnt_qposadr[sim.model.body_jntadr[body]])
        self.episode = -1
        self.status: EpisodeStatus | None = None
        self._t0 = 0.0
        self._at_goal_since: float | None = None

    def box(self) -> np.ndarray:
        """Box position (3) and quaternion (4), world frame: the policy's object_pose."""
        return np.concatenate([self.sim.data.xpos[self.body], self.sim.data.xquat[self.body]])

    def reset(self, sim_time: float, seed: int | None = None) -> EpisodeStatus:
        """A new episode: the arm at home, the box and the goal drawn from the task's workspace."""
        import mujoco

        self.episode += 1
        seed = self.base_seed + self.episode if seed is None else int(seed)
        rng = np.random.default_rng(seed)
        o, g = self.settings["object"], self.settings["target"]
        self.sim.reset()
        qpos = self.sim.data.qpos
        qpos[self.adr : self.adr + 2] = rng.uniform(o.get("low", (0.35, -0.15)), o.get("high", (0.55, 0.15)))
        yaw = rng.uniform(-o.get("yaw", 0.0), o.get("yaw", 0.0))
        qpos[self.adr + 3 : self.adr + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        self.sim.data.qvel[:] = 0.0
        goal = rng.uniform(g.get("low", (0.3, -0.2, 0.08)), g.get("high", (0.55, 0.2, 0.3)))
        if rng.uniform() < g.get("table_fraction", 0.0):
            goal[2] = g.get("table_z", 0.025)
        self.sim.set_goal(goal)
        mujoco.mj_forward(self.sim.model, self.sim.data)
        self._t0, self._at_goal_since = sim_time, None
        self.status = EpisodeStatus(self.episode, seed, "running", 0.0, goal=goal.tolist())
        return self.update(sim_time)

    def update(self, sim_time: float) -> EpisodeStatus:
        """The episode's state after the physics reached `sim_time` (s); final once over."""
        s = self.status
        if s is None or s.over:
            return s
        box, goal = self.sim.data.xpos[self.body], np.asarray(s.goal)
        s.t, s.box, s.distance = sim_time - self._t0, box.tolist(), float(np.linalg.norm(box - goal))
        if s.distance < self.settings["success_threshold"]:
            self._at_goal_since = s.t if self._at_goal_since is None else self._at_goal_since
            if s.time_to_success_s is None and s.t - self._at_goal_since >= self.settings["hold_s"]:
                s.time_to_success_s = s.t
        else:
            self._at_goal_since = None
        if s.t >= self.episode_s:
            held = self._at_goal_since is not None and s.t - self._at_goal_since >= self.settings["hold_s"] - 1e-9
            s.state = "success" if held else "timeout"
        return s
