"""Training entry: `run_training(SystemConfig) -> TrainResult`, dispatched on ai.training.backend.

`mjx`: PPO (joshua/train/ppo) on an MJX task (joshua/envs). The host loop only dispatches the
jitted update and, every `log_interval` updates, reads the metrics (one sync), prints the progress
line and reports through the tracker; every `save_interval` updates (and at the end) it writes a
checkpoint, every `video_interval` updates (and at the end) a rollout video. `resume=<dir>`
restores params, optimiser state, normaliser, RNG and step counters from the newest checkpoint
there and continues to total_timesteps.

`lerobot`: imitation learning on a LeRobot v3 dataset (joshua/train/lerobot_finetune.py); its
TrainResult counts optimizer steps in `env_steps` and samples/s in `sps`.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import fields
from pathlib import Path
from typing import Any

import jax
import numpy as np

from joshua.config.compile import message_to_dict
from joshua.config.errors import ConfigError
from joshua.config.secrets import redact_config
from joshua.config.training import (
    BACKENDS,
    SCHEME_POLICY,
    TRAINING_DEFAULTS,
    VIEWERS,
    ppo_values_from_message,
)
from joshua.proto import joshua_pb2
from joshua.train.result import TrainResult

log = logging.getLogger(__name__)


def run_training(config: joshua_pb2.SystemConfig) -> TrainResult:
    """One tracked run: the tracker opens first, so any error after it (a bad term name, a
    diverged update) marks the run FAILED with the error, and Ctrl-C marks it KILLED. Only joining a
    multi-process group (`ai.training.distributed`) comes before it, so that only process 0 tracks."""
    from joshua.tracking import NullTracker, make_tracker
    from joshua.train.distributed import initialize_from_config, is_primary

    if (config.ai.training.backend or "mjx") != "lerobot":  # JAX backends: only process 0 of several tracks
        initialize_from_config(config.ai.training)
    with (make_tracker(config) if is_primary() else NullTracker()) as tracker:
        backend = config.ai.training.backend or "mjx"
        if backend not in BACKENDS:
            raise ConfigError(
                f"ai.training.backend {backend!r} is not supported here; allowed: {', '.join(BACKENDS)}"
            )
        try:
            if backend == "lerobot":
                from joshua.train.lerobot_finetune import train_lerobot  # torch + LeRobot only when asked for

                return train_lerobot(config, tracker)
            return train_mjx(config, tracker)
        except Exception as err:
            if interrupted(err):   # Ctrl-C inside a library that wrapped it (JAX's pytree __eq__ does)
                raise KeyboardInterrupt from err
            raise


def interrupted(err: BaseException) -> bool:
    """Whether a KeyboardInterrupt is in `err`'s chain of causes."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return True
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return False


def ppo_settings(ppo: joshua_pb2.PPOConfig):
    """PPOConfig → PPOSettings: fields as written, unset ones the default (joshua/config/training.py
    declares each default once; a finalized config has every field set already)."""
    from joshua.train.ppo.update import PPOSettings

    return ppo_values_from_message(ppo, PPOSettings)


# The settings that fix the layout of the saved parameters and optimizer state (the scheme fixes the
# policy distribution).
LAYOUT_SETTINGS = ("hidden_sizes", "activation", "shared_backbone", "policy_distribution")
# What every checkpoint of this trainer records about how its optimizer state is stored (with the
# network's STACKED_TRUNKS): over one flat parameter vector, which the minibatch steps carry.
# A checkpoint without these records was written in a layout that is no longer built.
SAVED_OPT_STATE = {"flat_params": True}


