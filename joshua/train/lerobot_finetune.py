"""Backend `lerobot`: imitation learning on a LeRobot v3 dataset (what record.py writes), tracked
through our Tracker, written as checkpoints that infer.py loads (SMOL_VLA) and lerobot-train resumes.

Every piece that has a LeRobot implementation is LeRobot's: the policy config class and
`make_policy`, the dataset with the policy's delta timestamps (`make_dataset`), the processors with
the dataset's normalisation stats (`make_pre_post_processors`), the optimizer and scheduler presets
(`make_optimizer_and_scheduler`), the episode-aware sampler, and the checkpoint layout
(`save_checkpoint` / `load_training_state`: <run>/checkpoints/<step>/{pretrained_model,training_state},
`last` → the newest). What is ours is the loop: one device, no accelerate, and no host sync per
step — loss and grad norm stay on the device and are read once per `log_interval` (stock
lerobot-train reads both every step).

`resume=<run dir>` continues from that run's last checkpoint (weights, processors, optimizer,
scheduler, RNG, step and the sampler's place in its epoch) to `steps`. With `val_episodes`, every
`eval_interval` steps and at the end the held-out episodes give `val/loss` and `val/action_mse`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import time
from dataclasses import replace
from pathlib import Path

from joshua.config.errors import ConfigError
from joshua.config.training import LEROBOT_DEFAULTS
from joshua.proto import joshua_pb2
from joshua.train.finetune import dataset as ds
from joshua.train.finetune import policy as pol
from joshua.train.finetune.validation import evaluate, to_float_images
from joshua.train.result import TrainResult

log = logging.getLogger(__name__)

def settings_with_defaults(settings: joshua_pb2.LeRobotTrainingConfig) -> joshua_pb2.LeRobotTrainingConfig:
    """A copy with the unset fields at their defaults (declared once, in joshua/config/training.py)."""
    out = joshua_pb2.LeRobotTrainingConfig()
    out.CopyFrom(settings)
    for name, (value, _) in LEROBOT_DEFAULTS.items():
        if not out.HasField(name):
            setattr(out, name, value)
    return out


def find_resume_checkpoint(path: str) -> Path:
    """A run dir (its checkpoints/last), or one checkpoint dir (<step>/ or its pretrained_model/)."""
    given = Path(path).expanduser()
    for candidate in (given / "checkpoints" / "last", given, given.parent):
        if (candidate / "training_state").is_dir() and (candidate / pol.PRETRAINED_MODEL_DIR).is_dir():
            return candidate.resolve()
    raise FileNotFoundError(
        f"ai.training.resume {path!r}: no LeRobot checkpoint there (looked for training_state/ and "
        f"pretrained_model/ in {given}/checkpoints/last, {given} and {given.parent})"
    )


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask: a container's or taskset's share)."""
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def fit_workers(requested: int, cores: int | None = None) -> int:
    """DataLoader workers for this machine: at most one per core besides the training process's own
    (more only make the processes fight over the cores: 4 workers on 2 cores slow decoding down).
    0 stays 0 (decode in the training process)."""
    cores = usable_cores() if cores is None else cores
    fitted = min(int(requested), max(cores - 1, 0))
    if fitted != requested:
        log.info("ai.training.lerobot.num_workers %d → %d DataLoader worker(s): this machine lets the run use %d CPU "
                 "core(s), and training itself needs one", requested, fitted, cores)
    return fitted


def pipeline_config(settings, source: ds.DatasetSource, policy_config, run_dir: Path, seed: int):
    """LeRobot's TrainPipelineConfig for this run: what its factories and checkpoint writer read."""
    from lerobot.configs.default import DatasetConfig
    from lerobot.configs.train import TrainPipelineConfig

    from joshua.data.writers.lerobot import video_backend

    dataset = DatasetConfig(
        repo_id=source.repo_id,
        root=str(source.root),
        episodes=source.train_episodes,
        video_backend=settings.dataset.video_backend or video_backend(),
    )
    config = TrainPipelineConfig(
        dataset=dataset,
        policy=policy_config,
        output_dir=run_dir,
        job_name=f"joshua_{policy_config.type}",
        seed=seed,
        num_workers=fit_workers(settings.num_workers),
        batch_size=settings.batch_size,
        steps=settings.steps,
        log_freq=settings.log_interval,
        save_freq=settings.save_interval,
        eval_steps=settings.eval_interval if source.val_episodes else 0,
        env_eval_freq=0,
        rename_map=dict(settings.rename_map),
    )
    config.optimizer = policy_config.get_optimizer_preset()
    config.scheduler = policy_config.get_scheduler_preset()
    if settings.learning_rate:
        config.optimizer.lr = settings.learning_rate
        if hasattr(config.scheduler, "peak_lr"):
            config.scheduler.peak_lr = settings.learning_rate
    return config


