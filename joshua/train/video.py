"""Seeing the policy: an mp4 of one deterministic rollout (mujoco.Renderer; MUJOCO_GL=egl when
headless), or, with `viewer=live` and a display, the same rollout played in `mujoco.viewer`."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from joshua.envs.core import MjxEnv
from joshua.train.ppo.networks import env_action

log = logging.getLogger(__name__)


def make_recorder(env: MjxEnv, apply_fn: Callable, num_steps: int,
                  squash: bool = False) -> Callable[..., dict[str, jax.Array]]:
    """jit(params, normalizer, key) → per-step qpos and mocap_pos of one env under the
    deterministic policy."""

    def record(params: Any, normalizer: Any, key: jax.Array) -> dict[str, jax.Array]:
        state = env.reset(key)

        def one(state: Any, _: None) -> tuple[Any, dict[str, jax.Array]]:
            mean, _, _ = apply_fn(params, normalizer(state.obs))
            nxt = env.step(state, env_action(mean, squash))
            return nxt, {"qpos": nxt.data.qpos, "mocap_pos": nxt.data.mocap_pos, "reward": nxt.reward}

        _, frames = jax.lax.scan(one, state, None, length=num_steps)
        first = {"qpos": state.data.qpos[None], "mocap_pos": state.data.mocap_pos[None],
                 "reward": jnp.zeros((1,))}
        return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), first, frames)

    return jax.jit(record)


def _camera(model: mujoco.MjModel, name: str | None) -> int | str:
    if name:
        return name
    return 0 if model.ncam else -1


def render_mp4(model: mujoco.MjModel, frames: dict[str, np.ndarray], path: str | Path, fps: float,
               camera: str | None = None, width: int = 480, height: int = 360) -> Path:
    """Render recorded qpos/mocap_pos frames with mujoco.Renderer into an H.264 mp4 (PyAV)."""
    import av

    os.environ.setdefault("MUJOCO_GL", "egl")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = mujoco.MjData(model)
    cam = _camera(model, camera)
    with mujoco.Renderer(model, height, width) as renderer, av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=max(1, round(fps)))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for qpos, mocap in zip(frames["qpos"], frames["mocap_pos"], strict=True):
            data.qpos[:] = qpos
            if model.nmocap:
                data.mocap_pos[:] = mocap
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            frame = av.VideoFrame.from_ndarray(renderer.render(), format="rgb24")
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def can_open_viewer() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class LiveViewer:
    """Plays recorded rollouts in a passive mujoco.viewer window at real time."""

    def __init__(self, model: mujoco.MjModel):
        import mujoco.viewer

        self.model = model
        self.data = mujoco.MjData(model)
        self.handle = mujoco.viewer.launch_passive(model, self.data)

    def play(self, frames: dict[str, np.ndarray], dt: float) -> None:
        for qpos, mocap in zip(frames["qpos"], frames["mocap_pos"], strict=True):
            if not self.handle.is_running():
                return
            self.data.qpos[:] = qpos
            if self.model.nmocap:
                self.data.mocap_pos[:] = mocap
            mujoco.mj_forward(self.model, self.data)
            self.handle.sync()
            time.sleep(dt)

    def close(self) -> None:
        self.handle.close()
