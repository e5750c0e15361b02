"""PPO_POLICY: a policy trained by `train.py` (MJX PPO) deployed as a JOSHUA model.

It loads a checkpoint folder (or the run dir holding `checkpoints/`): `metadata.json` says how the
observation was built (term layout), how actions map to joint commands and what the network is;
`state.msgpack` holds the weights and the observation normaliser. Inference runs training's own
network, normaliser and action map (`joshua.models.ppo_deploy`), jitted with JAX on the CPU by
default (`ai.model.device`) and compiled at load.

The observation is rebuilt term by term from the ROS inputs; `OBSERVATION_SOURCES` below is the
one table saying where each term's value comes from on the robot. Terms that need forward
kinematics (end_effector_pos, relative_position) are computed with MuJoCo on the task's MJCF from
the measured joint positions; the target comes from `Observation.extras["target_position"]`, the
box from `Observation.extras["object_pose"]`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import numpy as np

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.registry import ModelRegistry, ModelType

log = logging.getLogger(__name__)


def _extra(obs: Observation, key: str, size: int) -> np.ndarray:
    """`Observation.extras[key]` (an input topic with that `key`), or under the name without
    "_position" ("target"), checked for its size."""
    for name in (key, key.replace("_position", "")):
        if name in obs.extras:
            value = np.asarray(obs.extras[name], dtype=np.float64).ravel()
            if value.size != size:
                raise ValueError(f"PPO_POLICY: Observation.extras[{name!r}] has {value.size} values, expected {size}")
            return value
    raise ValueError(f"PPO_POLICY: the policy observes {key!r}; put it in Observation.extras[{key!r}]")


# A term's deploy-time source: (builder, observation, measured joint positions in the policy's
# joint order, the term's params) → its values.
Source = Callable[["ObservationBuilder", Observation, np.ndarray, dict[str, Any]], np.ndarray]

# Where each observation term of joshua/envs/terms/observations.py comes from on the robot. A term
# not listed here is read from Observation.extras under its own name (an input topic whose `key`
# is the term's name), with the size the checkpoint's layout gives it.
OBSERVATION_SOURCES: dict[str, Source] = {
    # /joint_states (a state without velocities counts as at rest)
    "joint_positions": lambda b, obs, q, p: q,
    "joint_velocities": lambda b, obs, q, p: float(p.get("scale", 1.0)) * b.joints(
        obs, obs.joint_velocities if np.size(obs.joint_velocities) else np.zeros(len(q))),
    # the goal marker's topic (the sim robot's /target_position)
    "target_position": lambda b, obs, q, p: _extra(obs, "target_position", 3),
    # the box's pose topic (the sim robot's /object_pose): position, then quaternion
    "object_pose": lambda b, obs, q, p: _extra(obs, "object_pose", 7),
    # forward kinematics of the measured joints
    "end_effector_pos": lambda b, obs, q, p: b.point("end_effector", obs, q),
    # b − a of two points, each as `ObservationBuilder.point` finds it
    "relative_position": lambda b, obs, q, p: (b.point(p.get("b", "target"), obs, q)
                                               - b.point(p.get("a", "end_effector"), obs, q)),
}

# Where a named point (of relative_position, end_effector_pos) comes from; any other name is an
# Observation.extras entry of that name, else a site or body of the task's MJCF placed by forward
# kinematics of the measured joints.
POINT_SOURCES: dict[str, Callable[[Observation], np.ndarray | None]] = {
    "target": lambda obs: _extra(obs, "target_position", 3),
    "object": lambda obs: _extra(obs, "object_pose", 7)[:3] if "object_pose" in obs.extras else None,
}


class ObservationBuilder:
    """Rebuilds the training observation from an Observation, term by term (metadata layout)."""

    def __init__(self, metadata: dict[str, Any]):
        self.layout = metadata["observation_layout"]
        self.joint_names = list(metadata["joint_names"])
        self.size = int(metadata["observation_size"])
        self._mj = None
        task = metadata.get("config", {}).get("ai", {}).get("training", {}).get("task", {})
        self.mjcf = task.get("mjcf")
        unknown = [t["name"] for t in self.layout if t["name"] not in OBSERVATION_SOURCES]
        if unknown:
            log.info("PPO_POLICY: observation terms %s come from Observation.extras under their names", unknown)

    def _kinematics(self, joint_positions: np.ndarray):
        import mujoco

        if self._mj is None:
            from joshua.envs.core import load_model

            model = load_model(self.mjcf, {}, None)
            key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
            data = mujoco.MjData(model)
            if key >= 0:
                mujoco.mj_resetDataKeyframe(model, data, key)
            adr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in self.joint_names]
            self._mj = (model, data, np.asarray(adr))
        model, data, adr = self._mj
        data.qpos[adr] = joint_positions
        mujoco.mj_kinematics(model, data)
        return model, data

    def point(self, name: str, obs: Observation, q: np.ndarray) -> np.ndarray:
        import mujoco

        if name in POINT_SOURCES and (value := POINT_SOURCES[name](obs)) is not None:
            return value
        if name in obs.extras:
            return np.asarray(obs.extras[name], dtype=np.float64)[:3]
        model, data = self._kinematics(q)
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site >= 0:
            return data.site_xpos[site].copy()
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body >= 0:
            return data.xpos[body].copy()
        raise ValueError(f"PPO_POLICY: point {name!r} is neither in Observation.extras nor in {self.mjcf}")

    def joints(self, obs: Observation, values: np.ndarray) -> np.ndarray:
        """`values` per joint of `obs.joint_names` → the policy's joint order."""
        values = np.asarray(values, dtype=np.float64)
        if obs.joint_names:
            index = {n: i for i, n in enumerate(obs.joint_names)}
            missing = [n for n in self.joint_names if n not in index]
            if missing:
                raise ValueError(f"PPO_POLICY: joint state lacks joints {missing} (has {obs.joint_names})")
            return values[[index[n] for n in self.joint_names]]
        if values.size != len(self.joint_names):
            raise ValueError(f"PPO_POLICY: {values.size} joint values, expected {len(self.joint_names)}")
        return values

    def __call__(self, obs: Observation) -> np.ndarray:
        q = self.joints(obs, obs.joint_positions)
        parts = []
        for term in self.layout:
            name, params, size = term["name"], term.get("params") or {}, int(term["size"])
            source = OBSERVATION_SOURCES.get(name)
            value = source(self, obs, q, params) if source is not None else _extra(obs, name, size)
            parts.append(np.asarray(value, dtype=np.float64).ravel())
        out = np.concatenate(parts)
        if out.size != self.size:
            raise ValueError(f"PPO_POLICY: built {out.size} observation values, the policy expects {self.size}")
        return out


