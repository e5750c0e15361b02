"""Imitation bench: record → train → evaluate pick_place, and its figures in docs/results/imitation.json.

Part `throughput` (GPU): our `backend=lerobot` loop against stock `lerobot-train` on the same recorded
dataset, the same policy (from scratch), batch, workers, steps and seed; samples/s over the steps after
the first log window (bench/lerobot_finetune.py times both the same way). Part `closed-loop`: `python
eval.py` on a trained checkpoint (the ROS 2 node against the sim robot), merged into the results
file with the training run's steps and wall time.

    python bench/imitation.py throughput --dataset outputs/datasets/pick_place_demos --policy act   # GPU
    python bench/imitation.py closed-loop --policy act --train outputs/train_lerobot/act_pick_place --episodes 100
    python bench/imitation.py strip --eval outputs/bench_imitation/closed_loop_act --png docs/imitation_act_strip.png
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import lerobot_finetune as ft  # noqa: E402 - the shared timing of ours and stock
import pick_place  # noqa: E402 - the shared results-file merge

log = logging.getLogger("bench.imitation")
RESULTS = Path("docs/results/imitation.json")
# LeRobot downloads ImageNet weights for the ResNet18 by default; offline, both train it from scratch
FROM_SCRATCH = {"pretrained_backbone_weights": None}


def merge_results(path: Path, policy: str, update: dict[str, Any]) -> dict:
    """Merge one policy's figures into the results file (pick_place's atomic write)."""
    current = json.loads(path.read_text()) if path.exists() else {}
    policies = current.get("policies", {})
    policies.setdefault(policy, {}).update(update)
    return pick_place.merge_results(path, {"task": "pick_place", "policies": policies})


def throughput_part(args: argparse.Namespace) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    args.seed = 1000
    results: dict[str, Any] = {"settings": {k: str(v) for k, v in vars(args).items() if k != "func"},
                               "environment": ft.environment(args.device)}
    workdir = Path(tempfile.mkdtemp(prefix="imitation_bench_"))   # checkpoints: not results
    overrides = {**FROM_SCRATCH, **json.loads(args.overrides)}
    results["ours"] = ft.run_ours(args, args.dataset.resolve(), None, workdir / "ours", args.policy, overrides)
    (args.out / "imitation_throughput.json").write_text(json.dumps(results, indent=2))
    results["stock"] = ft.run_stock(args, args.dataset.resolve(), None, workdir / "stock", args.policy, overrides)
    results["ours_over_stock"] = results["ours"]["samples_per_s"] / results["stock"]["samples_per_s"]
    (args.out / "imitation_throughput.json").write_text(json.dumps(results, indent=2))
    text = ft.table(results)
    (args.out / "imitation_throughput.md").write_text(text + "\n")
    print(text)


def closed_loop_part(args: argparse.Namespace) -> None:
    """`python eval.py model=<policy>` on the training run's last checkpoint, merged with its training figures."""
    train = Path(args.train)
    checkpoint = train / "checkpoints" / "last" / "pretrained_model"
    run_dir = Path(args.out) / f"closed_loop_{args.policy}"
    command = [sys.executable, "eval.py", f"model={args.policy}", f"ai.model.checkpoint={checkpoint}",
               f"ai.evaluation.episodes={args.episodes}", f"hydra.run.dir={run_dir}", *args.override]
    log.info("%s", " ".join(command))
    rc = subprocess.call(command, cwd=Path(__file__).resolve().parents[1])
    summary = json.loads((run_dir / "eval_summary.json").read_text())
    state = json.loads((train / "checkpoints" / "last" / "training_state" / "training_step.json").read_text())
    merge_results(Path(args.results), args.policy, {
        "closed_loop_success": summary["success_rate"],
        "closed_loop_ci95": summary["success_ci95"],
        "episodes": summary["episodes"],
        "latency_p50_ms": summary.get("latency_p50_ms"),
        "latency_p99_ms": summary.get("latency_p99_ms"),
        "time_to_success_s": summary.get("time_to_success_s_median"),
        "eval_device": f"cpu ({os.cpu_count()} cores): ROS 2 inference node + MuJoCo sim robot, real time",
        "eval_date": datetime.date.today().isoformat(),
        "train_steps": state["step"],    # what LeRobot's checkpoint records
        "batch_size": state["batch_size"],
        **({"train_wall_s": args.train_wall_s} if args.train_wall_s else {}),
        **({"train_device": args.train_device} if args.train_device else {}),
    })
    if rc:
        raise SystemExit(rc)


