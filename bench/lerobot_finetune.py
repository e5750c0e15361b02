#!/usr/bin/env python
"""LeRobot fine-tuning throughput: our `backend=lerobot` loop vs stock `lerobot-train`, one run.

Records a synthetic LeRobot v3 dataset with our LeRobot writer (what record.py writes: two
cameras, 7-dim state and action, AV1 video), builds a SmolVLA checkpoint offline
(joshua.tools.tiny_smolvla: the full-size SmolVLM2-500M architecture with random weights, or the
tiny one), then trains the same policy config on the same dataset with the same batch size, steps,
workers and seed twice:

- ours: `joshua.train.lerobot_finetune.train_lerobot` (tracking off), in this process;
- stock: `python -m lerobot.scripts.lerobot_train --policy.path=<checkpoint> ...` as a subprocess.

Both are timed the same way, by wall clock between metric lines: samples/s over the steps after
the first log window (`--log-every` steps: start-up, cuDNN autotuning and worker spawn are
excluded), and peak GPU memory (`torch.cuda.max_memory_allocated`, which both report). Writes
JSON + a Markdown table to --out.

GPU (one call, ≤ 10 min): python3 bench/lerobot_finetune.py --out $OUT
CPU (the tiny model's end-to-end loop: record → fine-tune → load + one chunk):
     python bench/lerobot_finetune.py --cpu
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")

log = logging.getLogger("bench.lerobot_finetune")

CAMERAS = ("front", "wrist")
JOINTS = 7
TASK = "reach the target"
STOCK_LINE = re.compile(r"step:(\d+)\b.*?loss:([\d.eE+-]+)")
STOCK_MEM = re.compile(r"mem_gb:([\d.]+)")


def record(root: Path, episodes: int, length: int, image_hw: tuple[int, int], fps: int = 30) -> float:
    """A dataset written by our LeRobot writer; smooth images and trajectories. Returns seconds."""
    from joshua.data.episodes import CameraSpec, DatasetSchema, Frame
    from joshua.data.writers import make_writer
    from joshua.proto import joshua_pb2

    start = time.perf_counter()
    height, width = image_hw
    spec = DatasetSchema(fps=float(fps), cameras=tuple(CameraSpec(c, height, width) for c in CAMERAS),
                         state_names=tuple(f"j{i}" for i in range(JOINTS)),
                         action_names=tuple(f"j{i}" for i in range(JOINTS)), robot_type="sim_arm")
    writer = make_writer(root, spec, joshua_pb2.DataStoreConfig(format=joshua_pb2.DataStoreConfig.LEROBOT))
    writer.open()
    yy, xx = np.mgrid[0:height, 0:width]
    for ep in range(episodes):
        writer.begin_episode()
        for i in range(length):
            phase = 2 * np.pi * i / length
            state = (0.5 * np.sin(np.arange(JOINTS) + phase + ep)).astype(np.float32)
            action = (0.5 * np.sin(np.arange(JOINTS) + phase + ep + 0.3)).astype(np.float32)
            base = ((xx + yy + 4 * i + 30 * ep) % 200 + 20).astype(np.uint8)
            image = np.repeat(base[..., None], 3, axis=2)
            writer.add_frame(Frame(images={"front": image, "wrist": image[::-1].copy()}, state=state,
                                   action=action, task=TASK, stamp=i / fps))
        writer.end_episode()
    writer.close()
    return time.perf_counter() - start


def steady_rate(points: list[tuple[int, float]], batch: int) -> float:
    """Samples/s between the first and the last (step, wall time) metric line."""
    (s0, t0), (s1, t1) = points[0], points[-1]
    return (s1 - s0) * batch / max(t1 - t0, 1e-9)


def run_ours(args, dataset: Path, checkpoint: Path | None, out_dir: Path, policy_type: str = "",
             overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Our loop: fine-tune `checkpoint`, or (checkpoint None) train `policy_type` from scratch."""
    from joshua.proto import joshua_pb2
    from joshua.tracking import NullTracker
    from joshua.train.lerobot_finetune import train_lerobot

    config = joshua_pb2.SystemConfig(operation_mode=joshua_pb2.TRAINING)
    training = config.ai.training
    training.backend, training.seed, training.output_dir = "lerobot", args.seed, str(out_dir)
    settings = training.lerobot
    if checkpoint is not None:
        settings.policy.path = str(checkpoint)
    settings.policy.type = policy_type
    if overrides:
        settings.policy.overrides.update(overrides)
    settings.dataset.root = str(dataset)
    settings.steps, settings.batch_size, settings.num_workers = args.steps, args.batch_size, args.num_workers
    settings.log_interval, settings.save_interval = args.log_every, args.steps
    settings.device = args.device
    start = time.perf_counter()
    marks: list[tuple[int, float]] = []

    class Clock(NullTracker):  # wall time of each metric line, as for stock's log lines
        def log_metrics(self, metrics, step):
            if "loss" in metrics:
                marks.append((int(step), time.perf_counter()))

    result = train_lerobot(config, Clock())
    windows = [h for h in result.history if "loss" in h]
    return {
        "samples_per_s": steady_rate(marks, args.batch_size),
        "peak_gpu_mem_gb": max((h.get("gpu_mem_gb", 0.0) for h in windows[1:] or windows), default=0.0),
        "first_loss": windows[0]["loss"], "last_loss": windows[-1]["loss"],
        "wall_s": time.perf_counter() - start, "checkpoint": result.checkpoint,
    }


