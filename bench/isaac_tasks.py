"""Isaac-ported tasks bench: env throughput of the Isaac Lab Ant port vs our Brax-style ant, and
learning curves of isaac_ant and trileg under backend=isaac (rsl_rl settings) and backend=mjx
(our default PPO), plus the Brax-style ant under mjx as the reference walker. One GPU, one call.

    python bench/isaac_tasks.py --out outputs/bench_isaac                 # GPU, < 10 min
    python bench/isaac_tasks.py --smoke --out /tmp/bench_isaac_smoke      # CPU, tiny: checks the code

Writes into --out, after every part (a run cut short still reports what it finished):
  isaac_tasks.json   throughput, per run: curve, final return, forward velocity (training metric
                     and a deterministic full-episode evaluation), falls, env steps, wall time
  isaac_ant_curves.png, trileg_curves.png   return and forward velocity vs env steps and wall time
Each training run is a normal tracked run (MLflow under --out unless --tracking none) with the
final rollout video logged as an artifact (`viewer=video`; --no-video to skip rendering).
Curves' wall time is measured from the first update's end, so it excludes compilation; the
per-run budget (--budget-s, default 70 s) includes it. On an H100 with --no-video,
a run takes its budget plus 25–36 s (the evaluation episodes and their compile; the training
compile is inside the budget), the throughput part ~50 s. Split the runs over calls of < 5 min:
a call the lender takes back returns nothing (docs/gpu_runbook.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
# Videos render headless; MuJoCo picks its GL backend when first imported (the GPU image: glfw).
os.environ.setdefault("MUJOCO_GL", "egl")

log = logging.getLogger("bench.isaac")

# name → (task group overrides, the task's own name, backend)
RUNS: dict[str, tuple[list[str], str, str]] = {
    "isaac_ant@isaac": (["backend=isaac", "task=ant"], "isaac_ant", "isaac"),
    "isaac_ant@mjx": (["backend=mjx", "task=isaac_ant"], "isaac_ant", "mjx"),
    "trileg@isaac": (["backend=isaac", "task=trileg"], "trileg", "isaac"),
    "trileg@mjx": (["backend=mjx", "task=trileg"], "trileg", "mjx"),
    "ant@mjx": (["backend=mjx", "task=ant"], "ant", "mjx"),
}
TRILEG_TARGET_SPEED = 0.5   # m/s over a full episode without falling (issue #9)


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '?')} x{jax.device_count()}"


# -- (a) env throughput ------------------------------------------------------------------------
def env_throughput(task_overrides: list[str], num_envs: int, steps: int, repeats: int) -> dict[str, float]:
    """Env steps/s of vmapped env.step under a jitted scan, uniform random actions in [−1, 1]."""
    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env

    env = make_env(compose_system_config("train", task_overrides).ai.training.task)
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    state = jax.jit(jax.vmap(env.reset))(keys)
    step = jax.vmap(env.step)

    @jax.jit
    def unroll(state, key):
        def one(s, k):
            a = jax.random.uniform(k, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
            return step(s, a), None

        state, _ = jax.lax.scan(one, state, jax.random.split(key, steps))
        return state

    t = time.perf_counter()
    state = jax.block_until_ready(unroll(state, jax.random.PRNGKey(1)))
    compile_s = time.perf_counter() - t
    t = time.perf_counter()
    for r in range(repeats):
        state = unroll(state, jax.random.PRNGKey(2 + r))
    jax.block_until_ready(state)
    elapsed = time.perf_counter() - t
    sps = num_envs * steps * repeats / elapsed
    return {"task": env.config.name, "num_envs": num_envs, "env_steps_per_s": sps,
            "physics_steps_per_s": sps * env.substeps, "sim_seconds_per_s": sps * env.dt,
            "control_dt": env.dt, "substeps": env.substeps, "compile_s": compile_s}


# -- (b) training ---------------------------------------------------------------------------
class TimedTracker:
    """Forwards to the run's tracker and stamps every metrics call with the wall clock."""

    def __init__(self, inner: Any):
        self.inner, self.stamps = inner, []

    def log_metrics(self, metrics, step):
        self.stamps.append(time.perf_counter())
        self.inner.log_metrics(metrics, step)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def forward_speed_metric(env, metrics: dict[str, float]) -> float:
    """Training-time forward speed (m/s) from the reward metrics: Isaac's progress term is
    Δdistance / sim dt per step (× timestep / control dt → m/s); the Brax ant's is v_x."""
    if "reward/progress_to_target" in metrics:
        return metrics["reward/progress_to_target"] * env.mj_model.opt.timestep / env.dt
    return metrics.get("reward/forward_velocity", float("nan"))


