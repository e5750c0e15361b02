"""PPO throughput and learning bench: our MJX PPO against Brax's, on the same ant, in one process.

Measures, in this order, writing `ppo_throughput.json` after every part (so a run cut short still
reports what it finished) and curve PNGs at the end:
  (a) the ceiling: raw env stepping of ant (2048 envs, random actions), ours and Brax's env;
  (b) our PPO training env-steps/s and deterministic eval return (joshua.train.trainer);
  (c) Brax PPO (`brax.training.agents.ppo`, backend="mjx" ant) env-steps/s and eval return, with
      the same hyperparameters and the same number of env steps as (b);
  (d) learning runs: reach success rate and what pick_place reaches, as far as the budget allows.

    python bench/ppo_throughput.py --out outputs/bench_ppo            # GPU: full run
    python bench/ppo_throughput.py --smoke --out /tmp/bench_smoke     # CPU: tiny, checks the code
    python bench/ppo_throughput.py --merge a.json,b.json --out DIR    # parts run in calls on one card

Brax 0.14 calls `jax.device_put_replicated` / `device_put_sharded`, which JAX 0.12 removed; a
shim that stacks leaves along a new leading device axis stands in for them when missing.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

log = logging.getLogger("bench.ppo")

# The shared hyperparameters: Brax's published ant settings (brax README / training notebook:
# discount 0.97, reward scaling 10, lr 3e-4, entropy 1e-2, unroll 5, 32 minibatches, 4 epochs,
# observation normalisation, swish activations: Brax's default), at 2048 envs with 256-256 policy and
# value networks. Per update both collect 2048 × 80 = 163,840 env steps and take 4 × 32 Adam steps on
# minibatches of 5,120.
SHARED = {
    "num_envs": 2048,
    "learning_rate": 3e-4,
    "gamma": 0.97,
    "gae_lambda": 0.95,
    "clip": 0.3,
    "entropy": 1e-2,
    "reward_scale": 10.0,
    "epochs": 4,
    "minibatches": 32,
    "hidden": [256, 256],
    "activation": "swish",
    "brax_unroll": 5,
    "brax_batch_size": 1024,   # 1024 × 32 minibatches × 5 = 163,840 = 2048 envs × 80 steps
    "our_unroll": 80,
}


# Our ant setting (conf/experiment/ant_brax_klguard.yaml): Brax's scheme and hyperparameters, and a KL
# guard on the rate, so that the comparison is of implementations, not of PPO schemes.
OURS_ANT = "experiment=ant_brax_klguard"


def shim_jax() -> None:
    if not hasattr(jax, "device_put_replicated"):
        def device_put_replicated(x: Any, devices: list) -> Any:
            return jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x)

        jax.device_put_replicated = device_put_replicated
    if not hasattr(jax, "device_put_sharded"):
        def device_put_sharded(shards: list, devices: list) -> Any:
            return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *shards)

        jax.device_put_sharded = device_put_sharded


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '?')} x{jax.device_count()}"


# ---------------------------------------------------------------------------------------------
# (a) ceiling
# ---------------------------------------------------------------------------------------------
def stepping_rate(step_fn, state, action_size: int, num_envs: int, steps: int, reps: int) -> float:
    """Env steps/s of `lax.scan` over `steps` vmapped steps with uniform random actions."""

    def run(state, key):
        def one(carry, k):
            s = carry
            a = jax.random.uniform(k, (num_envs, action_size), minval=-1, maxval=1)
            return step_fn(s, a), ()

        state, _ = jax.lax.scan(one, state, jax.random.split(key, steps))
        return state

    return timed_rate(run, state, num_envs * steps, reps)


def timed_rate(run, state, env_steps: int, reps: int) -> float:
    """Env steps/s of the jitted `run(state, key) -> state`, which makes `env_steps` env steps."""
    run = jax.jit(run)
    # Two warm-up calls: the first state (from reset) may differ in weak types from a stepped
    # one, which retraces once; neither compile is timed.
    for k in (0, 1):
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(100 + k)))
    times = []
    for r in range(reps):
        t = time.perf_counter()
        state = jax.block_until_ready(run(state, jax.random.PRNGKey(2 + r)))
        times.append(time.perf_counter() - t)
    return env_steps / statistics.median(times)


def acting_rate(env, num_envs: int, steps: int, reps: int) -> float:
    """Env steps/s of PPO's own rollout (`collect`: normaliser, policy, sampling, env step) with
    initial parameters and no learning: what separates the ceiling from training is then split
    into acting and learning (GAE + the epochs of Adam steps)."""
    from joshua.train.ppo.rollout import collect
    from joshua.train.ppo.update import PPOSettings, init_train_state

    cfg = PPOSettings(num_envs=num_envs, activation=SHARED["activation"])
    ts = init_train_state(env, cfg, 0)
    apply_fn = cfg.network(env.action_size).apply
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
    return timed_rate(lambda s, k: collect(env, apply_fn, ts.params, ts.normalizer, s, k, steps)[0],
                      state, num_envs * steps, reps)


FAST_FORMS = {"stock": False, "fused": True}  # the value of solver.fused_solve


def env_forms(unroll_check: bool, fast_check: bool, fast_forms: str = "") -> dict[str, list[str]]:
    """The forms of our env to time (same physics, other compiled code): the substep loop rolled and
    unrolled (--unroll-check); stock MJX and the fused SPD solves (--fast-check,
    joshua/envs/fast_mjx.py; `fast_forms` a comma list of FAST_FORMS names, all when empty); else
    the defaults."""
    chosen = [f for f in fast_forms.split(",") if f] or list(FAST_FORMS)
    if unknown := set(chosen) - set(FAST_FORMS):
        raise ValueError(f"--fast-forms: unknown {sorted(unknown)}; allowed: {', '.join(FAST_FORMS)}")
    forms: dict[str, list[str]] = {"default": []}
    if unroll_check:
        forms = {f"unroll_{str(u).lower()}": [f"++ai.training.task.solver.unroll_substeps={u}"] for u in (False, True)}
    if fast_check:
        forms = {f"{name}_{fast}".removeprefix("default_"):
                 [*ov, f"++ai.training.task.solver.fused_solve={on}"]
                 for name, ov in forms.items() for fast, on in FAST_FORMS.items() if fast in chosen}
    return forms


PHYSICS_TOLERANCE = 1e-3  # relative, after 3 control steps: float round-off, not another model


def probe_physics(env, state, steps: int = 3) -> np.ndarray:
    """The observations after `steps` control steps with fixed pseudo-random actions."""
    step = jax.jit(jax.vmap(env.step))
    for i in range(steps):
        action = jax.random.uniform(jax.random.PRNGKey(100 + i), (state.obs.shape[0], env.action_size),
                                    minval=-1, maxval=1)
        state = step(state, action)
    return np.asarray(state.obs)


def ceiling(num_envs: int, steps: int, reps: int, forms: dict[str, list[str]], brax_env: bool = True,
            on_progress: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Raw stepping of our ant env in each form (`env_forms`), PPO's acting with the fastest form,
    Brax's bare ant env, and Brax's ant as its PPO steps it (with its auto-reset and episode
    wrappers). A form that fails to build or compile, or steps other physics than the first form,
    is reported and skipped. `brax_env=False` leaves out Brax's env (two compiles fewer, for a call
    that only compares our forms). `on_progress` gets the results so far after each form, so a call
    cut short keeps the forms it timed."""
    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env

    out: dict[str, Any] = {}
    rates, envs_by_form, reference = {}, {}, None
    for name, overrides in forms.items():
        try:
            env = make_env(compose_system_config("train", ["task=ant", *overrides]).ai.training.task)
            state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
            # the same physics as the first form: 3 steps of 64 envs with the same actions (contacts
            # amplify round-off over longer spans)
            probe = probe_physics(env, jax.tree.map(lambda x: x[:64], state))
            reference = probe if reference is None else reference
            out[f"ours_env_max_obs_diff_{name}"] = diff = float(np.max(np.abs(probe - reference)))
            if not diff <= PHYSICS_TOLERANCE * max(1.0, float(np.max(np.abs(reference)))):
                raise ValueError(f"env form {name} steps other physics than {next(iter(forms))}: "
                                 f"max |obs difference| {diff:.3g} after 3 steps")
            rates[name] = stepping_rate(jax.vmap(env.step), state, env.action_size, num_envs, steps, reps)
        except Exception as err:  # noqa: BLE001 - e.g. a kernel this GPU's compiler rejects
            log.exception("env form %s failed", name)
            out[f"ours_env_error_{name}"] = repr(err)
            continue
        envs_by_form[name] = env
        out[f"ours_env_steps_per_s_{name}"] = rates[name]
        log.info("ceiling, our env %s: %.0f env-steps/s", name, rates[name])
        if on_progress:
            on_progress(out)
    if not rates:  # every form failed: the errors above say why
        return out
    best = max(rates, key=rates.get)
    out.update(best_form=best, best_form_overrides=forms[best], ours_env_steps_per_s=rates[best],
               unroll_substeps=envs_by_form[best].unroll_substeps, fused_solve=envs_by_form[best].fused_solve)
    out["ours_acting_env_steps_per_s"] = acting_rate(envs_by_form[best], num_envs, steps, reps)
    if not brax_env:
        return out
    try:
        from brax import envs

        benv = envs.get_environment("ant", backend="mjx")
        bstate = jax.jit(jax.vmap(benv.reset))(jax.random.split(jax.random.PRNGKey(0), num_envs))
        out["brax_env_steps_per_s"] = stepping_rate(jax.vmap(benv.step), bstate, benv.action_size,
                                                    num_envs, steps, reps)
        # Brax PPO's own training env: VmapWrapper + EpisodeWrapper + AutoResetWrapper, the
        # like-for-like peer of ours (which auto-resets and counts episode steps too)
        from brax.envs.wrappers import training as brax_wrappers

        wrapped = brax_wrappers.wrap(benv, episode_length=1000, action_repeat=1)
        wstate = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), num_envs))
        out["brax_training_env_steps_per_s"] = stepping_rate(wrapped.step, wstate, benv.action_size,
                                                             num_envs, steps, reps)
    except Exception as err:  # noqa: BLE001 - the bench reports what it could not measure
        out["brax_env_error"] = repr(err)
    return out


