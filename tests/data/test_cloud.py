"""Cloud storage against a real S3-compatible server on loopback (moto in server mode): episodes
upload with markers written last, a failed upload is retried, a killed upload never leaves an
episode that readers take as complete, and a LeRobot dataset loads from what was uploaded."""

from __future__ import annotations

import json
import logging
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from joshua.data.recorder import Command, RecordingSession
from joshua.data.storage import RemoteStore, Uploader
from joshua.data.writers import make_writer, read_episodes
from joshua.proto import joshua_pb2

from .helpers import frame, schema, store_config
from .record_worker import s3_options

REPO = Path(__file__).resolve().parents[2]
BUCKET = "joshua-test"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class S3Server:
    """moto's ThreadedMotoServer on a free loopback port; stop/start keeps its data (same process)."""

    def __init__(self):
        from moto.server import ThreadedMotoServer

        self._cls = ThreadedMotoServer
        self.port = free_port()
        self.endpoint = f"http://127.0.0.1:{self.port}"
        self.server = None

    def start(self) -> None:
        self.server = self._cls(ip_address="127.0.0.1", port=self.port, verbose=False)
        self.server.start()

    def stop(self) -> None:
        self.server.stop()


@pytest.fixture(scope="module")
def s3():
    import boto3

    server = S3Server()
    server.start()
    boto3.client(
        "s3", endpoint_url=server.endpoint, aws_access_key_id="testing", aws_secret_access_key="testing", region_name="us-east-1"
    ).create_bucket(Bucket=BUCKET)
    yield server
    server.stop()


def record(writer, lengths, spec):
    writer.open()
    frames = {}
    for length in lengths:
        index = writer.begin_episode()
        frames[index] = [frame(index, i, spec, smooth=True) for i in range(length)]
        for f in frames[index]:
            writer.add_frame(f)
        writer.end_episode()
    return frames


@pytest.mark.slow
def test_lerobot_session_uploads_and_the_remote_copy_loads(tmp_path, s3):
    from lerobot.datasets import LeRobotDataset

    spec = schema(height=48, width=64)
    url = f"s3://{BUCKET}/lerobot"
    config = store_config("LEROBOT", repo_id="test/cloud", video_codec="h264")
    writer = make_writer(tmp_path / "local", spec, config)
    store = RemoteStore(url, s3_options(s3.endpoint), attempts=3, base_delay=0.1)
    uploader = Uploader(writer.root, store, order=writer.upload_order, exclude=writer.is_temporary, mutable=writer.is_mutable)
    session = RecordingSession(writer, config, uploader)
    session.open()
    for index in range(2):
        session.command(Command.START)
        assert session.wait_idle()  # episode 0's save is durable before episode 1 takes frames
        for i in range(5):
            assert session.submit_frame(frame(index, i, spec, smooth=True))
        session.command(Command.SAVE)
    stats = session.close()
    assert stats.episodes_saved == 2 and not stats.errors
    assert store.complete_episodes() == [0, 1]
    assert store.fs.exists(f"{BUCKET}/lerobot/meta/info.json")

    copy = tmp_path / "downloaded"
    store.download(copy)
    ds = LeRobotDataset("test/cloud", root=copy)
    assert ds.num_episodes == 2 and len(ds) == 10
    np.testing.assert_array_equal(ds[7]["action"].numpy(), frame(1, 2, spec, True).action)


class RestartOnRetry(logging.Handler):
    """Brings the server back when the uploader logs its first retry: a real failure, then recovery."""

    def __init__(self, server: S3Server):
        super().__init__(logging.WARNING)
        self.server = server
        self.retries = 0

    def emit(self, record: logging.LogRecord) -> None:
        if "retrying" in record.getMessage():
            self.retries += 1
            if self.retries == 1:
                self.server.start()


def port_refuses(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1)
        return s.connect_ex(("127.0.0.1", port)) != 0


def test_failed_upload_is_retried_until_the_server_is_back(tmp_path, s3):
    spec = schema()
    writer = make_writer(tmp_path / "local", spec, store_config("PARQUET"))
    record(writer, [3], spec)
    store = RemoteStore(f"s3://{BUCKET}/retry", s3_options(s3.endpoint), attempts=4, base_delay=0.3)
    uploader = Uploader(writer.root, store, order=writer.upload_order)
    s3.stop()  # the network goes away ...
    deadline = time.monotonic() + 10
    while not port_refuses(s3.port):
        assert time.monotonic() < deadline, "moto server did not stop"
        time.sleep(0.1)
    handler = RestartOnRetry(s3)  # ... and comes back after the first failed attempt
    storage_log = logging.getLogger("joshua.data.storage")
    storage_log.addHandler(handler)
    try:
        uploader.upload_now(writer.completed_indices(writer.root))
    finally:
        storage_log.removeHandler(handler)
    assert handler.retries >= 1
    assert store.complete_episodes() == [0]
    assert store.fs.cat_file(f"{BUCKET}/retry/data/episode_000000.parquet") == (writer.root / "data/episode_000000.parquet").read_bytes()
    writer.close()


