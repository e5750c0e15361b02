"""pick_place bench: does the MJX-trained policy pick the box and place it at the goal?

Part `train` (GPU): `python train.py task=pick_place` with its defaults, for each seed, in this
process; eval success (256 deterministic episodes at every log) against env steps and wall time
(compile included). Part `closed-loop` (CPU or GPU): the trained policy through the ROS 2 node
against the MuJoCo sim robot (`python eval.py`), ≥ 100 episodes. Each part merges its figures into
`docs/results/pick_place.json` (or --results) as soon as it has them; a seed trained in a later
call joins the seeds already there (a GPU call fits about one seed), and `plot` draws every seed's
learning curve from that file.

    python bench/pick_place.py train --seeds 0,1,2 --out outputs/bench_pick_place     # GPU
    python bench/pick_place.py closed-loop --checkpoint <run>/checkpoints/best --episodes 100
    python bench/pick_place.py plot      # the learning curves of every seed in the results file
    python bench/pick_place.py strip --checkpoint <run>/checkpoints/best --plot-path docs/pick_place_strip.png
"""

from __future__ import annotations

import argparse
import datetime
import json
import logging
import os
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
    device = device_name()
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
        raw.write_text(json.dumps({"device": device, "runs": runs}, indent=1))
        log.info("seed %d: final eval success %.3f, best %.3f, %s steps, %.0f s", seed,
                 runs[str(seed)]["final_success"] or 0, runs[str(seed)]["best_success"] or 0, result.env_steps, wall)
        merge_seed(Path(args.results), str(seed), runs[str(seed)], device)  # a call cut short keeps its seeds


def merge_seed(path: Path, seed: str, run: dict[str, Any], device: str) -> dict[str, Any]:
    """One seed's figures into the results file beside the seeds already there (trained in other
    GPU calls): per-seed maps merge, the headline is the worst seed, each seed keeps its device."""
    current = json.loads(path.read_text()) if path.exists() else {}
    figures = {
        "mjx_success_per_seed": run["final_success"], "steps_to_95": run["steps_to_target"],
        "wall_to_95_s": run["wall_to_target_s"], "wall_s_per_seed": run["wall_s"],
        "env_steps_per_seed": run["env_steps"], "device_per_seed": device,
        "date_per_seed": datetime.date.today().isoformat(),
        "curve_per_seed": [[h["env_steps"], round(h["wall_s"], 2), h["eval/success_rate"]]
                           for h in run["history"] if "eval/success_rate" in h],
    }
    per_seed = {key: dict(current.get(key, {})) for key in figures}
    legacy = {"wall_s_per_seed": "wall_s", "env_steps_per_seed": "env_steps", "device_per_seed": "device",
              "date_per_seed": "date"}  # results written before these were kept per seed: one seed's run
    for known in current.get("mjx_success_per_seed", {}):
        for key, headline in legacy.items():
            per_seed[key].setdefault(known, current.get(headline))
    for key, value in figures.items():
        per_seed[key][seed] = value
    finals = [v for v in per_seed["mjx_success_per_seed"].values() if v is not None]
    return merge_results(path, {
        **per_seed,
        "mjx_success": min(finals) if finals else None,  # the worst seed: every seed must reach it
        "mjx_eval_episodes": 256,
        "env_steps": max(per_seed["env_steps_per_seed"].values()),
        "wall_s": max(per_seed["wall_s_per_seed"].values()),
        "seeds": sorted(int(s) for s in per_seed["mjx_success_per_seed"]),
        "device": " + ".join(sorted(set(per_seed["device_per_seed"].values()))),
        "date": max(per_seed["date_per_seed"].values()),
    })


def closed_loop_part(args: argparse.Namespace) -> None:
    """`python eval.py` on the checkpoint: the ROS 2 node against the sim robot's episodes."""
    import subprocess

    run_dir = Path(args.out) / "closed_loop"
    command = [sys.executable, "eval.py", "model=ppo_pick_place", f"ai.model.checkpoint={args.checkpoint}",
               f"ai.evaluation.episodes={args.episodes}", f"hydra.run.dir={run_dir}", *args.override]
    log.info("%s", " ".join(command))
    rc = subprocess.call(command, cwd=Path(__file__).resolve().parents[1])
    summary = json.loads((run_dir / "eval_summary.json").read_text())
    merge_results(Path(args.results), {
        "closed_loop_success": summary["success_rate"],
        "closed_loop_ci95": summary["success_ci95"],
        "closed_loop_episodes": summary["episodes"],
        "closed_loop_device": f"cpu ({os.cpu_count()} cores): ROS 2 inference node + MuJoCo sim robot, real time",
        "closed_loop_latency_p50_ms": summary.get("latency_p50_ms"),
        "closed_loop_latency_p99_ms": summary.get("latency_p99_ms"),
        "closed_loop_time_to_success_s": summary.get("time_to_success_s_median"),
        "closed_loop_date": datetime.date.today().isoformat(),
    })
    if rc:
        raise SystemExit(rc)


