"""The scripted pick-and-place expert for the sim arm: IK waypoints (approach, descend, grasp,
lift, carry, place, release, retreat) toward the box and the goal it observes, with small
human-like noise. `act` maps what a policy would observe (joint positions, box pose, goal) to the
next joint-position command, so the same expert drives plain MuJoCo, MJX tests and, through its
ROS node (`python -m joshua.ros.teleop expert`), the sim robot on the command topic a human uses.

The box's pose is read every step (closed loop): a box that slips before the grasp is followed.
A goal on the table is released onto it; a goal in the air is held there until the episode ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from joshua.control.ik import ArmIK, down_rotation

ARM = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]
GRIPPER_OPEN, GRIPPER_CLOSED = 0.04, 0.0
BOX_HALF = 0.025            # sim_arm.xml's object_geom half size (m)
TABLE_GOAL_Z = 0.05         # a goal lower than this is "on the table": the box is released there


def box_yaw(quat: np.ndarray) -> float:
    """The box's yaw about world z, folded into [−π/4, π/4) (a cube looks the same every 90°)."""
    w, x, y, z = quat
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return float((yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4)


@dataclass
class ExpertSettings:
    speed: float = 0.35          # end-effector speed along a segment (m/s)
    approach_height: float = 0.10  # above the box before descending (m)
    grasp_depth: float = 0.0     # end effector below the box centre at the grasp (m)
    lift: float = 0.12           # lift above the table before carrying (m)
    grasp_s: float = 0.35        # closing time before lifting (s)
    release_s: float = 0.3
    noise: float = 0.004         # per-waypoint offset, std (m): demos that differ like a person's
    speed_jitter: float = 0.2    # ± fraction of speed per episode


class PickPlaceExpert:
    """One episode at a time: `reset(seed)`, then `act(...)` once per control step of `dt` s."""

    PHASES = ("approach", "descend", "grasp", "lift", "carry", "place", "release", "retreat", "hold")

    def __init__(self, model: mujoco.MjModel, dt: float, settings: ExpertSettings | None = None):
        self.ik = ArmIK(model, ARM)
        self.dt = float(dt)
        self.s = settings or ExpertSettings()
        self.reset(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.phase = "approach"
        self.phase_t = 0.0
        self.q_cmd: np.ndarray | None = None
        self.ee_cmd: np.ndarray | None = None
        self.grip = GRIPPER_OPEN
        self.yaw = 0.0
        self.speed = self.s.speed * (1 + self.rng.uniform(-self.s.speed_jitter, self.s.speed_jitter))
        self._offsets = {p: self.rng.normal(0, self.s.noise, 3) for p in self.PHASES}

    @property
    def done(self) -> bool:
        return self.phase == "hold"

    def _waypoint(self, box: np.ndarray, goal: np.ndarray) -> np.ndarray:
        s, off = self.s, self._offsets[self.phase] * np.array([1, 1, 0.5])
        above_box = box + np.array([0, 0, s.approach_height])
        grasp = box - np.array([0, 0, s.grasp_depth])
        carry_z = max(goal[2], BOX_HALF) + s.lift
        table_goal = goal[2] < TABLE_GOAL_Z
        place = np.array([goal[0], goal[1], max(goal[2], BOX_HALF + 0.002)])
        wp = {
            "approach": above_box + off,
            "descend": grasp + off * np.array([0.3, 0.3, 0]),
            "grasp": self.ee_cmd,
            "lift": np.array([self.ee_cmd[0], self.ee_cmd[1], BOX_HALF + s.lift]),
            "carry": np.array([goal[0], goal[1], carry_z if table_goal else goal[2]]) + off,
            "place": place,
            "release": self.ee_cmd,
            "retreat": place + np.array([0, 0, s.approach_height]),
            "hold": place if self.grip == GRIPPER_CLOSED else place + np.array([0, 0, s.approach_height]),
        }[self.phase]
        wp = np.asarray(wp, np.float64)
        hang = self._ee_measured - box
        if self.phase in ("place", "hold") and self.grip == GRIPPER_CLOSED and np.linalg.norm(hang) < 0.04:
            # Servo the box, not the hand, once it is near the goal: a held box creeps down a
            # little through soft contacts, so the hand rises by that much to keep the box there.
            wp = wp + np.clip(hang, -0.03, 0.03)
        return wp

    def _advance(self, reached: bool, goal: np.ndarray) -> None:
        s, t = self.s, self.phase_t
        nxt = None
        if self.phase in ("approach", "descend", "lift", "carry", "place", "retreat") and reached:
            nxt = {"approach": "descend", "descend": "grasp", "lift": "carry", "carry": "place",
                   "place": "release" if goal[2] < TABLE_GOAL_Z else "hold", "retreat": "hold"}[self.phase]
        elif self.phase == "grasp" and t >= s.grasp_s:
            nxt = "lift"
        elif self.phase == "release" and t >= s.release_s:
            nxt = "retreat"
        if nxt is not None:
            self.phase, self.phase_t = nxt, 0.0

    def act(self, q: np.ndarray, box_pos: np.ndarray, box_quat: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Next command for the 7 joints (6 arm + gripper) from the measured state."""
        q = np.asarray(q, np.float64)
        if self.q_cmd is None:  # first step: start from where the arm is
            self.q_cmd = q[:6].copy()
            self.ee_cmd, _ = self.ik.site_pose(self.q_cmd)
        self._ee_measured, _ = self.ik.site_pose(q[:6])
        if self.phase in ("approach", "descend"):  # the grasp yaw follows the box until it is held
            self.yaw = box_yaw(np.asarray(box_quat))
        target = self._waypoint(np.asarray(box_pos, np.float64), np.asarray(goal, np.float64))
        delta = target - self.ee_cmd
        dist = float(np.linalg.norm(delta))
        step = self.speed * self.dt
        self.ee_cmd = target.copy() if dist <= step else self.ee_cmd + delta * (step / dist)
        self.q_cmd, _ = self.ik.solve(self.q_cmd, self.ee_cmd, down_rotation(self.yaw), iterations=20)
        if self.phase in ("grasp", "lift", "carry", "place"):
            self.grip = GRIPPER_CLOSED
        elif self.phase in ("release", "retreat", "approach", "descend"):
            self.grip = GRIPPER_OPEN  # "hold" keeps the gripper as it was: closed on an air goal
        self.phase_t += self.dt
        self._advance(dist <= step, goal)
        return np.concatenate([self.q_cmd, [self.grip]])