def test_killed_upload_never_leaves_an_episode_marked_complete(tmp_path, s3):
    spec = schema()
    writer = make_writer(tmp_path / "local", spec, store_config("CSV"))
    frames = record(writer, [30, 30], spec)  # 120 PNG files + tables: the upload takes a while
    writer.close()
    url = f"s3://{BUCKET}/killed"
    proc = subprocess.Popen(
        [sys.executable, "-m", "tests.data.record_worker", "upload", str(writer.root), url, s3.endpoint],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    uploaded = 0
    for line in proc.stdout:
        uploaded += "uploaded images/" in line
        if uploaded >= 20:
            break
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    store = RemoteStore(url, s3_options(s3.endpoint))
    assert store.complete_episodes() == []  # killed mid-upload: nothing claims to be complete
    assert not store.fs.exists(f"{BUCKET}/killed/{writer.marker_rel(0)}")

    # the restart finishes the job; every episode then reads back identical from the remote copy
    Uploader(writer.root, store, order=writer.upload_order).upload_now([0, 1])
    assert store.complete_episodes() == [0, 1]
    copy = tmp_path / "downloaded"
    store.download(copy)
    episodes = read_episodes(copy, joshua_pb2.DataStoreConfig.CSV)
    for ep in episodes:
        np.testing.assert_array_equal(ep.images["front"], np.stack([f.images["front"] for f in frames[ep.index]]))
        np.testing.assert_array_equal(ep.action, np.stack([f.action for f in frames[ep.index]]))


def test_a_second_dataset_is_refused_at_the_first_ones_prefix_naming_both(tmp_path, s3):
    """The mixing of two datasets on one prefix: the second is refused before it records anything, the
    message names both, and the first one's remote copy is untouched."""
    from joshua.data.storage import StorageError

    spec = schema()
    url = f"s3://{BUCKET}/shared"
    first = make_writer(tmp_path / "first", spec, store_config("PARQUET"))
    record(first, [3, 3], spec)
    store = RemoteStore(url, s3_options(s3.endpoint), attempts=2, base_delay=0.1)
    Uploader(first.root, store, order=first.upload_order).upload_now([0, 1])
    before = store.fs.cat_file(f"{BUCKET}/shared/data/episode_000000.parquet")

    config = store_config("PARQUET")
    second = make_writer(tmp_path / "second", spec, config)
    session = RecordingSession(second, config, Uploader(second.root, store, order=second.upload_order))
    with pytest.raises(StorageError) as refused:
        session.open()
    message = str(refused.value)
    ids = {json.loads((tmp_path / name / ".joshua/dataset.json").read_text())["dataset_id"] for name in ("first", "second")}
    assert "holds another dataset, 'first'" in message and "this one is 'second'" in message
    assert all(i in message for i in ids) and url in message
    assert store.complete_episodes() == [0, 1]
    assert store.fs.cat_file(f"{BUCKET}/shared/data/episode_000000.parquet") == before
    second.close()

    # a prefix with files but no identity (not ours) is refused too; the first dataset may come back
    store.fs.pipe_file(f"{BUCKET}/foreign/readme.txt", b"someone else's")
    with pytest.raises(StorageError, match="already holds files but no .joshua/dataset.json"):
        Uploader(first.root, RemoteStore(f"s3://{BUCKET}/foreign", s3_options(s3.endpoint), attempts=1)).claim()
    Uploader(first.root, store, order=first.upload_order).claim()
    first.close()


def test_episodes_left_unuploaded_are_counted_with_how_to_resume(tmp_path, s3):
    from joshua.data.recorder import unuploaded_message

    spec = schema()
    config = store_config("PARQUET")
    config.storage.type = joshua_pb2.DataStoreConfig.Storage.CLOUD
    config.storage.url = f"s3://{BUCKET}/later"
    writer = make_writer(tmp_path / "ds", spec, config)
    dead = f"http://127.0.0.1:{free_port()}"  # nothing listens: every upload fails
    uploader = Uploader(writer.root, RemoteStore(config.storage.url, s3_options(dead), attempts=1), order=writer.upload_order)
    uploader.claim = lambda: None  # the claim needs the endpoint too; this test is about the uploads
    session = RecordingSession(writer, config, uploader)
    session.open()
    for index in range(2):
        session.command(Command.START)
        assert session.wait_idle()
        for i in range(3):
            assert session.submit_frame(frame(index, i, spec))
        session.command(Command.SAVE)
    stats = session.close(timeout=60)
    assert stats.unuploaded == [0, 1] and stats.summary()["episodes_unuploaded"] == 2
    system = joshua_pb2.SystemConfig()
    system.ai.data_store.CopyFrom(config)
    system.ai.data_store.base_path = str(writer.root)
    message = unuploaded_message(system, session)
    assert message.startswith(f"2 of 2 episode(s) are not uploaded to {config.storage.url}")
    assert "start the same record command again" in message and f"python -m joshua.data upload {writer.root}" in message

    # the CLI named there finishes the job against the live endpoint
    endpoint = f"--option=client_kwargs.endpoint_url={s3.endpoint}"
    result = subprocess.run(
        [sys.executable, "-m", "joshua.data", "upload", str(writer.root), config.storage.url, endpoint,
         "--option=key=testing", "--option=secret=testing", "--option=client_kwargs.region_name=us-east-1"],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert RemoteStore(config.storage.url, s3_options(s3.endpoint)).complete_episodes() == [0, 1]