# ---------------------------------------------------------------------------------------------
# (b) ours
# ---------------------------------------------------------------------------------------------
def ours_overrides(task: str, num_envs: int, unroll: int, total: int, log_interval: int, eval_envs: int,
                   budget_s: float, out_dir: Path, shared: bool) -> list[str]:
    ov = [
        f"task={task}",
        f"algo.num_envs={num_envs}",
        f"algo.num_steps={unroll}",
        f"algo.total_timesteps={total}",
        f"algo.eval_envs={eval_envs}",
        f"ai.training.log_interval={log_interval}",
        "ai.training.save_interval=0",
        "tracking=none",   # the bench measures training, not a tracking store
        f"ai.training.output_dir={out_dir}",
        f"ai.training.max_seconds={budget_s}",
    ]
    if shared:
        ov += [
            f"algo.learning_rate={SHARED['learning_rate']}",
            f"algo.gamma={SHARED['gamma']}",
            f"algo.gae_lambda={SHARED['gae_lambda']}",
            f"algo.clip_coef={SHARED['clip']}",
            f"algo.ent_coef={SHARED['entropy']}",
            f"algo.reward_scale={SHARED['reward_scale']}",
            f"algo.update_epochs={SHARED['epochs']}",
            f"algo.num_minibatches={SHARED['minibatches']}",
            f"algo.activation={SHARED['activation']}",
            "algo.max_grad_norm=0",
            "algo.init_log_std=-0.37",   # ≈ Brax's initial scale softplus(0) + 0.001
        ]
    return ov


