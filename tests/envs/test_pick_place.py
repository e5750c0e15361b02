"""pick_place end to end on the physics: the scripted expert picks the box and places it at the
goal in plain MuJoCo and in MJX (so the task is solvable on this arm), the success rule means
placed-and-held, and the new terms give hand-computed values."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from joshua.config.compose import compose_system_config
from joshua.control.expert import PickPlaceExpert, box_yaw
from joshua.control.ik import ArmIK, down_rotation
from joshua.envs import make_env
from joshua.envs.context import StepView
from joshua.envs.core import REPO_ROOT
from joshua.envs.tasks import pick_place

ARM = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3"]


@pytest.fixture(scope="module")
def arm_model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(REPO_ROOT / "joshua/envs/assets/sim_arm.xml"))


@pytest.fixture(scope="module")
def pp_env():
    return make_env(compose_system_config("train", ["task=pick_place"]).ai.training.task)


def test_ik_reaches_a_pose_pointing_down(arm_model):
    ik = ArmIK(arm_model, ARM)
    home = arm_model.key_qpos[0][:6]
    for target, yaw in (([0.45, 0.1, 0.05], 0.3), ([0.35, -0.2, 0.25], -0.5)):
        q, err = ik.solve(home, np.array(target), down_rotation(yaw))
        pos, rot = ik.site_pose(q)
        assert err < 1e-3 and np.linalg.norm(pos - target) < 1e-3
        np.testing.assert_allclose(rot[:, 2], [0, 0, -1], atol=0.02)   # fingers point down
        assert abs(np.arctan2(-rot[0, 1], rot[1, 1]) - yaw) < 0.03      # slide axis at the yaw
        assert np.all(q >= ik.lower) and np.all(q <= ik.upper)


def test_box_yaw_folds_to_a_quarter_turn():
    for yaw in (0.3, 0.3 + np.pi / 2, 0.3 - np.pi):
        assert abs(box_yaw(np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])) - 0.3) < 1e-9


def _mujoco_episode(model, box_xy, yaw, goal, seed, steps=150, dt=0.04):
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "object")
    adr = model.jnt_qposadr[model.body_jntadr[box]]
    data.qpos[adr : adr + 2] = box_xy
    data.qpos[adr + 3 : adr + 7] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
    mujoco.mj_forward(model, data)
    expert = PickPlaceExpert(model, dt)
    expert.reset(seed)
    sub = round(dt / model.opt.timestep)
    dist, lifted = [], 0.0
    for _ in range(steps):
        data.ctrl[:] = expert.act(data.qpos[:7], data.xpos[box], data.xquat[box], goal)
        mujoco.mj_step(model, data, sub)
        dist.append(float(np.linalg.norm(data.xpos[box] - goal)))
        lifted = max(lifted, float(data.xpos[box][2]))
    return np.array(dist), lifted


@pytest.mark.parametrize("case", [
    ((0.45, 0.0), 0.0, (0.40, 0.15, 0.20)),    # into the air, held there
    ((0.38, -0.12), 0.35, (0.50, 0.18, 0.025)),  # onto the table, released
    ((0.52, 0.10), -0.3, (0.33, -0.15, 0.12)),
])
def test_scripted_pick_and_place_in_mujoco(arm_model, case):
    box_xy, yaw, goal = case
    dist, lifted = _mujoco_episode(arm_model, np.array(box_xy), yaw, np.array(goal), seed=1)
    assert lifted > 0.025 + 0.10 - 0.005          # lifted 10 cm off the table on the way
    hold = round(pick_place.HOLD_S / 0.04)
    assert dist[-hold:].max() < pick_place.SUCCESS_THRESHOLD   # placed and held for the last 0.5 s


@pytest.mark.slow
def test_scripted_pick_and_place_in_mjx(pp_env):
    """The same expert drives the MJX env through its action interface (arm steps relative to the
    measured joints, gripper absolute): the env's own success metric says placed."""
    env, ctx = pp_env, pp_env.ctx
    box = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, "object")
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    successes = []
    for seed in (0, 2):
        state = reset(jax.random.PRNGKey(seed))
        expert = PickPlaceExpert(env.mj_model, env.dt)
        expert.reset(seed)
        for _ in range(env.episode_length):
            d = state.data
            q = np.asarray(d.qpos[ctx.joint_qpos])
            cmd = expert.act(q, np.asarray(d.xpos[box]), np.asarray(d.xquat[box]), np.asarray(state.info["target"]))
            action = (cmd - np.where(ctx.action_relative, q, ctx.action_center)) / ctx.action_scale
            state = step(state, jnp.asarray(np.clip(action, -1, 1), jnp.float32))
        successes.append(float(state.metrics["success"]))
        assert float(state.done) == 1.0 and float(state.truncation) == 1.0
    assert successes == [1.0, 1.0]


def _info(target, at_goal=0, reached=0.0):
    return {"target": jnp.asarray(target, jnp.float32), "at_goal": jnp.asarray(at_goal, jnp.int32),
            "reached": jnp.asarray(reached, jnp.float32)}


