"""QoS profiles from QosConfig, with the defaults the issue asks for.

* Sensor inputs (Image, CompressedImage, JointState): best-effort, keep-last 1, volatile. A
  best-effort subscriber matches both reliable and best-effort publishers, and depth 1 means a
  cycle always sees the newest sample instead of a backlog.
* Task text (std_msgs/String) and other inputs: reliable, keep-last 1, volatile (matches the
  default publisher of `ros2 topic pub`; a transient-local subscriber would not match volatile
  publishers, so that is left to an explicit `durability: TRANSIENT_LOCAL`).
* Commands (the node's output, the sim robot's command input): reliable, keep-last 10, volatile —
  the profile ros2_control's controllers use (SystemDefaultsQoS).
* Status topics (the sim robot's episode status): reliable, keep-last 1, transient-local — a state,
  so a subscriber that matches late (discovery takes a moment after a process starts) still gets
  the current one; volatile subscribers match it too and see only what follows.
"""

from __future__ import annotations

from joshua.proto import joshua_pb2

QosConfig = joshua_pb2.QosConfig

SENSOR_TYPES = ("sensor_msgs/Image", "sensor_msgs/CompressedImage", "sensor_msgs/JointState")
SENSOR_DEPTH = 1
COMMAND_DEPTH = 10


def make_qos(config: QosConfig | None, *, best_effort: bool, depth: int):
    """A QoSProfile from a QosConfig; its unset fields take the given defaults."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    config = config or QosConfig()
    if config.reliability == QosConfig.RELIABLE:
        reliability = ReliabilityPolicy.RELIABLE
    elif config.reliability == QosConfig.BEST_EFFORT:
        reliability = ReliabilityPolicy.BEST_EFFORT
    else:
        reliability = ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
    durability = (
        DurabilityPolicy.TRANSIENT_LOCAL
        if config.durability == QosConfig.TRANSIENT_LOCAL
        else DurabilityPolicy.VOLATILE
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(config.depth or depth),
        reliability=reliability,
        durability=durability,
    )


def input_qos(topic: joshua_pb2.TopicConfig):
    """QoS for one of the node's input subscriptions."""
    sensor = topic.msg_type in SENSOR_TYPES
    return make_qos(topic.qos, best_effort=sensor, depth=SENSOR_DEPTH)


def command_qos(config: QosConfig | None = None):
    """QoS for command topics (the node's output, the sim robot's input)."""
    return make_qos(config, best_effort=False, depth=COMMAND_DEPTH)


def status_qos(depth: int = 1):
    """QoS for a latched status topic: the publisher keeps the current status (depth 1) for
    subscribers that match late; a subscriber that wants it takes this with a deeper queue
    (COMMAND_DEPTH), so two statuses in quick succession do not overwrite one another unread."""
    return make_qos(QosConfig(durability=QosConfig.TRANSIENT_LOCAL), best_effort=False, depth=depth)


def sensor_publisher_qos(depth: int = 2):
    """What the sim robot publishes sensors with: reliable (so every subscriber profile matches)."""
    return make_qos(None, best_effort=False, depth=depth)


def describe(profile) -> str:
    return f"{profile.reliability.name.lower()}/{profile.durability.name.lower()}/depth {profile.depth}"
