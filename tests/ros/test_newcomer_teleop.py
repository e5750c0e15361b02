"""Keyboard teleop you can see and a recorder that does what it says: the selected joint and the
targets after every key, help that matches the robot's joint count, a digit past it said, not
dropped; a warning when no robot listens; the progress line never overwritten by a log line (a
real pseudo-terminal); a manual save of the last of num_episodes ends the session."""

from __future__ import annotations

import logging
import os
import pty
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from joshua.config.compose import compose_system_config

pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def keyboard():
    import rclpy

    from joshua.ros.teleop import KeyboardTeleop

    own_context = not rclpy.ok()
    if own_context:
        rclpy.init()
    teleop = KeyboardTeleop(compose_system_config("record"))
    yield teleop
    teleop.node.destroy_node()
    if own_context:
        rclpy.shutdown()


def test_keyboard_help_matches_the_joint_count(keyboard):
    text = keyboard.help()
    assert "7 joints" in text and "1-7 pick a joint" in text and "1-9" not in text
    assert "7 gripper" in text and "[ / ]" in text


def test_keyboard_shows_the_selected_joint_and_targets(keyboard, caplog):
    caplog.set_level(logging.INFO, logger="joshua.ros.teleop")
    assert keyboard.handle_key("3") and keyboard.handle_key("+")
    status = caplog.records[-1].getMessage()
    q = keyboard.target(0.0)
    assert status.startswith(f"joint 3/7 elbow {q[2]:+.3f}") and f"[{q[2]:+.3f}]" in status
    assert status == keyboard.status()
    assert keyboard.handle_key("]") and keyboard.status().startswith("joint 4/7 wrist_1")
    assert keyboard.handle_key("[") and keyboard.handle_key("[") and keyboard.status().startswith("joint 2/7")


def test_keyboard_digit_past_the_joints_is_said_not_dropped(keyboard, caplog):
    caplog.set_level(logging.INFO, logger="joshua.ros.teleop")
    before = keyboard.target(0.0)
    assert keyboard.handle_key("9")  # taken: the recorder's keys never see it
    warning = [r for r in caplog.records if r.levelno == logging.WARNING][-1].getMessage()
    assert warning == "key 9: this robot has 7 joints (1-7 pick one)"
    assert keyboard.joint == 0 and np.array_equal(keyboard.target(0.0), before)
    assert not keyboard.handle_key("x")  # still left to the recorder's controls


def test_teleop_without_a_robot_says_so():
    env = {**os.environ}
    done = subprocess.run([sys.executable, "-m", "joshua.ros.teleop", "keyboard", "--duration", "3"], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "1-7 pick a joint" in done.stderr and "joint 1/7 shoulder_pan" in done.stderr
    assert "nothing listens on /action_commands" in done.stderr and "python -m joshua.ros.sim_robot" in done.stderr


def test_manual_save_of_the_last_episode_ends_the_session(tmp_path):
    from joshua.data.recorder import Command, RecordingSession, State
    from joshua.data.writers import make_writer
    from tests.data.helpers import frame, schema, store_config

    config = store_config("JSONL", num_episodes=1, auto_start=False, episode_time_s=0)
    session = RecordingSession(make_writer(tmp_path / "ds", schema(), config), config)
    session.open()
    session.command(Command.START)
    for i in range(3):
        assert session.submit_frame(frame(0, i, session.writer.schema))
    assert session.command(Command.SAVE) == "save: ok"
    assert session.state == State.STOPPED
    assert session.done.wait(10)  # what record.py's loop waits on: the session is over
    assert session.command(Command.START) == "session stopped"
    assert session.close().episodes_saved == 1


PROBE = textwrap.dedent("""
    import logging, sys, tempfile, time
    from pathlib import Path
    from joshua.cli import setup_logging
    from joshua.data.recorder import ProgressLine, RecordingSession
    from joshua.data.writers import make_writer
    from tests.data.helpers import schema, store_config
    setup_logging("INFO")
    config = store_config("JSONL")
    session = RecordingSession(make_writer(Path(tempfile.mkdtemp()) / "ds", schema(), config), config)
    session.open()
    with ProgressLine(session) as line:
        for i in range(4):
            line.update()
            time.sleep(0.3)
            logging.getLogger("probe").info("LOGLINE %d", i)
    session.close()
""")
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


def test_progress_line_is_not_overwritten_by_log_lines():
    main, child = pty.openpty()
    env = {**os.environ, "COLUMNS": "200", "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-c", PROBE], cwd=REPO, stdin=child, stdout=child, stderr=child,
                            env=env, close_fds=True)
    os.close(child)
    out, deadline = b"", time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            chunk = os.read(main, 65536)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    proc.wait(10)
    os.close(main)
    # what the terminal shows on each row: the text after the row's last carriage return
    rows = [ANSI.sub("", segment.rsplit("\r", 1)[-1]) for segment in out.decode(errors="replace").split("\r\n")]
    logged = [row for row in rows if "LOGLINE" in row]
    assert len(logged) == 4, rows
    assert not [row for row in logged if "episode 0 |" in row]  # each log line on a row of its own
    assert "episode 0 |" in rows[-2] or "episode 0 |" in rows[-1]  # and the progress line drawn again below
