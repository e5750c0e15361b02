"""Subprocess side of the crash tests: record (or upload) until the test SIGKILLs this process.

    python -m tests.data.record_worker session FORMAT ROOT --frames K --fps F [--episodes N]
    python -m tests.data.record_worker upload ROOT URL ENDPOINT

Every completed step is printed (flushed) so the test knows what must survive the kill.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time

from joshua.data.recorder import RecordingSession
from joshua.data.storage import RemoteStore, Uploader
from joshua.data.writers import make_writer

from .helpers import frame, schema, store_config


def say(text: str) -> None:
    print(text, flush=True)


def run_session(fmt: str, root: str, frames: int, fps: float, episodes: int) -> None:
    spec = schema(height=48, width=64, fps=fps)
    config = store_config(fmt, repo_id="test/crash", video_codec="h264", episode_time_s=frames / fps, auto_start=True)
    config.num_episodes = episodes
    session = RecordingSession(make_writer(root, spec, config), config)
    say(f"opened {session.open()}")
    saved = 0
    i = 0
    next_tick = time.perf_counter()
    while not session.done.is_set():
        session.poll()
        index = session.status()["episode"]
        if session.submit_frame(frame(index, i % 1000, spec, smooth=True)):
            i += 1
        if session.stats.episodes_saved > saved:
            for info in session.stats.saved[saved:]:
                say(f"saved {info.index} {info.length}")
            saved = session.stats.episodes_saved
        next_tick += 1.0 / fps
        time.sleep(max(0.0, next_tick - time.perf_counter()))
    session.close()
    say("done")


def upload(root: str, url: str, endpoint: str) -> None:
    logging.basicConfig(level=logging.DEBUG, stream=sys.stdout, format="%(name)s %(message)s")
    for noisy in ("botocore", "s3fs", "fsspec", "urllib3", "aiobotocore", "asyncio"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    options = s3_options(endpoint)
    uploader = Uploader(root, RemoteStore(url, options, attempts=2, base_delay=0.1))
    completed = make_writer(root, schema(), store_config("CSV")).completed_indices(root)
    uploader.upload_now(completed)
    say("uploaded all")


def s3_options(endpoint: str) -> dict:
    return {
        "key": "testing",
        "secret": "testing",
        "client_kwargs": {"endpoint_url": endpoint, "region_name": "us-east-1"},
        "config_kwargs": {"retries": {"max_attempts": 1}, "connect_timeout": 1, "read_timeout": 5},
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="mode", required=True)
    s = sub.add_parser("session")
    s.add_argument("format")
    s.add_argument("root")
    s.add_argument("--frames", type=int, default=10)
    s.add_argument("--fps", type=float, default=30.0)
    s.add_argument("--episodes", type=int, default=0)
    u = sub.add_parser("upload")
    u.add_argument("root")
    u.add_argument("url")
    u.add_argument("endpoint")
    args = parser.parse_args()
    if args.mode == "session":
        run_session(args.format, args.root, args.frames, args.fps, args.episodes)
    else:
        upload(args.root, args.url, args.endpoint)


if __name__ == "__main__":
    main()
