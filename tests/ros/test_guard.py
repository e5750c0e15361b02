"""The motion guard's rules without a ROS graph: output validation, position and step limits, the
rate cap, and the config checks that keep a node from starting in an unsafe shape."""

from __future__ import annotations

import numpy as np
import pytest

from bench.redteam_models import outputs
from joshua.config import ConfigError, finalize
from joshua.config.validate import DEFAULT_MAX_INPUT_AGE_MS, DEFAULT_MODEL_DEADLINE_MS
from joshua.proto import joshua_pb2
from joshua.ros.guard import BadOutput, MotionLimiter, RateCap, validate_output

DIM = 7


@pytest.mark.parametrize("name", sorted(outputs(DIM)))
def test_every_malformed_output_is_refused_with_a_reason(name):
    with pytest.raises(BadOutput) as err:
        validate_output(outputs(DIM)[name], DIM)
    assert err.value.reason


def test_a_chunk_under_actions_is_not_flattened_into_one_command():
    with pytest.raises(BadOutput, match=r"actions shape \(3, 7\): expected \(7,\).*action_chunk"):
        validate_output({"actions": np.zeros((3, DIM))}, DIM)


def test_good_outputs_pass_as_float64():
    actions, chunk = validate_output({"actions": [1, 2, 3, 4, 5, 6, 7]}, DIM)
    assert actions.dtype == np.float64 and chunk is None
    actions, chunk = validate_output({"actions": np.zeros(DIM, np.float32), "action_chunk": np.ones((5, DIM))}, DIM)
    assert chunk.shape == (5, DIM)


def limiter(vmax=(1.0, 0.5), lower=(-1.0, -1.0), upper=(1.0, 1.0), period=0.1):
    return MotionLimiter(np.array(lower), np.array(upper), np.array(vmax), period)


def test_first_command_steps_from_the_measured_position_then_from_the_last_command():
    lim = limiter()
    first = lim.command(np.array([1.0, -1.0]), now=0.0, measured=np.array([0.0, 0.0]))
    np.testing.assert_allclose(first.positions, [0.1, -0.05])  # max_velocity × period
    assert first.limited and not first.clipped
    second = lim.command(np.array([1.0, -1.0]), now=0.1, measured=np.array([0.0, 0.0]))
    np.testing.assert_allclose(second.positions, [0.2, -0.1])  # from the last command, not measured


def test_a_burst_of_commands_cannot_exceed_max_velocity():
    lim = limiter()
    lim.command(np.zeros(2), now=0.0, measured=np.zeros(2))
    burst = lim.command(np.ones(2), now=0.01, measured=np.zeros(2))  # 10 ms later, not 100
    np.testing.assert_allclose(burst.positions, [0.01, 0.005])
    late = lim.command(np.ones(2), now=5.0, measured=np.zeros(2))  # a pause allows no bigger jump
    np.testing.assert_allclose(late.positions - burst.positions, [0.1, 0.05])


def test_position_limits_are_clipped_and_counted():
    lim = limiter(vmax=(0.0, 0.0))  # no velocity limit: only the position clip
    out = lim.command(np.array([5.0, 0.3]), now=0.0, measured=None)
    np.testing.assert_allclose(out.positions, [1.0, 0.3])
    assert out.clipped and not out.limited


def test_velocity_limits_without_any_reference_refuse_to_command():
    assert limiter().command(np.ones(2), now=0.0, measured=None) is None


def test_reset_re_anchors_on_the_measured_position():
    lim = limiter()
    lim.command(np.zeros(2), now=0.0, measured=np.zeros(2))
    lim.reset()
    out = lim.command(np.ones(2), now=1.0, measured=np.array([0.8, 0.8]))
    np.testing.assert_allclose(out.positions, [0.9, 0.85])


def test_every_trajectory_point_is_limited_over_its_time_from_start():
    lim = limiter()
    points = np.array([[1.0, 1.0], [-1.0, -1.0], [1.0, 1.0]])
    times = np.array([0.1, 0.3, 0.35])
    out = lim.trajectory(points, times, now=0.0, measured=np.zeros(2))
    steps = np.abs(np.diff(np.vstack([np.zeros(2), out.positions]), axis=0))
    budget = np.diff(np.concatenate([[0.0], times]))[:, None] * np.array([1.0, 0.5])
    assert np.all(steps <= budget + 1e-12) and out.limited
    # the next trajectory starts from the previous one where it is at the time it is sent
    nxt = lim.trajectory(np.array([[1.0, 1.0]]), np.array([0.1]), now=0.2, measured=np.zeros(2))
    at_02 = (out.positions[0] + out.positions[1]) / 2
    assert np.all(np.abs(nxt.positions[0] - at_02) <= np.array([0.1, 0.05]) + 1e-12)


def test_a_command_after_a_trajectory_steps_from_where_the_trajectory_is_now():
    lim = limiter()
    lim.trajectory(np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([0.1, 0.2]), now=0.0, measured=np.zeros(2))
    out = lim.command(np.array([1.0, 1.0]), now=0.15, measured=np.zeros(2))  # halfway between the points
    np.testing.assert_allclose(out.positions, [0.25, 0.125])  # at (0.15, 0.075) now, + one period of max_velocity


