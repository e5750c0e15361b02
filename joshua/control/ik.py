"""Damped least-squares inverse kinematics for one site of a MuJoCo model (position, and
optionally the site's z axis and yaw), inside the joints' limits.

Works on a private MjData (kinematics only), so it never disturbs a running simulation: give it the
joint positions to start from and the target, get joint positions back. Levenberg–Marquardt-style
damping keeps steps bounded near singularities (Buss, "Introduction to inverse kinematics with
Jacobian transpose, pseudoinverse and damped least squares methods", 2004).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np


def down_rotation(yaw: float) -> np.ndarray:
    """The grasp frame: the site's z axis pointing down (−z world), its y axis (the fingers' slide
    axis) at `yaw` about world z. Columns are the site's x, y, z axes in the world."""
    y = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    return np.stack([np.cross(y, z), y, z], axis=1)


class ArmIK:
    """IK for `site` over the named hinge/slide joints (the others stay where they are)."""

    def __init__(self, model: mujoco.MjModel, joints: Sequence[str], site: str = "end_effector"):
        self.model = model
        self.data = mujoco.MjData(model)
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site < 0:
            raise ValueError(f"IK: the model has no site {site!r}")
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joints]
        missing = [j for j, i in zip(joints, ids, strict=True) if i < 0]
        if missing:
            raise ValueError(f"IK: the model has no joint {missing}")
        self.qpos_adr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dof_adr = np.array([model.jnt_dofadr[i] for i in ids])
        self.lower = np.array([model.jnt_range[i, 0] for i in ids])
        self.upper = np.array([model.jnt_range[i, 1] for i in ids])
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def site_pose(self, q: np.ndarray, qpos: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(position, rotation matrix) of the site with the IK joints at q."""
        self._set(q, qpos)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3).copy()

    def _set(self, q: np.ndarray, qpos: np.ndarray | None) -> None:
        if qpos is not None:
            self.data.qpos[:] = qpos
        self.data.qpos[self.qpos_adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # the Jacobians read cdof and subtree_com

    def solve(
        self,
        q0: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray | None = None,
        qpos: np.ndarray | None = None,
        iterations: int = 60,
        damping: float = 1e-2,
        rotation_weight: float = 0.3,
        tolerance: float = 1e-4,
    ) -> tuple[np.ndarray, float]:
        """Joint positions that put the site at `position` (and `rotation`, if given), starting
        from q0; returns (q, remaining position error in m)."""
        q = np.clip(np.asarray(q0, np.float64).copy(), self.lower, self.upper)
        err_p = np.inf
        for _ in range(iterations):
            self._set(q, qpos)
            err_p_vec = np.asarray(position) - self.data.site_xpos[self.site]
            err_p = float(np.linalg.norm(err_p_vec))
            mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site)
            jac, err = self._jacp[:, self.dof_adr], err_p_vec
            if rotation is not None:
                current = self.data.site_xmat[self.site].reshape(3, 3)
                # Rotation error as an axis-angle vector (small-angle form of log(R* Rᵀ)).
                err_r = 0.5 * sum(np.cross(current[:, i], rotation[:, i]) for i in range(3))
                jac = np.vstack([jac, rotation_weight * self._jacr[:, self.dof_adr]])
                err = np.concatenate([err_p_vec, rotation_weight * err_r])
                if err_p < tolerance and np.linalg.norm(err_r) < 10 * tolerance:
                    break
            elif err_p < tolerance:
                break
            dq = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(jac.shape[0]), err)
            q = np.clip(q + dq, self.lower, self.upper)
        return q, err_p
