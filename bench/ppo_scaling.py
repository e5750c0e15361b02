"""PPO scaling across the GPUs of one host: ant, 2048 envs per GPU, on 1, 2, 4, 8 GPUs in one call.

For each GPU count n (up to what the host has) a fresh subprocess, restricted to n GPUs with
CUDA_VISIBLE_DEVICES, trains ant through the real trainer (`run_training`, tracking=none) for a
fixed wall-clock budget with 2048·n envs (weak scaling: the per-GPU work is constant), then
evaluates the final checkpoint on 128 deterministic 1000-step episodes. Throughput is the
steady state: the trainer syncs after the first update, so its logged windows exclude the
compile, and the first window is dropped as warm-up. Writes `ppo_scaling.json` (after every run,
so a cut-short call keeps what finished) and `ppo_scaling.md` (the table) into --out.

    # GPU host (wheels in .whl_mjx/, see docs/training.md); one call, ≤ 10 min for 1, 2, 4, 8 GPUs
    python bench/ppo_scaling.py --out $OUT
    python bench/ppo_scaling.py --out $OUT --modes multi   # n processes × 1 GPU via jax.distributed
    python bench/ppo_scaling.py --cpu-smoke --out /tmp/scaling_smoke   # CPU: forced host devices

`--modes multi` runs each n as n processes on 127.0.0.1 (one GPU each, `ai.training.distributed`),
the multi-host code path on one host. `--cpu-smoke` uses forced host devices
(XLA_FLAGS=--xla_force_host_platform_device_count) and tiny settings: it checks the code, its
numbers are not a scaling measurement.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))
sys.path.insert(0, str(BENCH))

log = logging.getLogger("bench.scaling")
TARGETS = {2: 1.8, 4: 3.5}  # speed-up over 1 GPU (issue #8)
ENVS_PER_GPU = 2048


# ---------------------------------------------------------------------------------------------
# child: one training run on the devices this process was given
# ---------------------------------------------------------------------------------------------
def child_overrides(args: argparse.Namespace) -> list[str]:
    from ppo_throughput import SHARED, ours_overrides

    n = args.n  # envs scale with the mesh (n devices in either mode)
    if args.cpu_smoke:
        ov = ours_overrides("ant", 8 * n, 8, 10**9, 2, 0, args.budget_s, Path(args.runs) / f"{args.mode}_{n}",
                            shared=True)
        ov += ["algo.num_minibatches=2", "algo.hidden_sizes=[32,32]", "ai.training.task.episode_length=20"]
    else:
        ov = ours_overrides("ant", ENVS_PER_GPU * n, SHARED["our_unroll"], 10**10, args.log_interval, 0,
                            args.budget_s, Path(args.runs) / f"{args.mode}_{n}", shared=True)
    if args.mode == "multi":
        ids = f", local_device_ids: [{args.process_id}]" if not args.cpu_smoke else ""
        ov.append(f"+ai.training.distributed={{coordinator_address: '127.0.0.1:{args.port}', "
                  f"num_processes: {args.n}, process_id: {args.process_id}{ids}}}")
    return ov


def steady_rate(history: list[dict[str, float]]) -> dict[str, float]:
    """Env steps/s over the logged windows after the first (warm-up); each window's length is
    Δsteps / its sps. With a single window, that window."""
    windows = [(b["env_steps"] - a["env_steps"], b["sps"]) for a, b in zip(history, history[1:], strict=False)]
    if not windows:
        windows = [(h["env_steps"], h["sps"]) for h in history[:1]]
    steps, seconds = sum(d for d, _ in windows), sum(d / max(sps, 1e-9) for d, sps in windows)
    return {"steady_sps": steps / seconds if seconds else float("nan"),
            "window_sps_median": statistics.median(sps for _, sps in windows) if windows else float("nan"),
            "windows": len(windows)}


def evaluate_checkpoint(config: Any, checkpoint: str, episodes: int) -> dict[str, float]:
    import jax

    from joshua.envs import make_env
    from joshua.train import checkpoint as ckpt
    from joshua.train.ppo.rollout import evaluate
    from joshua.train.ppo.update import init_train_state
    from joshua.train.trainer import ppo_settings

    tc = config.ai.training
    cfg = ppo_settings(tc.ppo)
    env = make_env(tc.task)
    state = ckpt.load_state(ckpt.find_checkpoint(checkpoint), init_train_state(env, cfg, int(tc.seed)))
    net = cfg.network(env.action_size)
    t = time.perf_counter()
    out = jax.jit(lambda p, n, k: evaluate(env, net.apply, p, n, k, episodes))(
        state.params, state.normalizer, jax.random.PRNGKey(int(tc.seed) + 1))
    row = {k: float(v) for k, v in jax.device_get(out).items()}
    row["eval_wall_s"] = time.perf_counter() - t
    return row


def run_child(args: argparse.Namespace) -> int:
    import jax

    from joshua.config.compose import compose_system_config
    from joshua.train.trainer import run_training

    config = compose_system_config("train", child_overrides(args))
    t = time.perf_counter()
    result = run_training(config)
    d = jax.devices()[0]
    row: dict[str, Any] = {
        "mode": args.mode, "n": args.n, "process": jax.process_index(), "processes": jax.process_count(),
        "device": f"{d.platform}:{d.device_kind}", "devices": jax.device_count(),
        "num_envs": config.ai.training.ppo.num_envs, "env_steps": result.env_steps,
        "wall_s": time.perf_counter() - t,
        "updates": result.env_steps // (config.ai.training.ppo.num_envs * config.ai.training.ppo.num_steps),
        **steady_rate(result.history),
        "history": [{k: h[k] for k in ("env_steps", "sps", "episode_return") if k in h} for h in result.history],
    }
    if result.checkpoint:  # process 0 only
        row.update(evaluate_checkpoint(config, result.checkpoint, args.eval_episodes))
    print("RESULT " + json.dumps(row, default=float), flush=True)
    return 0


# ---------------------------------------------------------------------------------------------
# parent: one child (or n, for --modes multi) per GPU count
# ---------------------------------------------------------------------------------------------
def available_devices(cpu_smoke: bool, wanted: list[int]) -> int:
    if cpu_smoke:
        return max(wanted)
    if os.environ.get("CUDA_VISIBLE_DEVICES"):
        return len(os.environ["CUDA_VISIBLE_DEVICES"].split(","))
    if shutil.which("nvidia-smi"):
        out = subprocess.run(["nvidia-smi", "-L"], capture_output=True, text=True).stdout
        return sum(1 for line in out.splitlines() if line.startswith("GPU "))
    probe = "import jax; print(jax.device_count())"  # without nvidia-smi: ask JAX in a throwaway process
    return int(subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout.split()[-1])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def launch(args: argparse.Namespace, mode: str, n: int) -> dict[str, Any]:
    """Start the child process(es) for n devices and return process 0's result row."""
    env = dict(os.environ)
    if args.cpu_smoke:
        per_process = 1 if mode == "multi" else n
        env.update(JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={per_process}")
    else:
        visible = os.environ.get("CUDA_VISIBLE_DEVICES") or ",".join(str(i) for i in range(n))
        env["CUDA_VISIBLE_DEVICES"] = ",".join(visible.split(",")[:n])
    port = _free_port()
    procs = []
    for pid in range(n if mode == "multi" else 1):
        cmd = [sys.executable, __file__, "--child", "--mode", mode, "--n", str(n), "--process-id", str(pid),
               "--port", str(port), "--budget-s", str(args.budget_s), "--log-interval", str(args.log_interval),
               "--eval-episodes", str(args.eval_episodes), "--runs", args.runs]
        if args.cpu_smoke:
            cmd.append("--cpu-smoke")
        log_file = Path(args.out) / f"{mode}_{n}_p{pid}.log"
        procs.append((subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log_file.open("w"), text=True, env=env),
                      log_file))
    rows, errors = [], []
    deadline = time.monotonic() + args.budget_s + args.child_slack_s
    for proc, log_file in procs:
        try:
            out, _ = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            errors.append(f"timeout after {args.budget_s + args.child_slack_s:.0f} s")
        found = [json.loads(line[7:]) for line in out.splitlines() if line.startswith("RESULT ")]
        if proc.returncode != 0 and not found:
            errors.append(f"exit {proc.returncode}: " + log_file.read_text()[-1500:])
        rows += found
    primary = next((r for r in rows if r["process"] == 0), None)
    if primary is None:
        return {"mode": mode, "n": n, "error": "; ".join(errors) or "no result"}
    primary["process_rows"] = [{k: r[k] for k in ("process", "steady_sps", "env_steps")} for r in rows]
    return primary


