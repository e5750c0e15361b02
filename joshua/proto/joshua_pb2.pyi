from google.protobuf import struct_pb2 as _struct_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class OperationMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    OPERATION_MODE_UNSPECIFIED: _ClassVar[OperationMode]
    AI_INFERENCE: _ClassVar[OperationMode]
    TRAINING: _ClassVar[OperationMode]
    DATA_COLLECTION: _ClassVar[OperationMode]
    TELEOPERATION: _ClassVar[OperationMode]
    EVALUATION: _ClassVar[OperationMode]

class ModelType(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    UNKNOWN_MODEL: _ClassVar[ModelType]
    RANDOM_NOISE: _ClassVar[ModelType]
    SMOL_VLA: _ClassVar[ModelType]
    PPO_POLICY: _ClassVar[ModelType]
    ACT: _ClassVar[ModelType]
OPERATION_MODE_UNSPECIFIED: OperationMode
AI_INFERENCE: OperationMode
TRAINING: OperationMode
DATA_COLLECTION: OperationMode
TELEOPERATION: OperationMode
EVALUATION: OperationMode
UNKNOWN_MODEL: ModelType
RANDOM_NOISE: ModelType
SMOL_VLA: ModelType
PPO_POLICY: ModelType
ACT: ModelType

class JointConfig(_message.Message):
    __slots__ = ("name", "lower", "upper", "max_velocity", "max_effort", "default_position", "unlimited")
    NAME_FIELD_NUMBER: _ClassVar[int]
    LOWER_FIELD_NUMBER: _ClassVar[int]
    UPPER_FIELD_NUMBER: _ClassVar[int]
    MAX_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    MAX_EFFORT_FIELD_NUMBER: _ClassVar[int]
    DEFAULT_POSITION_FIELD_NUMBER: _ClassVar[int]
    UNLIMITED_FIELD_NUMBER: _ClassVar[int]
    name: str
    lower: float
    upper: float
    max_velocity: float
    max_effort: float
    default_position: float
    unlimited: bool
    def __init__(self, name: _Optional[str] = ..., lower: _Optional[float] = ..., upper: _Optional[float] = ..., max_velocity: _Optional[float] = ..., max_effort: _Optional[float] = ..., default_position: _Optional[float] = ..., unlimited: _Optional[bool] = ...) -> None: ...

class CameraConfig(_message.Message):
    __slots__ = ("name", "topic", "width", "height", "encoding", "fps")
    NAME_FIELD_NUMBER: _ClassVar[int]
    TOPIC_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    ENCODING_FIELD_NUMBER: _ClassVar[int]
    FPS_FIELD_NUMBER: _ClassVar[int]
    name: str
    topic: str
    width: int
    height: int
    encoding: str
    fps: float
    def __init__(self, name: _Optional[str] = ..., topic: _Optional[str] = ..., width: _Optional[int] = ..., height: _Optional[int] = ..., encoding: _Optional[str] = ..., fps: _Optional[float] = ...) -> None: ...

class RobotConfig(_message.Message):
    __slots__ = ("name", "joints", "cameras", "joint_state_topic", "command_topic", "mjcf", "sim")
    NAME_FIELD_NUMBER: _ClassVar[int]
    JOINTS_FIELD_NUMBER: _ClassVar[int]
    CAMERAS_FIELD_NUMBER: _ClassVar[int]
    JOINT_STATE_TOPIC_FIELD_NUMBER: _ClassVar[int]
    COMMAND_TOPIC_FIELD_NUMBER: _ClassVar[int]
    MJCF_FIELD_NUMBER: _ClassVar[int]
    SIM_FIELD_NUMBER: _ClassVar[int]
    name: str
    joints: _containers.RepeatedCompositeFieldContainer[JointConfig]
    cameras: _containers.RepeatedCompositeFieldContainer[CameraConfig]
    joint_state_topic: str
    command_topic: str
    mjcf: str
    sim: SimConfig
    def __init__(self, name: _Optional[str] = ..., joints: _Optional[_Iterable[_Union[JointConfig, _Mapping]]] = ..., cameras: _Optional[_Iterable[_Union[CameraConfig, _Mapping]]] = ..., joint_state_topic: _Optional[str] = ..., command_topic: _Optional[str] = ..., mjcf: _Optional[str] = ..., sim: _Optional[_Union[SimConfig, _Mapping]] = ...) -> None: ...

class SimConfig(_message.Message):
    __slots__ = ("target_topic", "target_period_s", "target_low", "target_high", "seed", "episode_task", "object_topic", "episode_topic", "reset_service", "episode_s")
    TARGET_TOPIC_FIELD_NUMBER: _ClassVar[int]
    TARGET_PERIOD_S_FIELD_NUMBER: _ClassVar[int]
    TARGET_LOW_FIELD_NUMBER: _ClassVar[int]
    TARGET_HIGH_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    EPISODE_TASK_FIELD_NUMBER: _ClassVar[int]
    OBJECT_TOPIC_FIELD_NUMBER: _ClassVar[int]
    EPISODE_TOPIC_FIELD_NUMBER: _ClassVar[int]
    RESET_SERVICE_FIELD_NUMBER: _ClassVar[int]
    EPISODE_S_FIELD_NUMBER: _ClassVar[int]
    target_topic: str
    target_period_s: float
    target_low: _containers.RepeatedScalarFieldContainer[float]
    target_high: _containers.RepeatedScalarFieldContainer[float]
    seed: int
    episode_task: str
    object_topic: str
    episode_topic: str
    reset_service: str
    episode_s: float
    def __init__(self, target_topic: _Optional[str] = ..., target_period_s: _Optional[float] = ..., target_low: _Optional[_Iterable[float]] = ..., target_high: _Optional[_Iterable[float]] = ..., seed: _Optional[int] = ..., episode_task: _Optional[str] = ..., object_topic: _Optional[str] = ..., episode_topic: _Optional[str] = ..., reset_service: _Optional[str] = ..., episode_s: _Optional[float] = ...) -> None: ...

class QosConfig(_message.Message):
    __slots__ = ("reliability", "durability", "depth")
    class Reliability(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        RELIABILITY_DEFAULT: _ClassVar[QosConfig.Reliability]
        RELIABLE: _ClassVar[QosConfig.Reliability]
        BEST_EFFORT: _ClassVar[QosConfig.Reliability]
    RELIABILITY_DEFAULT: QosConfig.Reliability
    RELIABLE: QosConfig.Reliability
    BEST_EFFORT: QosConfig.Reliability
    class Durability(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        DURABILITY_DEFAULT: _ClassVar[QosConfig.Durability]
        VOLATILE: _ClassVar[QosConfig.Durability]
        TRANSIENT_LOCAL: _ClassVar[QosConfig.Durability]
    DURABILITY_DEFAULT: QosConfig.Durability
    VOLATILE: QosConfig.Durability
    TRANSIENT_LOCAL: QosConfig.Durability
    RELIABILITY_FIELD_NUMBER: _ClassVar[int]
    DURABILITY_FIELD_NUMBER: _ClassVar[int]
    DEPTH_FIELD_NUMBER: _ClassVar[int]
    reliability: QosConfig.Reliability
    durability: QosConfig.Durability
    depth: int
    def __init__(self, reliability: _Optional[_Union[QosConfig.Reliability, str]] = ..., durability: _Optional[_Union[QosConfig.Durability, str]] = ..., depth: _Optional[int] = ...) -> None: ...

class TopicConfig(_message.Message):
    __slots__ = ("name", "msg_type", "qos", "required", "camera", "key")
    NAME_FIELD_NUMBER: _ClassVar[int]
    MSG_TYPE_FIELD_NUMBER: _ClassVar[int]
    QOS_FIELD_NUMBER: _ClassVar[int]
    REQUIRED_FIELD_NUMBER: _ClassVar[int]
    CAMERA_FIELD_NUMBER: _ClassVar[int]
    KEY_FIELD_NUMBER: _ClassVar[int]
    name: str
    msg_type: str
    qos: QosConfig
    required: bool
    camera: str
    key: str
    def __init__(self, name: _Optional[str] = ..., msg_type: _Optional[str] = ..., qos: _Optional[_Union[QosConfig, _Mapping]] = ..., required: _Optional[bool] = ..., camera: _Optional[str] = ..., key: _Optional[str] = ...) -> None: ...

class RandomNoiseParams(_message.Message):
    __slots__ = ("noise_lower_bound", "noise_upper_bound")
    NOISE_LOWER_BOUND_FIELD_NUMBER: _ClassVar[int]
    NOISE_UPPER_BOUND_FIELD_NUMBER: _ClassVar[int]
    noise_lower_bound: float
    noise_upper_bound: float
    def __init__(self, noise_lower_bound: _Optional[float] = ..., noise_upper_bound: _Optional[float] = ...) -> None: ...

class SmolVLAParams(_message.Message):
    __slots__ = ("camera_map", "num_steps", "compile", "dtype", "sampler", "eager", "robot_type")
    class CameraMapEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    CAMERA_MAP_FIELD_NUMBER: _ClassVar[int]
    NUM_STEPS_FIELD_NUMBER: _ClassVar[int]
    COMPILE_FIELD_NUMBER: _ClassVar[int]
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    SAMPLER_FIELD_NUMBER: _ClassVar[int]
    EAGER_FIELD_NUMBER: _ClassVar[int]
    ROBOT_TYPE_FIELD_NUMBER: _ClassVar[int]
    camera_map: _containers.ScalarMap[str, str]
    num_steps: int
    compile: bool
    dtype: str
    sampler: str
    eager: bool
    robot_type: str
    def __init__(self, camera_map: _Optional[_Mapping[str, str]] = ..., num_steps: _Optional[int] = ..., compile: _Optional[bool] = ..., dtype: _Optional[str] = ..., sampler: _Optional[str] = ..., eager: _Optional[bool] = ..., robot_type: _Optional[str] = ...) -> None: ...

class PPOPolicyParams(_message.Message):
    __slots__ = ("deterministic",)
    DETERMINISTIC_FIELD_NUMBER: _ClassVar[int]
    deterministic: bool
    def __init__(self, deterministic: _Optional[bool] = ...) -> None: ...

class ModelConfig(_message.Message):
    __slots__ = ("type", "target", "checkpoint", "input_topics", "output_topic", "output_msg_type", "output_qos", "device", "action_dim", "seed", "trigger", "trigger_topic", "control_rate_hz", "max_input_age_ms", "enable_control", "max_chunk_age_ms", "model_deadline_ms", "image_mismatch", "episode_topic", "random_noise", "smolvla", "ppo_policy", "custom_params")
    class Trigger(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        TRIGGER_DEFAULT: _ClassVar[ModelConfig.Trigger]
        TIMER: _ClassVar[ModelConfig.Trigger]
        ON_MESSAGE: _ClassVar[ModelConfig.Trigger]
    TRIGGER_DEFAULT: ModelConfig.Trigger
    TIMER: ModelConfig.Trigger
    ON_MESSAGE: ModelConfig.Trigger
    class ImageMismatch(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        IMAGE_MISMATCH_DEFAULT: _ClassVar[ModelConfig.ImageMismatch]
        REJECT: _ClassVar[ModelConfig.ImageMismatch]
        RESIZE: _ClassVar[ModelConfig.ImageMismatch]
    IMAGE_MISMATCH_DEFAULT: ModelConfig.ImageMismatch
    REJECT: ModelConfig.ImageMismatch
    RESIZE: ModelConfig.ImageMismatch
    TYPE_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    CHECKPOINT_FIELD_NUMBER: _ClassVar[int]
    INPUT_TOPICS_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_TOPIC_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_MSG_TYPE_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_QOS_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    ACTION_DIM_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    TRIGGER_FIELD_NUMBER: _ClassVar[int]
    TRIGGER_TOPIC_FIELD_NUMBER: _ClassVar[int]
    CONTROL_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    MAX_INPUT_AGE_MS_FIELD_NUMBER: _ClassVar[int]
    ENABLE_CONTROL_FIELD_NUMBER: _ClassVar[int]
    MAX_CHUNK_AGE_MS_FIELD_NUMBER: _ClassVar[int]
    MODEL_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    IMAGE_MISMATCH_FIELD_NUMBER: _ClassVar[int]
    EPISODE_TOPIC_FIELD_NUMBER: _ClassVar[int]
    RANDOM_NOISE_FIELD_NUMBER: _ClassVar[int]
    SMOLVLA_FIELD_NUMBER: _ClassVar[int]
    PPO_POLICY_FIELD_NUMBER: _ClassVar[int]
    CUSTOM_PARAMS_FIELD_NUMBER: _ClassVar[int]
    type: ModelType
    target: str
    checkpoint: str
    input_topics: _containers.RepeatedCompositeFieldContainer[TopicConfig]
    output_topic: str
    output_msg_type: str
    output_qos: QosConfig
    device: str
    action_dim: int
    seed: int
    trigger: ModelConfig.Trigger
    trigger_topic: str
    control_rate_hz: float
    max_input_age_ms: float
    enable_control: bool
    max_chunk_age_ms: float
    model_deadline_ms: float
    image_mismatch: ModelConfig.ImageMismatch
    episode_topic: str
    random_noise: RandomNoiseParams
    smolvla: SmolVLAParams
    ppo_policy: PPOPolicyParams
    custom_params: _struct_pb2.Struct
    def __init__(self, type: _Optional[_Union[ModelType, str]] = ..., target: _Optional[str] = ..., checkpoint: _Optional[str] = ..., input_topics: _Optional[_Iterable[_Union[TopicConfig, _Mapping]]] = ..., output_topic: _Optional[str] = ..., output_msg_type: _Optional[str] = ..., output_qos: _Optional[_Union[QosConfig, _Mapping]] = ..., device: _Optional[str] = ..., action_dim: _Optional[int] = ..., seed: _Optional[int] = ..., trigger: _Optional[_Union[ModelConfig.Trigger, str]] = ..., trigger_topic: _Optional[str] = ..., control_rate_hz: _Optional[float] = ..., max_input_age_ms: _Optional[float] = ..., enable_control: _Optional[bool] = ..., max_chunk_age_ms: _Optional[float] = ..., model_deadline_ms: _Optional[float] = ..., image_mismatch: _Optional[_Union[ModelConfig.ImageMismatch, str]] = ..., episode_topic: _Optional[str] = ..., random_noise: _Optional[_Union[RandomNoiseParams, _Mapping]] = ..., smolvla: _Optional[_Union[SmolVLAParams, _Mapping]] = ..., ppo_policy: _Optional[_Union[PPOPolicyParams, _Mapping]] = ..., custom_params: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ...) -> None: ...

class TermConfig(_message.Message):
    __slots__ = ("name", "weight", "params")
    NAME_FIELD_NUMBER: _ClassVar[int]
    WEIGHT_FIELD_NUMBER: _ClassVar[int]
    PARAMS_FIELD_NUMBER: _ClassVar[int]
    name: str
    weight: float
    params: _struct_pb2.Struct
    def __init__(self, name: _Optional[str] = ..., weight: _Optional[float] = ..., params: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ...) -> None: ...

class TaskConfig(_message.Message):
    __slots__ = ("name", "mjcf", "observations", "rewards", "terminations", "resets", "control_dt", "physics_substeps", "episode_length", "solver", "auto_reset", "params")
    NAME_FIELD_NUMBER: _ClassVar[int]
    MJCF_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    REWARDS_FIELD_NUMBER: _ClassVar[int]
    TERMINATIONS_FIELD_NUMBER: _ClassVar[int]
    RESETS_FIELD_NUMBER: _ClassVar[int]
    CONTROL_DT_FIELD_NUMBER: _ClassVar[int]
    PHYSICS_SUBSTEPS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_LENGTH_FIELD_NUMBER: _ClassVar[int]
    SOLVER_FIELD_NUMBER: _ClassVar[int]
    AUTO_RESET_FIELD_NUMBER: _ClassVar[int]
    PARAMS_FIELD_NUMBER: _ClassVar[int]
    name: str
    mjcf: str
    observations: _containers.RepeatedCompositeFieldContainer[TermConfig]
    rewards: _containers.RepeatedCompositeFieldContainer[TermConfig]
    terminations: _containers.RepeatedCompositeFieldContainer[TermConfig]
    resets: _containers.RepeatedCompositeFieldContainer[TermConfig]
    control_dt: float
    physics_substeps: int
    episode_length: int
    solver: _struct_pb2.Struct
    auto_reset: str
    params: _struct_pb2.Struct
    def __init__(self, name: _Optional[str] = ..., mjcf: _Optional[str] = ..., observations: _Optional[_Iterable[_Union[TermConfig, _Mapping]]] = ..., rewards: _Optional[_Iterable[_Union[TermConfig, _Mapping]]] = ..., terminations: _Optional[_Iterable[_Union[TermConfig, _Mapping]]] = ..., resets: _Optional[_Iterable[_Union[TermConfig, _Mapping]]] = ..., control_dt: _Optional[float] = ..., physics_substeps: _Optional[int] = ..., episode_length: _Optional[int] = ..., solver: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ..., auto_reset: _Optional[str] = ..., params: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ...) -> None: ...

class PPOConfig(_message.Message):
    __slots__ = ("num_envs", "total_timesteps", "num_steps", "learning_rate", "anneal_lr", "gamma", "gae_lambda", "update_epochs", "num_minibatches", "clip_coef", "clip_vloss", "ent_coef", "vf_coef", "max_grad_norm", "norm_adv", "normalize_observations", "reward_scale", "hidden_sizes", "activation", "target_kl", "init_log_std", "shared_backbone", "eval_envs", "lr_schedule", "desired_kl", "min_learning_rate", "max_learning_rate", "norm_adv_batch", "adam_eps", "segment_length", "obs_clip", "scheme")
    NUM_ENVS_FIELD_NUMBER: _ClassVar[int]
    TOTAL_TIMESTEPS_FIELD_NUMBER: _ClassVar[int]
    NUM_STEPS_FIELD_NUMBER: _ClassVar[int]
    LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    ANNEAL_LR_FIELD_NUMBER: _ClassVar[int]
    GAMMA_FIELD_NUMBER: _ClassVar[int]
    GAE_LAMBDA_FIELD_NUMBER: _ClassVar[int]
    UPDATE_EPOCHS_FIELD_NUMBER: _ClassVar[int]
    NUM_MINIBATCHES_FIELD_NUMBER: _ClassVar[int]
    CLIP_COEF_FIELD_NUMBER: _ClassVar[int]
    CLIP_VLOSS_FIELD_NUMBER: _ClassVar[int]
    ENT_COEF_FIELD_NUMBER: _ClassVar[int]
    VF_COEF_FIELD_NUMBER: _ClassVar[int]
    MAX_GRAD_NORM_FIELD_NUMBER: _ClassVar[int]
    NORM_ADV_FIELD_NUMBER: _ClassVar[int]
    NORMALIZE_OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    REWARD_SCALE_FIELD_NUMBER: _ClassVar[int]
    HIDDEN_SIZES_FIELD_NUMBER: _ClassVar[int]
    ACTIVATION_FIELD_NUMBER: _ClassVar[int]
    TARGET_KL_FIELD_NUMBER: _ClassVar[int]
    INIT_LOG_STD_FIELD_NUMBER: _ClassVar[int]
    SHARED_BACKBONE_FIELD_NUMBER: _ClassVar[int]
    EVAL_ENVS_FIELD_NUMBER: _ClassVar[int]
    LR_SCHEDULE_FIELD_NUMBER: _ClassVar[int]
    DESIRED_KL_FIELD_NUMBER: _ClassVar[int]
    MIN_LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    MAX_LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    NORM_ADV_BATCH_FIELD_NUMBER: _ClassVar[int]
    ADAM_EPS_FIELD_NUMBER: _ClassVar[int]
    SEGMENT_LENGTH_FIELD_NUMBER: _ClassVar[int]
    OBS_CLIP_FIELD_NUMBER: _ClassVar[int]
    SCHEME_FIELD_NUMBER: _ClassVar[int]
    num_envs: int
    total_timesteps: int
    num_steps: int
    learning_rate: float
    anneal_lr: bool
    gamma: float
    gae_lambda: float
    update_epochs: int
    num_minibatches: int
    clip_coef: float
    clip_vloss: bool
    ent_coef: float
    vf_coef: float
    max_grad_norm: float
    norm_adv: bool
    normalize_observations: bool
    reward_scale: float
    hidden_sizes: _containers.RepeatedScalarFieldContainer[int]
    activation: str
    target_kl: float
    init_log_std: float
    shared_backbone: bool
    eval_envs: int
    lr_schedule: str
    desired_kl: float
    min_learning_rate: float
    max_learning_rate: float
    norm_adv_batch: bool
    adam_eps: float
    segment_length: int
    obs_clip: float
    scheme: str
    def __init__(self, num_envs: _Optional[int] = ..., total_timesteps: _Optional[int] = ..., num_steps: _Optional[int] = ..., learning_rate: _Optional[float] = ..., anneal_lr: _Optional[bool] = ..., gamma: _Optional[float] = ..., gae_lambda: _Optional[float] = ..., update_epochs: _Optional[int] = ..., num_minibatches: _Optional[int] = ..., clip_coef: _Optional[float] = ..., clip_vloss: _Optional[bool] = ..., ent_coef: _Optional[float] = ..., vf_coef: _Optional[float] = ..., max_grad_norm: _Optional[float] = ..., norm_adv: _Optional[bool] = ..., normalize_observations: _Optional[bool] = ..., reward_scale: _Optional[float] = ..., hidden_sizes: _Optional[_Iterable[int]] = ..., activation: _Optional[str] = ..., target_kl: _Optional[float] = ..., init_log_std: _Optional[float] = ..., shared_backbone: _Optional[bool] = ..., eval_envs: _Optional[int] = ..., lr_schedule: _Optional[str] = ..., desired_kl: _Optional[float] = ..., min_learning_rate: _Optional[float] = ..., max_learning_rate: _Optional[float] = ..., norm_adv_batch: _Optional[bool] = ..., adam_eps: _Optional[float] = ..., segment_length: _Optional[int] = ..., obs_clip: _Optional[float] = ..., scheme: _Optional[str] = ...) -> None: ...

class TrainingConfig(_message.Message):
    __slots__ = ("backend", "task", "ppo", "seed", "output_dir", "resume", "save_interval", "log_interval", "video_interval", "viewer", "distributed", "lerobot", "max_seconds", "video_steps")
    BACKEND_FIELD_NUMBER: _ClassVar[int]
    TASK_FIELD_NUMBER: _ClassVar[int]
    PPO_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_DIR_FIELD_NUMBER: _ClassVar[int]
    RESUME_FIELD_NUMBER: _ClassVar[int]
    SAVE_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    LOG_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    VIDEO_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    VIEWER_FIELD_NUMBER: _ClassVar[int]
    DISTRIBUTED_FIELD_NUMBER: _ClassVar[int]
    LEROBOT_FIELD_NUMBER: _ClassVar[int]
    MAX_SECONDS_FIELD_NUMBER: _ClassVar[int]
    VIDEO_STEPS_FIELD_NUMBER: _ClassVar[int]
    backend: str
    task: TaskConfig
    ppo: PPOConfig
    seed: int
    output_dir: str
    resume: str
    save_interval: int
    log_interval: int
    video_interval: int
    viewer: str
    distributed: DistributedConfig
    lerobot: LeRobotTrainingConfig
    max_seconds: float
    video_steps: int
    def __init__(self, backend: _Optional[str] = ..., task: _Optional[_Union[TaskConfig, _Mapping]] = ..., ppo: _Optional[_Union[PPOConfig, _Mapping]] = ..., seed: _Optional[int] = ..., output_dir: _Optional[str] = ..., resume: _Optional[str] = ..., save_interval: _Optional[int] = ..., log_interval: _Optional[int] = ..., video_interval: _Optional[int] = ..., viewer: _Optional[str] = ..., distributed: _Optional[_Union[DistributedConfig, _Mapping]] = ..., lerobot: _Optional[_Union[LeRobotTrainingConfig, _Mapping]] = ..., max_seconds: _Optional[float] = ..., video_steps: _Optional[int] = ...) -> None: ...

class LeRobotTrainingConfig(_message.Message):
    __slots__ = ("policy", "dataset", "steps", "batch_size", "num_workers", "log_interval", "save_interval", "eval_interval", "eval_batches", "learning_rate", "device", "amp", "rename_map")
    class Policy(_message.Message):
        __slots__ = ("type", "path", "overrides")
        TYPE_FIELD_NUMBER: _ClassVar[int]
        PATH_FIELD_NUMBER: _ClassVar[int]
        OVERRIDES_FIELD_NUMBER: _ClassVar[int]
        type: str
        path: str
        overrides: _struct_pb2.Struct
        def __init__(self, type: _Optional[str] = ..., path: _Optional[str] = ..., overrides: _Optional[_Union[_struct_pb2.Struct, _Mapping]] = ...) -> None: ...
    class Dataset(_message.Message):
        __slots__ = ("root", "repo_id", "episodes", "val_episodes", "video_backend")
        ROOT_FIELD_NUMBER: _ClassVar[int]
        REPO_ID_FIELD_NUMBER: _ClassVar[int]
        EPISODES_FIELD_NUMBER: _ClassVar[int]
        VAL_EPISODES_FIELD_NUMBER: _ClassVar[int]
        VIDEO_BACKEND_FIELD_NUMBER: _ClassVar[int]
        root: str
        repo_id: str
        episodes: _containers.RepeatedScalarFieldContainer[int]
        val_episodes: _containers.RepeatedScalarFieldContainer[int]
        video_backend: str
        def __init__(self, root: _Optional[str] = ..., repo_id: _Optional[str] = ..., episodes: _Optional[_Iterable[int]] = ..., val_episodes: _Optional[_Iterable[int]] = ..., video_backend: _Optional[str] = ...) -> None: ...
    class RenameMapEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    POLICY_FIELD_NUMBER: _ClassVar[int]
    DATASET_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    BATCH_SIZE_FIELD_NUMBER: _ClassVar[int]
    NUM_WORKERS_FIELD_NUMBER: _ClassVar[int]
    LOG_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    SAVE_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    EVAL_INTERVAL_FIELD_NUMBER: _ClassVar[int]
    EVAL_BATCHES_FIELD_NUMBER: _ClassVar[int]
    LEARNING_RATE_FIELD_NUMBER: _ClassVar[int]
    DEVICE_FIELD_NUMBER: _ClassVar[int]
    AMP_FIELD_NUMBER: _ClassVar[int]
    RENAME_MAP_FIELD_NUMBER: _ClassVar[int]
    policy: LeRobotTrainingConfig.Policy
    dataset: LeRobotTrainingConfig.Dataset
    steps: int
    batch_size: int
    num_workers: int
    log_interval: int
    save_interval: int
    eval_interval: int
    eval_batches: int
    learning_rate: float
    device: str
    amp: bool
    rename_map: _containers.ScalarMap[str, str]
    def __init__(self, policy: _Optional[_Union[LeRobotTrainingConfig.Policy, _Mapping]] = ..., dataset: _Optional[_Union[LeRobotTrainingConfig.Dataset, _Mapping]] = ..., steps: _Optional[int] = ..., batch_size: _Optional[int] = ..., num_workers: _Optional[int] = ..., log_interval: _Optional[int] = ..., save_interval: _Optional[int] = ..., eval_interval: _Optional[int] = ..., eval_batches: _Optional[int] = ..., learning_rate: _Optional[float] = ..., device: _Optional[str] = ..., amp: _Optional[bool] = ..., rename_map: _Optional[_Mapping[str, str]] = ...) -> None: ...

class DistributedConfig(_message.Message):
    __slots__ = ("coordinator_address", "num_processes", "process_id", "local_device_ids", "initialization_timeout_s", "auto_detect")
    COORDINATOR_ADDRESS_FIELD_NUMBER: _ClassVar[int]
    NUM_PROCESSES_FIELD_NUMBER: _ClassVar[int]
    PROCESS_ID_FIELD_NUMBER: _ClassVar[int]
    LOCAL_DEVICE_IDS_FIELD_NUMBER: _ClassVar[int]
    INITIALIZATION_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    AUTO_DETECT_FIELD_NUMBER: _ClassVar[int]
    coordinator_address: str
    num_processes: int
    process_id: int
    local_device_ids: _containers.RepeatedScalarFieldContainer[int]
    initialization_timeout_s: float
    auto_detect: bool
    def __init__(self, coordinator_address: _Optional[str] = ..., num_processes: _Optional[int] = ..., process_id: _Optional[int] = ..., local_device_ids: _Optional[_Iterable[int]] = ..., initialization_timeout_s: _Optional[float] = ..., auto_detect: _Optional[bool] = ...) -> None: ...

class TrackingConfig(_message.Message):
    __slots__ = ("backend", "uri", "experiment", "run_name", "tags")
    class TagsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    BACKEND_FIELD_NUMBER: _ClassVar[int]
    URI_FIELD_NUMBER: _ClassVar[int]
    EXPERIMENT_FIELD_NUMBER: _ClassVar[int]
    RUN_NAME_FIELD_NUMBER: _ClassVar[int]
    TAGS_FIELD_NUMBER: _ClassVar[int]
    backend: str
    uri: str
    experiment: str
    run_name: str
    tags: _containers.ScalarMap[str, str]
    def __init__(self, backend: _Optional[str] = ..., uri: _Optional[str] = ..., experiment: _Optional[str] = ..., run_name: _Optional[str] = ..., tags: _Optional[_Mapping[str, str]] = ...) -> None: ...

class DataStoreConfig(_message.Message):
    __slots__ = ("base_path", "format", "episode_index", "metadata", "storage", "repo_id", "fps", "episode_time_s", "num_episodes", "reset_time_s", "auto_start", "control_topic", "teleop", "video_codec", "use_images", "max_input_age_ms", "upload_retries", "max_frame_gap_s", "frame_gap_policy", "on_interrupt", "episode_info_topic", "discard_failed", "reset_service", "reset_timeout_s", "environment_state")
    class Format(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        FORMAT_UNSPECIFIED: _ClassVar[DataStoreConfig.Format]
        LEROBOT: _ClassVar[DataStoreConfig.Format]
        HUGGINGFACE: _ClassVar[DataStoreConfig.Format]
        PARQUET: _ClassVar[DataStoreConfig.Format]
        CSV: _ClassVar[DataStoreConfig.Format]
        JSONL: _ClassVar[DataStoreConfig.Format]
    FORMAT_UNSPECIFIED: DataStoreConfig.Format
    LEROBOT: DataStoreConfig.Format
    HUGGINGFACE: DataStoreConfig.Format
    PARQUET: DataStoreConfig.Format
    CSV: DataStoreConfig.Format
    JSONL: DataStoreConfig.Format
    class Storage(_message.Message):
        __slots__ = ("type", "url", "options")
        class Type(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
            __slots__ = ()
            TYPE_UNSPECIFIED: _ClassVar[DataStoreConfig.Storage.Type]
            LOCAL: _ClassVar[DataStoreConfig.Storage.Type]
            CLOUD: _ClassVar[DataStoreConfig.Storage.Type]
        TYPE_UNSPECIFIED: DataStoreConfig.Storage.Type
        LOCAL: DataStoreConfig.Storage.Type
        CLOUD: DataStoreConfig.Storage.Type
        class OptionsEntry(_message.Message):
            __slots__ = ("key", "value")
            KEY_FIELD_NUMBER: _ClassVar[int]
            VALUE_FIELD_NUMBER: _ClassVar[int]
            key: str
            value: str
            def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
        TYPE_FIELD_NUMBER: _ClassVar[int]
        URL_FIELD_NUMBER: _ClassVar[int]
        OPTIONS_FIELD_NUMBER: _ClassVar[int]
        type: DataStoreConfig.Storage.Type
        url: str
        options: _containers.ScalarMap[str, str]
        def __init__(self, type: _Optional[_Union[DataStoreConfig.Storage.Type, str]] = ..., url: _Optional[str] = ..., options: _Optional[_Mapping[str, str]] = ...) -> None: ...
    class MetadataEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    BASE_PATH_FIELD_NUMBER: _ClassVar[int]
    FORMAT_FIELD_NUMBER: _ClassVar[int]
    EPISODE_INDEX_FIELD_NUMBER: _ClassVar[int]
    METADATA_FIELD_NUMBER: _ClassVar[int]
    STORAGE_FIELD_NUMBER: _ClassVar[int]
    REPO_ID_FIELD_NUMBER: _ClassVar[int]
    FPS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_TIME_S_FIELD_NUMBER: _ClassVar[int]
    NUM_EPISODES_FIELD_NUMBER: _ClassVar[int]
    RESET_TIME_S_FIELD_NUMBER: _ClassVar[int]
    AUTO_START_FIELD_NUMBER: _ClassVar[int]
    CONTROL_TOPIC_FIELD_NUMBER: _ClassVar[int]
    TELEOP_FIELD_NUMBER: _ClassVar[int]
    VIDEO_CODEC_FIELD_NUMBER: _ClassVar[int]
    USE_IMAGES_FIELD_NUMBER: _ClassVar[int]
    MAX_INPUT_AGE_MS_FIELD_NUMBER: _ClassVar[int]
    UPLOAD_RETRIES_FIELD_NUMBER: _ClassVar[int]
    MAX_FRAME_GAP_S_FIELD_NUMBER: _ClassVar[int]
    FRAME_GAP_POLICY_FIELD_NUMBER: _ClassVar[int]
    ON_INTERRUPT_FIELD_NUMBER: _ClassVar[int]
    EPISODE_INFO_TOPIC_FIELD_NUMBER: _ClassVar[int]
    DISCARD_FAILED_FIELD_NUMBER: _ClassVar[int]
    RESET_SERVICE_FIELD_NUMBER: _ClassVar[int]
    RESET_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    ENVIRONMENT_STATE_FIELD_NUMBER: _ClassVar[int]
    base_path: str
    format: DataStoreConfig.Format
    episode_index: bool
    metadata: _containers.ScalarMap[str, str]
    storage: DataStoreConfig.Storage
    repo_id: str
    fps: float
    episode_time_s: float
    num_episodes: int
    reset_time_s: float
    auto_start: bool
    control_topic: str
    teleop: str
    video_codec: str
    use_images: bool
    max_input_age_ms: float
    upload_retries: int
    max_frame_gap_s: float
    frame_gap_policy: str
    on_interrupt: str
    episode_info_topic: str
    discard_failed: bool
    reset_service: str
    reset_timeout_s: float
    environment_state: _containers.RepeatedCompositeFieldContainer[EnvironmentStateSource]
    def __init__(self, base_path: _Optional[str] = ..., format: _Optional[_Union[DataStoreConfig.Format, str]] = ..., episode_index: _Optional[bool] = ..., metadata: _Optional[_Mapping[str, str]] = ..., storage: _Optional[_Union[DataStoreConfig.Storage, _Mapping]] = ..., repo_id: _Optional[str] = ..., fps: _Optional[float] = ..., episode_time_s: _Optional[float] = ..., num_episodes: _Optional[int] = ..., reset_time_s: _Optional[float] = ..., auto_start: _Optional[bool] = ..., control_topic: _Optional[str] = ..., teleop: _Optional[str] = ..., video_codec: _Optional[str] = ..., use_images: _Optional[bool] = ..., max_input_age_ms: _Optional[float] = ..., upload_retries: _Optional[int] = ..., max_frame_gap_s: _Optional[float] = ..., frame_gap_policy: _Optional[str] = ..., on_interrupt: _Optional[str] = ..., episode_info_topic: _Optional[str] = ..., discard_failed: _Optional[bool] = ..., reset_service: _Optional[str] = ..., reset_timeout_s: _Optional[float] = ..., environment_state: _Optional[_Iterable[_Union[EnvironmentStateSource, _Mapping]]] = ...) -> None: ...

class EnvironmentStateSource(_message.Message):
    __slots__ = ("topic", "msg_type", "names")
    TOPIC_FIELD_NUMBER: _ClassVar[int]
    MSG_TYPE_FIELD_NUMBER: _ClassVar[int]
    NAMES_FIELD_NUMBER: _ClassVar[int]
    topic: str
    msg_type: str
    names: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, topic: _Optional[str] = ..., msg_type: _Optional[str] = ..., names: _Optional[_Iterable[str]] = ...) -> None: ...

class EvaluationConfig(_message.Message):
    __slots__ = ("episodes", "seed", "videos", "ready_timeout_s")
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    VIDEOS_FIELD_NUMBER: _ClassVar[int]
    READY_TIMEOUT_S_FIELD_NUMBER: _ClassVar[int]
    episodes: int
    seed: int
    videos: int
    ready_timeout_s: float
    def __init__(self, episodes: _Optional[int] = ..., seed: _Optional[int] = ..., videos: _Optional[int] = ..., ready_timeout_s: _Optional[float] = ...) -> None: ...

class AIConfig(_message.Message):
    __slots__ = ("model", "training", "data_store", "tracking", "evaluation")
    MODEL_FIELD_NUMBER: _ClassVar[int]
    TRAINING_FIELD_NUMBER: _ClassVar[int]
    DATA_STORE_FIELD_NUMBER: _ClassVar[int]
    TRACKING_FIELD_NUMBER: _ClassVar[int]
    EVALUATION_FIELD_NUMBER: _ClassVar[int]
    model: ModelConfig
    training: TrainingConfig
    data_store: DataStoreConfig
    tracking: TrackingConfig
    evaluation: EvaluationConfig
    def __init__(self, model: _Optional[_Union[ModelConfig, _Mapping]] = ..., training: _Optional[_Union[TrainingConfig, _Mapping]] = ..., data_store: _Optional[_Union[DataStoreConfig, _Mapping]] = ..., tracking: _Optional[_Union[TrackingConfig, _Mapping]] = ..., evaluation: _Optional[_Union[EvaluationConfig, _Mapping]] = ...) -> None: ...

class RunConfig(_message.Message):
    __slots__ = ("name", "output_dir", "duration_s", "dry_run", "max_cycles", "with_sim", "log_level")
    NAME_FIELD_NUMBER: _ClassVar[int]
    OUTPUT_DIR_FIELD_NUMBER: _ClassVar[int]
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    DRY_RUN_FIELD_NUMBER: _ClassVar[int]
    MAX_CYCLES_FIELD_NUMBER: _ClassVar[int]
    WITH_SIM_FIELD_NUMBER: _ClassVar[int]
    LOG_LEVEL_FIELD_NUMBER: _ClassVar[int]
    name: str
    output_dir: str
    duration_s: float
    dry_run: bool
    max_cycles: int
    with_sim: bool
    log_level: str
    def __init__(self, name: _Optional[str] = ..., output_dir: _Optional[str] = ..., duration_s: _Optional[float] = ..., dry_run: _Optional[bool] = ..., max_cycles: _Optional[int] = ..., with_sim: _Optional[bool] = ..., log_level: _Optional[str] = ...) -> None: ...

class SystemConfig(_message.Message):
    __slots__ = ("operation_mode", "robot", "ai", "run")
    OPERATION_MODE_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    AI_FIELD_NUMBER: _ClassVar[int]
    RUN_FIELD_NUMBER: _ClassVar[int]
    operation_mode: OperationMode
    robot: RobotConfig
    ai: AIConfig
    run: RunConfig
    def __init__(self, operation_mode: _Optional[_Union[OperationMode, str]] = ..., robot: _Optional[_Union[RobotConfig, _Mapping]] = ..., ai: _Optional[_Union[AIConfig, _Mapping]] = ..., run: _Optional[_Union[RunConfig, _Mapping]] = ...) -> None: ...