def run_ours(overrides: list[str]) -> dict[str, Any]:
    from joshua.config.compose import compose_system_config
    from joshua.train.trainer import run_training

    config = compose_system_config("train", overrides)
    t = time.perf_counter()
    result = run_training(config)
    wall = time.perf_counter() - t
    steady = [h["sps"] for h in result.history[1:]] or [h["sps"] for h in result.history]
    return {
        "env_steps": result.env_steps,
        "wall_s": wall,
        "train_sps_steady_median": statistics.median(steady) if steady else float("nan"),
        "history": result.history,
    }


def run_ours_seeds(overrides: list[str], seeds: list[int], budget_s: float) -> dict[str, Any]:
    """Our PPO for several seeds at once: one update vmapped over the seeds (`make_update(seeds=)`),
    evaluated as the trainer evaluates (128 deterministic episodes per seed at each log). One run's
    kernels leave an H100 mostly idle, so N seeds cost far less than N runs; their speed is not one
    run's speed (`aggregate_sps` counts all seeds' steps). Each seed's curve, and their mean per log."""
    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env
    from joshua.train.ppo.rollout import evaluate
    from joshua.train.ppo.update import init_train_states, make_mesh, make_update, replicate, reset_envs
    from joshua.train.trainer import ppo_settings

    tc = compose_system_config("train", overrides).ai.training
    cfg = ppo_settings(tc.ppo)
    env, mesh = make_env(tc.task), make_mesh()
    update = make_update(env, cfg, mesh, seeds=len(seeds))
    net = cfg.network(env.action_size)
    evaluate_all = jax.jit(jax.vmap(lambda p, n, k: evaluate(env, net.apply, p, n, k, cfg.eval_envs, cfg.squash)))
    state = init_train_states(env, cfg, seeds)
    env_state = reset_envs(env, jax.vmap(lambda k: jax.random.fold_in(k, 0))(state.key), cfg.num_envs, mesh)
    state = replicate(state, mesh)
    log_every = max(1, int(tc.log_interval or 10))
    runs: dict[str, list[dict[str, float]]] = {str(seed): [] for seed in seeds}
    t0 = time.perf_counter()
    t_log, steps_log, steady = t0, 0, []
    for u in range(cfg.num_updates):
        state, env_state, metrics = update(state, env_state)
        done = u + 1
        if u == 0:  # the first window holds the compile
            jax.block_until_ready(metrics)
            t_log, steps_log = time.perf_counter(), done * cfg.batch_size
        if done % log_every and done != cfg.num_updates:
            continue
        metrics = jax.device_get(metrics)
        now, steps = time.perf_counter(), done * cfg.batch_size
        sps = len(seeds) * (steps - steps_log) / max(now - t_log, 1e-9)
        steady.append(sps)
        keys = jnp.stack([jax.random.fold_in(jax.random.PRNGKey(seed + 1), done) for seed in seeds])
        evals = jax.device_get(evaluate_all(state.params, state.normalizer, keys))
        t_log, steps_log = time.perf_counter(), steps
        for i, seed in enumerate(seeds):
            row = {k: float(np.asarray(v)[i]) for k, v in {**metrics, **evals}.items()}
            runs[str(seed)].append({**row, "env_steps": float(steps), "aggregate_sps": sps})
        log.info("seeds %s, %d steps: eval %s, %.0f env-steps/s (all seeds)", seeds, steps,
                 [round(float(r), 1) for r in evals["eval/episode_return"]], sps)
        if now - t0 > budget_s:
            break
    history = [{"env_steps": rows[0]["env_steps"],
                "eval/episode_return": statistics.mean(r["eval/episode_return"] for r in rows),
                "sps": rows[0]["aggregate_sps"]} for rows in zip(*runs.values(), strict=True)]
    return {"seeds": seeds, "runs": runs, "history": history, "env_steps": history[-1]["env_steps"] if history else 0,
            "wall_s": time.perf_counter() - t0, "aggregate_sps_median": statistics.median(steady[1:] or steady),
            "train_sps_steady_median": float("nan")}  # not one run's speed