def run_stock(args, dataset: Path, checkpoint: Path | None, out_dir: Path, policy_type: str = "",
              overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """`lerobot-train` as a subprocess, the same policy, data and settings as `run_ours`."""
    from joshua.train.finetune.policy import override_args

    policy = [f"--policy.path={checkpoint}"] if checkpoint is not None else [f"--policy.type={policy_type}"]
    command = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train",
        *policy, *override_args(overrides or {}, "policy."),
        f"--policy.device={args.device.split(':')[0]}", "--policy.push_to_hub=false",
        f"--dataset.repo_id=local/{dataset.name}", f"--dataset.root={dataset}",
        f"--batch_size={args.batch_size}", f"--steps={args.steps}", f"--num_workers={args.num_workers}",
        f"--log_freq={args.log_every}", f"--seed={args.seed}", "--save_checkpoint=false", "--wandb.enable=false",
        "--env_eval_freq=0", f"--output_dir={out_dir}",
    ]
    start = time.perf_counter()
    marks: list[tuple[int, float]] = []
    losses: list[float] = []
    memory: list[float] = []
    tail: list[str] = []
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in process.stdout:  # tqdm's \r updates arrive with the log lines; timestamps at arrival
        now = time.perf_counter()
        tail = (tail + [line.rstrip()])[-40:]
        for match in STOCK_LINE.finditer(line):
            marks.append((int(match.group(1)), now))
            losses.append(float(match.group(2)))
        memory += [float(m) for m in STOCK_MEM.findall(line)]
    if process.wait() != 0 or len(marks) < 2:
        raise RuntimeError(f"lerobot-train failed (exit {process.returncode}):\n" + "\n".join(tail))
    return {
        "samples_per_s": steady_rate(marks, args.batch_size),
        "peak_gpu_mem_gb": max(memory[1:] or memory, default=0.0),
        "first_loss": losses[0], "last_loss": losses[-1], "wall_s": time.perf_counter() - start,
        "command": " ".join(command),
    }


def deploy(checkpoint: str, device: str) -> dict[str, float]:
    """The fine-tuned checkpoint through our inference path: load as SMOL_VLA, one chunk."""
    from joshua.models import ModelConfig, ModelType, Observation, build_model

    start = time.perf_counter()
    model = build_model(ModelConfig(type=ModelType.SMOL_VLA, checkpoint=checkpoint, device=device,
                                    action_dim=JOINTS))
    loaded = time.perf_counter()
    rng = np.random.default_rng(0)
    out = model.forward(Observation(images={c: rng.integers(0, 256, (128, 128, 3), dtype=np.uint8) for c in CAMERAS},
                                    joint_names=[f"j{i}" for i in range(JOINTS)],
                                    joint_positions=np.zeros(JOINTS), task=TASK))
    assert np.all(np.isfinite(out["action_chunk"]))
    return {"load_s": loaded - start, "first_chunk_s": time.perf_counter() - loaded}


def environment(device: str) -> dict[str, str]:
    import torch

    info = {"python": platform.python_version(), "torch": torch.__version__, "host_cpus": str(os.cpu_count()),
            "date_utc": time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())}
    try:
        import lerobot

        info["lerobot"] = lerobot.__version__
    except Exception:  # noqa: BLE001 - reported, not needed
        pass
    if device.startswith("cuda"):
        info["device"] = f"{torch.cuda.get_device_name(device)} ({torch.cuda.get_device_properties(device).total_memory / 2**30:.0f} GiB)"
    else:
        info["device"] = f"CPU ({platform.processor() or platform.machine()}, {torch.get_num_threads()} threads)"
    return info


