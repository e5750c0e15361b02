"""Episode control without ROS: terminal keys, automatic episodes, numbering, empty episodes, errors."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from joshua.data.recorder import Command, RecordingSession, State
from joshua.data.writers import make_writer, read_episodes
from joshua.proto import joshua_pb2
from joshua.ros.recorder_node import _control_key

from .helpers import frame, schema, store_config


def session_for(tmp_path, **fields) -> RecordingSession:
    config = store_config("JSONL", **fields)
    return RecordingSession(make_writer(tmp_path / "ds", schema(), config), config)


def feed(session, episode, n):
    assert session.wait_idle()  # a pending save must be durable before the next episode takes frames
    for i in range(n):
        assert session.submit_frame(frame(episode, i, session.writer.schema))


def test_keys_start_save_rerecord_discard_stop(tmp_path):
    session = session_for(tmp_path)
    session.open()
    assert not session.submit_frame(frame(0, 0, session.writer.schema))  # idle: frames are not taken
    assert _control_key(session, " ") and session.state == State.RECORDING
    feed(session, 0, 4)
    assert _control_key(session, " ") and session.state == State.IDLE  # SPACE again saves
    _control_key(session, " ")
    feed(session, 1, 2)
    assert _control_key(session, "z")  # re-record: episode 1 starts over
    feed(session, 1, 3)
    _control_key(session, " ")
    _control_key(session, " ")
    feed(session, 2, 5)
    assert _control_key(session, "x") and session.state == State.IDLE  # discarded
    assert not _control_key(session, "q")  # not a recorder key
    assert _control_key(session, "\x1b") and session.state == State.STOPPED
    stats = session.close()
    assert (stats.episodes_saved, stats.episodes_discarded) == (2, 2)
    episodes = read_episodes(tmp_path / "ds", joshua_pb2.DataStoreConfig.JSONL)
    assert [(e.index, len(e)) for e in episodes] == [(0, 4), (1, 3)]


def test_automatic_episodes_stop_after_num_episodes(tmp_path):
    session = session_for(tmp_path, episode_time_s=0.3, reset_time_s=0.2, num_episodes=2, auto_start=True)
    session.open()
    states, deadline, i = [], time.monotonic() + 10, 0
    while session.state != State.STOPPED and time.monotonic() < deadline:
        session.poll()
        states.append(session.state)
        i += session.submit_frame(frame(0, i, session.writer.schema))
        time.sleep(0.02)
    assert session.state == State.STOPPED and State.RESETTING in states
    stats = session.close()
    assert stats.episodes_saved == 2 and session.writer.num_episodes == 2
    lengths = [len(e) for e in read_episodes(tmp_path / "ds", joshua_pb2.DataStoreConfig.JSONL)]
    assert len(lengths) == 2 and all(3 <= n <= 20 for n in lengths), lengths  # ~0.3 s at <= 50 Hz of feeding


def test_saving_an_empty_episode_saves_nothing_and_commands_are_checked(tmp_path):
    session = session_for(tmp_path)
    session.open()
    session.command("start")
    assert session.command("start").startswith("already recording")
    session.command("save")
    assert session.command("save").startswith("not recording")
    with pytest.raises(ValueError, match="unknown recorder command 'jump'; allowed: start, save"):
        session.command("jump")
    assert Command.parse(" Stop_And_Save ") == Command.SAVE
    stats = session.close()
    assert stats.episodes_saved == 0 and session.writer.num_episodes == 0


def test_a_failed_save_stops_the_session_and_keeps_earlier_episodes(tmp_path):
    session = session_for(tmp_path)
    session.open()
    session.command("start")
    feed(session, 0, 3)
    session.command("save")
    session.command("start")
    feed(session, 1, 3)
    assert session.wait_idle()
    (tmp_path / "ds" / "meta" / "episodes").rename(tmp_path / "moved")
    (tmp_path / "ds" / "meta" / "episodes").write_text("a file where the markers go")
    session.command("save")
    assert session.done.wait(10) and session.fatal is not None
    assert "episode 1 could not be saved" in str(session.fatal)
    stats = session.close()
    assert stats.episodes_saved == 1 and stats.errors


def test_the_next_episode_takes_frames_only_once_the_last_one_is_durable(tmp_path):
    session = session_for(tmp_path)
    session.open()
    session.command("start")
    feed(session, 0, 30)
    session.command("save")
    session.command("start")  # at once, as an automatic session does
    deadline = time.monotonic() + 30
    while not session.submit_frame(frame(1, 0, session.writer.schema)):  # refused while saving ...
        assert time.monotonic() < deadline
    assert session.writer.num_episodes == 1  # ... the first frame taken comes after episode 0 is durable
    assert session.stats.boundary_waits and session.stats.frames_dropped == 0
    session.close()


def frames_with_a_gap(episode: int, spec, n: int, gap_after: int, gap_s: float):
    """n frames at the schema's fps whose capture times jump by `gap_s` after frame `gap_after`."""
    out = []
    for i in range(n):
        f = frame(episode, i, spec, smooth=True)
        f.stamp = 1.7e9 + episode * 100 + i / spec.fps + (gap_s if i > gap_after else 0.0)
        out.append(f)
    return out