def check_resumable(metadata: dict[str, Any], cfg, resume: str, env=None) -> None:
    """A checkpoint restores only into the task spec and layout it was saved with: name what differs."""
    from joshua.train.ppo.networks import OLDER_CHECKPOINT_NETWORK, stacked_layout_error

    if env is not None:
        spec = env.metadata()
        differ = [f"{name} {metadata.get(name)!r} (this run: {spec[name]!r})"
                  for name in ("task", "observation_size", "action_size")
                  if name in metadata and metadata[name] != spec[name]]
        if differ:
            raise ConfigError(f"ai.training.resume={resume}: the checkpoint does not fit this run; it has "
                              f"{', '.join(differ)}; resume it with task={metadata.get('task')} or start a new run")

    saved = {**OLDER_CHECKPOINT_NETWORK, **metadata.get("ppo", {}), **metadata.get("network", {})}
    if (why := stacked_layout_error(saved)) is not None:
        raise ConfigError(f"ai.training.resume={resume}: {why}")
    if not saved.get("flat_params", False):
        raise ConfigError(f"ai.training.resume={resume}: the checkpoint holds its optimizer state per parameter "
                          "(its ppo metadata lacks flat_params: true), an older layout that this version no "
                          "longer builds: the optimizer state is over one flat parameter vector now; start a "
                          "new run")
    for name in LAYOUT_SETTINGS:
        was, now = saved.get(name), getattr(cfg, name)
        if name == "hidden_sizes":
            was, now = list(was or []), list(now)
        if was == now:
            continue
        if name == "policy_distribution":
            scheme = next((s for s, (distribution, _) in SCHEME_POLICY.items() if distribution == was), "?")
            raise ConfigError(f"ai.training.resume={resume}: the checkpoint's policy is {was!r} (scheme {scheme!r}), "
                              f"this run's is {now!r} (scheme {cfg.scheme!r}); set algo.scheme={scheme} to "
                              "resume it")
        raise ConfigError(f"ai.training.resume={resume}: the checkpoint was trained with algo.{name}="
                          f"{was!r}, this run has {now!r}; set algo.{name} to the checkpoint's value "
                          f"to resume it")


_COMPILED: dict[tuple, tuple[Any, Any]] = {}


def _env_and_update(task: joshua_pb2.TaskConfig, cfg, mesh):
    """Build (env, jitted update) once per (task, settings, devices) in this process, so a resumed
    or repeated run in the same process reuses the compiled update."""
    from dataclasses import replace

    from joshua.envs import make_env
    from joshua.train.ppo.update import make_update

    # The run length only matters to the update through an annealed learning rate.
    shape_cfg = cfg if cfg.anneal_lr else replace(cfg, total_timesteps=1, eval_envs=0)
    key = (task.SerializeToString(deterministic=True), shape_cfg, tuple(d.id for d in mesh.devices.flat))
    if key not in _COMPILED:
        env = make_env(task)
        _COMPILED[key] = (env, make_update(env, cfg, mesh))
    return _COMPILED[key]


def _scalar_dict(metrics: dict[str, Any]) -> dict[str, float]:
    return {k: float(np.asarray(v)) for k, v in jax.device_get(metrics).items()}


# Means over the episodes that ended in one update: absent (0) when none did.
EPISODIC = ("episode_return", "episode_length", "success", "diverged")
# Which statistic `episode_return` holds in a progress line / the objective (docs/training.md).
STAT_WORDS = {
    "eval": "eval return (deterministic policy)",
    "ended": "mean return of the newest episodes that ended, {age} update(s) before the last",
    "in_progress": "return so far of the episodes in progress (none has ended yet)",
}


class EpisodeStats:
    """The episode statistic a progress line shows, never a silent 0: the means of the newest
    update in which episodes ended, carried across updates until new ones end, or, before any
    episode ended, the return so far of the episodes in progress (`running/*`). The per-update
    metrics stay on the device until a log point reads them all in its one sync."""

    def __init__(self) -> None:
        self.pending: list[dict[str, Any]] = []
        self.carried: dict[str, float] | None = None
        self.carried_at = 0   # the update whose episodes those were

    def add(self, metrics: dict[str, Any]) -> None:
        self.pending.append({k: metrics[k] for k in ("episodes", *EPISODIC) if k in metrics})

    def read(self, m: dict[str, float], update: int) -> str:
        """Put the statistic into `m` (episode_* keys, `episode_stat_age` in updates) and say which it is."""
        host = jax.device_get(self.pending)
        first = update - len(host) + 1
        self.pending = []
        for i, per_update in reversed(list(enumerate(host))):
            if float(per_update.get("episodes", 0)) > 0:
                self.carried = {k: float(np.asarray(v)) for k, v in per_update.items() if k in EPISODIC}
                self.carried_at = first + i
                break
        if self.carried is not None:
            m.update(self.carried)
            m["episode_stat_age"] = float(update - self.carried_at)
            return "ended"
        for name in ("episode_return", "episode_length"):
            if f"running/{name}" in m:
                m[name] = m[f"running/{name}"]
        for name in EPISODIC[2:]:
            m.pop(name, None)  # an in-progress episode has no success or divergence yet
        return "in_progress"


