"""The sharded update: 2 host devices give the 1-device result (same code path, one mesh each).

Runs in a subprocess with XLA_FLAGS=--xla_force_host_platform_device_count=2 (the flag must be set
before JAX starts). The env is a real MJX task on a tiny 2-link arm, so the update compiles fast.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    '''
    import json, sys, tempfile
    import jax, jax.numpy as jnp, numpy as np, mujoco
    from joshua.envs.context import TaskContext
    from joshua.envs.tasks import TaskSpec, register_task
    from joshua.envs import make_env
    from joshua.proto import joshua_pb2
    from joshua.config.compile import dict_to_message
    from joshua.train.ppo.update import PPOSettings, init_train_state, make_mesh, make_update, replicate, reset_envs

    XML = """<mujoco><option timestep="0.01"/><worldbody>
      <body name="l1"><joint name="j1" type="hinge" axis="0 1 0" damping="0.1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="1"/>
        <body name="l2" pos="0 0 -0.3"><joint name="j2" type="hinge" axis="0 1 0" damping="0.1"/>
          <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="1"/>
          <site name="tip" pos="0 0 -0.3"/></body></body></worldbody>
      <actuator><motor joint="j1" ctrlrange="-1 1" gear="2"/><motor joint="j2" ctrlrange="-1 1" gear="2"/></actuator>
    </mujoco>"""
    path = tempfile.mktemp(suffix=".xml"); open(path, "w").write(XML)

    def build(m, params, dt, n):
        return TaskContext(name="swing", mj_model=m, dt=dt, episode_length=n, joint_names=["j1", "j2"],
            joint_qpos=np.array([0, 1]), joint_qvel=np.array([0, 1]), init_qpos=np.zeros(2), init_qvel=np.zeros(2),
            init_ctrl=np.zeros(2), action_mode="torque", action_center=np.zeros(2), action_scale=np.ones(2),
            ctrl_lower=-np.ones(2), ctrl_upper=np.ones(2), points={"tip": ("site", 0)})
    register_task(TaskSpec(name="swing", default_mjcf=path, build_context=build))
    task = dict_to_message({"name": "swing", "control_dt": 0.02, "physics_substeps": 2, "episode_length": 5,
        "observations": [{"name": "joint_positions"}, {"name": "joint_velocities"}],
        "rewards": [{"name": "forward_velocity", "weight": 1.0, "params": {"point": "tip"}},
                    {"name": "energy_penalty", "weight": 0.1}],
        "resets": [{"name": "randomize_init", "params": {"noise": 0.3}}]}, joshua_pb2.TaskConfig())
    env = make_env(task)
    cfg = PPOSettings(num_envs=8, total_timesteps=8 * 6 * 2, num_steps=6, update_epochs=1, num_minibatches=1,
                      hidden_sizes=(16, 16), learning_rate=1e-2)
    results = {}
    for n in (1, 2):
        mesh = make_mesh(jax.devices()[:n])
        update = make_update(env, cfg, mesh)
        ts = replicate(init_train_state(env, cfg, 0), mesh)
        es = reset_envs(env, jax.random.PRNGKey(7), cfg.num_envs, mesh)
        for _ in range(2):
            ts, es, metrics = update(ts, es)
        leaves = jax.tree.leaves(jax.device_get(ts.params))
        results[n] = {"params": [np.asarray(x).ravel().tolist() for x in leaves],
                      "obs": np.asarray(jax.device_get(es.obs)).tolist(),
                      "return": float(metrics["reward/forward_velocity"]), "devices": len(es.obs.sharding.device_set)}
    json.dump(results, sys.stdout)
    '''
)


@pytest.mark.slow
def test_two_devices_match_one(tmp_path):
    import json

    import numpy as np

    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, env=env, timeout=400,
                          cwd=str(tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    one, two = out["1"], out["2"]
    assert one["devices"] == 1 and two["devices"] == 2
    np.testing.assert_allclose(np.asarray(two["obs"]), np.asarray(one["obs"]), atol=1e-4)
    for a, b in zip(one["params"], two["params"], strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=2e-4, rtol=1e-3)
    assert one["return"] == pytest.approx(two["return"], rel=1e-3, abs=1e-4)
