#!/usr/bin/env python
"""Recording throughput: two 480×640 cameras at 30 fps + joint states, our recorder vs LeRobot's
own loop, on the same frames, one after the other in the same run.

    python bench/record_throughput.py --duration 300 [--episode 30] [--codec h264] [--out results.json]

* ours: `RecordingSession` + `LeRobotWriter` (LeRobot's streaming encoder, episode saved + finalized
  + reopened at every boundary, journaled). The frame clock never waits for the disk: frames queue
  while an episode is saved and the next episode starts at once.
* lerobot: `LeRobotDataset.create(image_writer_threads=4*cameras)` → `add_frame` every tick →
  `save_episode()` at the end of each episode (PNG frames → video inside save_episode), exactly as
  `lerobot-record` drives it with its defaults; the operator waits for save_episode.

Reported per pipeline: frames offered / written / dropped, throughput (frames written per second
of wall time, boundary waits included), the wait at each episode boundary, CPU % (this process and
its children, of one core), MB/s written, and the time to finalise.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from joshua.data.episodes import CameraSpec, DatasetSchema, Frame  # noqa: E402
from joshua.data.recorder import Command, RecordingSession  # noqa: E402
from joshua.data.writers.lerobot import LeRobotWriter, lerobot_features, video_backend  # noqa: E402
from joshua.proto import joshua_pb2  # noqa: E402

log = logging.getLogger("bench.record")
JOINTS = tuple(f"joint_{i}" for i in range(7))


def frame_pool(height: int, width: int, n: int = 60) -> list[dict[str, np.ndarray]]:
    """Camera images that look like a rendered scene: smooth shading, a moving object, sensor noise."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    pool = []
    for i in range(n):
        images = {}
        for k, name in enumerate(("front", "wrist")):
            cx, cy = width * (0.3 + 0.4 * np.sin(i / 9 + k)), height * (0.5 + 0.3 * np.cos(i / 7 + k))
            blob = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * 40.0**2))
            base = 90 + 60 * (yy / height) + 20 * np.sin(xx / 37 + k)
            rgb = np.stack([base + 120 * blob, base * 0.9 + 40 * blob, base * 0.8 + 10 * blob], axis=-1)
            rgb += rng.normal(0, 2.0, size=rgb.shape)
            images[name] = np.clip(rgb, 0, 255).astype(np.uint8)
        pool.append(images)
    return pool


