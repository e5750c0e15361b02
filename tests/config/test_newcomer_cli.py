"""The entry points as a newcomer meets them: short help, `--config FILE key=value`, one-line
failures before anything starts (missing checkpoints, a cuda device without a GPU, an S3 endpoint
with nothing listening), plain output off a terminal. Real subprocesses: exit codes and text."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from joshua.cli import apply_overrides
from joshua.config import ConfigError, load_pbtxt

REPO = Path(__file__).resolve().parents[2]
PRESETS = REPO / "conf" / "presets"


def run(script: str, *args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl"}
    return subprocess.run([sys.executable, str(REPO / script), *args], cwd=cwd or REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(("script", "group"), [("infer.py", "model"), ("train.py", "backend"),
                                                ("record.py", "data_store"), ("eval.py", "model")])
def test_help_is_a_short_usage(script, group):
    done = run(script, "--help")
    assert done.returncode == 0, done.stderr
    text = done.stdout
    assert len(text.splitlines()) < 40  # Hydra's stock help is 200+ lines of composed config
    assert f"python {script}" in text and "--config FILE.pbtxt" in text and "--help-config" in text
    examples = text.split("examples:\n", 1)[1].split("\n\n", 1)[0].splitlines()
    assert len(examples) == 3 and all(e.startswith(f"  python {script}") for e in examples)
    assert f"  {group}" in text and "docs: README.md" in text
    assert "== Config ==" not in text


def test_hydra_help_stays_reachable():
    done = run("infer.py", "--help-config")
    assert done.returncode == 0 and "== Config ==" in done.stdout and "operation_mode" in done.stdout


def test_config_takes_overrides_after_the_file(tmp_path):
    done = run("infer.py", "--config", str(PRESETS / "random_noise_test.pbtxt"), "run.max_cycles=3",
               "ai.model.random_noise.noise_upper_bound=1e-3", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    (summary,) = tmp_path.glob("outputs/random_noise_test/*/summary.json")
    assert json.loads(summary.read_text())["cycles"] == 3
    written = load_pbtxt(summary.parent / "system_config.pbtxt")
    assert written.run.max_cycles == 3 and written.ai.model.random_noise.noise_upper_bound == pytest.approx(1e-3)
    # not a terminal: plain lines, no ANSI escape codes, no box wrapping of log lines
    assert "\x1b[" not in done.stderr + done.stdout
    assert any(line.endswith("summary.json") for line in done.stderr.splitlines())


@pytest.mark.parametrize(("override", "message"), [
    ("run.max_cylces=3", "unknown field 'run.max_cylces' in RunConfig (did you mean \"max_cycles\"?)"),
    ("run.max_cycles=many", "run.max_cycles: expected an integer, got 'many'"),
    ("ai.model.trigger=SOMETIMES", "ai.model.trigger: unknown Trigger value 'SOMETIMES'"),
    ("robot.joints.lower=0", "robot.joints is a list, not a message"),
])
def test_bad_override_is_one_line_naming_the_field(tmp_path, override, message):
    done = run("infer.py", "--config", str(PRESETS / "random_noise_test.pbtxt"), override, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and message in done.stderr


def test_overrides_reach_map_entries_with_dots_in_the_key():
    config = load_pbtxt(PRESETS / "record_sim_lerobot_s3.pbtxt")
    apply_overrides(config, ["ai.data_store.storage.options.client_kwargs.endpoint_url=http://h:1",
                             "ai.data_store.metadata.task=stack", "ai.data_store.fps=15"])
    store = config.ai.data_store
    assert store.storage.options["client_kwargs.endpoint_url"] == "http://h:1"
    assert store.metadata["task"] == "stack" and store.fps == 15
    with pytest.raises(ConfigError, match="expected field.path=value"):
        apply_overrides(config, ["run.name"])


@pytest.mark.parametrize(("preset", "message"), [
    ("smolvla_tiny_dry", "python -m joshua.tools.tiny_smolvla outputs/smolvla_tiny --cameras camera1,camera2"),
    ("smolvla_gpu", "ai.model.checkpoint 'lerobot/smolvla_base'"),
])
def test_missing_checkpoint_exits_2_before_the_sim(tmp_path, preset, message):
    done = run("infer.py", "--config", str(PRESETS / f"{preset}.pbtxt"), cwd=tmp_path, timeout=60)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and message in done.stderr
    assert "hf download outputs" not in done.stderr
    assert not list(tmp_path.glob("outputs/*/*/sim_robot.log"))  # nothing started


def test_bad_ppo_path_exits_2(tmp_path):
    done = run("infer.py", "model=ppo_policy", f"ai.model.checkpoint={tmp_path / 'nope'}",
               f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path, timeout=60)
    assert done.returncode == 2 and "ai.model.checkpoint" in done.stderr and "no such folder" in done.stderr
    assert not (tmp_path / "run" / "sim_robot.log").exists()


def test_cuda_device_without_a_gpu_is_a_clear_error(tmp_path):
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    done = run("infer.py", "--config", str(PRESETS / "sim_random_noise.pbtxt"), "ai.model.device=cuda:0",
               cwd=tmp_path, timeout=60)
    assert done.returncode == 2
    assert "ai.model.device 'cuda:0': torch sees no CUDA GPU" in done.stderr
    assert not list(tmp_path.glob("outputs/*/*/sim_robot.log"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_s3_preset_without_a_server_says_nothing_listens(tmp_path):
    url = f"http://127.0.0.1:{_free_port()}"
    done = run("record.py", "--config", str(PRESETS / "record_sim_lerobot_s3.pbtxt"),
               f"ai.data_store.storage.options.client_kwargs.endpoint_url={url}",
               f"ai.data_store.base_path={tmp_path / 'ds'}", cwd=tmp_path, timeout=60)
    assert done.returncode == 2
    assert f"nothing listens at 127.0.0.1:{url.rsplit(':', 1)[1]}" in done.stderr
    assert "credentials" not in done.stderr
    assert not (tmp_path / "ds").exists()


def test_s3_preset_has_its_own_base_path():
    from joshua.config.compose import compose_system_config

    local = load_pbtxt(PRESETS / "record_sim_lerobot.pbtxt").ai.data_store.base_path
    s3 = load_pbtxt(PRESETS / "record_sim_lerobot_s3.pbtxt").ai.data_store.base_path
    assert local and s3 and local != s3
    composed = [compose_system_config("record", [f"data_store={d}"]).ai.data_store.base_path
                for d in ("lerobot", "lerobot_s3")]
    assert composed[0] != composed[1]


def test_known_start_up_noise_is_quiet_unless_debug():
    probe = ("import logging, sys; from joshua.cli import setup_logging, _import_quietly; "
             "setup_logging(sys.argv[1]); _import_quietly('mujoco.mjx'); import jax; jax.devices(); "
             "print('mjx' if 'mujoco.mjx' in sys.modules else 'no mjx')")
    quiet = subprocess.run([sys.executable, "-c", probe, "INFO"], cwd=REPO, capture_output=True, text=True,
                           timeout=120)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout.strip().endswith("mjx")
    noisy = ("Failed to import warp", "Failed to import mujoco_warp", "Unable to initialize backend 'tpu'")
    assert not [n for n in noisy if n in quiet.stdout + quiet.stderr]
    debug = subprocess.run([sys.executable, "-c", probe, "DEBUG"], cwd=REPO, capture_output=True, text=True,
                           timeout=120)
    assert "Unable to initialize backend 'tpu'" in debug.stderr  # still there for whoever asks


@pytest.mark.slow
def test_recording_prints_no_per_episode_codec_lines(tmp_path):
    done = run("record.py", "ai.data_store.episode_time_s=1", f"ai.data_store.base_path={tmp_path / 'ds'}",
               f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    text = done.stdout + done.stderr
    assert "episode 1 saved" in text
    for noise in ("Using video codec", "JAX version", "Svt[info]", "\x1b["):
        assert noise not in text