# ---------------------------------------------------------------------------------------------
# (c) Brax
# ---------------------------------------------------------------------------------------------
class _Budget(Exception):
    pass


def run_brax(num_timesteps: int, num_evals: int, budget_s: float, num_envs: int, batch_size: int,
             minibatches: int, unroll: int, eval_envs: int, on_progress=None, seed: int = 0) -> dict[str, Any]:
    shim_jax()
    import flax.linen as nn
    from brax import envs
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    env = envs.get_environment("ant", backend="mjx")
    history: list[dict[str, float]] = []
    t0 = time.perf_counter()

    def progress(step: int, metrics: dict) -> None:
        row = {k: float(np.asarray(v)) for k, v in metrics.items() if np.asarray(v).size == 1}
        row["env_steps"] = float(step)
        row["wall_s"] = time.perf_counter() - t0
        history.append(row)
        log.info("brax %d steps: eval %.1f sps %.0f", step, row.get("eval/episode_reward", float("nan")),
                 row.get("training/sps", float("nan")))
        if on_progress is not None:  # a call cut short keeps Brax's speed so far
            on_progress({"history": history, "partial": True, **brax_speed(history)})
        if time.perf_counter() - t0 > budget_s:
            raise _Budget

    stopped = False
    try:
        ppo.train(
            environment=env,
            num_timesteps=num_timesteps,
            num_evals=num_evals,
            reward_scaling=SHARED["reward_scale"],
            episode_length=1000,
            normalize_observations=True,
            action_repeat=1,
            unroll_length=unroll,
            num_minibatches=minibatches,
            num_updates_per_batch=SHARED["epochs"],
            discounting=SHARED["gamma"],
            gae_lambda=SHARED["gae_lambda"],
            clipping_epsilon=SHARED["clip"],
            learning_rate=SHARED["learning_rate"],
            entropy_cost=SHARED["entropy"],
            num_envs=num_envs,
            batch_size=batch_size,
            num_eval_envs=eval_envs,
            deterministic_eval=True,
            seed=seed,
            network_factory=partial(ppo_networks.make_ppo_networks,
                                    policy_hidden_layer_sizes=tuple(SHARED["hidden"]),
                                    value_hidden_layer_sizes=tuple(SHARED["hidden"]),
                                    activation=getattr(nn, SHARED["activation"])),
            progress_fn=progress,
        )
    except _Budget:
        stopped = True
    return {"history": history, "stopped_by_budget": stopped, **brax_speed(history),
            "env_steps": history[-1]["env_steps"] if history else 0}


def brax_speed(history: list[dict[str, float]]) -> dict[str, Any]:
    """Brax's training windows (`training/sps`), their median and fastest after the first."""
    sps = [h["training/sps"] for h in history if "training/sps" in h]
    steady = sps[1:] or sps  # Brax's first epoch includes its compile, as our first window does
    return {"train_sps_windows": sps,
            "train_sps_median": statistics.median(steady) if steady else float("nan"),
            "train_sps_max": max(steady) if steady else float("nan")}


