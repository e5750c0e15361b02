"""isaac_ant: Isaac Lab's direct Ant (Isaac-Ant-Direct-v0) ported to MJX.

Isaac's Ant USD is the classic MuJoCo ant converted (IsaacGymEnvs' assets/mjcf/nv_ant.xml), so
this task loads Brax's ant.xml (same bodies, capsules and density) and sets what nv_ant.xml
does differently on the compiled model: hip ranges ±40° (Brax ±30°), ankle ranges 30°–100°
(Brax 30°–70°), joint armature 0.01 and damping 0.1 (Brax 1 and 1); gears and effort limit as
Isaac's (joshua/envs/tasks/locomotion.py). Kept from Brax's file: friction 1 (Isaac Lab's ground
material: static and dynamic friction 1.0) and feet-only ground contacts (cheaper in MJX; the
torso terminates at 0.31 m before it could touch). The start pose is ANT_CFG's: torso at 0.5 m,
legs 0, feet ±45°. Terms, timing and constants: conf/task/isaac_ant.yaml, docs/isaac_port.md.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco

from joshua.envs.context import TaskContext
from joshua.envs.tasks.ant import ANT_MJCF, BRAX_MJX_SOLVER
from joshua.envs.tasks.locomotion import build_locomotion_context
from joshua.envs.tasks.registry import TaskSpec, register_task

# IsaacGymEnvs assets/mjcf/nv_ant.xml
HIP_RANGE_DEG = (-40.0, 40.0)
ANKLE_RANGE_DEG = (30.0, 100.0)     # mirrored (−100, −30) on the legs whose Brax range is negative
JOINT_ARMATURE = 0.01
JOINT_DAMPING = 0.1
# isaaclab_assets/robots/ant.py ANT_CFG.init_state.joint_pos (Isaac's foot joint = Brax's ankle_i)
FOOT = 0.785398
START_JOINTS = {"hip_1": 0.0, "ankle_1": FOOT, "hip_2": 0.0, "ankle_2": -FOOT,
                "hip_3": 0.0, "ankle_3": -FOOT, "hip_4": 0.0, "ankle_4": FOOT}
# Brax's MJX solver settings, but RK4: nv_ant's light legs (0.04 kg, armature 0.01) under the 30 N·m
# effort limit diverge with MuJoCo's semi-implicit Euler at Isaac's 1/120 s (|qvel| ~1e12 within
# ~100 steps of saturated actions, in MJX and in MuJoCo C alike; 4 substeps or 4 solver iterations
# do not cure it), which corrupted the first GPU runs. PhysX's TGS solver is stable there; RK4 at the
# same timestep keeps the legs bounded, for ~4x the physics cost (docs/isaac_port.md).
ISAAC_SOLVER = {**BRAX_MJX_SOLVER, "integrator": "rk4"}


def apply_nv_ant_joints(model: mujoco.MjModel) -> None:
    """nv_ant.xml's joint ranges, armature and damping on Brax's compiled ant (in place)."""
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if name.startswith("hip"):
            lo, hi = HIP_RANGE_DEG
        else:
            lo, hi = ANKLE_RANGE_DEG if model.jnt_range[j, 0] > 0 else (-ANKLE_RANGE_DEG[1], -ANKLE_RANGE_DEG[0])
        model.jnt_range[j] = [math.radians(lo), math.radians(hi)]
        dof = model.jnt_dofadr[j]
        model.dof_armature[dof] = JOINT_ARMATURE
        model.dof_damping[dof] = JOINT_DAMPING


def build_isaac_ant_context(model: mujoco.MjModel, params: dict[str, Any], dt: float, episode_length: int) -> TaskContext:
    apply_nv_ant_joints(model)
    return build_locomotion_context("isaac_ant", model, params, dt, episode_length, START_JOINTS)


SPEC = register_task(
    TaskSpec(name="isaac_ant", default_mjcf=ANT_MJCF, build_context=build_isaac_ant_context,
             default_solver=ISAAC_SOLVER)
)
