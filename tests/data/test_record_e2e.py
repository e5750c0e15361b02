"""End to end without hardware: `record.py` starts the simulated arm, the scripted teleoperator and
the recorder, and writes a LeRobot dataset that LeRobot loads; SIGKILL of `record.py` at a random
moment loses no completed episode, and the next run continues the numbering."""

from __future__ import annotations

import os
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SAVED = re.compile(r"episode (\d+) saved")


def record_cmd(root, run_dir, *overrides):
    return [
        sys.executable,
        "record.py",
        f"ai.data_store.base_path={root}",
        "ai.data_store.repo_id=test/e2e",
        "ai.data_store.video_codec=h264",
        "ai.data_store.episode_time_s=1.5",
        "ai.data_store.reset_time_s=0.2",
        f"hydra.run.dir={run_dir}",
        *overrides,
    ]


def env():
    # a domain of its own: other suites on this machine publish the same topic names (/joint_states, ...)
    domain = str(random.SystemRandom().randint(101, 200))
    return {**os.environ, "COLUMNS": "250", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "ROS_DOMAIN_ID": domain}


def test_record_py_with_the_sim_writes_a_dataset_lerobot_loads(tmp_path, repo_root):
    from lerobot.datasets import LeRobotDataset

    from joshua.config import load_pbtxt

    root = tmp_path / "ds"
    result = subprocess.run(
        record_cmd(root, tmp_path / "run", "ai.data_store.num_episodes=2"),
        cwd=repo_root, capture_output=True, text=True, timeout=400, env=env(),
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    ds = LeRobotDataset("test/e2e", root=root)
    assert ds.num_episodes == 2 and len(ds) >= 30
    config = load_pbtxt(tmp_path / "run" / "system_config.pbtxt")  # the run's source of truth
    lower = np.array([j.lower for j in config.robot.joints])
    upper = np.array([j.upper for j in config.robot.joints])
    item = ds[len(ds) // 2]
    assert item["observation.images.front"].shape == (3, 128, 128)
    assert np.all(item["action"].numpy() >= lower - 1e-5) and np.all(item["action"].numpy() <= upper + 1e-5)
    assert (tmp_path / "run" / "summary.json").is_file()


def test_sigkill_of_record_py_then_restart_continues(tmp_path, repo_root):
    from lerobot.datasets import LeRobotDataset

    root = tmp_path / "ds"
    proc = subprocess.Popen(
        record_cmd(root, tmp_path / "run1", "ai.data_store.num_episodes=0"),
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env(),
    )
    saved: list[int] = []
    deadline = time.monotonic() + 400  # a loaded 2-core machine took 85–122 s to start it
    try:
        for line in proc.stdout:
            match = SAVED.search(line)
            if match:
                saved.append(int(match.group(1)))
                if len(saved) == 2:
                    break
            assert time.monotonic() < deadline, "record.py saved nothing in time"
        time.sleep(random.Random(7).uniform(0.0, 1.5))  # somewhere inside episode 2 (or its save)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=30)
    assert saved == [0, 1]

    result = subprocess.run(
        record_cmd(root, tmp_path / "run2", "ai.data_store.num_episodes=1"),
        cwd=repo_root, capture_output=True, text=True, timeout=400, env=env(),
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    resumed = [int(m) for m in SAVED.findall(result.stdout + result.stderr)]
    assert len(resumed) == 1 and resumed[0] in (2, 3)  # 3 if episode 2 was committed just before the kill
    ds = LeRobotDataset("test/e2e", root=root)
    assert ds.num_episodes == resumed[0] + 1
    _ = ds[len(ds) - 1]["observation.images.wrist"]  # the last episode's video decodes


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a non-interactive shell starts background jobs


@pytest.mark.parametrize(("signum", "policy", "kept"), [(signal.SIGINT, "save", 1), (signal.SIGTERM, "discard", 0)])
def test_sigint_even_when_ignored_at_start_and_sigterm_save_or_discard_then_exit(tmp_path, repo_root, signum, policy, kept):
    """Started with SIGINT ignored (Python then installs no handler of its own), record.py still stops
    on SIGINT; SIGTERM too. The open episode is saved or discarded as data_store.on_interrupt says."""
    from joshua.data.writers.lerobot import LeRobotWriter

    root = tmp_path / "ds"
    proc = subprocess.Popen(
        record_cmd(root, tmp_path / "run", "ai.data_store.num_episodes=0", "ai.data_store.episode_time_s=0",
                   f"ai.data_store.on_interrupt={policy}"),
        cwd=repo_root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env(),
        preexec_fn=_ignore_sigint,
    )
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 400  # a loaded 2-core machine took 85–122 s to start it
        for line in proc.stdout:
            lines.append(line)
            if "recording episode 0" in line:
                break
            assert time.monotonic() < deadline, "record.py did not start recording"
        time.sleep(2.0)  # ~60 frames into episode 0
        proc.send_signal(signum)
        rest, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise AssertionError(f"record.py did not exit after {signal.Signals(signum).name}") from None
    output = "".join(lines) + rest
    assert proc.returncode == 0, output[-3000:]
    assert f"{signal.Signals(signum).name}:" in output
    info = LeRobotWriter.read_episode_meta(root) if kept else []
    assert len(info) == kept
    if kept:
        from lerobot.datasets import LeRobotDataset

        assert len(LeRobotDataset("test/e2e", root=root, video_backend="pyav")) >= 20


def test_a_failed_upload_exits_nonzero_and_the_next_start_completes_it(tmp_path, repo_root):
    """The endpoint is down: record.py records, exits 1 saying how many episodes are not uploaded and
    how to resume; the next start, endpoint up, uploads them before recording more."""
    import boto3

    from joshua.config import load_pbtxt, save_pbtxt
    from joshua.config.compose import compose_system_config
    from joshua.data.storage import RemoteStore

    from .test_cloud import S3Server, free_port

    def pbtxt(endpoint: str, episodes: int, name: str):
        config = compose_system_config("record", [
            "data_store=lerobot_s3", f"ai.data_store.base_path={tmp_path / 'ds'}", "ai.data_store.repo_id=test/e2e",
            "ai.data_store.video_codec=h264", "ai.data_store.episode_time_s=1.0", "ai.data_store.reset_time_s=0.2",
            f"ai.data_store.num_episodes={episodes}", "ai.data_store.upload_retries=1",
        ])
        options = config.ai.data_store.storage.options
        options["client_kwargs.endpoint_url"] = endpoint
        options["client_kwargs.region_name"] = "us-east-1"
        options["config_kwargs.connect_timeout"] = "1"
        # botocore's own retries (with backoff) under ours: one attempt each, so a failure is quick
        options["config_kwargs.retries"] = '{"max_attempts": 1}'
        config.run.output_dir = str(tmp_path / name)
        return save_pbtxt(config, tmp_path / f"{name}.pbtxt")

    creds = {**env(), "AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing"}
    # Nothing listening at all is refused before recording (joshua.config.paths.check_endpoints);
    # an endpoint that accepts connections but answers no S3 lets the session record, then every
    # upload fails.
    down = f"http://127.0.0.1:{free_port()}"
    result = subprocess.run([sys.executable, "record.py", "--config", str(pbtxt(down, 1, "run0"))],
                            cwd=repo_root, capture_output=True, text=True, timeout=240, env=creds)
    assert result.returncode == 2 and "nothing listens at 127.0.0.1" in result.stderr, result.stderr[-2000:]
    broken = socket.socket()
    broken.bind(("127.0.0.1", 0))
    broken.listen(16)
    stop = threading.Event()

    def hang_up() -> None:
        broken.settimeout(0.2)
        while not stop.is_set():
            try:
                broken.accept()[0].close()
            except OSError:
                continue

    threading.Thread(target=hang_up, daemon=True).start()
    try:
        result = subprocess.run(
            [sys.executable, "record.py", "--config",
             str(pbtxt(f"http://127.0.0.1:{broken.getsockname()[1]}", 1, "run1"))],
            cwd=repo_root, capture_output=True, text=True, timeout=240, env=creds)
    finally:
        stop.set()
        broken.close()
    output = result.stdout + result.stderr
    assert result.returncode == 1, output[-3000:]
    assert "1 of 1 episode(s) are not uploaded to s3://joshua-datasets/ds" in output
    assert "To resume: start the same record command again" in output

    server = S3Server()
    server.start()
    try:
        boto3.client("s3", endpoint_url=server.endpoint, aws_access_key_id="testing", aws_secret_access_key="testing",
                     region_name="us-east-1").create_bucket(Bucket="joshua-datasets")
        result = subprocess.run([sys.executable, "record.py", "--config", str(pbtxt(server.endpoint, 1, "run2"))],
                                cwd=repo_root, capture_output=True, text=True, timeout=240, env=creds)
        assert result.returncode == 0, (result.stdout + result.stderr)[-3000:]
        store = RemoteStore("s3://joshua-datasets/ds", {"key": "testing", "secret": "testing",
                                                        "client_kwargs": {"endpoint_url": server.endpoint, "region_name": "us-east-1"}})
        assert store.complete_episodes() == [0, 1]
        assert load_pbtxt(tmp_path / "run2" / "system_config.pbtxt").ai.data_store.storage.url == "s3://joshua-datasets/ds"
    finally:
        server.stop()
