"""Defaults and checks that make a SystemConfig runnable, shared by the Hydra and .pbtxt paths.

`finalize` = `apply_defaults` then `validate`. It is idempotent, so Hydra → pbtxt → load → finalize
gives back the identical message, and the written .pbtxt holds every value the run used.
"""

from __future__ import annotations

import math
import re

from joshua.config.data_store import apply_data_store_defaults, validate_data_store
from joshua.config.errors import ConfigError
from joshua.config.training import apply_training_defaults, validate_training
from joshua.proto import joshua_pb2

SystemConfig = joshua_pb2.SystemConfig
ModelConfig = joshua_pb2.ModelConfig

DEFAULT_OUTPUT_TOPIC = "/action_commands"
DEFAULT_OUTPUT_MSG_TYPE = "std_msgs/Float64MultiArray"
DEFAULT_JOINT_STATE_TOPIC = "/joint_states"
DEFAULT_CONTROL_RATE_HZ = 30.0
# The motion guard's defaults (docs/safety.md). Unset and 0 differ: 0 turns a check off, explicitly.
DEFAULT_MAX_INPUT_AGE_MS = 500.0  # 15 periods at 30 Hz: a stalled driver or network stops motion within 0.5 s
DEFAULT_MODEL_DEADLINE_MS = 1000.0  # a forward call longer than this is a hung model

# Message types the inference node can subscribe to / publish (the ROS node issue implements them).
INPUT_MSG_TYPES = (
    "sensor_msgs/Image",
    "sensor_msgs/CompressedImage",
    "sensor_msgs/JointState",
    "std_msgs/String",
    "geometry_msgs/PointStamped",  # a vector into Observation.extras[key] (e.g. a goal position)
    "std_msgs/Float64MultiArray",
)
OUTPUT_MSG_TYPES = (
    "std_msgs/Float64MultiArray",
    "trajectory_msgs/JointTrajectory",
    "sensor_msgs/JointState",
)


# Modes whose model drives the robot through the inference node (EVALUATION runs it against the sim).
DRIVES_A_ROBOT = (joshua_pb2.AI_INFERENCE, joshua_pb2.EVALUATION)


def _validate_evaluation(config: SystemConfig) -> None:
    sim = config.robot.sim
    missing = [f"robot.sim.{f}" for f in ("episode_task", "reset_service", "episode_topic") if not getattr(sim, f)]
    _require(not missing, f"EVALUATION needs the sim robot's episodes: {', '.join(missing)} unset "
                          "(robot=sim_arm_pick_place sets them)")
    _require(config.run.with_sim, "run.with_sim: EVALUATION drives the simulated robot; it must be true")


def apply_defaults(config: SystemConfig) -> SystemConfig:
    """Fill the values a run needs but a short preset may leave out (in place; returns config)."""
    robot = config.robot
    if not robot.joint_state_topic:
        robot.joint_state_topic = DEFAULT_JOINT_STATE_TOPIC
    if config.operation_mode in DRIVES_A_ROBOT and config.ai.HasField("model"):
        model = config.ai.model
        if not model.output_topic:
            model.output_topic = DEFAULT_OUTPUT_TOPIC
        if not model.output_msg_type:
            model.output_msg_type = DEFAULT_OUTPUT_MSG_TYPE
        if not model.device:
            model.device = "cpu"
        if model.trigger == ModelConfig.TRIGGER_DEFAULT:
            model.trigger = ModelConfig.TIMER
        if model.control_rate_hz == 0:
            model.control_rate_hz = DEFAULT_CONTROL_RATE_HZ
        if not model.HasField("max_input_age_ms"):
            model.max_input_age_ms = DEFAULT_MAX_INPUT_AGE_MS
        if not model.HasField("max_chunk_age_ms"):
            model.max_chunk_age_ms = model.max_input_age_ms
        if not model.HasField("model_deadline_ms"):
            model.model_deadline_ms = DEFAULT_MODEL_DEADLINE_MS
        if not model.HasField("episode_topic"):
            sim = robot.sim
            model.episode_topic = sim.episode_topic if robot.HasField("sim") and sim.episode_task else ""
        if model.action_dim == 0 and len(robot.joints):
            model.action_dim = len(robot.joints)
    if config.operation_mode == joshua_pb2.DATA_COLLECTION:
        apply_data_store_defaults(config)
    apply_training_defaults(config)
    return config


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(message)


