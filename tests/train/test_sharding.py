"""The sharded update: 2 and 4 host devices, and 2 processes × 2 devices, give the 1-device result.

Each run is a subprocess with XLA_FLAGS=--xla_force_host_platform_device_count=N (the flag must be
set before JAX starts). One process with 4 devices runs meshes of 1, 2 and 4 (three compiles, one
process); the multi-process test starts two processes on 127.0.0.1 that join through
`ai.training.distributed` (jax.distributed + gloo CPU collectives), 2 devices each, 4 in the mesh.
The env is a real MJX task on a tiny 2-link arm, so the update compiles fast. After every update
the replicated parameters must be bit-identical on every device.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

NUM_ENVS = 8
UPDATES = 2

SCRIPT = textwrap.dedent(
    '''
    import json, os, sys
    mode = sys.argv[1]
    if mode == "multi":  # join the process group before anything touches a JAX device
        from joshua.proto import joshua_pb2
        from joshua.train.distributed import initialize_from_config
        tc = joshua_pb2.TrainingConfig()
        tc.distributed.coordinator_address = "127.0.0.1:" + sys.argv[2]
        tc.distributed.num_processes, tc.distributed.process_id = 2, int(sys.argv[3])
        tc.distributed.initialization_timeout_s = 120
        assert initialize_from_config(tc) and initialize_from_config(tc)  # the second call is a no-op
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
    path = f"swing_{os.getpid()}.xml"; open(path, "w").write(XML)  # cwd: the test's tmp folder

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
    cfg = PPOSettings(num_envs=NUM_ENVS, total_timesteps=NUM_ENVS * 6 * UPDATES, num_steps=6, update_epochs=1,
                      num_minibatches=1, hidden_sizes=(16, 16), learning_rate=1e-2)

    def local_rows(x):  # this process's env rows, by global env index
        return {int(s.index[0].start or 0) + i: row.tolist()
                for s in x.addressable_shards for i, row in enumerate(np.asarray(s.data))}

    def run(mesh):
        update = make_update(env, cfg, mesh)
        ts = replicate(init_train_state(env, cfg, 0), mesh)
        es = reset_envs(env, jax.random.PRNGKey(7), cfg.num_envs, mesh)
        spread = []  # per update: max |shard - first shard| over every parameter leaf (must be 0)
        for _ in range(UPDATES):
            ts, es, metrics = update(ts, es)
            spread.append(max(float(np.abs(np.asarray(s.data) - np.asarray(leaf.addressable_shards[0].data)).max())
                              for leaf in jax.tree.leaves(ts.params) for s in leaf.addressable_shards))
        leaves = jax.tree.leaves(jax.device_get(ts.params))  # replicated: readable on every process
        return {"params": [np.asarray(x).ravel().tolist() for x in leaves], "obs": local_rows(es.obs),
                "return": float(metrics["reward/forward_velocity"]), "spread": spread,
                "devices": len(es.obs.sharding.device_set),
                "env_shards": sorted(s.data.shape[0] for s in es.obs.addressable_shards),
                "param_shards": len(jax.tree.leaves(ts.params)[0].addressable_shards),
                "compiles": update._cache_size(),
                "process": jax.process_index(), "processes": jax.process_count()}

    if mode == "multi":
        results = {"4": run(make_mesh())}  # make_mesh(): every process's devices
    else:
        results = {n: run(make_mesh(jax.devices()[:int(n)])) for n in sys.argv[2].split(",")}
    print(json.dumps(results))
    '''
).replace("NUM_ENVS", str(NUM_ENVS)).replace("UPDATES", str(UPDATES))


def _env(devices: int) -> dict[str, str]:
    return {**os.environ, "XLA_FLAGS": f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}", "JAX_PLATFORMS": "cpu"}


def _result(proc: subprocess.CompletedProcess | tuple[int, str, str]) -> dict:
    rc, out, err = proc if isinstance(proc, tuple) else (proc.returncode, proc.stdout, proc.stderr)
    assert rc == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def single_process(tmp_path_factory) -> dict:
    """One process with 4 host devices: meshes of 1, 2 and 4 devices, same seed and envs."""
    proc = subprocess.run([sys.executable, "-c", SCRIPT, "single", "1,2,4"], capture_output=True, text=True,
                          env=_env(4), timeout=500, cwd=str(tmp_path_factory.mktemp("sharding")))
    return _result(proc)


def _assert_matches(run: dict, ref: dict, atol: float = 2e-4, rtol: float = 1e-3) -> None:
    assert run["obs"].keys() <= ref["obs"].keys()
    np.testing.assert_allclose(np.asarray([run["obs"][k] for k in sorted(run["obs"])]),
                               np.asarray([ref["obs"][k] for k in sorted(run["obs"])]), atol=1e-4)
    for a, b in zip(ref["params"], run["params"], strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=atol, rtol=rtol)
    assert run["return"] == pytest.approx(ref["return"], rel=1e-3, abs=1e-4)


def _assert_sharded(run: dict, devices: int, local_devices: int) -> None:
    assert run["devices"] == devices  # the env state spans the whole mesh …
    assert run["env_shards"] == [NUM_ENVS // devices] * local_devices  # … num_envs/devices each, here
    assert run["param_shards"] == local_devices  # parameters: one full copy per device
    assert len(run["spread"]) == UPDATES and all(s == 0.0 for s in run["spread"]), run["spread"]
    assert run["compiles"] == 1  # the outputs' shardings equal the inputs': no second compile


@pytest.mark.slow
@pytest.mark.parametrize("devices", [2, 4])
def test_devices_match_one(single_process, devices):
    one, many = single_process["1"], single_process[str(devices)]
    _assert_sharded(one, 1, 1)
    _assert_sharded(many, devices, devices)
    _assert_matches(many, one)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_match_one_process(single_process, tmp_path):
    """2 processes × 2 host devices on loopback (one 4-device mesh) = 1 process × 4 devices."""
    port = str(_free_port())
    # Files, not pipes: while we wait on one process, the other must never block on a full pipe
    # (it would stall the collective both are in).
    logs = [(tmp_path / f"p{pid}.out", tmp_path / f"p{pid}.err") for pid in (0, 1)]
    files = [(open(o, "w"), open(e, "w")) for o, e in logs]  # noqa: SIM115 - closed below
    procs = [subprocess.Popen([sys.executable, "-c", SCRIPT, "multi", port, str(pid)], stdout=out, stderr=err,
                              text=True, env=_env(2), cwd=str(tmp_path))
             for pid, (out, err) in zip((0, 1), files, strict=True)]
    try:
        for p in procs:
            p.wait(timeout=500)
    finally:
        for p in procs:
            p.kill()  # only if one hung: the other then waits for its peer forever
        for out, err in files:
            out.close()
            err.close()
    runs = [_result((p.returncode, o.read_text(), e.read_text()))["4"] for p, (o, e) in zip(procs, logs, strict=True)]
    ref = single_process["4"]
    for pid, run in enumerate(runs):
        assert (run["process"], run["processes"]) == (pid, 2)
        _assert_sharded(run, 4, 2)
        _assert_matches(run, ref, atol=1e-5, rtol=1e-5)
    assert runs[0]["params"] == runs[1]["params"]  # both processes hold the identical parameters
    owned = [sorted(int(k) for k in run["obs"]) for run in runs]
    assert owned == [[0, 1, 2, 3], [4, 5, 6, 7]]  # each process holds its own devices' envs