def table(results: dict[str, Any]) -> str:
    rows = ["| run | samples/s | peak GPU GiB | first → last loss | wall s |", "| --- | ---: | ---: | --- | ---: |"]
    for name in ("ours", "stock"):
        r = results.get(name)
        if r:
            rows.append(f"| {name} | {r['samples_per_s']:.1f} | {r['peak_gpu_mem_gb']:.2f} | "
                        f"{r['first_loss']:.3f} → {r['last_loss']:.3f} | {r['wall_s']:.1f} |")
    if results.get("ours") and results.get("stock"):
        ratio = results["ours"]["samples_per_s"] / results["stock"]["samples_per_s"]
        rows.append(f"\nours / stock samples/s: **{ratio:.2f}×**")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cpu", action="store_true", help="tiny model on the CPU: the end-to-end loop time")
    parser.add_argument("--size", default=None, choices=("smolvlm2-500m", "tiny"))
    parser.add_argument("--device", default=None)
    parser.add_argument("--episodes", type=int, default=None)
    parser.add_argument("--length", type=int, default=None, help="frames per episode")
    parser.add_argument("--image-hw", default=None, help="camera HxW in the dataset")
    parser.add_argument("--batch-size", type=int, default=None)
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--log-every", type=int, default=None)
    parser.add_argument("--num-workers", type=int, default=None)
    parser.add_argument("--seed", type=int, default=1000)
    parser.add_argument("--skip-stock", action="store_true")
    parser.add_argument("--workdir", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", "outputs/bench_lerobot_finetune")))
    args = parser.parse_args(argv)
    # GPU defaults: the full-size SmolVLA, 20 × 50 frames at 256², batch 8; CPU: the tiny one, 3 × 20 at 32².
    gpu = {"size": "smolvlm2-500m", "device": "cuda:0", "episodes": 20, "length": 50, "image_hw": "256x256",
           "batch_size": 8, "steps": 80, "log_every": 20, "num_workers": 4}
    cpu = {"size": "tiny", "device": "cpu", "episodes": 3, "length": 20, "image_hw": "32x32",
           "batch_size": 8, "steps": 20, "log_every": 5, "num_workers": 0}
    for key, value in (cpu if args.cpu else gpu).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    from joshua.tools.tiny_smolvla import make_checkpoint

    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="lerobot_ft_bench_"))
    image_hw = tuple(int(v) for v in args.image_hw.lower().split("x"))
    dataset = workdir / "dataset"
    results: dict[str, Any] = {"settings": {k: v for k, v in vars(args).items() if k not in ("out", "workdir")}}
    results["settings"]["workdir"] = str(workdir)
    results["environment"] = environment(args.device)
    results["record_s"] = record(dataset, args.episodes, args.length, image_hw)
    start = time.perf_counter()
    overrides = {"chunk_size": 10, "n_action_steps": 10} if args.size == "tiny" else {"head_std": None}
    checkpoint = make_checkpoint(workdir / "base", args.size, CAMERAS, JOINTS, JOINTS, image_hw, **overrides)
    results["checkpoint_build_s"] = time.perf_counter() - start

    args.out.mkdir(parents=True, exist_ok=True)
    results["ours"] = run_ours(args, dataset, checkpoint, workdir / "ours")
    if args.cpu:
        results["deploy"] = deploy(results["ours"]["checkpoint"], args.device)
        results["loop_s"] = (results["record_s"] + results["ours"]["wall_s"] + results["deploy"]["load_s"]
                             + results["deploy"]["first_chunk_s"])
    if not args.skip_stock:
        results["stock"] = run_stock(args, dataset, checkpoint, workdir / "stock")
        results["ours_over_stock"] = results["ours"]["samples_per_s"] / results["stock"]["samples_per_s"]
    (args.out / "lerobot_finetune_bench.json").write_text(json.dumps(results, indent=2))
    text = table(results)
    if args.cpu:
        text += (f"\n\nend-to-end loop (record {results['record_s']:.1f} s + fine-tune {results['ours']['wall_s']:.1f} s"
                 f" + load {results['deploy']['load_s']:.1f} s + first chunk {results['deploy']['first_chunk_s']:.2f} s):"
                 f" **{results['loop_s']:.1f} s**")
    (args.out / "lerobot_finetune_bench.md").write_text(text + "\n")
    print(text)
    return results


if __name__ == "__main__":
    main()