def train_mjx(config: joshua_pb2.SystemConfig, tracker) -> TrainResult:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from joshua.tracking import NullTracker
    from joshua.train import checkpoint as ckpt
    from joshua.train.distributed import initialize_from_config, is_primary, process_0_decides
    from joshua.train.ppo.networks import STACKED_TRUNKS
    from joshua.train.ppo.rollout import evaluate
    from joshua.train.ppo.update import init_train_state, make_mesh, replicate, reset_envs

    tc = config.ai.training
    initialize_from_config(tc)  # idempotent; before make_mesh, so the mesh spans every process's devices
    primary = is_primary()  # process 0 writes checkpoints, videos and tracking; all run the update
    if not primary:
        tracker = NullTracker()
    if not tc.task.name:
        raise ConfigError("ai.training.task.name is required (e.g. task=reach)")
    viewer = tc.viewer or "none"
    if viewer not in VIEWERS:
        raise ConfigError(f"ai.training.viewer {viewer!r}: allowed {', '.join(VIEWERS)}")
    cfg = ppo_settings(tc.ppo)
    warn_if_gpu_sized_on_cpu(cfg)
    enable_compilation_cache()
    run_dir = Path(tc.output_dir or config.run.output_dir or f"outputs/train_{tc.task.name}")
    run_dir.mkdir(parents=True, exist_ok=True)
    if tc.resume:  # a path without a checkpoint fails now, not after the env's programs are built
        ckpt.find_checkpoint(tc.resume)
    mesh = make_mesh()
    env, update = _env_and_update(tc.task, cfg, mesh)
    net = cfg.network(env.action_size)
    log.info("task %s: obs %d, actions %d, dt %.3fs (%d substeps), %d envs on %d device(s) (%s)",
             tc.task.name, env.observation_size, env.action_size, env.dt, env.substeps, cfg.num_envs,
             mesh.devices.size, jax.devices()[0].platform)

    state = init_train_state(env, cfg, int(tc.seed))
    if tc.resume:
        source, state, _ = ckpt.load_checkpoint(tc.resume, state,
                                                check=lambda meta: check_resumable(meta, cfg, tc.resume, env))
        log.info("resumed from %s at %d env steps (update %d)", source, int(state.env_steps), int(state.update))
    state = replicate(state, mesh)
    env_key = jax.random.fold_in(state.key, int(state.update))
    env_state = reset_envs(env, env_key, cfg.num_envs, mesh)

    metadata = {
        **env.metadata(),
        "network": {"hidden_sizes": list(cfg.hidden_sizes), "activation": cfg.activation,
                    "shared_backbone": cfg.shared_backbone, "init_log_std": cfg.init_log_std,
                    "policy_distribution": cfg.policy_distribution, "network_init": cfg.network_init,
                    **STACKED_TRUNKS},
        "ppo": {**{f.name: getattr(cfg, f.name) for f in fields(cfg)}, **SAVED_OPT_STATE},
        "seed": int(tc.seed),
        "config": message_to_dict(redact_config(config)),  # metadata.json is written: no secrets in it
    }
    eval_fn = None
    if cfg.eval_envs:
        eval_fn = jax.jit(lambda p, n, k: evaluate(env, net.apply, p, n, k, cfg.eval_envs, cfg.squash))
    videos_on = primary and (viewer in ("video", "live") or tc.video_interval > 0)
    live = None
    if viewer == "live" and primary:
        from joshua.train.video import LiveViewer, can_open_viewer

        if can_open_viewer():
            live = LiveViewer(env.mj_model)
        else:
            log.warning("viewer=live needs a display (DISPLAY is unset); rendering mp4 videos instead")
    max_seconds = float(tc.max_seconds)  # wall-clock budget: stop early at a log point
    recorder = None
    if videos_on:
        from joshua.train.video import make_recorder

        video_steps = tc.video_steps if tc.HasField("video_steps") else min(env.episode_length, 300)
        recorder = make_recorder(env, net.apply, int(video_steps),
                                 cfg.squash)

    start_update, total = int(state.update), cfg.num_updates
    log_every = max(1, int(tc.log_interval if tc.HasField("log_interval") else TRAINING_DEFAULTS["log_interval"][0]))
    save_every = int(tc.save_interval if tc.HasField("save_interval") else TRAINING_DEFAULTS["save_interval"][0])
    history: list[dict[str, float]] = []
    videos: list[str] = []
    last_ckpt: Path | None = None
    objective = float("nan")
    # checkpoints/best: the state of the highest eval return so far (a late collapse keeps it)
    best_return = ckpt.best_eval_return(run_dir)
    best_ckpt = ckpt.best_checkpoint_dir(run_dir) if math.isfinite(best_return) else None

    def make_video(tag: str) -> None:
        from joshua.train.video import render_mp4

        key = jax.random.fold_in(jax.random.PRNGKey(int(tc.seed)), int(state.update))
        # host copies: the recording runs on this process's device only (no other process joins it)
        frames = jax.device_get(recorder(*jax.device_get((state.params, state.normalizer)), key))
        if live is not None:
            live.play(frames, env.dt)
            return
        path = render_mp4(env.mj_model, frames, run_dir / "videos" / f"{tag}.mp4", 1.0 / env.dt,
                          camera=_video_camera(env))
        videos.append(str(path))
        tracker.log_artifact(str(path), "videos")
        log.info("video: %s", path)

    tracker.set_tags({"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
                      "num_devices": mesh.devices.size})
    with Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"),
        TimeElapsedColumn(), TimeRemainingColumn(), transient=False, disable=not primary,
    ) as progress:
        bar = progress.add_task(f"ppo {tc.task.name}", total=total, completed=start_update, status="compiling")
        t_log, steps_log = time.perf_counter(), int(state.env_steps)
        t_start, steps_start = t_log, steps_log
        t_wall = t_log
        stats = EpisodeStats()
        stat_source = "in_progress"
        for u in range(start_update, total):
            state, env_state, metrics = update(state, env_state)
            stats.add(metrics)
            done_updates = u + 1
            last = done_updates == total
            if u == start_update and not last:  # one extra sync: SPS excludes the compile
                jax.block_until_ready(metrics)
                log.info("first update %.1f s (compiling, or loading it from the compilation cache %s)",
                         time.perf_counter() - t_wall, jax.config.jax_compilation_cache_dir or "(off)")
                if log_every > 1:  # else this update's line is the first, and its SPS is all there is
                    t_log, steps_log = time.perf_counter(), done_updates * cfg.batch_size
            if done_updates % log_every == 0 or last:
                m = _scalar_dict(metrics)  # the one host sync per log interval
                stat_source = stats.read(m, done_updates)
                now, steps = time.perf_counter(), done_updates * cfg.batch_size
                m["sps"] = (steps - steps_log) / max(now - t_log, 1e-9)
                t_log, steps_log = now, steps
                if eval_fn is not None:
                    ek = jax.random.fold_in(jax.random.PRNGKey(int(tc.seed) + 1), done_updates)
                    m.update(_scalar_dict(eval_fn(state.params, state.normalizer, ek)))
                    t_log = time.perf_counter()  # evaluation time is not training time
                m["env_steps"] = float(steps)
                m["wall_s"] = now - t_wall  # since the run started, compile included: time to a result
                # the adaptive schedule reports its own (stateful) rate
                m.setdefault("learning_rate", cfg.learning_rate * ((1 - done_updates / total) if cfg.anneal_lr else 1.0))
                history.append(m)
                tracker.log_metrics(m, step=steps)
                if primary and eval_fn is not None and m["eval/episode_return"] > best_return:  # NaN never is
                    best_return = m["eval/episode_return"]
                    evals = {k: v for k, v in m.items() if k.startswith("eval/")}
                    best_ckpt = ckpt.save_checkpoint(run_dir, state, {**metadata, "eval": evals}, name=ckpt.BEST_DIR)
                    t_log = time.perf_counter()  # nor is saving it
                status = f"{steps:,} steps  {m['sps']:,.0f} sps  " + _episode_words(m, stat_source)
                if "success" in m:
                    status += f"  success {m['success']:.2f}"
                if "eval/episode_return" in m:
                    status += f"  eval {m['eval/episode_return']:.2f}"
                progress.update(bar, completed=done_updates, status=status)
                if not progress.console.is_terminal:  # logs and CI: one line per log interval
                    log.info("update %d/%d: %s", done_updates, total, status)
            out_of_time = bool(max_seconds) and done_updates % log_every == 0 and process_0_decides(
                time.perf_counter() - t_start > max_seconds)
            if out_of_time and not last:
                log.warning("max_seconds %.0f reached after %d updates; stopping", max_seconds, done_updates)
                last = True
            if primary and ((save_every and done_updates % save_every == 0) or last):
                last_ckpt = ckpt.save_checkpoint(run_dir, state, metadata)
            if recorder is not None and ((tc.video_interval and done_updates % tc.video_interval == 0) or last):
                make_video(f"update_{done_updates:06d}")
            if last:
                break
        # named, so neither overwrites the other in the store: checkpoints/last, checkpoints/best
        if last_ckpt is not None:
            tracker.log_artifact(str(last_ckpt), f"{ckpt.CHECKPOINTS_DIR}/last")
            tracker.set_tags({"checkpoint.last": last_ckpt.name})
        if best_ckpt is not None and primary:
            tracker.log_artifact(str(best_ckpt), f"{ckpt.CHECKPOINTS_DIR}/{ckpt.BEST_DIR}")
            tracker.set_tags({"checkpoint.best_eval_return": f"{best_return:.4f}"})
            log.info("best eval return %.2f: %s", best_return, best_ckpt)
    if live is not None:
        live.close()
    elapsed = time.perf_counter() - t_start
    end_steps = int(jax.device_get(state.env_steps))
    source = "none"
    if history:
        final = history[-1]
        source = "eval" if "eval/episode_return" in final else stat_source
        objective = final.get("eval/episode_return", final.get("episode_return", float("nan")))
        if not math.isfinite(objective):
            objective = float("nan")
    sps = (end_steps - steps_start) / max(elapsed, 1e-9)
    words = STAT_WORDS.get(source, "no log point").format(
        age=int(history[-1].get("episode_stat_age", 0)) if history else 0)
    log.info("done: %d env steps, %.0f steps/s overall, objective %.3f (%s), checkpoint %s",
             end_steps, sps, objective, words, last_ckpt)
    tracker.set_tags({"objective.source": source})
    tracker.log_metrics({"final/objective": objective, "final/sps": sps, "final/env_steps": float(end_steps),
                         "final/wall_s": elapsed}, step=end_steps)
    return TrainResult(objective=objective, env_steps=end_steps, run_dir=str(run_dir),
                       checkpoint=str(last_ckpt) if last_ckpt else None, history=history, videos=videos, sps=sps,
                       best_checkpoint=str(best_ckpt) if best_ckpt else None)