def make_processors(policy, config, dataset_meta, pretrained: Path | None, resuming: bool):
    """LeRobot's pre/post-processors: new ones with the dataset's stats, or a checkpoint's, re-pointed
    at this device and (unless resuming, when the checkpoint's stats are the truth) this dataset's stats."""
    from lerobot.policies import make_pre_post_processors

    if pretrained is None:
        return make_pre_post_processors(config.policy, dataset_stats=dataset_meta.stats)
    features = {**policy.config.input_features, **policy.config.output_features}
    pre = {
        "device_processor": {"device": config.policy.device},
        "normalizer_processor": {"features": features, "norm_map": policy.config.normalization_mapping},
        "rename_observations_processor": {"rename_map": config.rename_map},
    }
    post = {"unnormalizer_processor": {"features": policy.config.output_features,
                                       "norm_map": policy.config.normalization_mapping}}
    if not resuming:
        pre["normalizer_processor"]["stats"] = dataset_meta.stats
        post["unnormalizer_processor"]["stats"] = dataset_meta.stats
    stats = {} if resuming else {"dataset_stats": dataset_meta.stats}
    return make_pre_post_processors(config.policy, pretrained_path=str(pretrained), preprocessor_overrides=pre,
                                    postprocessor_overrides=post, **stats)


def make_loader(dataset, config, sampler, device: str):
    import torch
    from lerobot.utils.collate import lerobot_collate_fn

    workers = config.num_workers > 0
    return torch.utils.data.DataLoader(
        dataset,
        batch_size=config.batch_size,
        sampler=sampler,
        shuffle=False,
        num_workers=config.num_workers,
        pin_memory=device.startswith("cuda"),
        drop_last=False,
        collate_fn=lerobot_collate_fn if dataset.meta.has_language_columns else None,
        prefetch_factor=config.prefetch_factor if workers else None,
        persistent_workers=config.persistent_workers and workers,
        multiprocessing_context=config.dataloader_multiprocessing_context if workers else None,
    )


