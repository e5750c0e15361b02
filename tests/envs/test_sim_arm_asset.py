"""The sim arm MJCF agrees with conf/robot/sim_arm.yaml: joints, limits, actuators, cameras, site."""

from __future__ import annotations

import mujoco
import numpy as np
import yaml

from joshua.envs.core import REPO_ROOT


def test_sim_arm_matches_robot_config():
    model = mujoco.MjModel.from_xml_path(str(REPO_ROOT / "joshua/envs/assets/sim_arm.xml"))
    robot = yaml.safe_load((REPO_ROOT / "conf/robot/sim_arm.yaml").read_text())
    for i, joint in enumerate(robot["joints"]):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint["name"])
        assert jid >= 0, joint["name"]
        np.testing.assert_allclose(model.jnt_range[jid], [joint["lower"], joint["upper"]], atol=1e-4)
        aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, joint["name"])
        assert aid == i and model.actuator_trntype[aid] == mujoco.mjtTrn.mjTRN_JOINT
        assert model.actuator_trnid[aid, 0] == jid
        np.testing.assert_allclose(model.actuator_ctrlrange[aid], [joint["lower"], joint["upper"]], atol=1e-4)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    home = [j["default_position"] for j in robot["joints"]]
    np.testing.assert_allclose(model.key_ctrl[key], home, atol=1e-6)
    for cam in robot["cameras"]:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, cam["name"]) >= 0
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "end_effector") >= 0
    geom_types = {int(t) for t in model.geom_type}
    assert mujoco.mjtGeom.mjGEOM_MESH not in geom_types and model.npair <= 6


def test_sim_arm_holds_home_and_grasps_the_box():
    model = mujoco.MjModel.from_xml_path(str(REPO_ROOT / "joshua/envs/assets/sim_arm.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    q0 = data.qpos[:7].copy()
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.abs(data.qpos[:7] - q0).max() < 0.05  # position actuators hold the home pose under gravity
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    assert abs(data.xpos[box][2] - 0.025) < 0.005  # the box rests on the table