def test_capture_time_and_frame_gaps_reach_stock_lerobot_and_the_episode_metadata(tmp_path):
    """A 0.63 s hole in the capture (frames lost upstream) is not hidden by frame_index / fps: every
    frame keeps its capture time (a column stock LeRobot reads), the episode records its largest gap
    and the flag, the summary reports it; with frame_gap_policy discard such an episode is not saved."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    from joshua.data.writers import read_episode_meta

    spec = schema(height=48, width=64, fps=10.0)
    config = store_config("LEROBOT", repo_id="test/gaps", video_codec="h264", max_frame_gap_s=0.25, frame_gap_policy="mark")
    config.metadata["operator"] = "alice"
    root = tmp_path / "ds"
    session = RecordingSession(make_writer(root, spec, config), config)
    session.open()
    recorded = {0: frames_with_a_gap(0, spec, 8, gap_after=3, gap_s=0.53), 1: frames_with_a_gap(1, spec, 6, gap_after=99, gap_s=0)}
    for index in (0, 1):
        session.command("start")
        assert session.wait_idle()
        for f in recorded[index]:
            assert session.submit_frame(f)
        session.command("save")
    stats = session.close()
    assert stats.episodes_saved == 2 and stats.gap_marked == 1
    assert stats.summary()["max_frame_gap_s"] == pytest.approx(0.63, abs=1e-3)

    ds = LeRobotDataset("test/gaps", root=root, video_backend="pyav")  # stock LeRobot: the column loads
    capture = [float(ds[i]["capture_time"]) for i in range(len(ds))]  # s since the episode's first frame
    relative = [f.stamp - recorded[e][0].stamp for e in (0, 1) for f in recorded[e]]
    np.testing.assert_allclose(capture, relative, rtol=0, atol=1e-5)
    assert capture[4] == pytest.approx(0.93) and float(ds[4]["timestamp"]) == pytest.approx(0.4)  # frame_index / fps
    meta = LeRobotDatasetMetadata("test/gaps", root=root)
    assert meta.episodes["joshua/capture_start"][1] == recorded[1][0].stamp  # epoch s, exact (float64)
    assert list(meta.episodes["joshua/frame_gap_exceeded"]) == [True, False]
    assert meta.episodes["joshua/max_frame_gap_s"][0] == pytest.approx(0.63, abs=1e-3)
    assert json.loads(meta.episodes["joshua/metadata"][1])["operator"] == "alice"  # the DataStore metadata block
    rows = read_episode_meta(root, config.format)
    assert rows[1]["max_frame_gap_s"] == pytest.approx(0.1, abs=1e-5) and rows[0]["metadata"]["operator"] == "alice"

    discard = store_config("PARQUET", max_frame_gap_s=0.25, frame_gap_policy="discard")
    session = RecordingSession(make_writer(tmp_path / "pq", spec, discard), discard)
    session.open()
    for index in (0, 1):
        session.command("start")
        assert session.wait_idle()
        for f in recorded[index]:
            assert session.submit_frame(f)
        session.command("save")
    stats = session.close()
    assert (stats.episodes_saved, stats.gap_discarded) == (1, 1)
    episodes = read_episodes(tmp_path / "pq", discard.format)
    assert len(episodes) == 1 and np.allclose(episodes[0].capture_time, [f.stamp for f in recorded[1]])


def test_episode_info_ends_the_episode_and_is_stored_and_failures_can_be_discarded(tmp_path):
    from joshua.data.writers import read_episode_meta

    config = store_config("JSONL", episode_info_topic="/sim/episode_info", discard_failed=True, auto_start=True, num_episodes=2)
    session = RecordingSession(make_writer(tmp_path / "ds", schema(), config), config)
    resets = []
    session.before_start = lambda: resets.append(session.writer.num_episodes)  # the robot's reset, before frames
    session.open()
    outcomes = [{"success": True, "state": "success", "seed": 12}, {"success": False, "state": "timeout"}, {"success": True, "state": "success", "seed": 14}]
    for n, outcome in enumerate(outcomes):
        deadline = time.monotonic() + 10
        while not session.submit_frame(frame(n, 0, session.writer.schema)):  # refused until the reset ran
            assert time.monotonic() < deadline
        assert session.report_episode_info({"success": None, "state": "running", "episode": n}) is False
        for i in range(1, 4):
            assert session.submit_frame(frame(n, i, session.writer.schema))
        assert session.report_episode_info({**outcome, "episode": n}) is True  # over: saved (or discarded) at once
        assert session.state in (State.RESETTING, State.STOPPED)
        session.poll(time.monotonic() + 10)  # reset_time_s passed: the next episode starts
    assert session.state == State.STOPPED  # num_episodes counts saved episodes; the failure was discarded
    stats = session.close()
    assert (stats.episodes_saved, stats.failed_discarded) == (2, 1) and len(resets) == 3
    rows = read_episode_meta(tmp_path / "ds", config.format)
    assert [r["success"] for r in rows] == [True, True]
    assert [r["info"]["seed"] for r in rows] == [12, 14] and rows[0]["info"]["state"] == "success"
