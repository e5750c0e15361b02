"""A recording session: episode control, writer thread, uploads. The ROS 2 recorder node
(`joshua.ros.recorder_node`) drives it; `joshua.recording.run_recording` wires the two together.

Threads: the ROS node's frame clock calls `RecordingSession.submit_frame` at the dataset fps; the
session's writer thread takes frames and commands from one ordered queue and does all disk work,
so the clock never waits for the disk (frames wait in the queue; only a full queue, > 3 s behind,
drops one). After "save" no frame is taken until the episode is durable — the next episode starts
the moment it is (that save is the wait at an episode boundary). Uploads run in their own thread.
"""

from __future__ import annotations

import enum
import logging
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from joshua.config.secrets import redact_value, secret_name
from joshua.data.episodes import DatasetSchema, EpisodeInfo, EpisodeMeta, EpisodeWriter, Frame, StorageError
from joshua.data.storage import IdentityConflict, RemoteStore, Uploader, check_writable, storage_options
from joshua.data.writers import make_writer
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)

QUEUE_SECONDS = 3.0  # frames the writer may fall behind (e.g. during a save) before one is dropped
EPISODE_OVER = ("success", "timeout", "failure")  # episode info "state" values that end the episode


class ResetError(RuntimeError):
    """The robot could not start a fresh episode (data_store.reset_service failed or timed out)."""


@dataclass(frozen=True)
class _Save:
    """A save request, with the robot's last episode info at the moment it was asked for."""

    info: dict


class Command(enum.StrEnum):
    START = "start"  # begin an episode (when idle)
    SAVE = "save"  # stop the episode and save it
    DISCARD = "discard"  # stop the episode and throw it away
    RERECORD = "rerecord"  # throw the current (or last unsaved) episode away and record it again
    STOP = "stop"  # save nothing more: discard an open episode and end the session

    @classmethod
    def parse(cls, text: str) -> Command:
        aliases = {"stop_and_save": "save", "quit": "stop", "exit": "stop", "redo": "rerecord", "begin": "start"}
        word = text.strip().lower()
        try:
            return cls(aliases.get(word, word))
        except ValueError:
            raise ValueError(f"unknown recorder command {text!r}; allowed: {', '.join(c.value for c in cls)}") from None


class State(enum.StrEnum):
    IDLE = "idle"
    RECORDING = "recording"
    RESETTING = "resetting"  # between automatic episodes
    STOPPED = "stopped"


@dataclass
class SessionStats:
    episodes_saved: int = 0
    episodes_discarded: int = 0
    frames_written: int = 0
    frames_dropped: int = 0
    drop_reasons: dict[str, int] = field(default_factory=dict)
    boundary_waits: list[float] = field(default_factory=list)  # seconds from "save" until the next start is possible
    errors: list[str] = field(default_factory=list)
    saved: list[EpisodeInfo] = field(default_factory=list)
    frame_gaps: list[float] = field(default_factory=list)  # largest capture-time gap of each saved episode
    gap_marked: int = 0  # saved, flagged: a gap over max_frame_gap_s
    gap_discarded: int = 0  # discarded: a gap over max_frame_gap_s with frame_gap_policy "discard"
    failed_discarded: int = 0  # discarded: the robot said success false (discard_failed)
    unuploaded: list[int] = field(default_factory=list)  # CLOUD: completed locally, not on the remote

    def drop(self, reason: str) -> None:
        self.frames_dropped += 1
        self.drop_reasons[reason] = self.drop_reasons.get(reason, 0) + 1

    def summary(self) -> dict[str, object]:
        waits = self.boundary_waits
        return {
            "episodes_saved": self.episodes_saved,
            "episodes_discarded": self.episodes_discarded,
            "frames_written": self.frames_written,
            "frames_dropped": self.frames_dropped,
            "boundary_wait_max_s": round(max(waits), 3) if waits else 0.0,
            "boundary_wait_mean_s": round(sum(waits) / len(waits), 3) if waits else 0.0,
            "max_frame_gap_s": round(max(self.frame_gaps), 3) if self.frame_gaps else 0.0,
            "episodes_gap_marked": self.gap_marked,
            "episodes_gap_discarded": self.gap_discarded,
            "episodes_failed_discarded": self.failed_discarded,
            "episodes_unuploaded": len(self.unuploaded),
            "errors": len(self.errors),
        }


