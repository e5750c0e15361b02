"""The README's "Add a new model" steps, run as written: its plugin code and its preset are cut out
of README.md here, so the doc and the test cannot drift. A real infer.py with the simulated arm."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def section() -> str:
    text = (REPO / "README.md").read_text()
    start = text.index("## Add a new model\n")
    return text[start:text.index("\n## ", start + 1)]


def blocks() -> tuple[str, str]:
    """(the plugin's Python, the preset) as the README shows them."""
    found = re.findall(r"^( *)```(\w*)\n(.*?)^\1```", section(), flags=re.S | re.M)
    code = [textwrap.dedent(body) for _, lang, body in found if lang == "python"]
    presets = [textwrap.dedent(body) for _, lang, body in found if lang == "" and "operation_mode" in body]
    assert len(code) == 1 and len(presets) == 1, "the section shows one plugin module and one preset"
    return code[0], presets[0]


def plugin_dir(tmp_path: Path) -> tuple[Path, Path]:
    code, preset = blocks()
    package = tmp_path / "my_package"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "my_model.py").write_text(code)
    preset_path = tmp_path / "my_model.pbtxt"
    preset_path.write_text(preset)
    return tmp_path, preset_path


def run_infer(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl", "PYTHONPATH": str(cwd)}
    return subprocess.run([sys.executable, str(REPO / "infer.py"), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=240)


def test_readme_steps_name_what_a_plugin_needs():
    text = section()
    assert "1000 up" in text and "custom_params" in text and "importable" in text
    code, preset = blocks()
    number = re.search(r"= (\d+)\s+# a plugin ModelType", code).group(1)
    assert int(number) >= 1000 and f"type: {number}" in preset
    assert "robot {" in preset and "run {" in preset and "with_sim: true" in preset


@pytest.mark.slow
def test_readme_plugin_and_preset_run_end_to_end(tmp_path):
    cwd, preset = plugin_dir(tmp_path)
    done = run_infer(cwd, "--config", str(preset))
    assert done.returncode == 0, done.stderr[-3000:]
    (summary_path,) = cwd.glob("outputs/my_model/*/summary.json")
    summary = json.loads(summary_path.read_text())
    assert summary["actions"] > 10 and summary["model_errors"] == 0 and summary["bad_outputs"] == 0
    taken = re.search(r"sim robot stopping: (\d+) commands \((\d+) ignored\)", done.stderr)
    assert taken and int(taken.group(1)) > 10 and taken.group(2) == "0"  # the arm took the plugin's commands
    assert (summary_path.parent / "sim_front.mp4").stat().st_size > 0
    written = (summary_path.parent / "system_config.pbtxt").read_text()
    assert 'target: "my_package.my_model.MyModel"' in written and "gain" in written


def test_readme_preset_with_a_cuda_device_on_a_cpu_machine_is_one_line(tmp_path):
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    cwd, preset = plugin_dir(tmp_path)
    done = run_infer(cwd, "--config", str(preset), "ai.model.device=cuda:0")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert "ai.model.device 'cuda:0': torch sees no CUDA GPU" in done.stderr
    assert not list(cwd.glob("outputs/my_model/*/sim_robot.log"))


def test_readme_plugin_not_importable_is_a_config_error(tmp_path):
    _, preset = blocks()
    (tmp_path / "my_model.pbtxt").write_text(preset.replace("with_sim: true", "with_sim: false dry_run: true"))
    done = run_infer(tmp_path, "--config", str(tmp_path / "my_model.pbtxt"))
    assert done.returncode == 2 and "ai.model.target: cannot import 'my_package.my_model.MyModel'" in done.stderr


def test_readme_override_example_sets_the_plugin_param():
    from joshua.cli import apply_overrides
    from joshua.config import parse_pbtxt

    _, preset = blocks()
    shown = re.search(r"--config my_model\.pbtxt ([^`]+)`", section()).group(1).split()
    config = apply_overrides(parse_pbtxt(preset), shown)
    assert config.run.duration_s == 20 and config.ai.model.custom_params["gain"] == 0.5