def table(rows: list[dict[str, Any]]) -> str:
    lines = ["| mode | devices | envs | env steps | updates | steady env-steps/s | × 1 device | efficiency "
             "| eval return (episodes) | train wall s |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    base = {r["mode"]: r["steady_sps"] for r in rows if r.get("n") == 1 and "steady_sps" in r}
    base.setdefault("multi", base.get("single"))  # one process of one device is the same run
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['mode']} | {r['n']} | | | | failed: {r['error'][:120]} | | | | |")
            continue
        b = base.get(r["mode"])
        ratio = r["steady_sps"] / b if b else float("nan")
        target = f" (target ≥ {TARGETS[r['n']]}×)" if r["n"] in TARGETS else ""
        ret = r.get("eval/episode_return", float("nan"))
        lines.append(f"| {r['mode']} | {r['n']} | {r['num_envs']:,} | {r['env_steps']:,} | {r['updates']} "
                     f"| {r['steady_sps']:,.0f} | {ratio:.2f}×{target} | {ratio / r['n']:.0%} "
                     f"| {ret:.1f} | {r['wall_s']:.0f} |")
    return "\n".join(lines)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for mode in sorted({r["mode"] for r in rows}):
        ok = {r["n"]: r for r in rows if r["mode"] == mode and "steady_sps" in r}
        base = ok.get(1) or next((r for r in rows if r.get("n") == 1 and "steady_sps" in r), None)
        if not base:
            continue
        out[mode] = {str(n): {"speedup": r["steady_sps"] / base["steady_sps"],
                              "target": TARGETS.get(n), "met": (r["steady_sps"] / base["steady_sps"] >= TARGETS[n])
                              if n in TARGETS else None} for n, r in sorted(ok.items())}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="outputs/bench_scaling")
    parser.add_argument("--runs", default="/tmp/bench_scaling_runs", help="run dirs (checkpoints), not in --out")
    parser.add_argument("--gpus", default="1,2,4,8", help="device counts to run (capped at what the host has)")
    parser.add_argument("--modes", default="single", help="single (one process, n GPUs), multi (n processes)")
    parser.add_argument("--budget-s", type=float, default=75.0,
                        help="wall seconds per run, compile included (the trainer's max_seconds)")
    parser.add_argument("--child-slack-s", type=float, default=150.0, help="startup + eval allowance per run")
    parser.add_argument("--log-interval", type=int, default=5, help="updates per throughput window")
    parser.add_argument("--eval-episodes", type=int, default=128)
    parser.add_argument("--cpu-smoke", action="store_true", help="forced host devices, tiny settings (CPU check)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--mode", default="single", help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--process-id", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if args.child:
        return run_child(args)
    if args.cpu_smoke:
        args.budget_s = min(args.budget_s, 20.0)
        args.eval_episodes = min(args.eval_episodes, 4)
        args.log_interval = 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = [int(x) for x in args.gpus.split(",") if x]
    if args.cpu_smoke and args.gpus == parser.get_default("gpus"):
        wanted = [1, 2]
    have = available_devices(args.cpu_smoke, wanted)
    counts = [n for n in wanted if n <= have]
    results: dict[str, Any] = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "command": " ".join([sys.executable, *sys.argv]),
        "host_devices": have, "cpu_smoke": args.cpu_smoke, "envs_per_device": 8 if args.cpu_smoke else ENVS_PER_GPU,
        "budget_s": args.budget_s, "rows": [],
    }
    log.info("device counts %s of %d available, modes %s", counts, have, args.modes)
    for mode in args.modes.split(","):
        for n in counts:
            if mode == "multi" and n == 1:
                continue  # the single-process row is the baseline
            log.info("%s: %d device(s)", mode, n)
            row = launch(args, mode, n)
            log.info("%s", {k: v for k, v in row.items() if k not in ("history", "process_rows")})
            results["rows"].append(row)
            results["device"] = next((r["device"] for r in results["rows"] if "device" in r), "?")
            results["summary"] = summarize(results["rows"])
            (out / "ppo_scaling.json").write_text(json.dumps(results, indent=1, default=float))
    md = (f"ant, {results['envs_per_device']} envs per device, {args.budget_s:.0f} s per run (compile included), "
          f"{results.get('device', '?')}, {results['date_utc']} UTC\n\n{table(results['rows'])}\n")
    (out / "ppo_scaling.md").write_text(md)
    print(md)
    print(json.dumps(results.get("summary", {}), indent=1))
    return 0 if results["rows"] and all("error" not in r for r in results["rows"]) else 1


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