# ---------------------------------------------------------------------------------------------
# same physics: our ant against Brax's, step for step
# ---------------------------------------------------------------------------------------------
def equivalence(steps: int = 5) -> dict[str, Any]:
    """Start our ant in Brax's reset state, apply the same random actions to both and compare
    observation and reward per step (float32 round-off expected)."""
    from brax import envs
    from mujoco import mjx

    from joshua.config.compose import compose_system_config
    from joshua.envs import make_env

    benv = envs.get_environment("ant", backend="mjx")
    env = make_env(compose_system_config("train", ["task=ant"]).ai.training.task)
    key = jax.random.PRNGKey(3)
    bstate = jax.jit(benv.reset)(key)
    state = env.reset(key)
    data = mjx.kinematics(env.model, state.data.replace(qpos=bstate.pipeline_state.qpos,
                                                       qvel=bstate.pipeline_state.qvel))
    state = state.replace(data=data, obs=env._observe(data, state.info))
    bstep, ostep = jax.jit(benv.step), jax.jit(env.step)
    rows = []
    for i in range(steps):
        a = jax.random.uniform(jax.random.PRNGKey(10 + i), (env.action_size,), minval=-1, maxval=1)
        bstate, state = bstep(bstate, a), ostep(state, a)
        rows.append({"step": i + 1, "obs_max_abs_diff": float(jnp.abs(state.obs - bstate.obs).max()),
                     "reward_brax": float(bstate.reward), "reward_ours": float(state.reward)})
    return {"steps": rows, "max_obs_diff": max(r["obs_max_abs_diff"] for r in rows),
            "max_reward_diff": max(abs(r["reward_brax"] - r["reward_ours"]) for r in rows)}


# ---------------------------------------------------------------------------------------------
# plots
# ---------------------------------------------------------------------------------------------
def side_runs(results: dict[str, Any], side: str) -> list[dict[str, Any]]:
    """One side's ant runs ("ours" or "brax"), seed 0 (`{side}_ant`) first, then `{side}_ant_seedK`."""
    names = [name for name in results if name == f"{side}_ant" or name.startswith(f"{side}_ant_seed")]
    return [results[name] for name in sorted(names, key=lambda n: int(n.rpartition("seed")[2] or 0) if "seed" in n else -1)]