class RecordingSession:
    """Episode control around one `EpisodeWriter` (and optionally an `Uploader`).

    Thread-safe entry points: `submit_frame`, `command`, `poll` (automatic episode timing) and the
    read-only `status`. Everything that touches the disk runs in the writer thread.
    """

    def __init__(self, writer: EpisodeWriter, store: joshua_pb2.DataStoreConfig, uploader: Uploader | None = None):
        self.writer = writer
        self.store = store
        self.uploader = uploader
        self.stats = SessionStats()
        fps = writer.schema.fps
        # unbounded, so a command is never refused; frames are capped by `_max_queued`
        self._queue: queue.Queue[Frame | Command | _Save | None] = queue.Queue()
        self._max_queued = max(8, int(QUEUE_SECONDS * fps))
        self._saves_requested = 0
        self._saving = 0  # saves queued or running: no frames are taken until they are durable
        self._lock = threading.Lock()
        self._state = State.IDLE
        self._episode_index = 0
        self._episode_frames = 0  # frames accepted into the current episode
        self._episode_started = 0.0
        self._reset_until = 0.0
        self._starting = 0  # starts waiting for the robot's reset: no frames until it is done
        self._info: dict = {}  # the robot's newest episode info during the open episode
        self._thread: threading.Thread | None = None
        self.done = threading.Event()
        self.fatal: StorageError | ResetError | None = None
        # called in the writer thread before each episode begins (the robot's reset); ResetError stops the session
        self.before_start: Callable[[], None] | None = None

    # -- control (any thread) ---------------------------------------------------------------------

    def open(self, start: bool | None = None) -> int:
        """Open the dataset and the writer thread; `start` (default data_store.auto_start) begins episode one."""
        self._episode_index = self.writer.open()
        if self.uploader is not None:
            try:
                self.uploader.claim()  # before anything is recorded: a remote prefix of another dataset is refused
            except IdentityConflict:
                raise
            except StorageError as err:  # unreachable now: record locally; the check runs again before each upload
                log.warning("%s; recording locally, the remote is checked again before uploading", err)
            self.uploader.start()
            if self.writer.num_episodes:
                self.uploader.submit(list(range(self.writer.num_episodes)))  # finish what a crash left
        self._thread = threading.Thread(target=self._run, name="joshua-writer", daemon=True)
        self._thread.start()
        if self.store.auto_start if start is None else start:
            self.command(Command.START)
        return self._episode_index

    @property
    def state(self) -> State:
        return self._state

    def status(self) -> dict[str, object]:
        with self._lock:
            elapsed = time.monotonic() - self._episode_started if self._state == State.RECORDING else 0.0
            return {
                "state": "saving" if self._saving else "resetting" if self._starting else self._state.value,
                "episode": self._episode_index,
                "frames": self._episode_frames,
                "elapsed_s": round(elapsed, 2),
                "dropped": self.stats.frames_dropped,
                "saved": self.stats.episodes_saved,
            }

    def command(self, command: Command | str) -> str:
        """Apply a command; returns a one-line answer (also what the ROS services reply)."""
        command = Command.parse(command) if isinstance(command, str) else command
        with self._lock:
            state = self._state
            if state == State.STOPPED:
                return "session stopped"
            if command == Command.START and state == State.RECORDING:
                return f"already recording episode {self._episode_index}"
            if command in (Command.SAVE, Command.DISCARD) and state != State.RECORDING:
                return f"not recording (state {state.value})"
            note, last = "", False
            if command == Command.SAVE and self.store.discard_failed and self._info.get("success") is False:
                command, note = Command.DISCARD, " (the robot reported success false; discard_failed)"
                self.stats.failed_discarded += 1
            item: Command | _Save = command
            if command in (Command.START, Command.RERECORD):
                self._state = State.RECORDING
                self._episode_frames = 0
                self._episode_started = time.monotonic()
                self._info = {}
                self._starting += self.before_start is not None
            elif command in (Command.SAVE, Command.DISCARD):
                self._state = State.IDLE
                self._saves_requested += command == Command.SAVE
                self._saving += command == Command.SAVE
                if command == Command.SAVE:
                    item = _Save(dict(self._info))
            elif command == Command.STOP:
                self._state = State.STOPPED
            self._queue.put(item)
            # The last of num_episodes saved, by the operator or automatically: the session is over
            # (a manual save would otherwise leave it idle, waiting for a "start" nobody sends).
            last = bool(isinstance(item, _Save) and self.store.num_episodes
                        and self._saves_requested >= self.store.num_episodes)
            if last:
                self._state = State.STOPPED
                self._queue.put(Command.STOP)
        if last:
            log.info("episode %d is the last of num_episodes %d: the session ends once it is saved",
                     self._episode_index, self.store.num_episodes)
        if note:
            log.info("episode %d discarded%s", self._episode_index, note)
        return f"{command.value}: ok{note}"

    def report_episode_info(self, info: dict, now: float | None = None) -> bool:
        """The robot's episode info (data_store.episode_info_topic): kept as the open episode's newest;
        a "state" of success / timeout / failure ends the episode like an automatic save. Returns True then."""
        with self._lock:
            if self._state != State.RECORDING or self._starting:
                return False  # between episodes: the info of one that is over, or of one not begun
            self._info = dict(info)
            over = info.get("state") in EPISODE_OVER and self._episode_frames > 0
        if over:
            log.info("episode %d over: the robot reports %s", self._episode_index, info.get("state"))
            self._end_automatic(time.monotonic() if now is None else now)
        return over

    def interrupt(self) -> str:
        """SIGINT / SIGTERM: save or discard the open episode (data_store.on_interrupt), then stop."""
        with self._lock:
            recording = self._state == State.RECORDING and self._episode_frames > 0
        answer = ""
        if recording and self.store.on_interrupt == "save":
            answer = self.command(Command.SAVE)
        self.command(Command.STOP)
        return answer or "open episode not saved"

    def _end_automatic(self, now: float) -> None:
        """Save the episode (an automatic end), then stop after num_episodes or pause before the next."""
        store = self.store
        answer = self.command(Command.SAVE)
        if not answer.startswith(("save: ok", "discard: ok")):
            return  # someone else ended it first
        if store.num_episodes and self._saves_requested >= store.num_episodes:
            self.command(Command.STOP)
        elif store.auto_start:
            with self._lock:
                self._state = State.RESETTING
                self._reset_until = now + store.reset_time_s

    def poll(self, now: float | None = None) -> None:
        """Automatic episodes: save after episode_time_s, restart after reset_time_s, stop after num_episodes."""
        now = time.monotonic() if now is None else now
        store = self.store
        with self._lock:
            state, started, frames = self._state, self._episode_started, self._episode_frames
        if state == State.RECORDING and store.episode_time_s and now - started >= store.episode_time_s and frames:
            self._end_automatic(now)
        elif state == State.RESETTING and now >= self._reset_until:
            with self._lock:
                self._state = State.IDLE
            self.command(Command.START)

    def submit_frame(self, frame: Frame | None, drop_reason: str = "") -> bool:
        """Called at every frame tick while recording; `None` with a reason counts a dropped frame."""
        with self._lock:
            if self._state != State.RECORDING or self._saving or self._starting:
                return False  # idle, or the next episode waits until the last one is durable (and the robot reset)
            if frame is None:
                self.stats.drop(drop_reason or "no data")
                return False
            if self._queue.qsize() >= self._max_queued:
                self.stats.drop("writer behind (queue full)")
                return False
            self._queue.put(frame)
            self._episode_frames += 1
        return True

    def wait_idle(self, timeout: float = 30.0) -> bool:
        """Block until the writer thread has processed everything queued so far."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._queue.unfinished_tasks == 0:
                return True
            time.sleep(0.01)
        return False

    def close(self, timeout: float = 120.0) -> SessionStats:
        if self._state != State.STOPPED:
            self.command(Command.STOP)
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join(timeout)
        self.writer.close()
        if self.uploader is not None:
            self.uploader.submit(list(range(self.writer.num_episodes)))
            self.uploader.wait(timeout)
            self.uploader.close(5)
            self.stats.errors += self.uploader.errors
            self.stats.unuploaded = self.uploader.pending(list(range(self.writer.num_episodes)))
        self.done.set()
        return self.stats

    # -- writer thread ----------------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self.fatal is None:
                    self._handle(item)
            except (StorageError, ResetError) as err:
                self.fatal = err
                self.stats.errors.append(str(err))
                log.error("%s", err)
                with self._lock:
                    self._state = State.STOPPED
                self.done.set()
            except Exception as err:  # a writer bug must not silently hang the session
                self.fatal = StorageError(f"writer failed: {type(err).__name__}: {err}")
                self.stats.errors.append(str(self.fatal))
                log.exception("writer failed")
                with self._lock:
                    self._state = State.STOPPED
                self.done.set()
            finally:
                self._queue.task_done()

    def _handle(self, item: Frame | Command | _Save) -> None:
        writer = self.writer
        if isinstance(item, Frame):
            if writer.recording:
                writer.add_frame(item)
                self.stats.frames_written += 1
            return
        if item in (Command.START, Command.RERECORD):
            if writer.recording:
                writer.discard_episode()
                self.stats.episodes_discarded += 1
                log.info("episode %d discarded; recording it again", self._episode_index)
            try:
                # the writer's episode first (opening it can take a second), then the robot's reset:
                # the robot starts its episode (an expert moves at once) as the first frame can be taken
                index = writer.begin_episode()
                if self.before_start is not None:
                    self.before_start()  # a fresh (randomised) episode on the robot before the first frame
            finally:
                with self._lock:
                    if self.before_start is not None:
                        self._starting = max(0, self._starting - 1)
                        self._episode_started = time.monotonic()  # the episode's time starts after the reset
                        self._episode_frames = 0
            with self._lock:
                self._episode_index = index
            log.info("recording episode %d", index)
        elif isinstance(item, _Save):
            try:
                self._save(item.info)
            finally:
                with self._lock:  # the episode is durable (or failed): the next one may take frames now
                    self._saving -= 1
                    if not self._saving and self._state == State.RECORDING:
                        self._episode_started = time.monotonic()
                        self._episode_frames = 0
        elif item == Command.DISCARD and writer.recording:
            writer.discard_episode()
            self.stats.episodes_discarded += 1
            log.info("episode %d discarded", self._episode_index)
        elif item == Command.STOP:
            if writer.recording:
                writer.discard_episode()
                self.stats.episodes_discarded += 1
                log.info("episode %d not saved (session stopped)", self._episode_index)
            self.done.set()

    def _save(self, robot_info: dict) -> None:
        writer = self.writer
        if not writer.recording or writer.buffer is None:
            return
        start = time.perf_counter()
        if len(writer.buffer) == 0:
            writer.discard_episode()
            log.warning("episode %d had no frames; nothing saved", self._episode_index)
            return
        gap = writer.buffer.max_frame_gap()
        limit = self.store.max_frame_gap_s
        exceeded = bool(limit) and gap > limit
        if exceeded and self.store.frame_gap_policy == "discard":
            writer.discard_episode()
            self.stats.episodes_discarded += 1
            self.stats.gap_discarded += 1
            log.warning(
                "episode %d discarded: frames %.3f s apart (max_frame_gap_s %.3f, frame_gap_policy discard)",
                self._episode_index, gap, limit,
            )
            return
        lock = self.uploader.lock if self.uploader is not None else _NO_LOCK
        with lock:
            info = writer.end_episode(EpisodeMeta(max_frame_gap_s=gap, frame_gap_exceeded=exceeded, info=robot_info))
        self.stats.boundary_waits.append(time.perf_counter() - start)
        self.stats.episodes_saved += 1
        self.stats.saved.append(info)
        self.stats.frame_gaps.append(gap)
        self.stats.gap_marked += exceeded
        with self._lock:
            self._episode_index = info.index + 1
        log.info(
            "episode %d saved: %d frames in %.2f s; largest frame gap %.3f s%s",
            info.index, info.length, info.save_seconds, gap,
            f" (over max_frame_gap_s {limit:g}: marked frame_gap_exceeded)" if exceeded else "",
        )
        if self.uploader is not None:
            self.uploader.submit(list(range(writer.num_episodes)))


class _NullLock:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


_NO_LOCK = _NullLock()


# ---------------------------------------------------------------------------------------------
# Building a session from config
# ---------------------------------------------------------------------------------------------


def dataset_root(config: joshua_pb2.SystemConfig) -> Path:
    return Path(config.ai.data_store.base_path).expanduser()


def build_session(config: joshua_pb2.SystemConfig) -> RecordingSession:
    """Writer (+ uploader for CLOUD storage) for `config.ai.data_store`; StorageError if unusable."""
    store = config.ai.data_store
    schema = DatasetSchema.from_config(config)
    root = check_writable(dataset_root(config))
    writer = make_writer(root, schema, store)
    uploader = None
    if store.storage.type == joshua_pb2.DataStoreConfig.Storage.CLOUD:
        remote = RemoteStore(store.storage.url, storage_options(store.storage.options), attempts=store.upload_retries or 5)
        exclude = getattr(writer, "is_temporary", None)
        mutable = getattr(writer, "is_mutable", None)
        uploader = Uploader(root, remote, order=writer.upload_order, exclude=exclude, mutable=mutable)
    return RecordingSession(writer, store, uploader)


class ProgressLine:
    """One status line (episode, state, frames, elapsed, dropped, saved): live on a terminal, logged otherwise."""

    def __init__(self, session: RecordingSession, interval_s: float = 0.5):
        self.session = session
        self.interval_s = interval_s
        self._live = None
        self._last_log = 0.0

    def text(self) -> str:
        s = self.session.status()
        return (
            f"episode {s['episode']} | {s['state']:<9} | frames {s['frames']:>5} | {s['elapsed_s']:>6.1f} s | "
            f"dropped {s['dropped']} | saved {s['saved']}"
        )

    def __enter__(self) -> ProgressLine:
        if sys.stderr.isatty():
            from rich.console import Console
            from rich.live import Live

            self._stderr = sys.stderr
            self._live = Live(self.text(), console=Console(stderr=True), refresh_per_second=4, transient=False)
            self._live.__enter__()
            self._route_logs_through(self._live)
        return self

    def _route_logs_through(self, live: object) -> None:
        """Log lines go above the live line, not over it: Rich handlers print through the Live's
        console, stream handlers write to the stderr the Live redirects (it reprints the line after)."""
        from rich.logging import RichHandler

        self._restore: list[tuple[logging.Handler, str, object]] = []
        for handler in logging.getLogger().handlers:
            if isinstance(handler, RichHandler):
                self._restore.append((handler, "console", handler.console))
                handler.console = live.console
            elif isinstance(handler, logging.StreamHandler) and handler.stream in (sys.__stderr__, self._stderr):
                self._restore.append((handler, "stream", handler.stream))
                handler.setStream(sys.stderr)

    def update(self) -> None:
        if self._live is not None:
            self._live.update(self.text())
        elif time.monotonic() - self._last_log >= 5.0:
            self._last_log = time.monotonic()
            log.info("%s", self.text())

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            for handler, attr, value in getattr(self, "_restore", []):
                if attr == "console":
                    handler.console = value
                else:
                    handler.setStream(value)
            self._live.__exit__(None, None, None)


def unuploaded_message(config: joshua_pb2.SystemConfig, session: RecordingSession) -> str:
    """What a run that leaves episodes off the remote says as it exits non-zero: how many, why, how to resume."""
    store = config.ai.data_store
    root, url = dataset_root(config), store.storage.url
    missing = session.stats.unuploaded
    last = session.stats.errors[-1] if session.stats.errors else "the upload did not finish in time"
    # a credential in the options is never printed: the upload command reads it from the environment
    options = " ".join(f"--option {k}={redact_value(v)}" for k, v in sorted(store.storage.options.items())
                       if not secret_name(k))
    return (
        f"{len(missing)} of {session.writer.num_episodes} episode(s) are not uploaded to {url} "
        f"(episodes {', '.join(map(str, missing))}; last error: {last}). They are complete in {root}. "
        f"To resume: start the same record command again (it uploads them before recording anything), "
        f"or run `python -m joshua.data upload {root} {url}{' ' + options if options else ''}`"
    )
