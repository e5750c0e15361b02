"""joshua.ros.io: every encoding decodes to the known array; malformed messages raise MessageError."""

from __future__ import annotations

import io
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from builtin_interfaces.msg import Time  # noqa: E402
from sensor_msgs.msg import CompressedImage, Image, JointState  # noqa: E402

from joshua.ros import io as rosio  # noqa: E402
from joshua.ros.io import MessageError  # noqa: E402

pytestmark = pytest.mark.ros

RNG = np.random.default_rng(0)
RGB = RNG.integers(0, 256, (5, 7, 3), dtype=np.uint8)
JOINTS = ["a", "b", "c"]


def raw_image(
    encoding: str, payload: bytes, height: int, width: int, step: int, big_endian: int = 0
) -> Image:
    msg = Image(height=height, width=width, encoding=encoding, step=step, is_bigendian=big_endian)
    msg.data = payload
    return msg


# -- Image: wire bytes built by hand, decoded array checked against the known pixels ---------------


def test_rgb8_decodes_as_is():
    msg = raw_image("rgb8", RGB.tobytes(), 5, 7, 21)
    np.testing.assert_array_equal(rosio.image_msg_to_array(msg), RGB)


def test_bgr8_is_returned_as_rgb():
    msg = raw_image("bgr8", RGB[..., ::-1].tobytes(), 5, 7, 21)
    np.testing.assert_array_equal(rosio.image_msg_to_array(msg), RGB)


def test_rgba8_drops_alpha_or_keeps_it():
    rgba = np.concatenate([RGB, np.full((5, 7, 1), 200, np.uint8)], axis=2)
    msg = raw_image("rgba8", rgba.tobytes(), 5, 7, 28)
    np.testing.assert_array_equal(rosio.image_msg_to_array(msg), RGB)
    np.testing.assert_array_equal(rosio.image_msg_to_array(msg, to_rgb=False), rgba)


def test_bgra8_is_rgb():
    bgra = np.concatenate([RGB[..., ::-1], np.full((5, 7, 1), 9, np.uint8)], axis=2)
    np.testing.assert_array_equal(rosio.image_msg_to_array(raw_image("bgra8", bgra.tobytes(), 5, 7, 28)), RGB)


def test_mono8():
    mono = RGB[..., 0]
    out = rosio.image_msg_to_array(raw_image("mono8", mono.tobytes(), 5, 7, 7))
    assert out.shape == (5, 7) and out.dtype == np.uint8
    np.testing.assert_array_equal(out, mono)


def test_16uc1_little_and_big_endian():
    depth = RNG.integers(0, 65535, (5, 7), dtype=np.uint16)
    little = rosio.image_msg_to_array(raw_image("16UC1", depth.astype("<u2").tobytes(), 5, 7, 14, 0))
    big = rosio.image_msg_to_array(raw_image("16UC1", depth.astype(">u2").tobytes(), 5, 7, 14, 1))
    for out in (little, big):
        assert out.dtype == np.uint16 and out.dtype.isnative
        np.testing.assert_array_equal(out, depth)


def test_32fc1():
    depth = RNG.uniform(0.1, 5.0, (5, 7)).astype(np.float32)
    out = rosio.image_msg_to_array(raw_image("32FC1", depth.tobytes(), 5, 7, 28))
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, depth)
    big = rosio.image_msg_to_array(raw_image("32FC1", depth.astype(">f4").tobytes(), 5, 7, 28, 1))
    np.testing.assert_array_equal(big, depth)


def test_padded_rows_are_cropped():
    padded = np.zeros((5, 24), np.uint8)
    padded[:, :21] = RGB.reshape(5, 21)
    out = rosio.image_msg_to_array(raw_image("rgb8", padded.tobytes(), 5, 7, 24))
    np.testing.assert_array_equal(out, RGB)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8", "16UC1", "32FC1"])
def test_array_to_image_round_trip(encoding):
    if encoding in ("mono8",):
        array = RGB[..., 0]
    elif encoding == "16UC1":
        array = RNG.integers(0, 65535, (5, 7), dtype=np.uint16)
    elif encoding == "32FC1":
        array = RNG.uniform(0, 3, (5, 7)).astype(np.float32)
    else:
        array = RGB
    msg = rosio.array_to_image_msg(array, encoding, stamp=12.5, frame_id="cam")
    assert (msg.encoding, msg.height, msg.width, msg.header.frame_id) == (encoding, 5, 7, "cam")
    assert rosio.stamp_to_sec(msg.header.stamp) == 12.5
    np.testing.assert_array_equal(rosio.image_msg_to_array(msg), array)