def dir_size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def cpu_seconds() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def run_ours(root: Path, pool, fps: int, duration: float, episode_s: float, codec: str) -> dict:
    schema = DatasetSchema(fps, (CameraSpec("front", *pool[0]["front"].shape[:2]), CameraSpec("wrist", *pool[0]["wrist"].shape[:2])), JOINTS, JOINTS, "bench_arm")
    store = joshua_pb2.DataStoreConfig(format=joshua_pb2.DataStoreConfig.LEROBOT, repo_id="bench/ours", video_codec=codec, fps=fps)
    session = RecordingSession(LeRobotWriter(root, schema, store), store)
    session.open()
    period, offered, rng = 1.0 / fps, 0, np.random.default_rng(1)
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    session.command(Command.START)
    episode_start = t0
    next_tick = t0
    while time.perf_counter() - t0 < duration:
        images = pool[offered % len(pool)]
        session.submit_frame(Frame(images=images, state=rng.normal(size=7), action=rng.normal(size=7), task="bench"))
        offered += 1
        if time.perf_counter() - episode_start >= episode_s:
            session.command(Command.SAVE)
            session.command(Command.START)
            episode_start = time.perf_counter()
        next_tick += period
        delay = next_tick - time.perf_counter()
        if delay < -period:  # the same rule as the recorder node's clock: late ticks are lost frames
            missed = int(-delay // period)
            for _ in range(missed):
                session.submit_frame(None, "clock behind")
            next_tick += missed * period
            delay = next_tick - time.perf_counter()
        time.sleep(max(0.0, delay))
    session.command(Command.SAVE)
    t_end = time.perf_counter()
    session.wait_idle(600)
    t_final = time.perf_counter()
    stats = session.close()
    finalise = time.perf_counter() - t_end
    wall = time.perf_counter() - t0
    encoder_dropped = session.writer.encoder_dropped
    return {
        "pipeline": "ours (RecordingSession + LeRobotWriter, streaming encode)",
        "frames_offered": offered,
        "frames_written": stats.frames_written,
        "frames_saved": sum(info.length for info in stats.saved),
        "frames_dropped": stats.frames_dropped + encoder_dropped,
        "episodes": stats.episodes_saved,
        "boundary_wait_max_s": max(stats.boundary_waits, default=0.0),
        "boundary_wait_mean_s": float(np.mean(stats.boundary_waits)) if stats.boundary_waits else 0.0,
        "time_to_finalise_s": finalise,
        "drain_after_last_frame_s": t_final - t_end,
        "wall_s": wall,
        "cpu_percent": 100 * (cpu_seconds() - cpu0) / wall,
        "bytes": dir_size(root),
        "errors": stats.errors,
        "drop_reasons": stats.drop_reasons,
    }


def run_lerobot(root: Path, pool, fps: int, duration: float, episode_s: float, codec: str) -> dict:
    from lerobot.configs import RGBEncoderConfig
    from lerobot.datasets import LeRobotDataset

    schema = DatasetSchema(fps, (CameraSpec("front", *pool[0]["front"].shape[:2]), CameraSpec("wrist", *pool[0]["wrist"].shape[:2])), JOINTS, JOINTS, "bench_arm")
    kwargs = {"rgb_encoder": RGBEncoderConfig(vcodec=codec)} if codec else {}
    dataset = LeRobotDataset.create(
        "bench/lerobot", fps, lerobot_features(schema), root=root, robot_type="bench_arm",
        image_writer_threads=4 * 2, video_backend=video_backend(), **kwargs,
    )
    period, offered, written, dropped, rng = 1.0 / fps, 0, 0, 0, np.random.default_rng(1)
    waits, saved_frames = [], 0
    cpu0, t0 = cpu_seconds(), time.perf_counter()
    while time.perf_counter() - t0 < duration:
        episode_start, in_episode = time.perf_counter(), 0
        next_tick = episode_start
        while time.perf_counter() - episode_start < episode_s and time.perf_counter() - t0 < duration:
            images = pool[offered % len(pool)]
            dataset.add_frame({
                "observation.images.front": images["front"], "observation.images.wrist": images["wrist"],
                "observation.state": rng.normal(size=7).astype(np.float32), "action": rng.normal(size=7).astype(np.float32),
                "task": "bench",
            })
            offered += 1
            in_episode += 1
            next_tick += period
            delay = next_tick - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        expected = int(round((time.perf_counter() - episode_start) * fps))
        dropped += max(0, expected - in_episode)  # ticks the loop could not serve (it ran late)
        start = time.perf_counter()
        dataset.save_episode()
        waits.append(time.perf_counter() - start)
        written += in_episode
        saved_frames += in_episode
    t_end = time.perf_counter()
    dataset.finalize()
    finalise = time.perf_counter() - t_end
    wall = time.perf_counter() - t0
    return {
        "pipeline": "lerobot (add_frame + save_episode, lerobot-record defaults)",
        "frames_offered": offered,
        "frames_written": written,
        "frames_saved": saved_frames,
        "frames_dropped": dropped,
        "episodes": len(waits),
        "boundary_wait_max_s": max(waits, default=0.0),
        "boundary_wait_mean_s": float(np.mean(waits)) if waits else 0.0,
        "time_to_finalise_s": finalise,
        "drain_after_last_frame_s": 0.0,
        "wall_s": wall,
        "cpu_percent": 100 * (cpu_seconds() - cpu0) / wall,
        "bytes": dir_size(root),
        "errors": [],
    }


def idle_clock(fps: int, duration: float) -> dict:
    """The same frame clock doing no work: the ticks this machine's load alone makes us miss."""
    period, missed, worst = 1.0 / fps, 0, 0.0
    t0 = next_tick = time.perf_counter()
    while time.perf_counter() - t0 < duration:
        next_tick += period
        delay = next_tick - time.perf_counter()
        worst = min(worst, delay)
        if delay < -period:
            skipped = int(-delay // period)
            missed += skipped
            next_tick += skipped * period
            delay = next_tick - time.perf_counter()
        time.sleep(max(0.0, delay))
    return {"pipeline": "idle clock (no work)", "ticks": int(duration * fps), "missed_ticks": missed, "worst_lateness_ms": -1000 * worst}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=300.0, help="seconds of recording per pipeline")
    parser.add_argument("--episode", type=float, default=30.0, help="episode length (s)")
    parser.add_argument("--fps", type=int, default=30)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--codec", default="h264", help="video codec for both pipelines ('' = LeRobot's default, libsvtav1)")
    parser.add_argument("--only", choices=["ours", "lerobot"], help="run one pipeline")
    parser.add_argument("--root", default="", help="scratch folder (default: a temp dir, removed)")
    parser.add_argument("--out", default="", help="write the results as JSON here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("libav").setLevel(logging.ERROR)

    import av

    av.logging.set_level(av.logging.ERROR)
    pool = frame_pool(args.height, args.width)
    scratch = Path(args.root or tempfile.mkdtemp(prefix="joshua_bench_record_"))
    results = []
    try:
        # LeRobot's pipeline first: ours changes one LeRobot function in-process (skip_noop_embedding)
        for name, fn in (("lerobot", run_lerobot), ("ours", run_ours)):
            if args.only and args.only != name:
                continue
            root = scratch / name
            shutil.rmtree(root, ignore_errors=True)
            print(f"running {name} for {args.duration:.0f} s ...", file=sys.stderr, flush=True)
            result = fn(root, pool, args.fps, args.duration, args.episode, args.codec)
            result["frames_not_taken"] = result["frames_offered"] - result["frames_written"]  # e.g. during a save
            result["throughput_fps"] = result["frames_saved"] / result["wall_s"]
            result["mb_per_s"] = result["bytes"] / 2**20 / result["wall_s"]
            results.append(result)
            print(json.dumps(result, indent=1), file=sys.stderr, flush=True)
    finally:
        if not args.root:
            shutil.rmtree(scratch, ignore_errors=True)
    results.append(idle_clock(args.fps, min(60.0, args.duration)))
    if not args.only:
        ratio = results[1]["throughput_fps"] / results[0]["throughput_fps"]
        results.append({"pipeline": "ratio ours / lerobot (throughput)", "ratio": ratio})
    report = {
        "config": vars(args) | {"cameras": 2, "cpus": os.cpu_count(), "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())},
        "results": results,
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