def test_success_means_placed_and_held_not_passed_through(pp_env):
    env, ctx = pp_env, pp_env.ctx
    data, _ = jax.jit(env._start)(jax.random.PRNGKey(0))
    box = np.asarray(ctx.point(data, {}, "object"))
    need = pick_place.hold_steps(ctx)
    update_info = jax.jit(lambda d, i: pick_place._update_info(ctx, d, i))  # one program, not one compile per op
    assert need == 13  # 0.5 s at 40 ms
    at = _info(box + [0.01, 0, 0])
    for _ in range(need - 1):
        at = update_info(data, at)
    assert int(at["at_goal"]) == need - 1 and not bool(pick_place._success(ctx, data, at))
    at = update_info(data, at)
    assert bool(pick_place._success(ctx, data, at))
    # leaving the goal for one step (a box carried through it) starts the count again
    away = update_info(data, {**at, "target": jnp.asarray(box + [0.1, 0, 0])})
    assert int(away["at_goal"]) == 0 and not bool(pick_place._success(ctx, data, away))
    # the reached latch: set once the gripper is at the box, never cleared
    far = update_info(data, _info(box))
    assert float(far["reached"]) == 0.0
    near = update_info(data.replace(site_xpos=data.site_xpos.at[:].set(jnp.asarray(box))), far)
    assert float(near["reached"]) == 1.0
    assert float(update_info(data, near)["reached"]) == 1.0


def test_gated_rewards_and_contact_penalty(pp_env):
    from joshua.envs.terms.rewards import contact_penalty, distance_reward, success_bonus

    env, ctx = pp_env, pp_env.ctx
    state = env.reset(jax.random.PRNGKey(0))
    d = float(np.linalg.norm(np.asarray(ctx.point(state.data, state.info, "object")) - np.asarray(state.info["target"])))
    for reached in (0.0, 1.0):
        view = StepView(state.data, state.data, jnp.zeros(7), {**state.info, "reached": jnp.asarray(reached)})
        value = float(distance_reward(ctx, view, a="object", b="target", scale=0.2, gate="reached"))
        assert value == pytest.approx(reached * (1 - np.tanh(d / 0.2)), rel=1e-5)
        assert float(success_bonus(ctx, view, a="object", b="target", threshold=10.0, gate="reached")) == reached
    with pytest.raises(ValueError, match="gate 'nope'"):
        distance_reward(ctx, view, gate="nope")
    # fingers pressed into the table (plain MuJoCo, then put into MJX): the penalty fires
    assert float(contact_penalty(ctx, view)) == 0.0
    m = env.mj_model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    q, _ = ArmIK(m, ARM).solve(d.qpos[:6], np.array([0.45, 0.2, -0.005]), down_rotation(0.0))
    d.qpos[:6] = q
    mujoco.mj_forward(m, d)
    pressed = mjx.put_data(m, d)
    assert float(contact_penalty(ctx, StepView(pressed, pressed, jnp.zeros(7), state.info))) == -1.0
    with pytest.raises(ValueError, match="no contact pair"):
        contact_penalty(ctx, view, pairs=("nope",))


def test_relative_arm_actions_and_absolute_gripper(pp_env):
    ctx = pp_env.ctx
    q = jnp.asarray(ctx.init_qpos[ctx.joint_qpos], jnp.float32)
    ctrl = np.asarray(ctx.action_to_ctrl(jnp.array([1, -1, 0, 0.5, 0, 0, -1.0]), q))
    np.testing.assert_allclose(ctrl[:6], np.asarray(q[:6]) + 0.1 * np.array([1, -1, 0, 0.5, 0, 0]), atol=1e-6)
    assert ctrl[6] == pytest.approx(0.0)   # gripper −1: fully closed whatever its position
    assert pp_env.metadata()["action_relative"] == [True] * 6 + [False]


def test_bench_merges_a_later_seed_beside_the_earlier_ones(tmp_path):
    """A GPU call fits about one seed: a seed trained later joins the results, the worst one heads them."""
    import json

    from bench.pick_place import merge_seed

    results = tmp_path / "pick_place.json"
    results.write_text(json.dumps({  # what a one-seed run wrote before per-seed walls were kept
        "mjx_success": 1.0, "mjx_success_per_seed": {"0": 1.0}, "seeds": [0], "steps_to_95": {"0": 8.2e6},
        "wall_to_95_s": {"0": 185.0}, "wall_s": 404.0, "env_steps": 20152320, "device": "gpu:H100",
        "date": "2026-12-17", "closed_loop_success": 1.0}))
    run = {"final_success": 0.97, "steps_to_target": 9.8e6, "wall_to_target_s": 201.0, "wall_s": 390.0,
           "env_steps": 20152320, "history": [{"env_steps": 4e6, "wall_s": 90.0, "eval/success_rate": 0.4},
                                              {"env_steps": 2e7, "wall_s": 390.0, "eval/success_rate": 0.97}]}
    merged = merge_seed(results, "1", run, "gpu:H200")
    assert merged == json.loads(results.read_text())
    assert merged["seeds"] == [0, 1] and merged["mjx_success"] == 0.97
    assert merged["mjx_success_per_seed"] == {"0": 1.0, "1": 0.97}
    assert merged["wall_to_95_s"] == {"0": 185.0, "1": 201.0}
    assert merged["wall_s_per_seed"] == {"0": 404.0, "1": 390.0} and merged["wall_s"] == 404.0
    assert merged["device_per_seed"] == {"0": "gpu:H100", "1": "gpu:H200"}
    assert merged["device"] == "gpu:H100 + gpu:H200"
    assert merged["date_per_seed"]["0"] == "2026-12-17"
    assert merged["curve_per_seed"] == {"1": [[4e6, 90.0, 0.4], [2e7, 390.0, 0.97]]}
    assert merged["closed_loop_success"] == 1.0  # the other part's figures stay