def train_lerobot(config: joshua_pb2.SystemConfig, tracker) -> TrainResult:
    tc = config.ai.training
    settings = settings_with_defaults(tc.lerobot)
    # the checkpoint paths first: a wrong one fails in a second, before torch, LeRobot or any weights load
    try:
        resume_from = find_resume_checkpoint(tc.resume) if tc.resume else None
        if resume_from is not None:
            pretrained = resume_from / pol.PRETRAINED_MODEL_DIR
        else:
            pretrained = pol.find_pretrained(settings.policy.path) if settings.policy.path else None
    except FileNotFoundError as err:
        raise ConfigError(str(err)) from err
    import torch
    from lerobot.common.train_utils import (
        get_step_checkpoint_dir,
        get_step_identifier,
        load_training_batch_size,
        load_training_state,
        save_checkpoint,
        should_save_checkpoint,
        update_last_checkpoint,
    )
    from lerobot.datasets import EpisodeAwareSampler, LeRobotDatasetMetadata, compute_sampler_state
    from lerobot.datasets.factory import make_dataset
    from lerobot.optim.factory import make_optimizer_and_scheduler
    from lerobot.policies import make_policy
    from lerobot.utils.random_utils import set_seed
    from lerobot.utils.utils import cycle
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from joshua.data.preload import preload
    from joshua.train.finetune.norms import train_backbone_norms

    run_dir = Path(tc.output_dir or config.run.output_dir or "outputs/train_lerobot").resolve()
    run_dir.mkdir(parents=True, exist_ok=True)

    # 1. the dataset and the policy config, checked against each other before anything heavy loads
    source = ds.open_source(settings.dataset)
    meta = LeRobotDatasetMetadata(source.repo_id, root=source.root)
    device = pol.resolve_device(settings.device)
    policy_config = pol.make_config(settings, device, pretrained)
    pol.check_features(policy_config, meta, dict(settings.rename_map), source.root)
    train_config = pipeline_config(settings, source, policy_config, run_dir, int(tc.seed))

    # 2. LeRobot's pieces: datasets (delta timestamps from the policy), policy, processors, optimizer
    set_seed(int(tc.seed))
    train_set = preload(make_dataset(train_config))
    val_set = None
    if source.val_episodes:
        no_augmentation = replace(train_config.dataset.image_transforms, enable=False)
        val_config = replace(train_config, dataset=replace(train_config.dataset, episodes=source.val_episodes,
                                                           image_transforms=no_augmentation))
        val_set = preload(make_dataset(val_config))
    policy = make_policy(policy_config, ds_meta=train_set.meta, rename_map=train_config.rename_map or None)
    trained_norms = train_backbone_norms(policy)  # before the optimizer, which must see their parameters
    preprocessor, postprocessor = make_processors(policy, train_config, train_set.meta, pretrained,
                                                  resuming=resume_from is not None)
    optimizer, scheduler = make_optimizer_and_scheduler(train_config, policy)
    step = 0
    if resume_from is not None:
        try:
            step, optimizer, scheduler = load_training_state(resume_from, optimizer, scheduler)
        except ValueError as error:  # torch's "parameter group that doesn't match the size"
            raise ConfigError(f"ai.training.resume {resume_from}: its optimizer state does not fit this "
                              f"policy's parameters ({error}); a checkpoint trained with another policy "
                              "config cannot resume, but policy.path=<it> fine-tunes it") from error
        log.info("resumed from %s at step %d", resume_from, step)
        if step >= settings.steps:
            raise ConfigError(f"ai.training.lerobot.steps = {settings.steps}: the checkpoint {resume_from} is "
                              f"already at step {step}; raise steps to continue")

    sampler = EpisodeAwareSampler(
        train_set.meta.episodes["dataset_from_index"],
        train_set.meta.episodes["dataset_to_index"],
        episode_indices_to_use=train_set.episodes,
        drop_n_last_frames=getattr(policy_config, "drop_n_last_frames", 0),
        shuffle=True,
        seed=int(tc.seed),
        absolute_to_relative_idx=train_set.absolute_to_relative_idx,
    )
    if step:
        saved_batch = load_training_batch_size(resume_from) or settings.batch_size
        sampler.load_state_dict(compute_sampler_state(step, len(sampler), saved_batch, 1))
    batches = cycle(make_loader(train_set, train_config, sampler, device))
    val_loader = None
    if val_set is not None:
        val_loader = make_loader(val_set, train_config, None, device)  # persistent workers: no respawn per pass

    camera_keys = list(train_set.meta.camera_keys)
    use_amp = bool(policy_config.use_amp) and device.startswith("cuda")
    if device.startswith("cuda"):  # lerobot-train's CUDA settings, so both run the same kernels
        torch.backends.cudnn.benchmark = True
        torch.backends.cuda.matmul.allow_tf32 = True

    def autocast():
        if use_amp:
            return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    num_params = sum(p.numel() for p in policy.parameters())
    learnable = sum(p.numel() for p in policy.parameters() if p.requires_grad)
    tracker.log_params({
        **ds.identity(source, train_set.num_frames, val_set.num_frames if val_set is not None else 0),
        "policy.type": policy_config.type,
        "policy.pretrained": str(pretrained or ""),
        "policy.num_params": num_params,
        "policy.num_learnable_params": learnable,
        "resume.checkpoint": str(resume_from or ""),
        "resume.step": step,
    })
    tracker.set_tags({"device": f"{device}:{torch.cuda.get_device_name(device)}" if device.startswith("cuda") else device,
                      "policy": policy_config.type})
    log.info("%s policy (%s params, %s learnable) on %s; %d train frames (episodes %s), %d val frames; "
             "batch %d, steps %d→%d", policy_config.type, f"{num_params:,}", f"{learnable:,}", device,
             train_set.num_frames, source.train_episodes, val_set.num_frames if val_set else 0,
             settings.batch_size, step, settings.steps)
    if trained_norms:
        log.info("the vision backbone has no pretrained weights: its %d batch norms train", trained_norms)

    # 3. the loop: forward, backward, clip, step; the host reads the device once per log interval
    clip = float(train_config.optimizer.grad_clip_norm or 0.0)
    params = [p for p in policy.parameters() if p.requires_grad]
    on_cuda = device.startswith("cuda")
    has_update = callable(getattr(policy, "update", None))
    history: list[dict[str, float]] = []
    max_seconds = float(tc.max_seconds)
    last_checkpoint: Path | None = None
    start_step = step
    loss_sum = torch.zeros((), device=device)
    grad_sum = torch.zeros((), device=device)
    window_steps, data_s = 0, 0.0
    if on_cuda:
        torch.cuda.reset_peak_memory_stats(device)
    policy.train()
    t_start = t_window = time.perf_counter()
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), TextColumn("{task.fields[status]}"),
                  TimeElapsedColumn(), TimeRemainingColumn()) as progress:
        bar = progress.add_task(f"lerobot {policy_config.type}", total=settings.steps, completed=step,
                                status="loading")
        while step < settings.steps:
            t_data = time.perf_counter()
            batch = preprocessor(to_float_images(next(batches), camera_keys, device))
            data_s += time.perf_counter() - t_data
            with autocast():
                loss, _ = policy.forward(batch)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(params, clip if clip > 0 else float("inf"))
            optimizer.step()
            optimizer.zero_grad(set_to_none=True)
            if scheduler is not None:
                scheduler.step()
            if has_update:
                policy.update()
            loss_sum += loss.detach().float()
            grad_sum += grad_norm.detach().float()
            window_steps += 1
            step += 1
            last = step == settings.steps
            if (max_seconds and not last and step % settings.log_interval == 0
                    and time.perf_counter() - t_start > max_seconds):
                last = True   # a wall-clock budget (a preemptible slot): stop here with a checkpoint
                log.warning("ai.training.max_seconds %.0f reached at step %d; stopping (resume=%s continues)",
                            max_seconds, step, run_dir)

            if step % settings.log_interval == 0 or last:
                mean_loss = float(loss_sum) / window_steps  # the one host sync of the window
                now = time.perf_counter()
                metrics = {
                    "loss": mean_loss,
                    "grad_norm": float(grad_sum) / window_steps,
                    "learning_rate": optimizer.param_groups[0]["lr"],
                    "samples_per_s": window_steps * settings.batch_size / max(now - t_window, 1e-9),
                    "data_s": data_s / window_steps,
                    "epoch": step * settings.batch_size / train_set.num_frames,
                }
                if on_cuda:
                    metrics["gpu_mem_gb"] = torch.cuda.max_memory_allocated(device) / 2**30
                    torch.cuda.reset_peak_memory_stats(device)
                if not math.isfinite(mean_loss):
                    raise FloatingPointError(f"training loss is {mean_loss} at step {step}; lower the learning "
                                             "rate (ai.training.lerobot.learning_rate) or check the dataset")
                history.append({"step": float(step), **metrics})
                tracker.log_metrics(metrics, step=step)
                status = (f"step {step}  loss {mean_loss:.4f}  {metrics['samples_per_s']:,.1f} samples/s  "
                          f"lr {metrics['learning_rate']:.2e}")
                progress.update(bar, completed=step, status=status)
                if not progress.console.is_terminal:
                    log.info("%s", status)
                loss_sum.zero_()
                grad_sum.zero_()
                window_steps, data_s = 0, 0.0
                t_window = time.perf_counter()

            if val_loader is not None and (step % settings.eval_interval == 0 or last):
                scores = evaluate(policy, preprocessor, postprocessor, val_loader, camera_keys,
                                  settings.eval_batches, autocast, device)
                tracker.log_metrics(scores, step=step)
                if not history or history[-1]["step"] != step:
                    history.append({"step": float(step)})
                history[-1].update(scores)
                log.info("step %d: val loss %.4f, action mse %.5f", step, scores["val/loss"],
                         scores["val/action_mse"])
                t_window = time.perf_counter()  # validation time is not training time

            if last or should_save_checkpoint(step, settings.save_interval, settings.steps):
                last_checkpoint = get_step_checkpoint_dir(run_dir, settings.steps, step)
                save_checkpoint(last_checkpoint, step, train_config, policy, optimizer, scheduler,
                                preprocessor, postprocessor, num_processes=1, batch_size=settings.batch_size)
                update_last_checkpoint(last_checkpoint)
                log.info("checkpoint %s", last_checkpoint)
                t_window = time.perf_counter()
            if last:
                break

    elapsed = time.perf_counter() - t_start
    samples_per_s = (step - start_step) * settings.batch_size / max(elapsed, 1e-9)
    if last_checkpoint is not None:
        tracker.log_artifact(last_checkpoint / pol.PRETRAINED_MODEL_DIR,
                             f"checkpoints/{get_step_identifier(step, settings.steps)}/pretrained_model")
    final_val = next((h["val/loss"] for h in reversed(history) if "val/loss" in h), None)
    final_train = next((h["loss"] for h in reversed(history) if "loss" in h), float("nan"))
    objective = -(final_val if final_val is not None else final_train)
    tracker.log_metrics({"final/objective": objective, "final/samples_per_s": samples_per_s,
                         "final/steps": float(step), "final/wall_s": elapsed}, step=step)
    log.info("done: %d steps, %.1f samples/s overall, objective %.4f, checkpoint %s", step, samples_per_s,
             objective, last_checkpoint)
    return TrainResult(objective=objective, env_steps=step, run_dir=str(run_dir),
                       checkpoint=str(last_checkpoint / pol.PRETRAINED_MODEL_DIR) if last_checkpoint else None,
                       history=history, sps=samples_per_s)
