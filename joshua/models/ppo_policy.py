"""PPO_POLICY: a policy trained by `train.py` (MJX PPO) deployed as a JOSHUA model.

It loads a checkpoint folder (or the run dir holding `checkpoints/`): `metadata.json` says how the
observation was built (term layout), how actions map to joint commands and what the network is;
`state.msgpack` holds the weights and the observation normaliser. Inference is a numpy forward
pass of the same MLP (no JAX on the robot, no compile latency). Observation terms that need
forward kinematics (end_effector_pos, relative_position) are computed with MuJoCo on the task's
MJCF from the measured joint positions; the target comes from `Observation.extras["target_position"]`.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from joshua.models.base import ModelBase, ModelConfig
from joshua.models.observation import Observation
from joshua.models.registry import ModelRegistry, ModelType

MIN_STD = 0.001  # joshua.train.ppo.networks.MIN_STD, repeated: this module deploys without JAX

log = logging.getLogger(__name__)


def _activation(name: str):
    import math

    table = {
        "relu": lambda x: np.maximum(x, 0.0),
        "tanh": np.tanh,
        "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
        "swish": lambda x: x / (1.0 + np.exp(-x)),
        # flax.linen.gelu's default tanh approximation
        "gelu": lambda x: 0.5 * x * (1 + np.tanh(math.sqrt(2 / math.pi) * (x + 0.044715 * x**3))),
    }
    if name not in table:
        raise ValueError(f"PPO_POLICY: activation {name!r} is not one of {', '.join(table)}")
    return table[name]


class NumpyActorCritic:
    """The forward pass of joshua.train.ppo.networks.ActorCritic over its saved parameters."""

    def __init__(self, params: dict[str, Any], network: dict[str, Any]):
        p = params["params"]
        self.act = _activation(network.get("activation", "relu"))
        self.shared = bool(network.get("shared_backbone", False))
        n = len(network.get("hidden_sizes", [256, 256]))

        def layers(scope: dict[str, Any]) -> list[tuple[np.ndarray, np.ndarray]]:
            return [(np.asarray(scope[f"Dense_{i}"]["kernel"]), np.asarray(scope[f"Dense_{i}"]["bias"]))
                    for i in range(n)]

        if "trunks" in p:  # stacked trunks: [actor, critic] on the leading axis
            stack = layers(p["trunks"])
            self.actor, self.critic = ([(w[i], b[i]) for w, b in stack] for i in (0, 1))
        else:
            self.actor = layers(p["trunk" if self.shared else "actor"])
            self.critic = self.actor if self.shared else layers(p["critic"])
        self.mean_head = (np.asarray(p["Dense_0"]["kernel"]), np.asarray(p["Dense_0"]["bias"]))
        self.value_head = (np.asarray(p["Dense_1"]["kernel"]), np.asarray(p["Dense_1"]["bias"]))
        # tanh_normal: the policy head holds [mean | raw scale]; the env gets tanh of the sample
        self.squash = network.get("policy_distribution", "gaussian") == "tanh_normal"
        self.log_std = None if self.squash else np.asarray(p["log_std"])

    def _mlp(self, x: np.ndarray, layers: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        for w, b in layers:
            x = self.act(x @ w + b)
        return x

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        h = self._mlp(obs, self.actor)
        head = h @ self.mean_head[0] + self.mean_head[1]
        hv = h if self.shared else self._mlp(obs, self.critic)
        value = (hv @ self.value_head[0] + self.value_head[1])[..., 0]
        if self.squash:
            mean, raw_scale = np.split(head, 2, axis=-1)
            return mean, np.log(np.logaddexp(0.0, raw_scale) + MIN_STD), value
        return head, np.broadcast_to(self.log_std, head.shape), value


class ObservationBuilder:
    """Rebuilds the training observation from an Observation, term by term (metadata layout)."""

    def __init__(self, metadata: dict[str, Any]):
        self.layout = metadata["observation_layout"]
        self.joint_names = list(metadata["joint_names"])
        self.size = int(metadata["observation_size"])
        self._mj = None
        task = metadata.get("config", {}).get("ai", {}).get("training", {}).get("task", {})
        self.mjcf = task.get("mjcf")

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

    def _point(self, name: str, obs: Observation, q: np.ndarray) -> np.ndarray:
        import mujoco

        if name == "target":
            return self._extra(obs, "target_position", 3)
        if name == "object" and "object_pose" in obs.extras:  # the sim's box pose: position first
            return self._extra(obs, "object_pose", 7)[:3]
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

    @staticmethod
    def _extra(obs: Observation, key: str, size: int) -> np.ndarray:
        for name in (key, key.replace("_position", "")):
            if name in obs.extras:
                value = np.asarray(obs.extras[name], dtype=np.float64).ravel()
                if value.size != size:
                    raise ValueError(f"PPO_POLICY: Observation.extras[{name!r}] has {value.size} values, expected {size}")
                return value
        raise ValueError(f"PPO_POLICY: the policy observes {key!r}; put it in Observation.extras[{key!r}]")

    def joints(self, obs: Observation, values: np.ndarray) -> np.ndarray:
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
            if name == "joint_positions":
                value = q
            elif name == "joint_velocities":
                qd = obs.joint_velocities if np.size(obs.joint_velocities) else np.zeros(len(q))
                value = self.joints(obs, qd) * float(params.get("scale", 1.0))
            elif name == "target_position":
                value = self._extra(obs, "target_position", 3)
            elif name == "end_effector_pos":
                value = self._point("end_effector", obs, q)
            elif name == "relative_position":
                value = self._point(params.get("b", "target"), obs, q) - self._point(params.get("a", "end_effector"), obs, q)
            else:
                value = self._extra(obs, name, size)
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
        from joshua.train import checkpoint as ckpt
        from joshua.train.ppo.networks import CLEANRL_OBS_CLIP, observation_clip

        path = ckpt.find_checkpoint(Path(self.config.checkpoint))
        self.checkpoint_dir = path
        self.metadata = ckpt.load_metadata(path)
        state = ckpt.load_state(path)
        self.network = NumpyActorCritic(state["params"], self.metadata.get("network", {}))
        norm = state["normalizer"]
        self.obs_mean = np.asarray(norm["mean"], dtype=np.float64)
        self.obs_std = np.sqrt(np.asarray(norm["var"], dtype=np.float64) + 1e-8)
        self.obs_clip = observation_clip(float(self.metadata.get("ppo", {}).get("obs_clip", CLEANRL_OBS_CLIP)))  # as trained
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
        self.deterministic = (not self.config.HasField("ppo_policy")) or self.config.ppo_policy.deterministic
        self.rng = np.random.default_rng(self.config.seed)
        log.info("PPO_POLICY %s: task %s, %d obs → %d actions (step %s)", path, self.metadata.get("task"),
                 self.builder.size, len(self.center), self.metadata.get("env_steps"))

    def handle_input(self, observation: Observation) -> dict:
        if self.relative.any():
            self._joints = self.builder.joints(observation, observation.joint_positions)
        return {"obs": self.builder(observation)}

    def preprocess_input(self, raw_input: dict) -> np.ndarray:
        return np.clip((raw_input["obs"] - self.obs_mean) / self.obs_std, -self.obs_clip, self.obs_clip)

    def inference(self, processed_input: np.ndarray) -> np.ndarray:
        mean, log_std, _ = self.network(processed_input)
        raw = mean if self.deterministic else mean + np.exp(log_std) * self.rng.standard_normal(mean.shape)
        return np.tanh(raw) if self.network.squash else raw

    def postprocess_output(self, raw_output: np.ndarray) -> dict:
        action = np.clip(raw_output, -1.0, 1.0)
        if self.torque:
            return {"actions": action, "policy_action": action}
        center = np.where(self.relative, self._joints, self.center)
        command = np.clip(center + self.scale * action, self.ctrl_lower, self.ctrl_upper)
        return {"actions": self.clip(command), "policy_action": action}
