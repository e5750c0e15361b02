"""The inference node's inputs: one decoder per configured topic, the latest value of each, its age.

Each `ai.model.input_topics` entry resolves to an `InputSpec` (what the message decodes to and
where it goes in the `Observation`). Its subscription callback decodes the message
(`joshua.ros.io`), holds an image to its `robot.cameras[]` entry (encoding and size; RESIZE
resizes instead) and stores the result in a `LatestCache`; a malformed message is rejected with
its reason, counted and logged (throttled), and never reaches the cache. A cycle then takes one
snapshot of the cache, checks that every required input is fresh (`max_input_age_ms`) and builds
the `Observation` from it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from joshua.models.observation import Observation
from joshua.proto import joshua_pb2
from joshua.ros import io as rosio
from joshua.ros import qos as rosqos
from joshua.ros.cycle import CycleStats
from joshua.ros.diagnostics import Throttle
from joshua.ros.sync import Entry, LatestCache, check_fresh, stale_ages_ms

log = logging.getLogger("joshua.ros.inference")

# msg_type → what it decodes to; joshua.config.validate allows exactly these
INPUT_KINDS = {
    "sensor_msgs/Image": "image",
    "sensor_msgs/CompressedImage": "compressed",
    "sensor_msgs/JointState": "joints",
    "std_msgs/String": "text",
    "geometry_msgs/PointStamped": "vector",
    "std_msgs/Float64MultiArray": "vector",
}


@dataclass
class InputSpec:
    """One configured input topic, resolved: what it decodes to and where it goes in the Observation."""

    topic: str
    msg_type: str
    kind: str  # image | compressed | joints | text | vector
    required: bool
    name: str  # camera name for images; the Observation.extras key for vectors; topic otherwise
    config: joshua_pb2.TopicConfig


def resolve_inputs(config: joshua_pb2.SystemConfig) -> list[InputSpec]:
    cameras_by_topic = {cam.topic: cam.name for cam in config.robot.cameras}
    specs = []
    for topic in config.ai.model.input_topics:
        kind = INPUT_KINDS.get(topic.msg_type)
        if kind is None:
            raise ValueError(
                f"input {topic.name}: unsupported msg_type {topic.msg_type!r}; allowed: {', '.join(INPUT_KINDS)}"
            )
        if kind in ("image", "compressed"):
            name = topic.camera or cameras_by_topic.get(topic.name) or topic.name.strip("/").replace("/", "_")
        elif kind == "vector":
            name = topic.key or topic.name
        else:
            name = topic.name
        specs.append(InputSpec(topic.name, topic.msg_type, kind, topic.required, name, topic))
    return specs


def joint_names_of(config: joshua_pb2.SystemConfig) -> list[str]:
    names = [j.name for j in config.robot.joints]
    return names or [f"joint_{i}" for i in range(config.ai.model.action_dim)]


def _resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """ai.model.image_mismatch RESIZE: bilinear resize of an 8-bit image to the camera's size."""
    from PIL import Image as PILImage

    if image.dtype != np.uint8:
        raise rosio.MessageError(f"cannot resize a {image.dtype} image (RESIZE handles 8-bit images)")
    resized = PILImage.fromarray(image).resize((width, height), PILImage.BILINEAR)
    return np.asarray(resized)