def plot(results: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    variants = {k.removeprefix("variant_"): v for k, v in results.items() if k.startswith("variant_") and v.get("history")}
    if side_runs(results, "ours") or side_runs(results, "brax") or variants:
        fig, ax = plt.subplots(figsize=(6, 4))
        for side, metric, style, label in (("ours", "eval/episode_return", "o-", "ours (eval)"),
                                           ("brax", "eval/episode_reward", "s-", "Brax PPO (eval)")):
            for i, run in enumerate(side_runs(results, side)):  # seed 0 solid, further seeds (--seeds) fainter
                h = [r for r in run.get("history", []) if metric in r]
                ax.plot([r["env_steps"] / 1e6 for r in h], [r[metric] for r in h], style, alpha=1.0 if i == 0 else 0.4,
                        color="C0" if side == "ours" else "C1", label=label if i == 0 else None)
        for i, (name, run) in enumerate(variants.items()):  # --variants; with --vmap-seeds, the seeds' mean
            h = [r for r in run["history"] if "eval/episode_return" in r]
            seeds = len(run.get("seeds") or [])
            ax.plot([r["env_steps"] / 1e6 for r in h], [r["eval/episode_return"] for r in h], "^--", color=f"C{2 + i}",
                    label=f"ours, {name} (eval" + (f", mean of {seeds} seeds)" if seeds else ")"))
            for rows in run.get("runs", {}).values():  # each seed faintly: a mean hides a seed that collapses
                ax.plot([r["env_steps"] / 1e6 for r in rows], [r["eval/episode_return"] for r in rows], "-",
                        color=f"C{2 + i}", alpha=0.3, linewidth=0.8)
        ax.set_xlabel("env steps (M)")
        ax.set_ylabel("ant eval return (1000-step episode)")
        ax.set_title(f"ant, 2048 envs, 256-256 — {results['device']}")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out / "ppo_ant_curve.png"
        fig.savefig(path, dpi=110)
        written.append(str(path))
    for task, metric in (("reach", "success"), ("pick_place", "success")):
        run = results.get(f"ours_{task}")
        if not run:
            continue
        h = run["history"]
        fig, ax1 = plt.subplots(figsize=(6, 4))
        xs = [r["env_steps"] / 1e6 for r in h]
        ax1.plot(xs, [r["episode_return"] for r in h], "b-", label="episode return")
        ax1.set_xlabel("env steps (M)")
        ax1.set_ylabel("episode return", color="b")
        ax2 = ax1.twinx()
        ax2.plot(xs, [r.get(metric, float("nan")) for r in h], "g-", label="success rate")
        if any("eval/success_rate" in r for r in h):
            he = [r for r in h if "eval/success_rate" in r]
            ax2.plot([r["env_steps"] / 1e6 for r in he], [r["eval/success_rate"] for r in he], "go", label="eval success")
        ax2.set_ylabel("success rate", color="g")
        ax2.set_ylim(0, 1.05)
        ax1.set_title(f"{task} — {results['device']}")
        fig.tight_layout()
        path = out / f"ppo_{task}_curve.png"
        fig.savefig(path, dpi=110)
        written.append(str(path))
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="outputs/bench_ppo")
    parser.add_argument("--runs", default="/tmp/bench_ppo_runs", help="run dirs (checkpoints) go here, not in --out")
    parser.add_argument("--smoke", action="store_true", help="tiny sizes (CPU check of the code path)")
    parser.add_argument("--ant-budget", type=float, default=170.0, help="seconds for each PPO ant run")
    parser.add_argument("--brax-budget", type=float, default=0.0,
                        help="seconds for Brax's ant run (0 = ant-budget); its evals are slower than ours")
    parser.add_argument("--ant-steps", type=int, default=50_000_000)
    parser.add_argument("--task-budget", type=float, default=70.0, help="seconds for reach / pick_place")
    parser.add_argument("--pick-budget", type=float, default=0.0, help="seconds for pick_place (0 = task-budget)")
    parser.add_argument("--evals", type=int, default=6, help="evaluations per ant run (Brax's num_evals)")
    parser.add_argument("--ceiling-steps", type=int, default=100)
    parser.add_argument("--envs", type=int, default=0, help="envs for the ant runs (0 = 2048)")
    parser.add_argument("--unroll-check", action="store_true", help="time the substep loop rolled and unrolled")
    parser.add_argument("--fast-check", action="store_true",
                        help="time stock MJX and the fused SPD solves (solver.fused_solve); our runs take "
                             "the fastest")
    parser.add_argument("--fast-forms", default="",
                        help="with --fast-check, the comma list of forms to time (of stock,fused; "
                             "all when empty); the first is the physics reference")
    parser.add_argument("--task-log-interval", type=int, default=20)
    parser.add_argument("--equivalence-only", action="store_true",
                        help="only compare our ant with Brax's step for step (cheap; CPU is fine)")
    parser.add_argument("--ours-extra", default=OURS_ANT,
                        help="comma list of overrides for our ant run (default: %(default)s, Brax's scheme with "
                             "a KL guard; '' gives the CleanRL scheme with the shared hyperparameters)")
    parser.add_argument("--variants", default="",
                        help="extra ant runs of ours before the main one: NAME=OV,OV;NAME=OV (overrides as "
                             "--ours-extra), each for --variant-steps steps")
    parser.add_argument("--variant-steps", type=int, default=20_000_000)
    parser.add_argument("--main-from-best-variant", action="store_true",
                        help="our main ant run takes the overrides of the variant with the best last eval return "
                             "(added to --ours-extra); every variant's curve is reported")
    parser.add_argument("--seeds", default="0",
                        help="comma list of seeds: an ant run per side for each (one seed cannot settle a return "
                             "difference of a few %%); seed 0's runs are ours_ant / brax_ant, seed k's "
                             "ours_ant_seedk / brax_ant_seedk, so --merge joins seeds run in separate calls")
    parser.add_argument("--vmap-seeds", default="",
                        help="comma list of seeds: each variant (--variants) runs them all at once, vmapped in one "
                             "update (curves per seed, and their mean, for little more than one run's time)")
    parser.add_argument("--skip", default="",
                        help="comma list of parts to skip: ceiling,ours,brax,reach,pick_place; brax_env leaves "
                             "Brax's env out of the ceiling")
    parser.add_argument("--merge", default="",
                        help="comma list of ppo_throughput.json files of calls on one card (parts of one "
                             "measurement): write their joint summary and curves to --out, run nothing")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.merge:
        results = merge_parts([Path(f) for f in args.merge.split(",") if f])
        results["plots"] = plot(results, out)
        (out / "ppo_throughput.json").write_text(json.dumps(results, indent=1, default=float))
        print(json.dumps(results["summary"], indent=1, default=float))
        return 0
    runs = Path(args.runs)
    skip = set(filter(None, args.skip.split(",")))
    seeds = [int(seed) for seed in args.seeds.split(",") if seed]
    vmap_seeds = [int(seed) for seed in args.vmap_seeds.split(",") if seed]
    smoke = args.smoke
    n_envs = 16 if smoke else (args.envs or SHARED["num_envs"])
    results: dict[str, Any] = {
        "device": device_name(),
        "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime()),
        "jax": jax.__version__,
        "python": platform.python_version(),
        "shared_hyperparameters": SHARED,
        "command": " ".join([sys.executable, *sys.argv]),
    }
    json_path = out / "ppo_throughput.json"
    if args.equivalence_only:
        shim_jax()
        results["equivalence"] = equivalence()
        (out / "ant_equivalence.json").write_text(json.dumps(results, indent=1, default=float))
        print(json.dumps(results["equivalence"], indent=1))
        return 0

    def dump(with_plots: bool = False) -> None:
        if with_plots:
            try:
                results["plots"] = plot(results, out)
            except Exception as err:  # noqa: BLE001 - a plot must not lose the numbers
                log.warning("plot failed: %r", err)
        json_path.write_text(json.dumps(results, indent=1, default=float))

    if "ceiling" not in skip:
        log.info("(a) ceiling")
        results["ceiling"] = ceiling(n_envs, 20 if smoke else args.ceiling_steps, 1 if smoke else 3,
                                     env_forms(args.unroll_check, args.fast_check, args.fast_forms),
                                     "brax_env" not in skip,
                                     on_progress=lambda part: (results.__setitem__("ceiling", part), dump()))
        log.info("ceiling: %s", results["ceiling"])
        dump()
    # Brax's step count per update: batch × minibatches × unroll.
    unroll = SHARED["our_unroll"] if not smoke else 10
    minibatches = SHARED["minibatches"] if not smoke else 4
    # equal data per update: batch × minibatches × 5 (Brax) = envs × unroll (ours)
    brax_batch = n_envs * unroll // (minibatches * SHARED["brax_unroll"])
    per_update = n_envs * unroll
    log_interval = max(1, round(args.ant_steps / per_update / (args.evals - 1)))  # evals as Brax's num_evals
    if smoke:
        log_interval = 1
    # the env form the ceiling measured fastest (same physics either way) for every run of ours; the
    # task's defaults when the ceiling is skipped
    form_best = results.get("ceiling", {}).get("best_form_overrides", [])
    for spec in filter(None, args.variants.split(";")):
        name, _, extra = spec.partition("=")
        log.info("(b') ours, ant, variant %s: %s", name, extra)
        ov = ours_overrides("ant", n_envs, unroll, 2 * per_update if smoke else args.variant_steps, log_interval,
                            8 if smoke else 128, args.ant_budget, runs / f"ours_ant_{name}", shared=True)
        ov += form_best
        try:
            ov += list(filter(None, extra.split(",")))
            run = run_ours_seeds(ov, vmap_seeds, args.ant_budget) if vmap_seeds else run_ours(ov)
            results[f"variant_{name}"] = {"overrides": extra, **run}
        except Exception as err:  # noqa: BLE001 - one bad variant must not lose the others
            log.exception("variant %s failed", name)
            results[f"variant_{name}"] = {"overrides": extra, "error": repr(err), "history": []}
        dump()
    if "ours" not in skip:
        extra = args.ours_extra
        if args.main_from_best_variant and (best := best_variant(results)):
            log.info("main run takes variant %s: %s", best, results[best]["overrides"])
            extra = ",".join(filter(None, [extra, results[best]["overrides"]]))
        # later seeds reuse the first one's compiled update (one per process and settings)
        for seed in seeds:
            name = "ours_ant" + (f"_seed{seed}" if seed else "")
            log.info("(b) ours, ant, seed %d", seed)
            ov = ours_overrides("ant", n_envs, unroll, 2 * per_update if smoke else args.ant_steps, log_interval,
                                8 if smoke else 128, args.ant_budget, runs / name, shared=True)
            if smoke:
                ov += [f"algo.num_minibatches={minibatches}", "ai.training.task.episode_length=20"]
            ov += [*form_best, f"seed={seed}"]
            results[name] = {"overrides": extra, **run_ours(ov + list(filter(None, extra.split(","))))}
            dump(with_plots=True)
    if "brax" not in skip:
        log.info("(c) Brax, ant")
        steps = int(results.get("ours_ant", {}).get("env_steps", 0) or args.ant_steps)
        for seed in seeds:
            name = "brax_ant" + (f"_seed{seed}" if seed else "")
            try:
                results[name] = run_brax(
                    steps, 3 if smoke else args.evals, args.brax_budget or args.ant_budget, n_envs, brax_batch,
                    minibatches, 5, 8 if smoke else 128, seed=seed,
                    on_progress=lambda part, name=name: (results.__setitem__(name, part), dump()))
            except Exception as err:  # noqa: BLE001
                log.exception("brax failed")
                results[name] = {"error": repr(err), "history": []}
            results["summary"] = summarize(results)
            dump(with_plots=True)
    for task in ("reach", "pick_place"):
        if task in skip:
            continue
        log.info("(d) ours, %s", task)
        envs = 16 if smoke else 2048
        t_unroll = 8 if smoke else 32
        budget = (args.pick_budget or args.task_budget) if task == "pick_place" else args.task_budget
        ov = ours_overrides(task, envs, t_unroll, 2 * envs * t_unroll if smoke else 200_000_000,
                            1 if smoke else args.task_log_interval, 8 if smoke else 128, budget,
                            runs / f"ours_{task}", shared=False)
        ov += [f"algo.num_minibatches={4 if smoke else 32}"]
        try:
            results[f"ours_{task}"] = run_ours(ov)
        except Exception as err:  # noqa: BLE001
            log.exception("%s failed", task)
            results[f"ours_{task}"] = {"error": repr(err), "history": []}
        results["summary"] = summarize(results)
        dump(with_plots=True)
    summary = summarize(results)
    results["summary"] = summary
    dump(with_plots=True)
    print(json.dumps(summary, indent=1, default=float))
    return 0


