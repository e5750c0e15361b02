"""pick_place bench: does the MJX-trained policy pick the box and place it at the goal?

Part `train` (GPU): `python train.py task=pick_place` with its defaults, for each seed, in this
process; eval success (256 deterministic episodes at every log) against env steps and wall time
(compile included). Part `closed-loop` (CPU or GPU): the trained policy through the ROS 2 node
against the MuJoCo sim robot (`python eval.py`), ≥ 100 episodes. Each part merges its figures into
`docs/results/pick_place.json` (or --results) as soon as it has them, and `--plot` draws the
learning curve.

    python bench/pick_place.py train --seeds 0,1,2 --out outputs/bench_pick_place     # GPU
    python bench/pick_place.py closed-loop --checkpoint <run>/checkpoints/best --episodes 100
    python bench/pick_place.py plot --out outputs/bench_pick_place
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import platform
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

log = logging.getLogger("bench.pick_place")
RESULTS = Path("docs/results/pick_place.json")
TARGET_SUCCESS = 0.95


def device_name() -> str:
    import jax

    d = jax.devices()[0]
    return f"{d.platform}:{d.device_kind}" if d.platform != "cpu" else f"cpu ({platform.processor() or 'x86_64'})"


def merge_results(path: Path, update: dict[str, Any]) -> dict[str, Any]:
    path.parent.mkdir(parents=True, exist_ok=True)
    current = json.loads(path.read_text()) if path.exists() else {}
    current.update(update)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(current, indent=1, sort_keys=True) + "\n")
    tmp.replace(path)
    return current


def train_part(args: argparse.Namespace) -> None:
    from joshua.config.compose import compose_system_config
    from joshua.train.trainer import run_training

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs: dict[str, Any] = {}
    raw = out / "pick_place_train.json"
    for seed in [int(s) for s in args.seeds.split(",")]:
        overrides = ["task=pick_place", f"seed={seed}", "tracking=none",
                     f"ai.training.output_dir={out / f'seed{seed}'}", *args.override]
        config = compose_system_config("train", overrides)
        t = time.perf_counter()
        result = run_training(config)
        wall = time.perf_counter() - t
        hist = [{k: h[k] for k in ("env_steps", "wall_s", "eval/success_rate", "eval/episode_return", "sps") if k in h}
                for h in result.history]
        reached = next((h for h in hist if h.get("eval/success_rate", 0) >= TARGET_SUCCESS), None)
        runs[str(seed)] = {
            "history": hist, "wall_s": wall, "env_steps": result.env_steps,
            "final_success": hist[-1].get("eval/success_rate") if hist else None,
            "best_success": max((h.get("eval/success_rate", 0) for h in hist), default=None),
            "steps_to_target": reached["env_steps"] if reached else None,
            "wall_to_target_s": reached["wall_s"] if reached else None,
            "checkpoint": result.best_checkpoint or result.checkpoint,
        }
        raw.write_text(json.dumps({"device": device_name(), "runs": runs}, indent=1))
        log.info("seed %d: final eval success %.3f, best %.3f, %s steps, %.0f s", seed,
                 runs[str(seed)]["final_success"] or 0, runs[str(seed)]["best_success"] or 0, result.env_steps, wall)
    finals = [r["final_success"] for r in runs.values() if r["final_success"] is not None]
    merge_results(Path(args.results), {
        "mjx_success": min(finals) if finals else None,   # the worst seed: every seed must reach it
        "mjx_success_per_seed": {s: r["final_success"] for s, r in runs.items()},
        "mjx_eval_episodes": 256,
        "env_steps": max(r["env_steps"] for r in runs.values()),
        "wall_s": max(r["wall_s"] for r in runs.values()),
        "steps_to_95": {s: r["steps_to_target"] for s, r in runs.items()},
        "wall_to_95_s": {s: r["wall_to_target_s"] for s, r in runs.items()},
        "seeds": [int(s) for s in runs], "device": device_name(),
        "date": datetime.date.today().isoformat(),
    })


def closed_loop_part(args: argparse.Namespace) -> None:
    from joshua.evaluate import main as eval_main

    summary_path = Path(args.out) / "closed_loop.json"
    rc = eval_main(["model=ppo_policy", f"ai.model.checkpoint={args.checkpoint}", "robot=sim_arm_pick_place",
                    f"eval.episodes={args.episodes}", f"eval.summary={summary_path}", *args.override])
    summary = json.loads(summary_path.read_text())
    merge_results(Path(args.results), {
        "closed_loop_success": summary["success_rate"],
        "closed_loop_ci95": summary["success_ci95"],
        "closed_loop_episodes": summary["episodes"],
        "closed_loop_device": f"cpu ({platform.processor() or 'x86_64'}), ROS 2 node + MuJoCo sim robot",
        "closed_loop_latency_ms": summary.get("latency_ms"),
        "closed_loop_date": datetime.date.today().isoformat(),
    })
    if rc:
        raise SystemExit(rc)


def plot_part(args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = json.loads((Path(args.out) / "pick_place_train.json").read_text())
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for seed, run in data["runs"].items():
        h = [r for r in run["history"] if "eval/success_rate" in r]
        a1.plot([r["env_steps"] / 1e6 for r in h], [r["eval/success_rate"] for r in h], label=f"seed {seed}")
        a2.plot([r["wall_s"] for r in h], [r["eval/success_rate"] for r in h], label=f"seed {seed}")
    for ax, xl in ((a1, "env steps (M)"), (a2, "wall time (s, compile included)")):
        ax.axhline(TARGET_SUCCESS, color="grey", ls="--", lw=0.8)
        ax.set_xlabel(xl)
        ax.set_ylabel("eval success (256 episodes)")
        ax.set_ylim(0, 1.02)
        ax.legend()
    fig.suptitle(f"pick_place: python train.py task=pick_place ({data['device']})")
    fig.tight_layout()
    fig.savefig(args.plot_path, dpi=110)
    log.info("plot: %s", args.plot_path)


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("part", choices=("train", "closed-loop", "plot"))
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--out", default="outputs/bench_pick_place")
    parser.add_argument("--results", default=str(RESULTS))
    parser.add_argument("--checkpoint", default="", help="closed-loop: the policy (a run dir or checkpoint dir)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--plot-path", default="docs/pick_place_curve.png")
    parser.add_argument("override", nargs="*", help="Hydra overrides for train.py / eval.py")
    args = parser.parse_intermixed_args(argv)
    {"train": train_part, "closed-loop": closed_loop_part, "plot": plot_part}[args.part](args)


if __name__ == "__main__":
    main()
