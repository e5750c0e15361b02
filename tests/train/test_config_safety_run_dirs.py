"""Runs never overwrite each other: a run started from a .pbtxt gets a new run dir unless it
continues (`resume=`), and no run writes into a folder that holds another run. Real `train.py` and
`infer.py` processes."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest

from joshua.config import load_pbtxt
from tests.train.test_config_safety import REPO_ROOT, TINY, config_error, run

pytestmark = pytest.mark.slow
UPDATE = 64 * 16  # env steps per update of TINY


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under `folder` (relative path → sha256), to prove nothing in it changed."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rundirs")
    proc = run("train.py", *TINY, f"algo.total_timesteps={UPDATE}", f"hydra.run.dir={root / 'first'}", cwd=root,
               timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "first"


def test_config_of_an_edited_copy_writes_a_new_run_dir(first_run, tmp_path):
    before = snapshot(first_run)
    edited = tmp_path / "edited.pbtxt"
    edited.write_text((first_run / "system_config.pbtxt").read_text().replace("seed: 0", "seed: 3")
                      .replace("  training {\n", "  training {\n    seed: 3\n", 1))
    proc = run("train.py", "--config", str(edited), cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert snapshot(first_run) == before  # checkpoints and pbtxt of the original untouched
    [new_dir] = [p.parent for p in (tmp_path / "outputs").rglob("system_config.pbtxt")]
    assert new_dir != first_run and (new_dir / "checkpoints" / "latest").is_file()
    assert (tmp_path / load_pbtxt(new_dir / "system_config.pbtxt").run.output_dir).resolve() == new_dir.resolve()


def test_explicit_output_dir_holding_a_run_is_refused(first_run, tmp_path):
    before = snapshot(first_run)
    line = config_error(run("train.py", *TINY, f"ai.training.output_dir={first_run}", f"hydra.run.dir={tmp_path / 'h'}",
                            cwd=tmp_path))
    assert "ai.training.output_dir" in line and "already holds a run" in line and f"resume={first_run}" in line
    line = config_error(run("train.py", *TINY, f"hydra.run.dir={first_run}", cwd=tmp_path))
    assert "run.output_dir" in line and "already holds a run" in line
    assert snapshot(first_run) == before


def test_resume_continues_in_place(first_run, tmp_path):
    continued = tmp_path / "continued"
    shutil.copytree(first_run, continued)
    pbtxt = continued / "system_config.pbtxt"
    pbtxt.write_text(pbtxt.read_text().replace(str(first_run), str(continued))
                     .replace(f"total_timesteps: {UPDATE}", f"total_timesteps: {2 * UPDATE}"))
    proc = run("train.py", "--config", str(pbtxt), f"resume={continued}", cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    steps = sorted(p.name for p in (continued / "checkpoints").glob("step_*"))
    assert steps == [f"step_{UPDATE:012d}", f"step_{2 * UPDATE:012d}"]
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
