"""Shared fixtures: repo paths, an isolated ROS 2 domain per test session, no hub access ever, one JAX
compilation cache kept between runs."""

from __future__ import annotations

import atexit
import os
import random
import shutil
import socket
import tempfile
from pathlib import Path

import pytest

from joshua.ros import transport

REPO_ROOT = Path(__file__).resolve().parents[1]

# Nothing may reach a model hub at test time; ROS traffic stays on this machine in its own domain.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(1, 80)))
# pytest-xdist workers inherit the controller's domain: each takes its own next to it, so two
# workers' nodes (same topic names) never see each other.
if os.environ.get("PYTEST_XDIST_WORKER", "").startswith("gw"):
    _base = int(os.environ.get("JOSHUA_TEST_DOMAIN", os.environ["ROS_DOMAIN_ID"]))
    os.environ["ROS_DOMAIN_ID"] = str(_base + 1 + int(os.environ["PYTEST_XDIST_WORKER"][2:]))
os.environ.setdefault("JOSHUA_TEST_DOMAIN", os.environ["ROS_DOMAIN_ID"])
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
# Tests compile many small XLA programs and run each for a few steps, so compiling is most of the
# suite's time: LLVM's optimisation passes are off for them (25-30 % less time per compile). XLA's
# HLO passes still run, so each program is the one training compiles; benches and train.py keep
# XLA's defaults. Subprocesses inherit it through os.environ.
TEST_XLA_FLAGS = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
os.environ["XLA_FLAGS"] = " ".join(filter(None, [os.environ.get("XLA_FLAGS", ""), TEST_XLA_FLAGS]))
# The compilation cache (pytest_configure below) keeps every program, not only those over a
# second: the suite's small ones add up. No size bound for JAX to enforce: its eviction lists the
# whole folder on every write, which costs more than the thousands of small programs save.
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# a full suite's programs take ~40 MB; past this (many edits' worth) the next run starts it empty
TEST_CACHE_MAX_BYTES = 2 << 30
# the transport the product's processes use (tests also create their own participants, first)
transport.configure()


# reach on the smallest arm the sim-arm tasks accept (tests/assets/tiny_arm.xml): for tests of the
# training CLI, tracking, checkpoints and the PPO update, not of the arm's physics. Its programs
# compile in about half the sim arm's time (a cold tiny train.py run: 36 s against 59 s).
TINY_ARM = ["task=reach", f"ai.training.task.mjcf={REPO_ROOT / 'tests' / 'assets' / 'tiny_arm.xml'}",
            "+ai.training.task.params.joints=[shoulder_pan,shoulder_lift]"]


def pytest_configure(config):
    """One JAX compilation cache for the suite, the train.py / eval subprocesses included, kept in
    pytest's cache folder between runs: a program one test compiled loads for the next test and
    for the next run of the suite, until the code or flags behind it change (JAX keys each entry on
    the program, the flags and its own version). `pytest --cache-clear` starts it empty;
    `-p no:cacheprovider` gives a cache for this session only."""
    if "JOSHUA_JAX_CACHE" in os.environ:
        return
    if getattr(config, "cache", None) is not None:
        folder = config.cache.mkdir("jax_compilation")
        controller = not hasattr(config, "workerinput")  # configured before any worker starts
        if controller and sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()) > TEST_CACHE_MAX_BYTES:
            shutil.rmtree(folder)
            folder.mkdir()
        os.environ["JOSHUA_JAX_CACHE"] = str(folder)
    else:
        os.environ["JOSHUA_JAX_CACHE"] = tempfile.mkdtemp(prefix="joshua_test_jax_cache_")
        atexit.register(shutil.rmtree, os.environ["JOSHUA_JAX_CACHE"], True)


@pytest.fixture(scope="session", autouse=True)
def session_compilation_cache():
    """In-process compiles use the same cache as the subprocesses."""
    from joshua.train.trainer import enable_compilation_cache

    return enable_compilation_cache()


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture
def no_network(monkeypatch):
    """Any attempt to open a network connection fails the test (local sockets stay allowed)."""
    real_connect = socket.socket.connect

    def guarded(self, address):
        if self.family in (socket.AF_INET, socket.AF_INET6):
            raise AssertionError(f"network access attempted: {address}")
        return real_connect(self, address)

    monkeypatch.setattr(socket.socket, "connect", guarded)


# Longest file first. `./test.sh` keeps each file on one worker (`--dist loadfile`), so the suite ends
# when the last file does: handing out the longest files first leaves only short ones for the end
# (the schedule of the longest-processing-time rule). Each test's seconds from earlier runs are
# kept in pytest's cache; a file is as long as its collected tests' sum, so a subset (`-m`, `-k`)
# orders by what it runs. Without a record (a fresh clone) files go most tests first, as xdist orders
# them; test.sh passes `--no-loadscope-reorder` so that xdist keeps this order.
TEST_SECONDS_KEY = "joshua/test_seconds"


@pytest.hookimpl(tryfirst=True)   # before --failed-first / --new-first, which then still win
def pytest_collection_modifyitems(config, items):
    cache = getattr(config, "cache", None)
    seconds = cache.get(TEST_SECONDS_KEY, {}) if cache is not None else {}
    per_file: dict[str, list[float]] = {}
    for item in items:
        per_file.setdefault(item.nodeid.split("::")[0], []).append(seconds.get(item.nodeid, 0.0))
    length = {f: (sum(s), len(s)) for f, s in per_file.items()}   # seconds, then the number of tests
    items.sort(key=lambda item: tuple(-v for v in length[item.nodeid.split("::")[0]]))   # stable within a file


_durations: dict[str, float] = {}


def pytest_runtest_logreport(report):
    _durations[report.nodeid] = _durations.get(report.nodeid, 0.0) + report.duration


def pytest_sessionfinish(session):
    cache = getattr(session.config, "cache", None)
    if cache is None or hasattr(session.config, "workerinput") or not _durations:
        return
    cache.set(TEST_SECONDS_KEY, {**cache.get(TEST_SECONDS_KEY, {}), **_durations})