def test_random_noise_at_full_range_never_steps_more_than_max_velocity_dt():
    rng = np.random.default_rng(0)
    lim = limiter(vmax=(1.0, 1.0), lower=(-3.14, -3.14), upper=(3.14, 3.14), period=1 / 30)
    measured, previous, worst = np.zeros(2), np.zeros(2), 0.0
    for k in range(1800):
        out = lim.command(rng.uniform(-3.14, 3.14, 2), now=k / 30, measured=measured)
        worst = max(worst, float(np.max(np.abs(out.positions - previous))))
        previous = out.positions
    assert worst <= 1.0 / 30 + 1e-12


def test_rate_cap_holds_a_flood_to_the_control_rate_and_lets_jitter_through():
    cap = RateCap(30.0)
    admitted = sum(cap.admit(t) for t in np.arange(0, 2.0, 1 / 5000))  # 5 kHz for 2 s
    assert admitted <= 2.0 * 30 + 2
    cap = RateCap(30.0)
    jittered = [k / 30 + (0.004 if k % 2 else 0.0) for k in range(300)]
    assert all(cap.admit(t) for t in jittered)


# ------------------------------------------------------------------------------------------- config


def config(**model_fields) -> joshua_pb2.SystemConfig:
    c = joshua_pb2.SystemConfig(operation_mode=joshua_pb2.AI_INFERENCE)
    c.robot.joints.add(name="a", lower=-1, upper=1, max_velocity=1.0)
    c.robot.joints.add(name="b", lower=0, upper=0.04, max_velocity=0.1)
    m = c.ai.model
    m.type = joshua_pb2.RANDOM_NOISE
    m.input_topics.add(name="/joint_states", msg_type="sensor_msgs/JointState", required=True)
    m.input_topics.add(name="/camera", msg_type="sensor_msgs/Image")
    for key, value in model_fields.items():
        setattr(m, key, value)
    return c


@pytest.mark.parametrize("topic,field", [("/joint_states", r"input_topics\[0\]"), ("/camera", r"input_topics\[1\]")])
def test_output_topic_equal_to_an_input_topic_is_refused_naming_both(topic, field):
    with pytest.raises(ConfigError, match=rf"ai\.model\.output_topic '{topic}' is also ai\.model\.{field}\.name"):
        finalize(config(output_topic=topic))


def test_output_topic_on_the_joint_state_topic_is_refused():
    c = config(output_topic="/robot/joint_states")
    c.robot.joint_state_topic = "/robot/joint_states"
    with pytest.raises(ConfigError, match=r"output_topic '/robot/joint_states' is robot\.joint_state_topic"):
        finalize(c)


def test_a_joint_without_limits_is_an_error_with_enable_control():
    c = config(enable_control=True)
    c.robot.joints.add(name="wrist", max_velocity=1.0)
    with pytest.raises(ConfigError, match=r"robot\.joints\[2\] \(wrist\): lower and upper missing.*unlimited: true"):
        finalize(c)
    c.robot.joints[2].upper = 1.0
    with pytest.raises(ConfigError, match=r"robot\.joints\[2\] \(wrist\): lower missing"):
        finalize(c)


def test_an_explicitly_unlimited_joint_is_accepted_and_not_clipped():
    c = config(enable_control=True)
    c.robot.joints.add(name="spin", unlimited=True, max_velocity=2.0)
    finalize(c)
    lim = MotionLimiter.from_config(c)
    assert lim.lower[2] == -np.inf and lim.upper[2] == np.inf
    c.robot.joints[2].lower = -1.0
    with pytest.raises(ConfigError, match=r"unlimited: true with lower/upper set"):
        finalize(c)


def test_a_zero_lower_limit_is_a_limit_and_survives_the_pbtxt_round_trip(tmp_path):
    from joshua.config import load_pbtxt, save_pbtxt

    c = finalize(config(enable_control=True))
    path = save_pbtxt(c, tmp_path / "c.pbtxt")
    assert "lower: 0" in path.read_text()  # the gripper's 0.0 is written, not dropped as a proto3 zero
    assert finalize(load_pbtxt(path)) == c


def test_unset_freshness_gets_the_default_and_zero_stays_an_explicit_opt_out():
    c = finalize(config())
    assert c.ai.model.max_input_age_ms == DEFAULT_MAX_INPUT_AGE_MS
    assert c.ai.model.max_chunk_age_ms == DEFAULT_MAX_INPUT_AGE_MS
    assert c.ai.model.model_deadline_ms == DEFAULT_MODEL_DEADLINE_MS
    off = finalize(config(max_input_age_ms=0.0))
    assert off.ai.model.HasField("max_input_age_ms") and off.ai.model.max_input_age_ms == 0.0
    assert finalize(off) == off  # idempotent: the written pbtxt reproduces the run


def test_velocity_limits_with_control_need_a_joint_state_input():
    c = config(enable_control=True)
    del c.ai.model.input_topics[0]
    with pytest.raises(ConfigError, match=r"no sensor_msgs/JointState.*measured joint positions"):
        finalize(c)


@pytest.mark.parametrize("field", ["max_chunk_age_ms", "model_deadline_ms"])
def test_negative_guard_times_are_refused(field):
    with pytest.raises(ConfigError, match=rf"ai\.model\.{field} = -1.0: must be >= 0"):
        finalize(config(**{field: -1.0}))


def test_unknown_operation_mode_is_a_config_error():
    c = config()
    c.operation_mode = 9
    with pytest.raises(ConfigError, match=r"operation_mode 9 is unknown; allowed: AI_INFERENCE"):
        finalize(c)


def test_non_finite_joint_limits_are_refused():
    c = config()
    c.robot.joints[0].upper = float("inf")
    with pytest.raises(ConfigError, match=r"robot\.joints\[0\]\.upper = inf: must be finite"):
        finalize(c)
