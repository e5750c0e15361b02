"""Where PPO's time goes between the raw-stepping ceiling and training, per update (ant, 2048 envs,
the shared hyperparameters of bench/ppo_throughput.py): stepping alone, acting (PPO's rollout), and
the whole jitted update, for XLA flag sets (each flag set in a process of its own, since XLA reads
its flags once). Brax's wrapped ant env is stepped under each
flag set too, so a flag that speeds up the physics shows on both sides.

    python bench/ppo_overhead.py --out outputs/bench_overhead \
        --xla "default=;cmdbuf_while=--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE"
    python bench/ppo_overhead.py --smoke --out /tmp/overhead     # CPU: tiny, checks the code
    python bench/ppo_overhead.py --count-ops --envs 256 --out /tmp/ops   # instructions per Adam step, any device
    python bench/ppo_overhead.py --profile 1 --no-brax --out /tmp/prof  # kernels by phase
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

def update_rate(update, train_state, env_state, env_steps: int, reps: int) -> tuple[float, Any, Any]:
    """Env steps/s of the trainer's jitted, donating update called as the trainer calls it, and the
    states it left (the inputs are donated)."""
    import jax

    times = []
    for _ in range(reps + 2):  # two warm-up calls (compile, and a retrace on weak types)
        t = time.perf_counter()
        train_state, env_state, metrics = update(train_state, env_state)
        jax.block_until_ready(metrics)
        times.append(time.perf_counter() - t)
    return env_steps / statistics.median(times[2:]), train_state, env_state


def hlo_computations(hlo_text: str) -> tuple[str | None, dict[str, list[str]]]:
    """Compiled HLO text → (the entry computation's name, {computation: its instruction lines})."""
    entry, bodies, current = None, {}, None
    for line in hlo_text.splitlines():
        if head := re.match(r"^(?:ENTRY )?%?(\S+) .*\{\s*$", line):
            current = bodies.setdefault(head.group(1), [])
            if line.startswith("ENTRY"):
                entry = head.group(1)
        elif line.startswith("}"):
            current = None
        elif current is not None and " = " in line:
            current.append(line)
    return entry, bodies


def trip_count(while_line: str) -> int | None:
    """The known trip count XLA wrote on a while instruction (a scan's length), if any."""
    trip = re.search(r"known_trip_count[^0-9]*(\d+)", while_line)
    return int(trip.group(1)) if trip else None


def hlo_phases(hlo_text: str) -> dict[str, str]:
    """Instruction name → the while loops around it, as their trip counts from the entry ("entry",
    "entry>80" for the rollout's scan, "entry>4>32" for the minibatch steps): a profile's kernels name
    the instruction they run, and this says which part of the update each belongs to."""
    entry, bodies = hlo_computations(hlo_text)
    owner: dict[str, str] = {}
    parent: dict[str, tuple[str, str]] = {entry: ("", "entry")} if entry else {}
    for current, lines in bodies.items():
        for line in lines:
            if not (name := re.match(r"\s*(?:ROOT )?%?([\w.\-]+) = ", line)):
                continue
            owner[name.group(1)] = current
            if loop := re.search(r"while\(.*condition=%?([\w.\-]+), body=%?([\w.\-]+)", line):
                trip = trip_count(line)
                parent[loop.group(2)] = (current, "while" if trip is None else str(trip))
                parent[loop.group(1)] = (current, "cond")
            for callee in re.findall(r"(?:calls|to_apply|branch_computations|true_computation|false_computation)"
                                     r"=\{?%?([\w.\-]+)", line):
                parent.setdefault(callee, (current, ""))

    def label(computation: str, depth: int = 0) -> str:
        up, step = parent.get(computation, ("", "?"))
        if not up or depth > 20:
            return step
        return label(up, depth + 1) + (f">{step}" if step else "")

    # the profiler names kernels as the instructions with "_" for "." (fusion.12 → fusion_12)
    return {alias: label(computation) for name, computation in owner.items() for alias in (name, name.replace(".", "_"))}


def summarize_trace(events: list[dict], phases: dict[str, str], updates: int) -> dict[str, Any]:
    """Per update, from a profile's Chrome-trace events: the first GPU's kernels per phase (count and
    summed time), its busy time (union of kernel intervals) against the update's span, and the
    kernels that take the most time."""
    gpu = {e["pid"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"
           and str(e["args"].get("name", "")).startswith("/device:GPU:0")}
    streams = {(e["pid"], e["tid"]) for e in events if e.get("ph") == "M" and e.get("name") == "thread_name"
               and e["pid"] in gpu and str(e["args"].get("name", "")).startswith("Stream")}
    kernels = [e for e in events if e.get("ph") == "X" and (e.get("pid"), e.get("tid")) in streams]
    source = "gpu kernels"
    if not kernels:  # a CPU run (smoke test): XLA's thunks, whose while thunks enclose their bodies'
        kernels = [e for e in events if e.get("ph") == "X" and "hlo_op" in e.get("args", {})]
        source = "cpu thunks (nested: times overlap)"
    if not kernels:
        return {"error": "no kernel events in the trace"}
    per_phase: dict[str, list[float]] = {}
    per_kernel: dict[tuple[str, str], float] = {}
    for e in kernels:
        op = e.get("args", {}).get("hlo_op", e["name"])
        phase = phases.get(op, "?")
        count_time = per_phase.setdefault(phase, [0, 0.0])
        count_time[0] += 1
        count_time[1] += e["dur"]
        per_kernel[(phase, e["name"])] = per_kernel.get((phase, e["name"]), 0.0) + e["dur"]
    intervals = sorted((e["ts"], e["ts"] + e["dur"]) for e in kernels)
    busy, end = 0.0, intervals[0][0]
    for start, stop in intervals:
        busy += max(0.0, stop - max(start, end))
        end = max(end, stop)
    span = intervals[-1][1] - intervals[0][0]
    top = sorted(per_kernel.items(), key=lambda kv: -kv[1])[:25]
    return {
        "source": source,
        "updates_traced": updates,
        "span_ms": span / 1e3 / updates,
        "busy_ms": busy / 1e3 / updates,
        "kernels": len(kernels) / updates,
        # per iteration of the innermost loop: "entry>4>32" → per Adam step (4 × 32 a update)
        "phases": {phase: {"kernels": n / updates, "ms": t / 1e3 / updates,
                           "kernels_per_iteration": n / updates / _iterations(phase)}
                   for phase, (n, t) in sorted(per_phase.items(), key=lambda kv: -kv[1][1])},
        "top_kernels_ms": [[phase, name, t / 1e3 / updates] for (phase, name), t in top],
    }


def _iterations(phase: str) -> int:
    """How often a phase's body runs per update: the product of its loops' trip counts."""
    return int(np.prod([int(part) for part in phase.split(">") if part.isdigit()] or [1]))


def profile_update(update, train_state, env_state, updates: int, out: Path) -> dict[str, Any]:
    """Trace `updates` calls of the (already compiled) update and summarise its kernels by phase."""
    import gzip
    import tempfile

    import jax

    phases = hlo_phases(update.lower(train_state, env_state).compile().as_text())  # a cache hit
    with tempfile.TemporaryDirectory() as trace_dir:
        with jax.profiler.trace(trace_dir, create_perfetto_trace=True):
            for _ in range(updates):
                train_state, env_state, metrics = update(train_state, env_state)
                jax.block_until_ready(metrics)
        trace = next(Path(trace_dir).rglob("perfetto_trace.json.gz"))
        data = json.loads(gzip.decompress(trace.read_bytes()))
        if trace.stat().st_size < 20e6:  # kept for a look in Perfetto (ui.perfetto.dev)
            out.mkdir(parents=True, exist_ok=True)
            (out / "profile_trace.json.gz").write_bytes(trace.read_bytes())
    events = data["traceEvents"] if isinstance(data, dict) else data
    return summarize_trace(events, phases, updates)


def bench_setup(smoke: bool, envs: int = 0):
    """(env, PPOSettings, envs, unroll): the settings of the throughput bench's runs of ours, built
    through the same config path."""
    from bench.ppo_throughput import SHARED, ours_overrides
    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env
    from joshua.train.trainer import ppo_settings

    envs, steps = (16, 10) if smoke else (envs or SHARED["num_envs"], SHARED["our_unroll"])
    overrides = ours_overrides("ant", envs, steps, envs * steps, 1, 0, 0, Path("/tmp/ppo_overhead_runs"), shared=True)
    config = compose_system_config("train", overrides + (["algo.num_minibatches=4"] if smoke else []))
    return make_env(config.ai.training.task), ppo_settings(config.ai.training.ppo), envs, steps


def loop_body_sizes(hlo_text: str) -> list[tuple[int, int]]:
    """(trip count, instructions) of every while loop in compiled HLO text, counting what becomes
    work (fusions, matmuls, copies, ...), not tuples, parameters, constants or bitcasts."""
    _, bodies = hlo_computations(hlo_text)
    free = ("parameter(", "get-tuple-element(", "tuple(", "bitcast(", "constant(", "after-all(")
    sizes = []
    for lines in bodies.values():
        for line in lines:
            if (loop := re.search(r"while\(.*body=%?([\w.\-]+)", line)) and loop.group(1) in bodies:
                work = [op for op in bodies[loop.group(1)] if not any(f in op for f in free)]
                sizes.append((-1 if (trip := trip_count(line)) is None else trip, len(work)))
    return sorted(sizes)


def count_ops(smoke: bool, envs: int) -> dict[str, Any]:
    """The instructions in the minibatch loop's body of the compiled update: a proxy for kernels per
    Adam step that runs without a GPU (XLA:CPU fuses differently, so the direction counts, not the
    number)."""
    import jax

    from joshua.train.ppo.update import init_train_state, make_mesh, make_update, reset_envs

    env, cfg, envs, _ = bench_setup(smoke, envs)
    mesh = make_mesh()
    out: dict[str, Any] = {"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}", "envs": envs}
    update = make_update(env, cfg, mesh)
    text = update.lower(init_train_state(env, cfg, 0), reset_envs(env, jax.random.PRNGKey(0), envs, mesh)
                        ).compile().as_text()
    sizes = loop_body_sizes(text)
    out["minibatch_body_ops"] = [n for trip, n in sizes if trip == cfg.num_minibatches]
    out["loops"] = sizes
    print("minibatch body ops", out["minibatch_body_ops"], flush=True)
    return out


def measure(smoke: bool, reps: int, profile: int = 0, out_dir: Path | None = None,
            brax: bool = True, save=lambda result: None) -> dict[str, Any]:
    """ms per update of stepping, acting and the whole update, in this process; `profile` > 0
    traces that many updates and splits their kernel time by phase.
    `save(result)` after each part: a call cut short (each part compiles for up to a minute on a
    GPU) still returns the parts it finished."""

    def done(key: str, value: Any) -> None:
        out[key] = value
        print(f"{key}: {value if isinstance(value, dict) else round(value, 2)}", flush=True)
        save(out)

    import jax

    from bench.ppo_throughput import acting_rate, stepping_rate
    from joshua.train.ppo.update import init_train_state, make_mesh, make_update, reset_envs

    env, cfg, envs, steps = bench_setup(smoke)
    per_update = envs * steps
    ms = lambda rate: 1e3 * per_update / rate  # noqa: E731
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), envs))
    out: dict[str, Any] = {"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
                           "xla_flags": os.environ.get("XLA_FLAGS", ""), "env_steps_per_update": per_update,
                           "unroll_substeps": env.unroll_substeps}
    done("stepping_ms", ms(stepping_rate(jax.vmap(env.step), state, env.action_size, envs, steps, reps)))
    done("acting_ms", ms(acting_rate(env, envs, steps, reps)))
    mesh = make_mesh()
    update = make_update(env, cfg, mesh)
    rate, ts, es = update_rate(update, init_train_state(env, cfg, 0),
                               reset_envs(env, jax.random.PRNGKey(0), envs, mesh), per_update, reps)
    out["update_ms"] = ms(rate)
    out["learning_ms"] = ms(rate) - out["acting_ms"]
    done("learning_us_per_sgd_step", 1e3 * out["learning_ms"] / (cfg.update_epochs * cfg.num_minibatches))
    if profile:
        done("profile", profile_update(update, ts, es, profile, out_dir or Path(".")))
    if not brax:
        return out
    try:
        from bench.ppo_throughput import shim_jax

        shim_jax()
        from brax import envs as brax_envs
        from brax.envs.wrappers import training as brax_wrappers

        benv = brax_wrappers.wrap(brax_envs.get_environment("ant", backend="mjx"), episode_length=1000,
                                  action_repeat=1)
        bstate = jax.jit(benv.reset)(jax.random.split(jax.random.PRNGKey(0), envs))
        done("brax_training_env_stepping_ms", ms(stepping_rate(benv.step, bstate, benv.action_size, envs, steps,
                                                                reps)))
    except Exception as err:  # noqa: BLE001 - the bench reports what it could not measure
        out["brax_error"] = repr(err)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="outputs/bench_overhead")
    parser.add_argument("--smoke", action="store_true")
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--xla", default="", help="NAME=FLAGS;NAME=FLAGS: one process per flag set, FLAGS added "
                                                  "to XLA_FLAGS (empty: this process only)")
    parser.add_argument("--count-ops", action="store_true",
                        help="no timing: instructions per minibatch step of the compiled update")
    parser.add_argument("--envs", type=int, default=0, help="envs for --count-ops (0 = 2048)")
    parser.add_argument("--profile", type=int, default=0,
                        help="trace this many updates: kernel time per phase of the update")
    parser.add_argument("--no-brax", action="store_true", help="do not step Brax's env (saves its compile)")
    parser.add_argument("--child", default="", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    reps = 1 if args.smoke else args.reps
    if args.count_ops:
        result = count_ops(args.smoke, args.envs)
        (out / "ppo_ops.json").write_text(json.dumps(result, indent=1))
        return 0
    if args.child or not args.xla:
        path = out / f"overhead_{args.child or 'default'}.json"
        measure(args.smoke, reps, args.profile, out / f"trace_{args.child or 'default'}", not args.no_brax,
                save=lambda result: path.write_text(json.dumps(result, indent=1)))
        return 0
    results: dict[str, Any] = {"date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}
    for spec in filter(None, args.xla.split(";")):
        name, _, flags = spec.partition("=")
        env = {**os.environ, "XLA_FLAGS": " ".join(filter(None, [os.environ.get("XLA_FLAGS", ""), flags]))}
        t = time.perf_counter()
        proc = subprocess.run([sys.executable, __file__, "--out", str(out), "--reps", str(args.reps),
                               "--profile", str(args.profile), "--child", name]
                              + (["--smoke"] if args.smoke else []) + (["--no-brax"] if args.no_brax else []), env=env)
        path = out / f"overhead_{name}.json"
        results[name] = (json.loads(path.read_text()) if proc.returncode == 0 and path.exists()
                         else {"error": f"exit {proc.returncode}", "xla_flags": env["XLA_FLAGS"]})
        results[name]["wall_s"] = time.perf_counter() - t
        (out / "ppo_overhead.json").write_text(json.dumps(results, indent=1))
    summary = {name: {k: round(v, 2) for k, v in r.items() if isinstance(v, float)}
               for name, r in results.items() if isinstance(r, dict)}
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