def _episode_words(m: dict[str, float], source: str) -> str:
    """The episode part of a progress line, saying which statistic it is."""
    if source == "in_progress":
        return f"return so far {m['episode_return']:.2f} at step {m['episode_length']:.0f} (episodes in progress)"
    age = int(m.get("episode_stat_age", 0))
    when = "ended in the last update" if age == 0 else f"ended {age} update(s) ago"
    return f"return {m['episode_return']:.2f}  len {m['episode_length']:.0f} ({when})"


# A run this big on a CPU is hours of compile-then-crawl; the quick preset is minutes.
GPU_SIZED_ENVS = 1024
GPU_SIZED_STEPS = 10_000_000


def warn_if_gpu_sized_on_cpu(cfg) -> bool:
    """One warning when JAX sees only a CPU and the run is sized for a GPU; True when it warned."""
    if jax.default_backend() != "cpu":
        return False
    if cfg.num_envs < GPU_SIZED_ENVS and cfg.total_timesteps < GPU_SIZED_STEPS:
        return False
    log.warning("JAX sees only a CPU, and this run is sized for a GPU (%d envs, %s env steps); for a "
                "run of minutes on a CPU use `python train.py experiment=reach_quick` (or lower "
                "algo.num_envs / algo.total_timesteps)", cfg.num_envs, f"{cfg.total_timesteps:,}")
    return True