def _finite_non_negative(value: float, path: str) -> None:
    _require(math.isfinite(value), f"{path} = {value}: must be a finite number")
    _require(value >= 0, f"{path} = {value}: must be >= 0")


def _validate_robot(robot: joshua_pb2.RobotConfig) -> None:
    seen: set[str] = set()
    for i, joint in enumerate(robot.joints):
        path = f"robot.joints[{i}]"
        _require(bool(joint.name), f"{path}.name is required")
        _require(joint.name not in seen, f"{path}.name {joint.name!r} appears twice; joint names must be unique")
        seen.add(joint.name)
        for bound in ("lower", "upper"):
            value = getattr(joint, bound)
            _require(
                math.isfinite(value),
                f"{path}.{bound} = {value}: must be finite; for a joint without limits set unlimited: true",
            )
        _require(
            joint.lower <= joint.upper,
            f"{path} ({joint.name}): lower {joint.lower} > upper {joint.upper}; lower must be <= upper",
        )
        _finite_non_negative(joint.max_velocity, f"{path}.max_velocity")
        _finite_non_negative(joint.max_effort, f"{path}.max_effort")
    for i, camera in enumerate(robot.cameras):
        path = f"robot.cameras[{i}]"
        _require(bool(camera.name), f"{path}.name is required")
        _require(bool(camera.topic), f"{path}.topic is required ({camera.name})")
        _finite_non_negative(camera.fps, f"{path}.fps")


def _validate_joint_limits(robot: joshua_pb2.RobotConfig) -> None:
    """With enable_control every joint needs position limits, or says explicitly it has none."""
    for i, joint in enumerate(robot.joints):
        path = f"robot.joints[{i}] ({joint.name})"
        has_lower, has_upper = joint.HasField("lower"), joint.HasField("upper")
        if joint.unlimited:
            _require(
                not has_lower and not has_upper,
                f"{path}: unlimited: true with lower/upper set; give the limits or unlimited, not both",
            )
            continue
        missing = [name for name, has in (("lower", has_lower), ("upper", has_upper)) if not has]
        _require(
            not missing,
            f"{path}: {' and '.join(missing)} missing; with ai.model.enable_control: true every joint needs "
            "position limits (lower and upper, rad or m; commands are clipped to them), or "
            "unlimited: true for a continuous joint",
        )


def _validate_topics(model: ModelConfig, robot: joshua_pb2.RobotConfig) -> None:
    """The node must never subscribe to what it publishes: it would act on its own commands."""
    for i, topic in enumerate(model.input_topics):
        _require(
            topic.name != model.output_topic,
            f"ai.model.output_topic {model.output_topic!r} is also ai.model.input_topics[{i}].name: the node "
            "would feed its own commands back as observations; publish on the robot's command topic "
            f"(robot.command_topic{', ' + repr(robot.command_topic) if robot.command_topic else ''})",
        )
    _require(
        not model.episode_topic or model.episode_topic != model.output_topic,
        f"ai.model.episode_topic {model.episode_topic!r} is also ai.model.output_topic: the robot announces "
        "episodes there (std_msgs/String), the node publishes commands",
    )
    _require(
        model.output_topic != robot.joint_state_topic,
        f"ai.model.output_topic {model.output_topic!r} is robot.joint_state_topic: commands would mix with the "
        "robot's measured joint states; publish on the robot's command topic (robot.command_topic)",
    )