class NodeInputs:
    """Decoders into the cache (subscription side) and freshness + Observation (cycle side)."""

    def __init__(
        self,
        config: joshua_pb2.SystemConfig,
        joint_names: list[str],
        *,
        stats: CycleStats,
        throttle: Throttle,
        clock: Callable[[], float],
        max_age_s: float,
    ):
        self.config = config
        self.joint_names = joint_names
        self.stats = stats
        self.max_age_s = max_age_s
        self.specs = resolve_inputs(config)
        self.required = [s.topic for s in self.specs if s.required]
        self.joint_topic = next((s.topic for s in self.specs if s.kind == "joints"), None)
        self.default_task = config.ai.data_store.metadata.get("task", "")
        self.cache = LatestCache(clock=clock)
        self._now = clock
        self._throttle = throttle
        self._joint_orders: dict[str, rosio.JointOrder] = {}

    # -- subscription side (executor thread) ---------------------------------------------------

    def subscribe(
        self,
        node: Any,
        callback_group: Any,
        trigger: tuple[Any, str, Callable[[Callable], Callable]] | None = None,
    ) -> None:
        """Subscribe every input on `node`; `trigger` = (other node, topic, wrap) puts that topic's
        subscription on the other node, its callback wrapped (ON_MESSAGE: the cycle runs in it)."""
        for spec in self.specs:
            msg_cls = rosio.message_class(spec.msg_type)
            profile = rosqos.input_qos(spec.config)
            callback = self.callback(spec)
            if trigger is not None and spec.topic == trigger[1]:
                trigger_node, _, wrap = trigger
                trigger_node.create_subscription(msg_cls, spec.topic, wrap(callback), profile)
            else:
                node.create_subscription(msg_cls, spec.topic, callback, profile, callback_group=callback_group)
            log.debug("subscribed %s (%s, %s)", spec.topic, spec.msg_type, rosqos.describe(profile))

    def callback(self, spec: InputSpec) -> Callable[[Any], None]:
        """msg → decoded value in the cache, or rejected with its reason (never raises)."""
        cache, kind, topic = self.cache, spec.kind, spec.topic
        if kind == "joints":
            order = self._joint_orders.setdefault(topic, rosio.JointOrder(self.joint_names))

            def decode(msg):
                arrays = rosio.joint_state_to_arrays(msg, order)
                for field, values in (("velocities", arrays.velocities), ("efforts", arrays.efforts)):
                    if not np.all(np.isfinite(values)):  # the model would see them as it sees positions
                        raise rosio.MessageError(f"JointState {field} contain NaN/inf")
                return arrays
        elif kind in ("image", "compressed"):
            decode = self._image_decoder(spec)
        elif kind == "vector" and spec.msg_type == "geometry_msgs/PointStamped":
            decode = rosio.point_msg_to_array
        elif kind == "vector":
            decode = rosio.float64_multiarray_to_array
        else:
            decode = rosio.string_msg_to_text
        now = self._now

        def callback(msg) -> None:
            received = now()
            try:
                value = decode(msg)
            except rosio.MessageError as err:
                self._reject(topic, err.reason)
                return
            except Exception as err:  # never let a bad message kill the executor
                self._reject(topic, f"{type(err).__name__}: {err}")
                return
            cache.put(topic, value, rosio.header_stamp(msg), received)

        return callback

    def _image_decoder(self, spec: InputSpec):
        """Decode, then hold the image to its robot.cameras[] entry: size and (raw images) encoding."""
        raw = spec.kind == "image"
        base = rosio.image_msg_to_array if raw else rosio.compressed_image_msg_to_array
        index, camera = next(
            ((i, c) for i, c in enumerate(self.config.robot.cameras) if c.name == spec.name), (None, None)
        )
        if camera is None:
            return base
        path = f"robot.cameras[{index}] ({camera.name})"
        resize = self.config.ai.model.image_mismatch == joshua_pb2.ModelConfig.RESIZE
        want = (camera.height, camera.width)

        def decode(msg):
            if raw and camera.encoding and msg.encoding.lower() != camera.encoding.lower():
                raise rosio.MessageError(
                    f"Image encoding {msg.encoding!r}, but {path} is {camera.encoding!r}"
                )
            image = base(msg)
            if camera.width and camera.height and image.shape[:2] != want:
                if not resize:
                    raise rosio.MessageError(
                        f"Image {image.shape[1]}x{image.shape[0]}, but {path} is {camera.width}x{camera.height} "
                        "(ai.model.image_mismatch: RESIZE resizes instead)"
                    )
                image = _resize(image, camera.width, camera.height)
            return image

        return decode

    def _reject(self, topic: str, reason: str) -> None:
        self.cache.reject(topic)
        self.stats.rejected_messages += 1
        held = self._throttle(f"reject:{topic}")
        if held is not None:
            more = f" (+{held} more)" if held else ""
            log.warning("dropped a malformed message on %s: %s%s", topic, reason, more)

    # -- cycle side ----------------------------------------------------------------------------

    def fresh(self) -> tuple[dict[str, Entry], str, dict[str, float] | None]:
        """(snapshot, "", None) when every required input is fresh; otherwise the reason (counted
        as a stale-input skip) and each required input's age in ms."""
        now = self._now()
        entries = self.cache.snapshot()
        ok, reason = check_fresh(entries, self.required, self.max_age_s, now)
        if ok:
            return entries, "", None
        self.stats.skip(reason)
        self.stats.stale_inputs += 1
        return entries, reason, stale_ages_ms(entries, self.required, now)

    def observed_at(self, entries: dict[str, Entry]) -> float:
        """When the cycle's observation was taken: the oldest stamp / receipt of its required inputs."""
        times = [min(entries[t].stamp, entries[t].received) for t in self.required if t in entries]
        return min(times) if times else self._now()

    def measured(self) -> np.ndarray | None:
        """The robot's latest measured joint positions (the step limit's reference at start)."""
        entry = self.cache.get(self.joint_topic) if self.joint_topic else None
        return None if entry is None else entry.value.positions

    def observation(self, entries: dict[str, Entry]) -> Observation:
        obs = Observation(joint_names=list(self.joint_names), task=self.default_task)
        have_joints = False
        for spec in self.specs:
            entry = entries.get(spec.topic)
            if entry is None:
                continue
            obs.stamps[spec.topic] = entry.stamp
            if spec.kind in ("image", "compressed"):
                obs.images[spec.name] = entry.value
            elif spec.kind == "joints":
                if not have_joints:
                    obs.joint_positions, obs.joint_velocities, obs.joint_efforts = entry.value
                    have_joints = True
                else:
                    obs.extras[spec.topic] = entry.value.positions
            elif spec.kind == "vector":
                obs.extras[spec.name] = entry.value
            elif spec.kind == "text" and entry.value:
                obs.task = entry.value
        return obs
