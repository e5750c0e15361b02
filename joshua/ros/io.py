"""ROS 2 messages ⇄ numpy, for the inference node, the simulated robot and the recorder.

Decoding (ROS → numpy) checks every message before trusting it: an unknown encoding, a `step` that
does not fit the width, a buffer of the wrong size or joint names that do not match the robot raise
`MessageError` with the reason, so a node can drop the message, count it and keep running.

Array conventions (what a model sees in `Observation.images`):

| wire encoding        | numpy array                                   |
|----------------------|-----------------------------------------------|
| rgb8, bgr8           | H×W×3 uint8, **RGB** channel order            |
| rgba8, bgra8         | H×W×3 uint8 RGB (alpha dropped); H×W×4 RGBA with `to_rgb=False` |
| mono8                | H×W uint8                                     |
| mono16, 16UC1        | H×W uint16 (depth in mm for 16UC1)            |
| 32FC1                | H×W float32 (depth in m)                      |
| CompressedImage jpeg/png | H×W×3 uint8 RGB (or H×W for grey / 16-bit png) |

Encoding (numpy → ROS) takes arrays in the same convention: colour arrays are RGB(A) and are
reordered for bgr8/bgra8, so `image_msg_to_array(array_to_image_msg(a, enc))` gives `a` back.
"""

from __future__ import annotations

import io as _io
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


class MessageError(ValueError):
    """A malformed or unusable message; `reason` says what is wrong with it."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# encoding → (channels, numpy dtype)
IMAGE_ENCODINGS: dict[str, tuple[int, np.dtype]] = {
    "rgb8": (3, np.dtype(np.uint8)),
    "bgr8": (3, np.dtype(np.uint8)),
    "rgba8": (4, np.dtype(np.uint8)),
    "bgra8": (4, np.dtype(np.uint8)),
    "mono8": (1, np.dtype(np.uint8)),
    "8UC1": (1, np.dtype(np.uint8)),
    "mono16": (1, np.dtype(np.uint16)),
    "16UC1": (1, np.dtype(np.uint16)),
    "32FC1": (1, np.dtype(np.float32)),
}
COMPRESSED_FORMATS = ("jpeg", "jpg", "png")
_HOST_BIG_ENDIAN = sys.byteorder == "big"


# ---------------------------------------------------------------------------------------------
# Time stamps
# ---------------------------------------------------------------------------------------------


def stamp_to_sec(stamp: Any) -> float:
    """builtin_interfaces/Time (or anything with sec/nanosec) → float seconds."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def to_stamp(stamp: Any = None):
    """A builtin_interfaces/Time from None (now, wall clock), float seconds, an rclpy Time, or a Time msg."""
    from builtin_interfaces.msg import Time

    if stamp is None:
        stamp = time.time()
    if isinstance(stamp, Time):
        return stamp
    if hasattr(stamp, "to_msg"):  # rclpy.time.Time
        return stamp.to_msg()
    if isinstance(stamp, int | float | np.floating | np.integer):
        ns = int(round(float(stamp) * 1e9))
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    raise TypeError(f"cannot make a stamp from {type(stamp).__name__}")


def _header(stamp: Any, frame_id: str):
    from std_msgs.msg import Header

    return Header(stamp=to_stamp(stamp), frame_id=frame_id)


# ---------------------------------------------------------------------------------------------
# sensor_msgs/Image
# ---------------------------------------------------------------------------------------------


