"""The simulated robot (`python -m joshua.ros.sim_robot`) as a child process of infer.py / record.py.

Its own process, not the caller's executor: physics and rendering would otherwise compete with the
node for one interpreter's GIL. It is tied to the caller's life (`--parent-pid`: it exits when the
caller is gone, however the caller died), so a killed node leaves nothing behind.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import weakref
from pathlib import Path

from joshua.proto import joshua_pb2

log = logging.getLogger("joshua.ros.sim")

# Longest deploy video of a run without run.duration_s (until Ctrl-C): ten minutes.
DEPLOY_VIDEO_CAP_S = 600.0


class SimProcess:
    """The simulated robot in its own process (its physics/rendering never steals this one's GIL)."""

    def __init__(self, config: joshua_pb2.SystemConfig, *, video: bool = True, video_seconds: float = 0.0,
                 video_from_first_command: bool | None = None):
        """`video_from_first_command` (default: for AI_INFERENCE) starts sim_front.mp4 at the robot's
        first command, so it shows the policy however long the model took to load, and records to
        the end of the run (run.duration_s after that, or `DEPLOY_VIDEO_CAP_S` without a duration)."""
        from joshua.config import save_pbtxt

        if config.run.output_dir:
            out = Path(config.run.output_dir)
        else:  # a scratch folder, kept while this object is (its log is read after stop()), then removed
            out = Path(tempfile.mkdtemp(prefix="joshua_sim_"))
            weakref.finalize(self, shutil.rmtree, out, True)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "sim_robot_config.pbtxt"
        save_pbtxt(config, path)
        command = [
            sys.executable,
            "-m",
            "joshua.ros.sim_robot",
            "--config",
            str(path),
            "--parent-pid",
            str(os.getpid()),
        ]
        if video_from_first_command is None:
            video_from_first_command = config.operation_mode == joshua_pb2.AI_INFERENCE
        if video and config.run.output_dir:
            command += ["--video", str(out / "sim_front.mp4")]
            if video_from_first_command:
                command.append("--video-from-first-command")
                if not video_seconds:  # the run's end bounds it; 1 s of pre-roll before the first command
                    video_seconds = (config.run.duration_s + 1.0) if config.run.duration_s else DEPLOY_VIDEO_CAP_S
            if video_seconds:
                command += ["--video-seconds", f"{video_seconds:g}"]
        self.metrics_path = out / "sim_task.json"  # goal distance over time, for the run's summary
        command += ["--metrics", str(self.metrics_path)]
        self.log_path = out / "sim_robot.log"
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in stop()
        log.info("starting the simulated robot (python -m joshua.ros.sim_robot; log: %s)", self.log_path)
        # Its own session: Ctrl-C reaches this process only, which stops the node first and then the
        # sim (SIGTERM); the sim also exits by itself if this process dies (--parent-pid).
        self.proc = subprocess.Popen(
            command, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True
        )

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 3.0) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("sim robot did not stop in %.0f s; killing it", timeout_s)
                self.proc.kill()
                self.proc.wait(2)
        self._log.close()