@ModelRegistry.register(ModelType.PPO_POLICY)
class PPOPolicyModel(ModelBase):
    """A trained MJX PPO policy: Observation → joint position (or torque) commands."""

    def __init__(self, config: ModelConfig | dict[str, Any] | None = None, **fields: Any):
        super().__init__(config, **fields)
        if not self.config.checkpoint:
            raise ValueError("ai.model.checkpoint is required for PPO_POLICY (a train.py run dir or checkpoint dir)")
        # JAX loads here, on first use: `import joshua.models` stays cheap
        from joshua.models.ppo_deploy import DeployedPolicy

        self.deterministic = (not self.config.HasField("ppo_policy")) or self.config.ppo_policy.deterministic
        # "auto" means the CPU here: a batch of one through a small MLP is fastest without transfers
        device = "cpu" if self.config.device in ("", "auto") else self.device
        self.policy = DeployedPolicy(self.config.checkpoint, device, self.deterministic)
        path = self.checkpoint_dir = self.policy.checkpoint_dir
        self.metadata = self.policy.metadata
        self.obs_clip = self.policy.obs_clip  # as trained
        self.builder = ObservationBuilder(self.metadata)
        self.center = np.asarray(self.metadata["action_center"])
        self.scale = np.asarray(self.metadata["action_scale"])
        self.ctrl_lower = np.asarray(self.metadata["ctrl_lower"])
        self.ctrl_upper = np.asarray(self.metadata["ctrl_upper"])
        self.torque = self.metadata.get("action_mode") == "torque"
        # arm joints trained with steps from their measured position (pick_place): command = q + scale·a
        self.relative = np.asarray(self.metadata.get("action_relative") or [False] * len(self.center), bool)
        self._joints = np.zeros(len(self.center))
        if self.action_dim and self.action_dim != len(self.center):
            raise ValueError(
                f"ai.model.action_dim = {self.action_dim} but the policy in {path} outputs {len(self.center)} actions"
            )
        self.rng = np.random.default_rng(self.config.seed)
        log.info("PPO_POLICY %s: task %s, %d obs → %d actions (step %s) on %s", path, self.metadata.get("task"),
                 self.builder.size, len(self.center), self.metadata.get("env_steps"), self.policy.device)

    def handle_input(self, observation: Observation) -> dict:
        if self.relative.any():
            self._joints = self.builder.joints(observation, observation.joint_positions)
        return {"obs": self.builder(observation)}

    def preprocess_input(self, raw_input: dict) -> np.ndarray:
        # normalisation is training's Normalizer, inside the jitted policy
        return raw_input["obs"]

    def inference(self, processed_input: np.ndarray) -> np.ndarray:
        noise = None if self.deterministic else self.rng.standard_normal(len(self.center))
        return self.policy(processed_input, noise)

    def postprocess_output(self, raw_output: np.ndarray) -> dict:
        action = np.asarray(raw_output, dtype=np.float64)
        if self.torque:
            return {"actions": action, "policy_action": action}
        center = np.where(self.relative, self._joints, self.center)
        command = np.clip(center + self.scale * action, self.ctrl_lower, self.ctrl_upper)
        return {"actions": self.clip(command), "policy_action": action}