def image_msg_to_array(msg: Any, *, to_rgb: bool = True) -> np.ndarray:
    """sensor_msgs/Image → numpy (see the module table). Raises MessageError on a malformed image.

    The returned array is a view on the message's buffer where no reordering is needed (rgb8,
    mono8, native-endian depth): copy it if the message may be reused.
    """
    encoding = msg.encoding
    if encoding not in IMAGE_ENCODINGS:
        raise MessageError(
            f"unsupported image encoding {encoding!r}; supported: {', '.join(IMAGE_ENCODINGS)}"
        )
    channels, dtype = IMAGE_ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise MessageError(f"empty image {width}x{height} ({encoding})")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise MessageError(
            f"step {step} is smaller than width*channels*bytes = {width}*{channels}*{dtype.itemsize} = {row_bytes} ({encoding})"
        )
    data = msg.data
    size = len(data)
    if size != step * height:
        raise MessageError(
            f"data has {size} bytes, expected step*height = {step}*{height} = {step * height} ({encoding})"
        )
    buffer = np.frombuffer(data, dtype=np.uint8)
    if step != row_bytes:  # padded rows
        buffer = buffer.reshape(height, step)[:, :row_bytes]
    wire = dtype.newbyteorder(">" if msg.is_bigendian else "<") if dtype.itemsize > 1 else dtype
    array = (
        np.ascontiguousarray(buffer)
        .view(wire)
        .reshape((height, width, channels) if channels > 1 else (height, width))
    )
    if wire.byteorder not in ("=", "|") and (wire.byteorder == ">") != _HOST_BIG_ENDIAN:
        array = array.astype(dtype)
    if encoding in ("bgr8", "bgra8"):
        array = array[..., [2, 1, 0, 3] if channels == 4 else [2, 1, 0]]
    if to_rgb and channels == 4:
        array = array[..., :3]
    return array if array.flags.c_contiguous else np.ascontiguousarray(array)


