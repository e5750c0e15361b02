"""ModelRegistry, the Hydra `_target_` path, RandomNoise, and adding a model without core changes."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hydra.utils import instantiate

from joshua.cli import main as cli_main
from joshua.config import ConfigError, finalize, parse_pbtxt
from joshua.config.compose import compose, compose_system_config
from joshua.config.validate import apply_defaults
from joshua.models import ModelBase, ModelRegistry, ModelType, Observation, RandomNoiseModel, build_model


def test_registry_is_a_singleton_and_knows_random_noise():
    assert ModelRegistry.instance() is ModelRegistry.instance()
    assert ModelRegistry.instance().get_class(ModelType.RANDOM_NOISE) is RandomNoiseModel


def test_get_model_on_unknown_type_lists_registered_types():
    with pytest.raises(ValueError, match=r"Unknown model type: 999; registered types: .*RANDOM_NOISE"):
        ModelRegistry.instance().get_model(999, None)


def test_unregistered_enum_value_through_config_is_a_config_error():
    config = finalize(parse_pbtxt("operation_mode: AI_INFERENCE ai { model { type: 4242 action_dim: 2 } }"))
    with pytest.raises(ConfigError, match=r"ai\.model\.type: Unknown model type: 4242; registered types:"):
        build_model(config.ai.model)


def test_register_rejects_non_models():
    with pytest.raises(TypeError, match="must subclass ModelBase"):
        ModelRegistry.register(1999)(dict)


def test_model_base_requires_all_four_steps():
    class Incomplete(ModelBase):
        def handle_input(self, observation):
            return {}

    with pytest.raises(TypeError, match="abstract"):
        Incomplete({"action_dim": 1})


def test_registry_and_hydra_target_give_the_same_class_and_config():
    cfg = compose("infer")
    via_hydra = instantiate(cfg.ai.model)
    via_registry = build_model(compose_system_config("infer").ai.model)
    assert type(via_hydra) is type(via_registry) is RandomNoiseModel
    # The registry's config is the finalized one: the YAML's fields plus the defaults finalize fills
    # (the guard's max_chunk_age_ms, model_deadline_ms); the same defaults on Hydra's give it.
    system = compose_system_config("infer")
    system.ai.model.CopyFrom(via_hydra.config)
    assert apply_defaults(system).ai.model == via_registry.config


def test_target_that_disagrees_with_type_is_rejected():
    config = compose_system_config("infer")
    config.ai.model.target = "tests.models.plugin_models.EchoJointsModel"
    with pytest.raises(ConfigError, match="disagrees with ai.model.type RANDOM_NOISE"):
        build_model(config.ai.model)


def test_random_noise_is_bounded_shaped_and_seeded():
    config = compose_system_config(
        "infer",
        ["ai.model.random_noise.noise_lower_bound=-0.2", "ai.model.random_noise.noise_upper_bound=0.3"],
    )
    first, second = build_model(config.ai.model), build_model(config.ai.model)
    observation = Observation()
    a = np.stack([first.forward(observation)["actions"] for _ in range(200)])
    b = np.stack([second.forward(observation)["actions"] for _ in range(200)])
    assert a.shape == (200, 7)
    assert np.array_equal(a, b), "same seed → same sequence"
    assert a.min() >= -0.2 and a.max() <= 0.3
    config.ai.model.seed = 1
    c = np.stack([build_model(config.ai.model).forward(observation)["actions"] for _ in range(200)])
    assert not np.array_equal(a, c)


def test_random_noise_rejects_inverted_bounds():
    with pytest.raises(ValueError, match="noise_lower_bound 1.0 > noise_upper_bound 0.0"):
        RandomNoiseModel(action_dim=2, random_noise={"noise_lower_bound": 1.0, "noise_upper_bound": 0.0})


PLUGIN_PRESET = """
operation_mode: AI_INFERENCE
robot {
  joints { name: "a" lower: -1 upper: 1 }
  joints { name: "b" lower: -1 upper: 1 }
}
ai { model {
  type: 1001
  target: "tests.models.plugin_models.EchoJointsModel"
  custom_params { fields { key: "offset" value { number_value: 5.0 } } }
  control_rate_hz: 200
} }
run { name: "plugin" dry_run: true max_cycles: 4 output_dir: "%s" }
"""


def test_a_user_model_runs_through_the_infer_pipeline_without_core_changes(tmp_path, capsys):
    from tests.models.plugin_models import EchoJointsModel

    preset = tmp_path / "plugin.pbtxt"
    preset.write_text(PLUGIN_PRESET % (tmp_path / "run"))
    before = EchoJointsModel.calls
    assert cli_main(["--config", str(preset)]) == 0
    assert EchoJointsModel.calls - before == 4
    assert (tmp_path / "run" / "system_config.pbtxt").is_file()
    model = build_model(finalize(parse_pbtxt(preset.read_text())).ai.model)
    model.set_joint_limits(np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    out = model.forward(Observation(joint_positions=np.array([0.1, -0.2])))
    assert np.allclose(out["actions"], [1.0, 1.0]), "offset 5 clipped to the joint limit"


def test_infer_py_runs_a_plugin_preset_in_a_fresh_process(tmp_path, repo_root):
    preset = tmp_path / "plugin.pbtxt"
    preset.write_text(PLUGIN_PRESET % (tmp_path / "run"))
    result = subprocess.run(
        [sys.executable, "infer.py", "--config", str(preset)],
        cwd=repo_root, capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["cycles"] == 4 and summary["model_errors"] == 0
    assert "inference summary" in result.stdout


def test_infer_py_reports_config_errors_with_exit_code_2(tmp_path, repo_root):
    bad = tmp_path / "bad.pbtxt"
    bad.write_text(textwrap.dedent("""\
        operation_mode: AI_INFERENCE
        ai { model { type: RANDOM_NOISE action_dim: 2 control_rate_hz: -1 } }
    """))
    result = subprocess.run(
        [sys.executable, "infer.py", "--config", str(bad)], cwd=repo_root, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    assert "ai.model.control_rate_hz = -1.0: must be > 0" in result.stderr
