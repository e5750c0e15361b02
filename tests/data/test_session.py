"""Episode control without ROS: terminal keys, automatic episodes, numbering, empty episodes, errors."""

from __future__ import annotations

import time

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
