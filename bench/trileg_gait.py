"""Is walking feasible for the trileg? An open-loop gait search in MuJoCo C, no learning.

One sinusoid of torque per joint (offset, amplitude, phase; one shared frequency: 28 numbers),
hill-climbed on the distance walked along +x over a full 15 s episode of the `trileg` task's own
model (gears, effort limit, timestep, start pose). An episode that falls below the termination
height scores its distance minus 5 m. A closed-loop PPO policy sees far more than a clock, so a
gait found here is a lower bound on what training can reach (docs/isaac_port.md).

    python bench/trileg_gait.py --seconds 200 [overrides ...]
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from joshua.config.compose import compose_system_config
from joshua.envs import make_env

FALL_PENALTY_M = 5.0


def rollout(model: mujoco.MjModel, start: np.ndarray, params: np.ndarray, steps: int, substeps: int,
            dt: float, limit: float, min_z: float) -> tuple[float, float, float]:
    """(score, x walked, lowest torso height) of one open-loop episode."""
    nu = model.nu
    offset, amp, phase = params[:nu], params[nu:2 * nu], params[2 * nu:3 * nu]
    freq = abs(params[-1])
    data = mujoco.MjData(model)
    data.qpos[:] = start
    mujoco.mj_forward(model, data)
    lowest = float(data.qpos[2])
    for t in range(steps):
        data.ctrl[:] = np.clip(offset + amp * np.sin(2 * np.pi * freq * t * dt + phase), -limit, limit)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        lowest = min(lowest, float(data.qpos[2]))
        if data.qpos[2] < min_z:
            return float(data.qpos[0]) - FALL_PENALTY_M, float(data.qpos[0]), lowest
    return float(data.qpos[0]), float(data.qpos[0]), lowest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=200.0, help="search budget")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("overrides", nargs="*", help="config overrides, e.g. ai.training.task.mjcf=my_trileg.xml")
    args = parser.parse_args(argv)
    task = compose_system_config("train", ["task=trileg", *args.overrides]).ai.training.task
    env = make_env(task)
    model, limit = env.mj_model, float(env.ctx.action_limit)
    min_z = float(next(t for t in task.terminations if t.name == "fallen").params["min_z"])
    run = dict(model=model, start=env.ctx.init_qpos, steps=env.episode_length, substeps=env.substeps,
               dt=env.dt, limit=limit, min_z=min_z)
    rng = np.random.default_rng(args.seed)
    best = np.concatenate([np.zeros(3 * model.nu), [1.0]]) + rng.normal(0, 0.05, 3 * model.nu + 1)
    best_score = rollout(params=best, **run)[0]
    tried, start = 0, time.time()
    while time.time() - start < args.seconds:
        candidate = best + rng.normal(0, 0.2, best.shape) * (rng.random(best.shape) < 0.3)
        score = rollout(params=candidate, **run)[0]
        tried += 1
        if score > best_score:
            best, best_score = candidate, score
    score, x, lowest = rollout(params=best, **run)
    seconds = env.episode_length * env.dt
    print(json.dumps({"episodes_tried": tried, "x_walked_m": round(x, 2), "speed_m_per_s": round(x / seconds, 3),
                      "fell": score < x, "lowest_torso_m": round(lowest, 3), "params": np.round(best, 3).tolist()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