def plot_part(args: argparse.Namespace) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = json.loads(Path(args.results).read_text())
    curves = results.get("curve_per_seed", {})
    if not curves:
        raise SystemExit(f"{args.results} has no curve_per_seed: run the train part first")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for seed, curve in sorted(curves.items()):
        steps, wall, success = zip(*curve, strict=True)
        a1.plot([x / 1e6 for x in steps], success, label=f"seed {seed}")
        a2.plot(wall, success, label=f"seed {seed}")
    for ax, xl in ((a1, "env steps (M)"), (a2, "wall time (s, compile included)")):
        ax.axhline(TARGET_SUCCESS, color="grey", ls="--", lw=0.8)
        ax.set_xlabel(xl)
        ax.set_ylabel("eval success (256 episodes)")
        ax.set_ylim(0, 1.02)
        ax.legend()
    fig.suptitle(f"pick_place: python train.py task=pick_place ({results['device']})")
    fig.tight_layout()
    fig.savefig(args.plot_path, dpi=110)
    log.info("plot: %s", args.plot_path)


def strip_part(args: argparse.Namespace) -> None:
    """A frame strip of one episode of the policy on the MuJoCo C sim (no ROS: the picture only)."""
    import numpy as np
    from PIL import Image

    from joshua.control.episodes import TaskEpisodes
    from joshua.models import ModelConfig, ModelType, build_model
    from joshua.models.observation import Observation
    from joshua.ros.sim_robot import DEFAULT_MJCF, SimRobot

    names = ["shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3", "gripper"]
    sim = SimRobot(DEFAULT_MJCF, names)
    episodes = TaskEpisodes(sim, "pick_place", seed=args.seed)
    model = build_model(ModelConfig(type=ModelType.PPO_POLICY, checkpoint=args.checkpoint, action_dim=7))
    status = episodes.reset(0.0, seed=args.seed)
    renderer = sim.make_renderer(240, 240)
    substeps = round(0.04 / sim.timestep)
    frames, t = [], 0.0
    for _ in range(int(episodes.episode_s / 0.04)):
        obs = Observation(joint_names=names, joint_positions=sim.positions(), joint_velocities=sim.velocities(),
                          extras={"target_position": np.asarray(status.goal), "object_pose": episodes.box()})
        sim.set_targets(model.forward(obs)["actions"])
        sim.step(substeps)
        t += substeps * sim.timestep
        status = episodes.update(t)
        if status.time_to_success_s is None or t < status.time_to_success_s + 0.2:  # up to the placement
            frames.append(sim.render(renderer, "front"))
    picks = np.linspace(0, len(frames) - 1, args.frames).round().astype(int)
    Image.fromarray(np.concatenate([frames[i] for i in picks], axis=1)).save(args.plot_path)
    log.info("episode seed %d: %s (box %.3f m from the goal); strip %s", args.seed, status.state, status.distance,
             args.plot_path)


def main(argv: list[str] | None = None) -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("part", choices=("train", "closed-loop", "plot", "strip"))
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--out", default="outputs/bench_pick_place")
    parser.add_argument("--results", default=str(RESULTS))
    parser.add_argument("--checkpoint", default="", help="closed-loop: the policy (a run dir or checkpoint dir)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--plot-path", default="docs/pick_place_curve.png")
    parser.add_argument("--seed", type=int, default=3, help="strip: the episode's seed")
    parser.add_argument("--frames", type=int, default=8, help="strip: frames from the start to the placement")
    parser.add_argument("override", nargs="*", help="Hydra overrides for train.py / eval.py")
    args = parser.parse_intermixed_args(argv)
    {"train": train_part, "closed-loop": closed_loop_part, "plot": plot_part, "strip": strip_part}[args.part](args)


if __name__ == "__main__":
    main()
