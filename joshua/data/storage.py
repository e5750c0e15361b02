"""Where datasets live: durable local writes, and upload of completed episodes to any fsspec URL.

Local side: `atomic_write_*` (tmp file + fsync + rename + fsync of the folder) and `check_writable`
(fail at start, naming the path, rather than after the first episode).

Cloud side: a dataset is always recorded into a local folder first; `Uploader` copies the files
of every completed episode to `storage.url` (s3://, gs://, memory://, file://, …) from a
background thread, with retries. Completeness on the remote is a marker object
`.joshua/complete/episode_NNNNNN.json` written only after every file of that episode is there,
so a reader (or `remote_complete_episodes`) never takes a half-uploaded episode as complete. A
killed upload is simply redone on the next start: what was uploaded is recorded in a local
manifest, and object-store PUTs are atomic (a multipart upload that never completes leaves nothing).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import shutil
import socket
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from joshua.data.episodes import StorageError

log = logging.getLogger(__name__)

T = TypeVar("T")

JOSHUA_DIR = ".joshua"  # our bookkeeping inside a dataset root (journal, upload manifest)
COMPLETE_DIR = f"{JOSHUA_DIR}/complete"
MANIFEST = f"{JOSHUA_DIR}/uploaded.json"
IDENTITY = f"{JOSHUA_DIR}/dataset.json"  # locally and at the remote prefix: which dataset this is
MIN_FREE_BYTES = 256 * 1024 * 1024
_ATOMIC_PUT_PROTOCOLS = {"s3", "s3a", "gs", "gcs", "abfs", "az", "adl", "memory"}


# ---------------------------------------------------------------------------------------------
# Local durability
# ---------------------------------------------------------------------------------------------


def fsync_path(path: str | Path) -> None:
    """fsync a file or a folder (a folder's entry list is what makes a rename durable)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_tree(root: str | Path) -> None:
    """fsync every file and folder under `root` (after a writer closed them)."""
    for dirpath, _dirs, files in os.walk(root):
        for name in files:
            fsync_path(os.path.join(dirpath, name))
        fsync_path(dirpath)


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write `data` so that `path` is either the old content or all of the new, never a mix."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_path(path.parent)
    return path


def atomic_write_json(path: str | Path, data: Any) -> Path:
    return atomic_write_bytes(path, (json.dumps(data, indent=2, sort_keys=True) + "\n").encode())


def atomic_copy(src: str | Path, dst: str | Path) -> Path:
    """Copy `src` over `dst` so that `dst` is either its old content or all of `src`."""
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.copyfile(src, tmp)
    fsync_path(tmp)
    os.replace(tmp, dst)
    fsync_path(dst.parent)
    return dst


# ---------------------------------------------------------------------------------------------
# Dataset identity
# ---------------------------------------------------------------------------------------------


class IdentityConflict(StorageError):
    """The remote prefix holds another dataset (or files that are no dataset's of ours)."""


def load_identity(root: str | Path) -> dict | None:
    path = Path(root) / IDENTITY
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise StorageError(f"{path} is damaged ({err}); it names the dataset, restore it from the remote copy") from err


def ensure_identity(root: str | Path, name: str, fmt: str, repo_id: str = "") -> dict:
    """The dataset's identity (a random id, its name and format), made once, when it is first opened.

    It is what ties a local dataset to its remote copy: the uploader writes it to the remote first and
    refuses a remote prefix that holds another dataset's."""
    found = load_identity(root)
    if found is not None:
        return found
    identity = {
        "dataset_id": uuid.uuid4().hex,
        "name": name,
        "format": fmt,
        "repo_id": repo_id,
        "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "created_on": socket.gethostname(),
        "local_path": str(Path(root).resolve()),
    }
    atomic_write_json(Path(root) / IDENTITY, identity)
    return identity


def describe_identity(identity: dict) -> str:
    extra = f", repo_id {identity['repo_id']}" if identity.get("repo_id") else ""
    return (
        f"{identity.get('name', '?')!r} (id {identity.get('dataset_id', '?')}{extra}, {identity.get('format', '?')}, "
        f"created {identity.get('created_at', '?')} on {identity.get('created_on', '?')} in {identity.get('local_path', '?')})"
    )


def check_writable(path: str | Path, min_free_bytes: int = MIN_FREE_BYTES) -> Path:
    """Create `path` if needed and prove a file can be written there; StorageError otherwise."""
    path = Path(path).expanduser()
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise StorageError(f"data_store.base_path {str(path)!r}: {str(existing)!r} is a file, not a folder")
    probe_dir = existing
    try:
        probe = probe_dir / f".joshua_write_probe_{os.getpid()}"
        with open(probe, "wb") as f:
            f.write(b"ok")
            os.fsync(f.fileno())
        probe.unlink()
    except OSError as err:
        raise StorageError(f"data_store.base_path {str(path)!r} is not writable: {err.strerror or err}") from err
    free = shutil.disk_usage(existing).free
    if free < min_free_bytes:
        raise StorageError(
            f"data_store.base_path {str(path)!r}: only {free / 2**20:.0f} MiB free on its disk; "
            f"need at least {min_free_bytes / 2**20:.0f} MiB to record"
        )
    return path


# ---------------------------------------------------------------------------------------------
# Cloud
# ---------------------------------------------------------------------------------------------


def retry[T](fn: Callable[[], T], what: str, attempts: int = 5, base_delay: float = 0.5, max_delay: float = 8.0) -> T:
    """Call `fn` until it succeeds, up to `attempts` times with exponential backoff."""
    attempts = max(1, attempts)
    for attempt in range(1, attempts + 1):
        try:
            return fn()
        except Exception as err:  # network and server errors come in many types (OSError, botocore, aiohttp)
            if attempt == attempts:
                raise StorageError(f"{what} failed after {attempts} attempts: {err}") from err
            delay = min(max_delay, base_delay * 2 ** (attempt - 1))
            log.warning("%s failed (attempt %d/%d: %s); retrying in %.1f s", what, attempt, attempts, err, delay)
            time.sleep(delay)
    raise AssertionError("unreachable")


def _parse_option(value: str) -> Any:
    """Storage options are strings in the proto; JSON values ({"k": 1}, true, 3) are decoded."""
    try:
        return json.loads(value)
    except (json.JSONDecodeError, TypeError):
        return value


def storage_options(options: dict[str, str] | Any) -> dict[str, Any]:
    """fsspec keyword arguments from DataStoreConfig.storage.options (`client_kwargs.x` nests)."""
    out: dict[str, Any] = {}
    for key, value in dict(options).items():
        parts = key.split(".")
        target = out
        for part in parts[:-1]:
            target = target.setdefault(part, {})
        target[parts[-1]] = _parse_option(value)
    return out


class RemoteStore:
    """One remote dataset folder at `url`, reached through fsspec, every call retried."""

    def __init__(self, url: str, options: dict[str, Any] | None = None, attempts: int = 5, base_delay: float = 0.5):
        import fsspec

        self.url = url.rstrip("/")
        self.attempts = attempts
        self.base_delay = base_delay
        options = dict(options or {})
        options.setdefault("skip_instance_cache", True)
        try:
            self.fs, self.path = fsspec.core.url_to_fs(self.url, **options)
        except (ImportError, ValueError, TypeError) as err:
            raise StorageError(f"data_store.storage.url {url!r}: cannot open ({err})") from err
        protocol = self.fs.protocol if isinstance(self.fs.protocol, str) else self.fs.protocol[0]
        self.atomic_put = protocol in _ATOMIC_PUT_PROTOCOLS
        if hasattr(self.fs, "retries"):
            self.fs.retries = 1  # s3fs: one try per call; our own retry loop is the one that counts

    def _remote(self, rel: str) -> str:
        return f"{self.path}/{rel}"

    def _retry(self, fn: Callable[[], T], what: str) -> T:
        return retry(fn, f"{what} ({self.url})", self.attempts, self.base_delay)

    def put_file(self, local: str | Path, rel: str) -> None:
        remote = self._remote(rel)

        def put() -> None:
            if self.atomic_put:
                self.fs.put_file(str(local), remote)
            else:  # plain file systems: write beside, then rename, so no reader sees half a file
                partial = f"{remote}.partial"
                self.fs.makedirs(self.fs._parent(remote), exist_ok=True)
                self.fs.put_file(str(local), partial)
                self.fs.mv(partial, remote)

        self._retry(put, f"upload {rel}")

    def put_bytes(self, rel: str, data: bytes) -> None:
        remote = self._remote(rel)

        def put() -> None:
            if self.atomic_put:
                self.fs.pipe_file(remote, data)
            else:
                partial = f"{remote}.partial"
                self.fs.makedirs(self.fs._parent(remote), exist_ok=True)
                self.fs.pipe_file(partial, data)
                self.fs.mv(partial, remote)

        self._retry(put, f"upload {rel}")

    def complete_episodes(self) -> list[int]:
        """Episode indices whose completion marker exists on the remote."""

        def listing() -> list[str]:
            try:
                return self.fs.ls(self._remote(COMPLETE_DIR), detail=False, refresh=True)
            except FileNotFoundError:
                return []

        names = self._retry(listing, "list completed episodes")
        out = []
        for name in names:
            stem = name.rstrip("/").rsplit("/", 1)[-1]
            if stem.startswith("episode_") and stem.endswith(".json"):
                out.append(int(stem[len("episode_") : -len(".json")]))
        return sorted(out)

    def read_marker(self, index: int) -> dict:
        data = self._retry(lambda: self.fs.cat_file(self._remote(marker_name(index))), f"read marker {index}")
        return json.loads(data)

    def read_identity(self) -> dict | None:
        """The identity stored at this prefix; None when there is none."""

        def read() -> bytes | None:
            try:
                return self.fs.cat_file(self._remote(IDENTITY))
            except FileNotFoundError:
                return None

        data = self._retry(read, "read the dataset identity")
        if data is None:
            return None
        try:
            return json.loads(data)
        except json.JSONDecodeError:
            return {"dataset_id": "?", "name": f"(unreadable {IDENTITY})"}

    def has_files(self) -> bool:
        def listing() -> bool:
            try:
                return bool(self.fs.ls(self.path, detail=False, refresh=True))
            except FileNotFoundError:
                return False

        return self._retry(listing, "list the remote prefix")

    def claim(self, identity: dict) -> None:
        """Make this prefix `identity`'s: write it where nothing is, accept it where it is already,
        and refuse (StorageError naming both datasets) a prefix that holds anything else."""
        found = self.read_identity()
        if found is None:
            if self.has_files():
                raise IdentityConflict(
                    f"data_store.storage.url {self.url} already holds files but no {IDENTITY}: it is not the "
                    f"remote copy of dataset {describe_identity(identity)}; refusing to upload into it. "
                    "Choose another storage.url (a url ending in '/' gets the dataset's name appended)"
                )
            self.put_bytes(IDENTITY, (json.dumps(identity, indent=2, sort_keys=True) + "\n").encode())
            return
        if found.get("dataset_id") != identity["dataset_id"]:
            raise IdentityConflict(
                f"data_store.storage.url {self.url} holds another dataset, {describe_identity(found)}; "
                f"this one is {describe_identity(identity)}. Refusing to upload: the two would mix. "
                "Choose another storage.url (a url ending in '/' gets the dataset's name appended)"
            )

    def download(self, local_root: str | Path) -> None:
        """Copy the whole remote dataset into `local_root` (to resume recording elsewhere)."""
        self._retry(lambda: self.fs.get(self.path + "/", str(local_root) + "/", recursive=True), "download")


def marker_name(index: int) -> str:
    return f"{COMPLETE_DIR}/episode_{index:06d}.json"


def remote_complete_episodes(url: str, options: dict[str, Any] | None = None) -> list[int]:
    """Episodes a reader may take as complete at `url` (their marker was written last)."""
    return RemoteStore(url, options).complete_episodes()


class Uploader:
    """Upload completed episodes in the background; `sync()` queues everything not yet on the remote.

    `order` puts the files that declare completeness to the reader (LeRobot's meta/info.json, our
    per-episode markers) after the data they describe.
    """

    def __init__(
        self,
        local_root: str | Path,
        store: RemoteStore,
        order: Callable[[list[str]], list[str]] = sorted,
        exclude: Callable[[str], bool] | None = None,
        mutable: Callable[[str], bool] | None = None,
        identity: dict | None = None,
    ):
        self.local_root = Path(local_root)
        self.store = store
        self.identity = identity  # default: the local dataset's own (read when the first upload starts)
        self._claimed = False
        self.order = order
        self.exclude = exclude or (lambda rel: False)
        self.mutable = mutable or (lambda rel: False)
        self.lock = threading.Lock()
        self._jobs: queue.Queue[list[int] | None] = queue.Queue()
        self._thread: threading.Thread | None = None
        self.errors: list[str] = []
        self.uploaded_episodes: list[int] = []
        self.bytes_uploaded = 0
        self._idle = threading.Event()
        self._idle.set()

    # -- bookkeeping --------------------------------------------------------------------------

    def _manifest_path(self) -> Path:
        return self.local_root / MANIFEST

    def _load_manifest(self) -> dict:
        path = self._manifest_path()
        if path.is_file():
            try:
                return json.loads(path.read_text())
            except json.JSONDecodeError:
                log.warning("%s is damaged; uploading everything again", path)
        return {"files": {}, "episodes": []}

    def _save_manifest(self, manifest: dict) -> None:
        atomic_write_json(self._manifest_path(), manifest)

    def _local_files(self) -> dict[str, list[int]]:
        out = {}
        for dirpath, dirs, files in os.walk(self.local_root):
            dirs[:] = [d for d in dirs if not d.startswith(".")]  # .joshua, .staging: never uploaded
            rel_dir = os.path.relpath(dirpath, self.local_root)
            for name in files:
                rel = os.path.normpath(os.path.join(rel_dir, name)).replace(os.sep, "/")
                if name.startswith(".") or self.exclude(rel):
                    continue
                st = os.stat(os.path.join(dirpath, name))
                out[rel] = [st.st_size, st.st_mtime_ns]
        return out

    def pending(self, episodes: list[int]) -> list[int]:
        """Those of `episodes` (completed locally) whose upload has not completed."""
        return sorted(set(episodes) - set(self._load_manifest()["episodes"]))

    # -- work ---------------------------------------------------------------------------------

    def claim(self) -> None:
        """Check (once) that the remote prefix is this dataset's own, and mark it so; StorageError if not."""
        if self._claimed:
            return
        if self.identity is None:
            self.identity = load_identity(self.local_root)
        if self.identity is None:
            raise StorageError(f"{self.local_root} has no {IDENTITY}: open it with its writer before uploading")
        self.store.claim(self.identity)
        self._claimed = True

    def upload_now(self, episodes: list[int]) -> None:
        """Upload every changed file, then a marker for each of `episodes` (blocking).

        Under `lock` (which the recorder holds while it saves an episode) the changed files are
        listed and the mutable ones (metadata rewritten by later episodes) are read into memory,
        so what goes up is one consistent snapshot even while the next episode is saved.
        """
        self.claim()
        manifest = self._load_manifest()
        with self.lock:
            current = self._local_files()
            changed = [rel for rel, sig in current.items() if manifest["files"].get(rel) != sig]
            snapshot = {rel: (self.local_root / rel).read_bytes() for rel in changed if self.mutable(rel)}
        for n, rel in enumerate(self.order(changed)):
            if rel in snapshot:
                self.store.put_bytes(rel, snapshot[rel])
            else:
                self.store.put_file(self.local_root / rel, rel)
            manifest["files"][rel] = current[rel]
            self.bytes_uploaded += current[rel][0]
            log.debug("uploaded %s", rel)
            if n % 50 == 49:
                self._save_manifest(manifest)
        self._save_manifest(manifest)
        for index in sorted(set(episodes) - set(manifest["episodes"])):
            body = {"episode_index": index, "uploaded_at": time.time(), "files": len(current)}
            self.store.put_bytes(marker_name(index), json.dumps(body).encode())
            manifest["episodes"].append(index)
            self._save_manifest(manifest)
            self.uploaded_episodes.append(index)
            log.info("episode %d uploaded to %s", index, self.store.url)

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                self.upload_now(job)
            except StorageError as err:
                self.errors.append(str(err))
                log.error("upload failed: %s (kept locally; retried at the next episode or restart)", err)
            except Exception as err:  # never let the upload thread die silently
                self.errors.append(f"{type(err).__name__}: {err}")
                log.exception("upload failed")
            finally:
                if self._jobs.empty():
                    self._idle.set()

    def start(self) -> Uploader:
        self._thread = threading.Thread(target=self._run, name="joshua-uploader", daemon=True)
        self._thread.start()
        return self

    def submit(self, episodes: list[int]) -> None:
        """Queue an upload of everything changed plus markers for `episodes` (all completed ones)."""
        self._idle.clear()
        self._jobs.put(list(episodes))

    def wait(self, timeout: float | None = None) -> bool:
        return self._idle.wait(timeout)

    def close(self, timeout: float | None = None) -> None:
        if self._thread is None:
            return
        self._jobs.put(None)
        self._thread.join(timeout)
        self._thread = None