def _validate_model(model: ModelConfig, robot: joshua_pb2.RobotConfig) -> None:
    _require(
        model.type != joshua_pb2.UNKNOWN_MODEL or bool(model.target),
        "ai.model.type is required for AI_INFERENCE (e.g. RANDOM_NOISE, SMOL_VLA, PPO_POLICY)",
    )
    _require(model.action_dim > 0, "ai.model.action_dim is required (> 0), or give robot.joints")
    if len(robot.joints):
        _require(
            model.action_dim == len(robot.joints),
            f"ai.model.action_dim = {model.action_dim} but robot.joints has {len(robot.joints)}; "
            "actions are one per robot joint",
        )
    rate = model.control_rate_hz
    _require(math.isfinite(rate) and rate > 0, f"ai.model.control_rate_hz = {rate}: must be > 0 (Hz)")
    _finite_non_negative(model.max_input_age_ms, "ai.model.max_input_age_ms")
    _finite_non_negative(model.max_chunk_age_ms, "ai.model.max_chunk_age_ms")
    _finite_non_negative(model.model_deadline_ms, "ai.model.model_deadline_ms")
    _require(
        model.image_mismatch in ModelConfig.ImageMismatch.values(),
        f"ai.model.image_mismatch {model.image_mismatch}: allowed: REJECT, RESIZE",
    )
    _require(
        model.output_msg_type in OUTPUT_MSG_TYPES,
        f"ai.model.output_msg_type {model.output_msg_type!r} is not supported; allowed: {', '.join(OUTPUT_MSG_TYPES)}",
    )
    names = []
    for i, topic in enumerate(model.input_topics):
        path = f"ai.model.input_topics[{i}]"
        _require(bool(topic.name), f"{path}.name is required")
        _require(
            topic.msg_type in INPUT_MSG_TYPES,
            f"{path}.msg_type {topic.msg_type!r} ({topic.name}) is not supported; allowed: {', '.join(INPUT_MSG_TYPES)}",
        )
        names.append(topic.name)
    _validate_topics(model, robot)
    if model.enable_control:
        _validate_joint_limits(robot)
        if any(j.max_velocity > 0 for j in robot.joints):
            _require(
                "sensor_msgs/JointState" in {t.msg_type for t in model.input_topics},
                "ai.model.input_topics has no sensor_msgs/JointState: with robot.joints[].max_velocity and "
                "enable_control the first command is limited from the measured joint positions; add "
                f"input_topics {{ name: {robot.joint_state_topic!r} msg_type: \"sensor_msgs/JointState\" required: true }}",
            )
    if model.trigger == ModelConfig.ON_MESSAGE:
        _require(bool(model.trigger_topic), "ai.model.trigger_topic is required when trigger is ON_MESSAGE")
        _require(
            model.trigger_topic in names,
            f"ai.model.trigger_topic {model.trigger_topic!r} is not one of ai.model.input_topics: {names}",
        )
    if model.HasField("random_noise"):
        noise = model.random_noise
        _require(
            noise.noise_lower_bound <= noise.noise_upper_bound,
            f"ai.model.random_noise: noise_lower_bound {noise.noise_lower_bound} > "
            f"noise_upper_bound {noise.noise_upper_bound}",
        )


_HOST_PORT = re.compile(r"^(\[[0-9a-fA-F:.]+\]|[^\s:\[\]]+):(\d{1,5})$")


def validate_distributed(dist: joshua_pb2.DistributedConfig, path: str = "ai.training.distributed") -> None:
    """A multi-process run needs a host:port coordinator (or auto_detect) and a process id below
    num_processes."""
    if dist.coordinator_address:
        match = _HOST_PORT.match(dist.coordinator_address)
        _require(match is not None and 0 < int(match.group(2)) < 65536,
                 f"{path}.coordinator_address {dist.coordinator_address!r}: expected host:port "
                 "(e.g. 10.0.0.1:1234), the address of process 0")
    _require(dist.num_processes <= 1 or bool(dist.coordinator_address) or dist.auto_detect,
             f"{path}.coordinator_address is required when {path}.num_processes = {dist.num_processes} "
             f"(host:port of process 0), or set {path}.auto_detect: true on SLURM / Open MPI")
    _require(not dist.coordinator_address or dist.num_processes > 0 or dist.auto_detect,
             f"{path}.num_processes is required with {path}.coordinator_address (the number of processes "
             f"that join), or set {path}.auto_detect: true to take it from the cluster")
    _require(dist.num_processes == 0 or dist.process_id < dist.num_processes,
             f"{path}.process_id = {dist.process_id}: must be < {path}.num_processes = {dist.num_processes} "
             "(ids run 0 .. num_processes-1)")
    _finite_non_negative(dist.initialization_timeout_s, f"{path}.initialization_timeout_s")
    _require(len(set(dist.local_device_ids)) == len(dist.local_device_ids),
             f"{path}.local_device_ids {list(dist.local_device_ids)}: ids must be unique")