# -- CompressedImage ----------------------------------------------------------------------------


def compressed(array: np.ndarray, fmt: str, pil_format: str) -> CompressedImage:
    from PIL import Image as PILImage

    buffer = io.BytesIO()
    PILImage.fromarray(array).save(buffer, format=pil_format)
    msg = CompressedImage(format=fmt)
    msg.data = buffer.getvalue()
    return msg


def test_png_decodes_exactly():
    np.testing.assert_array_equal(rosio.compressed_image_msg_to_array(compressed(RGB, "png", "PNG")), RGB)
    mono = RGB[..., 1]
    np.testing.assert_array_equal(rosio.compressed_image_msg_to_array(compressed(mono, "png", "PNG")), mono)
    depth = RNG.integers(0, 65535, (5, 7), dtype=np.uint16)
    out = rosio.compressed_image_msg_to_array(compressed(depth, "16UC1; png compressed", "PNG"))
    assert out.dtype == np.uint16
    np.testing.assert_array_equal(out, depth)


def test_jpeg_decodes_close_and_image_transport_format_strings_work():
    smooth = np.zeros((32, 32, 3), np.uint8)
    smooth[..., 0] = 200
    smooth[..., 2] = np.arange(32, dtype=np.uint8)[None, :] * 4
    for fmt in ("jpeg", "rgb8; jpeg compressed bgr8"):
        out = rosio.compressed_image_msg_to_array(compressed(smooth, fmt, "JPEG"))
        assert out.shape == (32, 32, 3) and out.dtype == np.uint8
        assert np.abs(out.astype(int) - smooth).mean() < 4


def test_array_to_compressed_round_trip():
    msg = rosio.array_to_compressed_image_msg(RGB, "png", stamp=3.0)
    assert msg.format == "png"
    np.testing.assert_array_equal(rosio.compressed_image_msg_to_array(msg), RGB)
    assert rosio.array_to_compressed_image_msg(RGB, "jpeg").format == "jpeg"


# -- malformed images ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("msg", "words"),
    [
        (raw_image("rgb8", RGB.tobytes(), 5, 7, 20), "step 20 is smaller"),
        (raw_image("rgb8", RGB.tobytes()[:-1], 5, 7, 21), "expected step*height"),
        (raw_image("rgb8", RGB.tobytes() + b"x", 5, 7, 21), "expected step*height"),
        (raw_image("yuv422", RGB.tobytes(), 5, 7, 21), "unsupported image encoding 'yuv422'"),
        (raw_image("rgb8", b"", 0, 7, 21), "empty image"),
    ],
)
def test_malformed_images_are_rejected_with_a_reason(msg, words):
    with pytest.raises(MessageError) as err:
        rosio.image_msg_to_array(msg)
    assert words in err.value.reason


def test_malformed_compressed_images_are_rejected():
    bad = CompressedImage(format="jpeg")
    bad.data = b"\xff\xd8 definitely not a jpeg"
    with pytest.raises(MessageError, match="cannot decode jpeg"):
        rosio.compressed_image_msg_to_array(bad)
    with pytest.raises(MessageError, match="unsupported compressed format"):
        rosio.compressed_image_msg_to_array(CompressedImage(format="tiff"))
    with pytest.raises(MessageError, match="empty"):
        rosio.compressed_image_msg_to_array(CompressedImage(format="png"))


# -- JointState ---------------------------------------------------------------------------------


def joint_state(names, positions, velocities=(), efforts=()) -> JointState:
    return JointState(
        name=list(names), position=list(positions), velocity=list(velocities), effort=list(efforts)
    )


