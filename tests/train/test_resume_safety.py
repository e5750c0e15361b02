"""Run folders and resume, as real `train.py` and `infer.py` processes. Runs never overwrite each
other: a run started from a .pbtxt gets a new run dir unless it continues (`resume=`), and no run
writes into a folder that holds another run. Resume from damaged or foreign checkpoints falls back
to the newest checkpoint that loads (with a warning naming what was skipped) or exits 2 naming the
folder or file; a checkpoint of another task says which of task / observation / action sizes
differ; the `.tmp_*` folder a killed save leaves is removed by the next save."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from joshua.config import load_pbtxt
from tests.conftest import REPO_ROOT, TINY_ARM
from tests.train.test_config_safety import TINY, config_error, run

pytestmark = pytest.mark.slow
UPDATE = 64 * 16  # env steps per update of TINY


def step_dir(run_dir: Path, updates: int) -> Path:
    return run_dir / "checkpoints" / f"step_{updates * UPDATE:012d}"


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under `folder` (relative path → sha256), to prove nothing in it changed."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory) -> Path:
    """A finished run of two updates with a checkpoint after each; a test that changes it works on a copy."""
    root = tmp_path_factory.mktemp("resume")
    proc = run("train.py", *TINY, f"algo.total_timesteps={2 * UPDATE}", "ai.training.save_interval=1",
               f"hydra.run.dir={root / 'run'}", cwd=root, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert step_dir(root / "run", 1).is_dir() and step_dir(root / "run", 2).is_dir()
    return root / "run"


def resume(source: Path, tmp_path: Path, *extra: str):
    return run("train.py", *TINY, f"algo.total_timesteps={3 * UPDATE}", f"resume={source}",
               f"hydra.run.dir={tmp_path / 'resumed'}", *extra, cwd=tmp_path, timeout=300)


def test_empty_dir_fails_naming_it(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    line = config_error(resume(empty, tmp_path))
    assert f"no checkpoint under {empty}" in line


def test_corrupt_latest_falls_back_to_the_newest_valid_step(two_checkpoints, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(two_checkpoints, damaged)
    bad = step_dir(damaged, 2) / "state.msgpack"
    bad.write_bytes(bad.read_bytes()[: len(bad.read_bytes()) // 2])  # a torn write
    proc = resume(damaged, tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = " ".join((proc.stdout + proc.stderr).split())  # rich wraps long lines
    assert f"cannot load {bad}" in log
    assert f"resumed from {step_dir(damaged, 1)}" in log


def test_only_checkpoint_corrupt_fails_naming_the_file(two_checkpoints, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(two_checkpoints, damaged)
    bad = step_dir(damaged, 2) / "state.msgpack"
    bad.write_bytes(b"\x93not msgpack at all")
    line = config_error(resume(step_dir(damaged, 2), tmp_path))
    assert f"{bad}" in line


def test_latest_pointing_at_a_deleted_step_falls_back_and_leftover_tmp_is_cleaned(two_checkpoints, tmp_path):
    run_dir = tmp_path / "gone"
    shutil.copytree(two_checkpoints, run_dir)
    shutil.rmtree(step_dir(run_dir, 2))
    leftover = run_dir / "checkpoints" / ".tmp_step_000000009999_4242"  # what a save killed mid-write leaves
    leftover.mkdir()
    (leftover / "state.msgpack").write_bytes(b"half")
    proc = run("train.py", *TINY, f"algo.total_timesteps={2 * UPDATE}", f"resume={run_dir}",
               f"ai.training.output_dir={run_dir}", f"hydra.run.dir={tmp_path / 'h'}", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = " ".join((proc.stdout + proc.stderr).split())
    assert "missing or incomplete" in log and f"resumed from {step_dir(run_dir, 1)}" in log
    assert step_dir(run_dir, 2).is_dir()  # saved again by the continued run
    assert not list((run_dir / "checkpoints").glob(".tmp_*"))


def test_reach_checkpoint_into_pick_place_names_what_differs(two_checkpoints, tmp_path):
    # pick_place's preset cuts the unroll into 10-step segments: a 20-step unroll keeps that legal
    pick_place = ["task=pick_place", *({"algo.num_steps=16": "algo.num_steps=20"}.get(o, o) for o in TINY
                                       if o not in TINY_ARM)]
    line = config_error(run("train.py", *pick_place,
                            f"resume={two_checkpoints}", f"hydra.run.dir={tmp_path / 'pp'}", cwd=tmp_path,
                            timeout=300))
    assert "the checkpoint does not fit this run" in line
    assert "task 'reach' (this run: 'pick_place')" in line
    assert "observation_size" in line or "action_size" in line


def test_config_of_an_edited_copy_writes_a_new_run_dir(two_checkpoints, tmp_path):
    before = snapshot(two_checkpoints)
    edited = tmp_path / "edited.pbtxt"
    edited.write_text((two_checkpoints / "system_config.pbtxt").read_text().replace("seed: 0", "seed: 3")
                      .replace("  training {\n", "  training {\n    seed: 3\n", 1))
    proc = run("train.py", "--config", str(edited), cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert snapshot(two_checkpoints) == before  # checkpoints and pbtxt of the original untouched
    [new_dir] = [p.parent for p in (tmp_path / "outputs").rglob("system_config.pbtxt")]
    assert new_dir != two_checkpoints and (new_dir / "checkpoints" / "latest").is_file()
    assert (tmp_path / load_pbtxt(new_dir / "system_config.pbtxt").run.output_dir).resolve() == new_dir.resolve()


def test_explicit_output_dir_holding_a_run_is_refused(two_checkpoints, tmp_path):
    before = snapshot(two_checkpoints)
    line = config_error(run("train.py", *TINY, f"ai.training.output_dir={two_checkpoints}",
                            f"hydra.run.dir={tmp_path / 'h'}", cwd=tmp_path))
    assert "ai.training.output_dir" in line and "already holds a run" in line and f"resume={two_checkpoints}" in line
    line = config_error(run("train.py", *TINY, f"hydra.run.dir={two_checkpoints}", cwd=tmp_path))
    assert "run.output_dir" in line and "already holds a run" in line
    assert snapshot(two_checkpoints) == before


def test_resume_continues_in_place(two_checkpoints, tmp_path):
    continued = tmp_path / "continued"
    shutil.copytree(two_checkpoints, continued)
    pbtxt = continued / "system_config.pbtxt"
    pbtxt.write_text(pbtxt.read_text().replace(str(two_checkpoints), str(continued))
                     .replace(f"total_timesteps: {2 * UPDATE}", f"total_timesteps: {3 * UPDATE}"))
    proc = run("train.py", "--config", str(pbtxt), f"resume={continued}", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert sorted(p.name for p in (continued / "checkpoints").glob("step_*")) == [
        step_dir(continued, k).name for k in (1, 2, 3)]
    # no new run dir: at most JAX's compilation cache (outputs/jax_cache) appears beside it
    assert not [p for p in (tmp_path / "outputs").glob("*") if p.name != "jax_cache"]


def test_inference_from_a_pbtxt_never_overwrites_summary_json(tmp_path):
    out = tmp_path / "infer_run"
    preset = (REPO_ROOT / "conf" / "presets" / "random_noise_test.pbtxt").read_text()
    pbtxt = tmp_path / "noise.pbtxt"
    pbtxt.write_text(preset.replace('run { name: "random_noise_test"', f'run {{ name: "random_noise_test" '
                                                                       f'output_dir: "{out}"'))
    assert f'output_dir: "{out}"' in pbtxt.read_text()
    first = run("infer.py", "--config", str(pbtxt), cwd=tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    before = snapshot(out)
    assert "summary.json" in before
    second = run("infer.py", "--config", str(pbtxt), cwd=tmp_path)
    assert second.returncode == 0, second.stderr[-3000:]
    assert snapshot(out) == before
    assert list((tmp_path / "outputs" / "random_noise_test").glob("*/summary.json"))