def array_to_image_msg(array: np.ndarray, encoding: str, stamp: Any = None, frame_id: str = ""):
    """numpy → sensor_msgs/Image. Colour arrays are RGB (RGBA for *a8; an RGB array gets alpha 255)."""
    from sensor_msgs.msg import Image

    if encoding not in IMAGE_ENCODINGS:
        raise MessageError(
            f"unsupported image encoding {encoding!r}; supported: {', '.join(IMAGE_ENCODINGS)}"
        )
    channels, dtype = IMAGE_ENCODINGS[encoding]
    array = np.asarray(array)
    if channels == 1:
        if array.ndim == 3 and array.shape[2] == 1:
            array = array[..., 0]
        if array.ndim != 2:
            raise MessageError(f"{encoding} needs an HxW array, got shape {array.shape}")
    else:
        if array.ndim != 3 or array.shape[2] not in (3, 4):
            raise MessageError(f"{encoding} needs an HxWx3 (or x4) array, got shape {array.shape}")
        if channels == 4 and array.shape[2] == 3:
            alpha = np.full(array.shape[:2] + (1,), 255, dtype=array.dtype)
            array = np.concatenate([array, alpha], axis=2)
        elif channels == 3 and array.shape[2] == 4:
            array = array[..., :3]
        if encoding in ("bgr8", "bgra8"):
            array = array[..., [2, 1, 0, 3] if channels == 4 else [2, 1, 0]]
    if array.dtype != dtype:
        if np.issubdtype(dtype, np.integer) and np.issubdtype(array.dtype, np.floating):
            raise MessageError(f"{encoding} needs {dtype} data, got {array.dtype} (scale and cast it first)")
        array = array.astype(dtype)
    array = np.ascontiguousarray(array)
    height, width = array.shape[:2]
    msg = Image(
        header=_header(stamp, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=int(_HOST_BIG_ENDIAN),
        step=width * channels * dtype.itemsize,
    )
    msg.data = array.tobytes()
    return msg


# ---------------------------------------------------------------------------------------------
# sensor_msgs/CompressedImage
# ---------------------------------------------------------------------------------------------


def _compressed_kind(fmt: str) -> str:
    """'jpeg' / 'png' from image_transport's format strings ('jpeg', 'rgb8; jpeg compressed bgr8', ...)."""
    text = fmt.lower()
    if "compresseddepth" in text:
        return "compressedDepth"
    for kind in ("jpeg", "jpg", "png"):
        if kind in text:
            return "jpeg" if kind == "jpg" else kind
    return ""


def compressed_image_msg_to_array(msg: Any) -> np.ndarray:
    """sensor_msgs/CompressedImage (jpeg or png; image_transport's format strings accepted) → numpy.

    Colour → H×W×3 uint8 RGB; greyscale → H×W uint8; 16-bit png → H×W uint16. The
    `compressedDepth` transport (12-byte header + png) decodes to H×W uint16, or float32 metres
    when the format names 32FC1.
    """
    kind = _compressed_kind(msg.format)
    if not kind:
        raise MessageError(f"unsupported compressed format {msg.format!r}; supported: jpeg, png")
    data = bytes(msg.data)
    if not data:
        raise MessageError(f"empty compressed image ({msg.format})")
    if kind == "compressedDepth":
        return _decode_compressed_depth(data, msg.format)
    from PIL import Image as PILImage

    try:
        with PILImage.open(_io.BytesIO(data)) as image:
            if image.format and image.format.lower() not in ("jpeg", "png"):
                raise MessageError(f"format says {msg.format!r} but the data is {image.format}")
            mode = image.mode
            if mode in ("I;16", "I;16B", "I;16L", "I"):
                array = np.asarray(image).astype(np.uint16)
            elif mode == "L":
                array = np.asarray(image)
            else:
                array = np.asarray(image.convert("RGB"))
    except MessageError:
        raise
    except Exception as err:  # PIL raises several types for corrupt data
        raise MessageError(f"cannot decode {kind} image: {err}") from err
    return array


def _decode_compressed_depth(data: bytes, fmt: str) -> np.ndarray:
    from PIL import Image as PILImage

    if len(data) <= 12:
        raise MessageError("compressedDepth image shorter than its 12-byte header")
    header, payload = data[:12], data[12:]
    try:
        with PILImage.open(_io.BytesIO(payload)) as image:
            raw = np.asarray(image).astype(np.uint16)
    except Exception as err:
        raise MessageError(f"cannot decode compressedDepth png: {err}") from err
    if "32fc1" not in fmt.lower():
        return raw
    quant_a, quant_b = np.frombuffer(header[4:12], dtype="<f4")
    depth = np.zeros(raw.shape, dtype=np.float32)
    valid = raw != 0
    depth[valid] = quant_a / (raw[valid].astype(np.float32) - quant_b)
    return depth


def array_to_compressed_image_msg(
    array: np.ndarray, fmt: str = "jpeg", stamp: Any = None, frame_id: str = "", quality: int = 90
):
    """numpy (RGB / grey uint8, or uint16 for png) → sensor_msgs/CompressedImage."""
    from PIL import Image as PILImage
    from sensor_msgs.msg import CompressedImage

    kind = _compressed_kind(fmt)
    if kind not in ("jpeg", "png"):
        raise MessageError(f"unsupported compressed format {fmt!r}; supported: jpeg, png")
    array = np.ascontiguousarray(array)
    if array.ndim == 3 and array.shape[2] == 1:
        array = array[..., 0]
    if kind == "jpeg" and array.dtype != np.uint8:
        raise MessageError(f"jpeg needs uint8 data, got {array.dtype}")
    buffer = _io.BytesIO()
    image = PILImage.fromarray(array)
    if kind == "jpeg":
        image.save(buffer, format="JPEG", quality=quality)
    else:
        image.save(buffer, format="PNG")
    msg = CompressedImage(header=_header(stamp, frame_id), format=kind)
    msg.data = buffer.getvalue()
    return msg


def image_to_array(msg: Any) -> np.ndarray:
    """Image or CompressedImage → numpy, whichever `msg` is."""
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        return compressed_image_msg_to_array(msg)
    return image_msg_to_array(msg)


# ---------------------------------------------------------------------------------------------
# sensor_msgs/JointState
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointArrays:
    """positions, velocities, efforts in the robot's joint order (a 3-tuple when unpacked)."""

    positions: np.ndarray
    velocities: np.ndarray
    efforts: np.ndarray

    def __iter__(self):
        return iter((self.positions, self.velocities, self.efforts))

    def __getitem__(self, index: int) -> np.ndarray:
        return (self.positions, self.velocities, self.efforts)[index]

    def __len__(self) -> int:
        return 3


class JointOrder:
    """Cached mapping from a message's joint-name list to the robot's order (names rarely change)."""

    def __init__(self, joint_names: Sequence[str]):
        self.joint_names = list(joint_names)
        self._key: tuple[str, ...] | None = None
        self._index: np.ndarray | None = None

    def index(self, names: Sequence[str]) -> np.ndarray | None:
        """Indices into the message arrays for each robot joint; None if the message is already in order."""
        key = tuple(names)
        if key == self._key:
            return self._index
        if not key:
            raise MessageError(f"JointState has no names; expected {self.joint_names}")
        if len(set(key)) != len(key):
            raise MessageError(f"JointState names repeat a joint: {list(key)}")
        position = {name: i for i, name in enumerate(key)}
        missing = [name for name in self.joint_names if name not in position]
        if missing:
            raise MessageError(
                f"JointState lacks joints {missing} (has {list(key)}; robot has {self.joint_names})"
            )
        index = np.array([position[name] for name in self.joint_names], dtype=np.intp)
        in_order = len(key) == len(self.joint_names) and bool(np.all(index == np.arange(len(index))))
        self._key, self._index = key, (None if in_order else index)
        return self._index


def joint_state_to_arrays(msg: Any, joint_names: Sequence[str] | JointOrder) -> JointArrays:
    """sensor_msgs/JointState → (positions, velocities, efforts) in `joint_names` order (float64).

    Extra joints in the message are ignored; a robot joint missing from it, repeated names, or a
    position/velocity/effort array whose length differs from `name` raise MessageError. Empty
    velocity / effort arrays (allowed by the message definition) come back as zeros.
    """
    order = joint_names if isinstance(joint_names, JointOrder) else JointOrder(joint_names)
    names = msg.name
    count = len(names)
    index = order.index(names)
    out = []
    for field in ("position", "velocity", "effort"):
        values = np.frombuffer(getattr(msg, field), dtype=np.float64) if len(getattr(msg, field)) else None
        if values is None:
            if field == "position":
                raise MessageError("JointState has no positions")
            out.append(np.zeros(len(order.joint_names)))
            continue
        if values.shape[0] != count:
            raise MessageError(f"JointState {field} has {values.shape[0]} values for {count} names")
        out.append(values.copy() if index is None else values[index])
    if not np.all(np.isfinite(out[0])):
        raise MessageError("JointState positions contain NaN/inf")
    return JointArrays(*out)


def arrays_to_joint_state(
    joint_names: Sequence[str],
    positions: np.ndarray,
    velocities: np.ndarray | None = None,
    efforts: np.ndarray | None = None,
    stamp: Any = None,
    frame_id: str = "",
):
    """numpy → sensor_msgs/JointState (velocities/efforts optional: left empty when None)."""
    from sensor_msgs.msg import JointState

    names = list(joint_names)
    msg = JointState(header=_header(stamp, frame_id), name=names)
    for field, values in (("position", positions), ("velocity", velocities), ("effort", efforts)):
        if values is None:
            continue
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape[0] != len(names):
            raise MessageError(f"{field} has {values.shape[0]} values for {len(names)} joints")
        setattr(msg, field, values)
    return msg


# ---------------------------------------------------------------------------------------------
# Commands: Float64MultiArray, JointTrajectory
# ---------------------------------------------------------------------------------------------


def array_to_float64_multiarray(actions: np.ndarray, label: str = "joints"):
    """One action (D,) → std_msgs/Float64MultiArray, as ros2_control's forward_command_controller takes."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    actions = np.asarray(actions, dtype=np.float64).reshape(-1)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=actions.shape[0], stride=actions.shape[0])]
    msg.data = actions
    return msg


def float64_multiarray_to_array(msg: Any, expected: int | None = None) -> np.ndarray:
    values = np.array(msg.data, dtype=np.float64)
    if expected is not None and values.shape[0] != expected:
        raise MessageError(f"Float64MultiArray has {values.shape[0]} values, expected {expected}")
    return values


def point_msg_to_array(msg: Any) -> np.ndarray:
    """geometry_msgs/PointStamped (or Point) → (3,) float64 x, y, z; NaN/inf is rejected."""
    point = getattr(msg, "point", msg)
    values = np.array([point.x, point.y, point.z], dtype=np.float64)
    if not np.all(np.isfinite(values)):
        raise MessageError(f"PointStamped has non-finite coordinates {values.tolist()}")
    return values


def array_to_point_msg(xyz: Sequence[float], stamp: Any = None, frame_id: str = "world"):
    from geometry_msgs.msg import Point, PointStamped

    x, y, z = (float(v) for v in xyz)
    return PointStamped(header=_header(stamp, frame_id), point=Point(x=x, y=y, z=z))


def _duration(seconds: float):
    from builtin_interfaces.msg import Duration

    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def chunk_to_joint_trajectory(
    chunk: np.ndarray, joint_names: Sequence[str], dt: float, stamp: Any = 0.0, frame_id: str = ""
):
    """(T, D) positions → trajectory_msgs/JointTrajectory; point i at time_from_start (i+1)*dt.

    `stamp` 0 (the default) means "start now" to joint_trajectory_controller.
    """
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    chunk = np.asarray(chunk, dtype=np.float64)
    if chunk.ndim == 1:
        chunk = chunk[None]
    if chunk.shape[1] != len(joint_names):
        raise MessageError(f"trajectory has {chunk.shape[1]} values per point for {len(joint_names)} joints")
    msg = JointTrajectory(header=_header(stamp, frame_id), joint_names=list(joint_names))
    msg.points = [
        JointTrajectoryPoint(positions=row, time_from_start=_duration((i + 1) * dt))
        for i, row in enumerate(chunk)
    ]
    return msg


def joint_trajectory_to_arrays(msg: Any, joint_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """trajectory_msgs/JointTrajectory → (times_from_start (T,), positions (T, D) in robot order)."""
    order = JointOrder(joint_names).index(msg.joint_names)
    times, rows = [], []
    for i, point in enumerate(msg.points):
        positions = np.array(point.positions, dtype=np.float64)
        if positions.shape[0] != len(msg.joint_names):
            raise MessageError(
                f"trajectory point {i} has {positions.shape[0]} positions for {len(msg.joint_names)} joints"
            )
        rows.append(positions if order is None else positions[order])
        times.append(point.time_from_start.sec + point.time_from_start.nanosec * 1e-9)
    if not rows:
        raise MessageError("JointTrajectory has no points")
    return np.array(times), np.stack(rows)


def string_msg_to_text(msg: Any) -> str:
    return str(msg.data)


# ---------------------------------------------------------------------------------------------
# Message types by name
# ---------------------------------------------------------------------------------------------


def message_class(type_name: str):
    """'sensor_msgs/Image' (or 'sensor_msgs/msg/Image') → the rclpy message class."""
    import importlib

    parts = type_name.split("/")
    if len(parts) == 2:
        package, name = parts
    elif len(parts) == 3 and parts[1] == "msg":
        package, name = parts[0], parts[2]
    else:
        raise ValueError(f"message type {type_name!r} is not 'package/Name'")
    try:
        module = importlib.import_module(f"{package}.msg")
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"unknown message type {type_name!r}: {err}") from err


def header_stamp(msg: Any) -> float | None:
    """The header stamp in seconds, or None when the message has no header or a zero stamp."""
    header = getattr(msg, "header", None)
    if header is None:
        return None
    stamp = header.stamp
    if stamp.sec == 0 and stamp.nanosec == 0:
        return None
    return stamp_to_sec(stamp)