def strip_part(args: argparse.Namespace) -> None:
    """Frames of the first successful episode in an evaluation's front-camera video, side by side.

    The video starts 1 s before the node's first command and the episodes follow one another, so
    episode k starts at VIDEO_PREROLL_S + the lengths of the episodes before it (a few ms of reset each aside).
    """
    import av
    import numpy as np
    from PIL import Image

    from joshua.ros.sim_robot import VIDEO_PREROLL_S

    summary = json.loads((args.eval / "eval_summary.json").read_text())
    start = VIDEO_PREROLL_S
    for episode in summary["per_episode"]:
        if episode["success"]:
            break
        start += float(episode["t"])
    else:
        raise SystemExit(f"{args.eval}: no successful episode")
    last = start + float(episode["time_to_success_s"]) + 0.2
    with av.open(str(args.eval / "sim_front.mp4")) as video:
        stream = video.streams.video[0]
        fps = float(stream.average_rate or 30)
        picks = np.linspace(start * fps, last * fps, args.frames).round().astype(int)
        frames: dict[int, np.ndarray] = {}
        for i, frame in enumerate(video.decode(stream)):  # decoded up to the placement only
            if i in picks:
                frames[i] = frame.to_ndarray(format="rgb24")
            if i >= picks[-1]:
                break
    if len(frames) < len(set(picks.tolist())):
        raise SystemExit(f"{args.eval}: the video ends before episode {episode['episode']}'s placement "
                         f"({last:.1f} s; record more with ai.evaluation.videos)")
    args.png.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate([frames[i] for i in picks], axis=1)).save(args.png)
    log.info("episode %d (seed %d): placed after %.2f s; strip %s", episode["episode"], episode["seed"],
             episode["time_to_success_s"], args.png)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parts = parser.add_subparsers(required=True)
    p = parts.add_parser("throughput", help="ours vs stock lerobot-train samples/s on one dataset (GPU)")
    p.add_argument("--dataset", type=Path, default=Path("outputs/datasets/pick_place_demos"))
    p.add_argument("--policy", default="act", choices=("act", "diffusion"))
    p.add_argument("--overrides", default="{}", help="JSON of policy config fields for both runs")
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--num-workers", type=int, default=8)
    p.add_argument("--out", type=Path, default=Path(os.environ.get("OUT", "outputs/bench_imitation")))
    p.set_defaults(func=throughput_part)
    p = parts.add_parser("closed-loop", help="eval.py on a trained run; merges the figures into --results")
    p.add_argument("--policy", default="act")
    p.add_argument("--train", required=True, help="the training run folder (hydra.run.dir of train.py)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default="outputs/bench_imitation")
    p.add_argument("--results", default=str(RESULTS))
    p.add_argument("--train-wall-s", type=float, default=0.0, help="the training run's wall time (its log's done: line)")
    p.add_argument("--train-device", default="", help="where it trained, e.g. 'NVIDIA H100 80GB HBM3, 2026-12-18'")
    p.add_argument("override", nargs="*", help="extra eval.py overrides")
    p.set_defaults(func=closed_loop_part)
    p = parts.add_parser("strip", help="a frame strip of the first successful episode of an evaluation's video")
    p.add_argument("--eval", type=Path, required=True, help="the evaluation's run folder (closed-loop --out/...)")
    p.add_argument("--png", type=Path, required=True)
    p.add_argument("--frames", type=int, default=8)
    p.set_defaults(func=strip_part)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    args.func(args)


if __name__ == "__main__":
    main()