def merge_parts(paths: list[Path]) -> dict[str, Any]:
    """One measurement from calls that each ran some parts on the same card (a call holds at most
    10 minutes): the parts side by side, each call's command kept, and one summary."""
    parts = [json.loads(path.read_text()) for path in paths]
    devices = {part["device"] for part in parts}
    if len(devices) != 1:
        raise SystemExit(f"--merge: the calls ran on different devices ({', '.join(sorted(devices))}); "
                         "speeds compare only on one card")
    merged: dict[str, Any] = {"device": devices.pop(), "date_utc": parts[0]["date_utc"],
                              "commands": [part["command"] for part in parts], "merged_from": [str(p) for p in paths]}
    for part in parts:
        for key, value in part.items():
            if key not in ("device", "date_utc", "command", "summary", "plots"):
                merged.setdefault(key, value)
    merged["summary"] = summarize(merged)
    return merged


def best_variant(results: dict[str, Any]) -> str | None:
    """The variant whose last evaluation returned most (variants run the same number of steps)."""
    last = {name: [h["eval/episode_return"] for h in run.get("history", []) if "eval/episode_return" in h]
            for name, run in results.items() if name.startswith("variant_")}
    scored = {name: evals[-1] for name, evals in last.items() if evals}
    return max(scored, key=scored.get) if scored else None