# Programs that take longer than this to compile are kept on disk between launches.
COMPILE_CACHE_MIN_SECONDS = 1.0


def enable_compilation_cache(directory: str | Path | None = None) -> Path | None:
    """JAX's persistent compilation cache, so a second launch (or a sweep's next job) loads the
    compiled update instead of compiling it again. `JOSHUA_JAX_CACHE` overrides the folder
    (default outputs/jax_cache; "off" disables it). The first setting in a process wins: JAX reads
    it at its first compile."""
    import os

    chosen = os.environ.get("JOSHUA_JAX_CACHE", str(directory or Path("outputs") / "jax_cache"))
    if chosen.lower() in ("off", "none", ""):
        return None
    path = Path(chosen).resolve()
    if jax.config.jax_compilation_cache_dir:  # set already (by the user, or an earlier run here)
        return Path(jax.config.jax_compilation_cache_dir)
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:  # JAX's own knob wins
        jax.config.update("jax_persistent_cache_min_compile_time_secs", COMPILE_CACHE_MIN_SECONDS)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    log.debug("jax compilation cache: %s", path)
    return path


def _video_camera(env) -> str | None:
    cam = (env.ctx.params or {}).get("camera")
    if cam:
        return cam
    import mujoco

    for name in ("front", "track"):
        if mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_CAMERA, name) >= 0:
            return name
    return None