def evaluate_forward_speed(env, checkpoint: str, num_envs: int, seed: int = 0) -> dict[str, float]:
    """Deterministic policy, one full episode per env: mean forward (+x) speed over the time it was
    up, and the fraction that fell (terminated before the time limit)."""
    from joshua.train import checkpoint as ckpt
    from joshua.train.ppo.networks import ActorCritic, Normalizer

    meta = ckpt.load_metadata(checkpoint)
    state = ckpt.load_state(checkpoint)
    net = meta["network"]
    model = ActorCritic.from_metadata(env.action_size, net)
    norm = Normalizer(*(jnp.asarray(state["normalizer"][k]) for k in ("mean", "var", "count")))
    params = state["params"]
    x_adr = env.ctx.root_qpos
    step = jax.vmap(env.step)

    @jax.jit
    def run(key):
        s = jax.vmap(env.reset)(jax.random.split(key, num_envs))
        x0 = s.data.qpos[:, x_adr]

        def one(carry, _):
            s, alive, x_last, n, fell = carry
            mean, _, _ = model.apply(params, norm(s.obs))
            x_last = jnp.where(alive > 0, s.data.qpos[:, x_adr], x_last)
            nxt = step(s, mean)
            n = n + alive
            fell = jnp.where((alive > 0) & (nxt.done > 0) & (nxt.truncation == 0), 1.0, fell)
            alive = alive * (1.0 - nxt.done)
            return (nxt, alive, x_last, n, fell), None

        zeros = jnp.zeros(num_envs)
        (_, _, x_last, n, fell), _ = jax.lax.scan(one, (s, jnp.ones(num_envs), x0, zeros, zeros), None,
                                                  length=env.episode_length)
        return (x_last - x0) / jnp.maximum(n * env.dt, 1e-9), fell, n

    speed, fell, n = jax.device_get(run(jax.random.PRNGKey(seed)))
    up = fell == 0
    return {"eval_forward_speed": float(np.mean(speed)), "eval_forward_speed_min": float(np.min(speed)),
            "eval_fell_fraction": float(np.mean(fell)), "eval_episode_steps": float(np.mean(n)),
            "eval_speed_of_upright": float(np.mean(speed[up])) if up.any() else float("nan")}