def summarize(r: dict[str, Any]) -> dict[str, Any]:
    s: dict[str, Any] = {"device": r["device"], "date_utc": r["date_utc"]}
    ceil = r.get("ceiling", {}).get("ours_env_steps_per_s")
    # speed and the last eval from seed 0's runs, else from the lowest seed's (a call of --seeds 3 alone)
    ours = next(iter(side_runs(r, "ours")), {})
    brax = next(iter(side_runs(r, "brax")), {})
    o_sps, b_sps = ours.get("train_sps_steady_median"), brax.get("train_sps_median")
    s.update(ceiling_sps=ceil, brax_env_ceiling_sps=r.get("ceiling", {}).get("brax_env_steps_per_s"),
             brax_training_env_ceiling_sps=r.get("ceiling", {}).get("brax_training_env_steps_per_s"),
             ours_train_sps=o_sps, brax_train_sps=b_sps)
    if o_sps and b_sps:
        s["speed_ratio_ours_over_brax"] = o_sps / b_sps
    if o_sps and brax.get("train_sps_max"):  # against Brax's fastest steady window: robust to a slow one
        s["speed_ratio_ours_over_brax_best"] = o_sps / brax["train_sps_max"]
    if o_sps and ceil:
        s["ours_fraction_of_ceiling"] = o_sps / ceil
    if acting := r.get("ceiling", {}).get("ours_acting_env_steps_per_s"):
        s["ours_acting_sps"] = acting   # rollout with the policy, no learning
    oe = [h for h in ours.get("history", []) if "eval/episode_return" in h]
    be = [h for h in brax.get("history", []) if "eval/episode_reward" in h]
    if oe:
        s["ours_final_eval"] = {"env_steps": oe[-1]["env_steps"], "return": oe[-1]["eval/episode_return"]}
    if be:
        s["brax_final_eval"] = {"env_steps": be[-1]["env_steps"], "return": be[-1]["eval/episode_reward"]}
    finals = {side: [(h[-1]["env_steps"], h[-1][metric]) for run in side_runs(r, side)
                     for h in [[x for x in run.get("history", []) if metric in x]] if h]
              for side, metric in (("ours", "eval/episode_return"), ("brax", "eval/episode_reward"))}
    if max(len(v) for v in finals.values()) > 1:  # --seeds: each run's last evaluation, and their mean
        s["final_eval_by_seed"] = {side: {"runs": v, "mean_return": statistics.mean(x[1] for x in v)}
                                   for side, v in finals.items() if v}
    for name, run in r.items():  # variants: eval return at each logged step, and steady speed
        if name.startswith("variant_") and run.get("history"):
            s[name] = {"overrides": run["overrides"], "sps": run["train_sps_steady_median"],
                       "eval": [(h["env_steps"], round(h["eval/episode_return"], 1)) for h in run["history"]
                                if "eval/episode_return" in h]}
            if "runs" in run:  # --vmap-seeds: the eval above is the seeds' mean; each seed's last one
                s[name].update(seeds=run["seeds"], aggregate_sps=run["aggregate_sps_median"],
                               final_eval_by_seed={seed: h[-1]["eval/episode_return"] for seed, h in run["runs"].items()})
    for task in ("reach", "pick_place"):
        h = r.get(f"ours_{task}", {}).get("history", [])
        if h:
            s[task] = {"env_steps": h[-1]["env_steps"], "train_success": h[-1].get("success"),
                       "eval_success": h[-1].get("eval/success_rate"), "eval_return": h[-1].get("eval/episode_return"),
                       "sps": statistics.median([x["sps"] for x in h[1:]] or [h[-1]["sps"]])}
    return s


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
