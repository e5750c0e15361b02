#!/usr/bin/env python
"""What MLflow tracking costs a training run (the MLflow issue's target: < 2 % of wall time).

Runs the same PPO job twice in one process — tracking=none (the peer) and tracking=mlflow on a
sqlite store, logging every update (the most frequent setting) — and reports the time spent inside
tracker calls (MlflowTracker.seconds_in_tracking: params, batched metrics, artifacts, the final
flush) against the tracked run's wall time, and the wall-time difference to the untracked run.

Usage: python bench/tracking_overhead.py [--task reach] [--num-envs 256] [--updates 40] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from joshua.config.compose import compose_system_config
from joshua.train.trainer import run_training


def run(task: str, num_envs: int, updates: int, tracking: list[str], out: Path) -> tuple[float, object]:
    steps = 16
    config = compose_system_config("train", [
        f"task={task}", f"algo.num_envs={num_envs}", f"algo.num_steps={steps}",
        f"algo.total_timesteps={num_envs * steps * updates}", "algo.num_minibatches=4",
        "algo.update_epochs=2", "ai.training.log_interval=1", f"ai.training.save_interval={updates}",
        f"ai.training.output_dir={out}", *tracking,
    ])
    start = time.perf_counter()
    result = run_training(config)
    return time.perf_counter() - start, result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reach")
    parser.add_argument("--num-envs", type=int, default=256)
    parser.add_argument("--updates", type=int, default=40)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()

    from mlflow import MlflowClient

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        uri = f"sqlite:///{tmp / 'mlflow.db'}"
        run(args.task, args.num_envs, 2, ["tracking=none"], tmp / "warm")  # compile once, outside the timing
        wall_none, _ = run(args.task, args.num_envs, args.updates, ["tracking=none"], tmp / "none")
        wall_mlflow, _ = run(args.task, args.num_envs, args.updates,
                             [f"tracking.uri={uri}", "tracking.experiment=overhead"], tmp / "mlflow")
        client = MlflowClient(tracking_uri=uri)
        (tracked,) = client.search_runs([client.get_experiment_by_name("overhead").experiment_id])
        tracking_s = tracked.data.metrics["tracking/seconds"]
    result = {
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()}, {platform.python_version()}",
        "task": args.task, "num_envs": args.num_envs, "updates": args.updates, "metrics_per_update": len(
            [k for k in tracked.data.metrics if not k.startswith(("final/", "tracking/"))]),
        "wall_s_untracked": wall_none, "wall_s_mlflow": wall_mlflow,
        "tracking_s": tracking_s, "tracking_fraction_of_wall": tracking_s / wall_mlflow,
        "wall_ratio_mlflow_vs_none": wall_mlflow / wall_none,
    }
    print(json.dumps(result, indent=2))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