def test_joint_state_reordered_to_robot_order():
    msg = joint_state(["c", "extra", "a", "b"], [3.0, 9.0, 1.0, 2.0], [30, 90, 10, 20], [0.3, 0.9, 0.1, 0.2])
    positions, velocities, efforts = rosio.joint_state_to_arrays(msg, JOINTS)
    np.testing.assert_array_equal(positions, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(velocities, [10, 20, 30])
    np.testing.assert_array_equal(efforts, [0.1, 0.2, 0.3])


def test_joint_state_empty_velocity_and_effort_are_zeros():
    result = rosio.joint_state_to_arrays(joint_state(JOINTS, [1, 2, 3]), JOINTS)
    np.testing.assert_array_equal(result.velocities, np.zeros(3))
    np.testing.assert_array_equal(result.efforts, np.zeros(3))
    np.testing.assert_array_equal(result[0], [1, 2, 3])


@pytest.mark.parametrize(
    ("msg", "words"),
    [
        (joint_state(["a", "b"], [1, 2]), "lacks joints ['c']"),
        (joint_state(["a", "b", "x"], [1, 2, 3]), "lacks joints ['c']"),
        (joint_state([], [1, 2, 3]), "no names"),
        (joint_state(JOINTS, [1, 2]), "position has 2 values for 3 names"),
        (joint_state(JOINTS, [1, 2, 3], [1]), "velocity has 1 values"),
        (joint_state(["a", "a", "b", "c"], [1, 1, 2, 3]), "repeat"),
        (joint_state(JOINTS, [1, float("nan"), 3]), "NaN"),
        (joint_state(JOINTS, []), "no positions"),
    ],
)
def test_joint_state_mismatch_is_rejected_with_a_reason(msg, words):
    with pytest.raises(MessageError) as err:
        rosio.joint_state_to_arrays(msg, JOINTS)
    assert words in err.value.reason


def test_arrays_to_joint_state_round_trip():
    msg = rosio.arrays_to_joint_state(JOINTS, np.array([1.0, 2, 3]), [0.1, 0.2, 0.3], None, stamp=Time(sec=4))
    assert list(msg.name) == JOINTS and len(msg.effort) == 0 and msg.header.stamp.sec == 4
    np.testing.assert_array_equal(rosio.joint_state_to_arrays(msg, JOINTS).velocities, [0.1, 0.2, 0.3])
    with pytest.raises(MessageError):
        rosio.arrays_to_joint_state(JOINTS, [1.0, 2.0])


# -- commands -----------------------------------------------------------------------------------


def test_float64_multiarray_and_trajectory():
    msg = rosio.array_to_float64_multiarray(np.array([0.5, -0.5, 0.0]))
    assert list(msg.data) == [0.5, -0.5, 0.0] and msg.layout.dim[0].size == 3
    with pytest.raises(MessageError):
        rosio.float64_multiarray_to_array(msg, expected=7)
    chunk = np.arange(6.0).reshape(2, 3)
    traj = rosio.chunk_to_joint_trajectory(chunk, JOINTS, dt=0.1)
    assert list(traj.joint_names) == JOINTS and len(traj.points) == 2
    assert traj.points[1].time_from_start.nanosec == 200_000_000
    times, points = rosio.joint_trajectory_to_arrays(traj, ["c", "b", "a"])
    np.testing.assert_allclose(times, [0.1, 0.2])
    np.testing.assert_array_equal(points, chunk[:, ::-1])


def test_stamps():
    now = time.time()
    assert abs(rosio.stamp_to_sec(rosio.to_stamp(now)) - now) < 1e-6
    assert rosio.header_stamp(JointState()) is None  # zero stamp = none
    assert rosio.header_stamp(rosio.arrays_to_joint_state(JOINTS, [1, 2, 3], stamp=5.25)) == 5.25
    assert rosio.message_class("sensor_msgs/msg/Image") is Image
    with pytest.raises(ValueError):
        rosio.message_class("sensor_msgs/NoSuchThing")


def test_point_stamped_round_trips_and_rejects_nan():
    msg = rosio.array_to_point_msg([0.4, -0.1, 0.25], stamp=12.5)
    np.testing.assert_array_equal(rosio.point_msg_to_array(msg), [0.4, -0.1, 0.25])
    assert rosio.header_stamp(msg) == pytest.approx(12.5) and msg.header.frame_id == "world"
    msg.point.y = float("nan")
    with pytest.raises(MessageError, match="non-finite"):
        rosio.point_msg_to_array(msg)


def test_every_input_type_the_config_allows_has_a_decoder():
    from joshua.config.validate import INPUT_MSG_TYPES
    from joshua.ros.inputs import INPUT_KINDS as _KINDS

    assert set(INPUT_MSG_TYPES) == set(_KINDS)