def train_run(name: str, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    from joshua.config.compose import compose_system_config
    from joshua.tracking import make_tracker
    from joshua.train.ppo.update import make_mesh
    from joshua.train.trainer import _env_and_update, ppo_settings, train_mjx

    task_overrides, task_name, backend = RUNS[name]
    run_dir = out / "runs" / name.replace("@", "_")
    overrides = task_overrides + [
        f"ai.training.output_dir={run_dir}", "ai.training.log_interval=1", "ai.training.save_interval=0",
        f"ai.training.max_seconds={args.budget_s}", f"ai.training.video_steps={args.video_steps}",
        f"viewer={'video' if args.video else 'none'}",
    ]
    if args.tracking == "none":
        overrides.append("tracking=none")
    else:
        overrides += [f"tracking.uri=sqlite:///{(out / 'mlflow.db').resolve()}", "tracking.experiment=bench_isaac",
                      f"tracking.run_name={name}"]
    if args.smoke:
        overrides += ["algo.num_envs=8", "algo.num_steps=8", "algo.num_minibatches=2",
                      "algo.update_epochs=2", "ai.training.task.episode_length=24",
                      "algo.total_timesteps=192"]
    else:
        overrides.append("algo.total_timesteps=10000000000")   # the wall budget ends it
    overrides += list(filter(None, args.train_overrides.split(",")))
    config = compose_system_config("train", overrides)
    with make_tracker(config) as inner:
        tracker = TimedTracker(inner)
        result = train_mjx(config, tracker)
    env, _ = _env_and_update(config.ai.training.task, ppo_settings(config.ai.training.ppo), make_mesh())
    t0 = tracker.stamps[0] if tracker.stamps else time.perf_counter()
    curve = []
    for h, t in zip(result.history, tracker.stamps, strict=False):
        ended = h.get("episodes", 1.0) > 0   # episode means are 0 where no episode ended in the rollout
        curve.append({"env_steps": h["env_steps"], "wall_s": t - t0,
                      "episode_return": h["episode_return"] if ended else float("nan"),
                      "forward_speed": forward_speed_metric(env, h),
                      "episode_length": h["episode_length"] if ended else float("nan"),
                      "diverged": h.get("diverged", 0.0) if ended else 0.0,   # share of endings that blew up
                      "learning_rate": h.get("learning_rate", float("nan"))})
    summary = {"task": task_name, "backend": backend, "env_steps": result.env_steps, "sps": result.sps,
               "final_return": next((p["episode_return"] for p in reversed(curve) if np.isfinite(p["episode_return"])),
                                    float("nan")),
               "final_forward_speed": curve[-1]["forward_speed"] if curve else float("nan"),
               "diverged_max": max((p["diverged"] for p in curve), default=0.0),
               "checkpoint": result.checkpoint, "videos": result.videos, "curve": curve,
               "num_envs": int(config.ai.training.ppo.num_envs)}
    if result.checkpoint:
        summary.update(evaluate_forward_speed(env, result.checkpoint, 4 if args.smoke else args.eval_envs))
    return summary


# -- (c) figures -----------------------------------------------------------------------------
def plot(results: dict[str, Any], out: Path) -> list[str]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("matplotlib is not installed: no PNGs")
        return []
    written = []
    for task, others in (("isaac_ant", ["ant@mjx"]), ("trileg", [])):
        runs = {k: v for k, v in results["runs"].items() if v.get("task") == task or k in others}
        if not runs:
            continue
        fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
        for name, run in runs.items():
            c = run["curve"]
            if not c:
                continue
            steps = [p["env_steps"] for p in c]
            wall = [p["wall_s"] for p in c]
            if run.get("task") == task:   # returns differ between reward definitions: only this task's
                axes[0, 0].plot(steps, [p["episode_return"] for p in c], label=name)
                axes[0, 1].plot(wall, [p["episode_return"] for p in c], label=name)
            axes[1, 0].plot(steps, [p["forward_speed"] for p in c], label=name)
            axes[1, 1].plot(wall, [p["forward_speed"] for p in c], label=name)
        for ax, (x, y) in zip(axes.flat, [("env steps", "episode return"), ("wall s (after compile)", "episode return"),
                                          ("env steps", "forward speed (m/s)"),
                                          ("wall s (after compile)", "forward speed (m/s)")], strict=True):
            ax.set_xlabel(x)
            ax.set_ylabel(y)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        if task == "trileg":
            for ax in axes[1]:
                ax.axhline(TRILEG_TARGET_SPEED, color="k", ls="--", lw=0.8)
        fig.suptitle(f"{task}: backend=isaac (rsl_rl settings) vs backend=mjx (our PPO), {results['device']}")
        fig.tight_layout()
        path = out / f"{task}_curves.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    return written


def verdicts(results: dict[str, Any]) -> dict[str, Any]:
    runs = results["runs"]
    out: dict[str, Any] = {}
    for name in ("trileg@isaac", "trileg@mjx"):
        r = runs.get(name)
        if r and "eval_forward_speed" in r:
            out[f"{name}: walks >= {TRILEG_TARGET_SPEED} m/s without falling"] = bool(
                r["eval_forward_speed_min"] >= TRILEG_TARGET_SPEED and r["eval_fell_fraction"] == 0.0)
    brax = runs.get("ant@mjx", {}).get("eval_forward_speed")
    for name in ("isaac_ant@isaac", "isaac_ant@mjx"):
        r = runs.get(name)
        if r and brax is not None and "eval_forward_speed" in r:
            out[f"{name}: forward speed / Brax-style ant's"] = r["eval_forward_speed"] / brax if brax else float("nan")
    tp = results.get("throughput", {})
    if "isaac_ant" in tp and "ant" in tp:
        out["isaac_ant env-steps/s / ant env-steps/s"] = tp["isaac_ant"]["env_steps_per_s"] / tp["ant"]["env_steps_per_s"]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("outputs/bench_isaac"))
    parser.add_argument("--smoke", action="store_true", help="tiny CPU run that checks the code")
    parser.add_argument("--runs", default=",".join(RUNS), help=f"comma list of {', '.join(RUNS)}")
    parser.add_argument("--budget-s", type=float, default=70.0,
                        help="training wall seconds per run, compile included (the trainer's max_seconds)")
    parser.add_argument("--num-envs", type=int, default=4096, help="envs for the throughput part")
    parser.add_argument("--eval-envs", type=int, default=16)
    parser.add_argument("--train-overrides", default="",
                        help="comma list of overrides for every training run, e.g. "
                             "algo.num_envs=256,algo.num_minibatches=8 for a CPU run")
    parser.add_argument("--video-steps", type=int, default=300)
    parser.add_argument("--no-video", dest="video", action="store_false")
    parser.add_argument("--no-throughput", dest="throughput", action="store_false")
    parser.add_argument("--tracking", choices=("mlflow", "none"), default="mlflow")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    if args.smoke:  # two runs cover both backends, both tasks' code paths and the evaluation
        args.budget_s, args.num_envs, args.video = 60.0, 8, False
        if args.runs == parser.get_default("runs"):
            args.runs = "isaac_ant@isaac,trileg@mjx"
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"device": device_name(), "host": platform.node(), "smoke": args.smoke,
                               "budget_s": args.budget_s, "throughput": {}, "runs": {}}
    path = args.out / "isaac_tasks.json"

    def save() -> None:
        path.write_text(json.dumps(results, indent=2))

    if args.throughput:
        steps, repeats = (8, 2) if args.smoke else (100, 5)
        for overrides in (["task=isaac_ant"], ["task=ant"]):
            tp = env_throughput(overrides, args.num_envs, steps, repeats)
            results["throughput"][tp["task"]] = tp
            log.info("throughput %s: %.0f env steps/s (%.0f physics steps/s, %.0f sim s/s) at %d envs",
                     tp["task"], tp["env_steps_per_s"], tp["physics_steps_per_s"], tp["sim_seconds_per_s"],
                     args.num_envs)
            save()
    for name in [r for r in args.runs.split(",") if r]:
        if name not in RUNS:
            parser.error(f"--runs: unknown {name!r}; choose from {', '.join(RUNS)}")
        t = time.perf_counter()
        try:
            results["runs"][name] = train_run(name, args, args.out)
        except Exception as err:  # one failed run (e.g. no GL for the video) must not lose the others
            log.exception("%s failed", name)
            results["runs"][name] = {"error": f"{type(err).__name__}: {err}", "curve": []}
            save()
            continue
        r = results["runs"][name]
        r["wall_total_s"] = time.perf_counter() - t
        log.info("%s: %d env steps, return %.1f, speed %.2f m/s (eval %.2f, fell %.0f%%) in %.0f s", name,
                 r["env_steps"], r["final_return"], r["final_forward_speed"], r.get("eval_forward_speed", float("nan")),
                 100 * r.get("eval_fell_fraction", float("nan")), time.perf_counter() - t)
        save()
    results["figures"] = plot(results, args.out)
    results["verdicts"] = verdicts(results)
    save()
    print(json.dumps({"throughput": {k: round(v["env_steps_per_s"]) for k, v in results["throughput"].items()},
                      "verdicts": results["verdicts"], "figures": results["figures"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