LEROBOT_DEVICES = ("auto", "cpu", "cuda", "mps")


def _validate_lerobot_training(training: joshua_pb2.TrainingConfig) -> None:
    """backend=lerobot: what can be checked before the dataset is opened (joshua/train/finetune checks the rest)."""
    settings = training.lerobot
    _require(
        bool(settings.dataset.root),
        "ai.training.lerobot.dataset.root is required: the LeRobot dataset folder, e.g. "
        "`python train.py backend=lerobot dataset.root=outputs/record/<run>/dataset`",
    )
    _require(
        bool(settings.policy.type or settings.policy.path or training.resume),
        "ai.training.lerobot.policy: give policy.type (policy=smolvla|act|diffusion) to train from scratch, "
        "or policy.path to fine-tune a checkpoint",
    )
    overlap = sorted(set(settings.dataset.episodes) & set(settings.dataset.val_episodes))
    _require(
        not overlap,
        f"ai.training.lerobot.dataset: episodes {overlap} are in both episodes and val_episodes",
    )
    _require(
        not settings.rename_map or bool(settings.policy.path or training.resume),
        "ai.training.lerobot.rename_map renames dataset keys to a checkpoint's; a policy trained from scratch "
        "takes the dataset's names (leave rename_map empty or give policy.path)",
    )
    device = settings.device or "auto"
    _require(
        device.split(":")[0] in LEROBOT_DEVICES,
        f"ai.training.lerobot.device {device!r}: expected one of {', '.join(LEROBOT_DEVICES)} (cuda:N for one GPU)",
    )
    _finite_non_negative(settings.learning_rate, "ai.training.lerobot.learning_rate")


def validate(config: SystemConfig) -> SystemConfig:
    """Raise ConfigError naming the first field that is missing or out of range."""
    allowed = [v.name for v in joshua_pb2.OperationMode.DESCRIPTOR.values if v.number != 0]
    if config.operation_mode == joshua_pb2.OPERATION_MODE_UNSPECIFIED:
        raise ConfigError(f"operation_mode is required; allowed: {', '.join(allowed)}")
    if config.operation_mode not in joshua_pb2.OperationMode.values():  # proto3 enums parse any number
        raise ConfigError(f"operation_mode {config.operation_mode} is unknown; allowed: {', '.join(allowed)}")
    _validate_robot(config.robot)
    _finite_non_negative(config.run.duration_s, "run.duration_s")
    if config.operation_mode in DRIVES_A_ROBOT:
        mode = joshua_pb2.OperationMode.Name(config.operation_mode)
        _require(config.ai.HasField("model"), f"ai.model is required for {mode}")
        _validate_model(config.ai.model, config.robot)
    if config.operation_mode == joshua_pb2.EVALUATION:
        _validate_evaluation(config)
    if config.operation_mode == joshua_pb2.DATA_COLLECTION:
        validate_data_store(config)
    validate_training(config)
    if config.operation_mode == joshua_pb2.TRAINING and config.ai.training.HasField("distributed"):
        validate_distributed(config.ai.training.distributed)
    if config.operation_mode == joshua_pb2.TRAINING and config.ai.training.backend == "lerobot":
        _validate_lerobot_training(config.ai.training)
    return config


def finalize(config: SystemConfig) -> SystemConfig:
    return validate(apply_defaults(config))
