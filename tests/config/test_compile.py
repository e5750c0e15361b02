"""Hydra → SystemConfig compilation, pbtxt round trips, and the error messages bad input gets."""

from __future__ import annotations

import pytest

from joshua.config import ConfigError, compile_config, finalize, load_pbtxt, parse_pbtxt, save_pbtxt, to_pbtxt
from joshua.config.compose import compose, compose_system_config
from joshua.proto import joshua_pb2


def test_infer_defaults_compose_to_a_valid_system_config():
    config = compose_system_config("infer")
    assert config.operation_mode == joshua_pb2.AI_INFERENCE
    model = config.ai.model
    assert model.type == joshua_pb2.RANDOM_NOISE
    assert model.target == "joshua.models.random_noise.RandomNoiseModel"
    assert model.action_dim == len(config.robot.joints) == 7
    assert [t.msg_type for t in model.input_topics][0] == "sensor_msgs/JointState"
    assert model.random_noise.noise_lower_bound == -1.0


def test_overrides_reach_the_message():
    config = compose_system_config(
        "infer", ["ai.model.control_rate_hz=200", "ai.model.random_noise.noise_upper_bound=0.25"]
    )
    assert config.ai.model.control_rate_hz == 200
    assert config.ai.model.random_noise.noise_upper_bound == 0.25


def test_round_trip_hydra_pbtxt_load_is_identical(tmp_path):
    config = compose_system_config("infer", ["ai.model.seed=7"])
    path = save_pbtxt(config, tmp_path / "system_config.pbtxt")
    loaded = finalize(load_pbtxt(path))
    assert loaded == config
    assert to_pbtxt(loaded) == to_pbtxt(config)


def test_every_preset_loads_and_validates(repo_root):
    presets = sorted((repo_root / "conf" / "presets").glob("*.pbtxt"))
    assert presets, "conf/presets holds at least the random_noise_test preset"
    for preset in presets:
        finalize(load_pbtxt(preset))


def test_unknown_yaml_field_names_dotted_path_and_closest_name():
    with pytest.raises(ConfigError) as err:
        compose_system_config("infer", ["+ai.model.acton_dim=3"])
    message = str(err.value)
    assert "'ai.model.acton_dim'" in message
    assert 'did you mean "action_dim"' in message


def test_unknown_nested_yaml_field_in_a_list():
    cfg = compose("infer")
    data = {"operation_mode": "AI_INFERENCE", "robot": {"joints": [{"name": "a", "lowr": 0}]}}
    with pytest.raises(ConfigError, match=r"robot\.joints\[0\]\.lowr.*did you mean \"lower\""):
        compile_config(data)
    assert cfg is not None


def test_unknown_pbtxt_field_names_file_line_col_and_closest_name(tmp_path):
    path = tmp_path / "bad.pbtxt"
    path.write_text('operation_mode: AI_INFERENCE\nai {\n  model {\n    typ: RANDOM_NOISE\n  }\n}\n')
    with pytest.raises(ConfigError) as err:
        load_pbtxt(path)
    message = str(err.value)
    assert message.startswith(f"{path}:4:")
    assert 'did you mean "type"' in message


def test_pbtxt_syntax_error_names_file_line_col(tmp_path):
    path = tmp_path / "broken.pbtxt"
    path.write_text("operation_mode: AI_INFERENCE\nrobot {\n  name: \"arm\"\n")  # missing brace
    with pytest.raises(ConfigError, match=rf"^{path}:\d+:\d+: "):
        load_pbtxt(path)


def test_missing_config_file_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="no such config file"):
        load_pbtxt(tmp_path / "nope.pbtxt")


def test_unknown_model_type_in_yaml_lists_the_allowed_values():
    with pytest.raises(ConfigError) as err:
        compose_system_config("infer", ["ai.model.type=SMOLVLA"])
    message = str(err.value)
    assert "ai.model.type" in message and 'did you mean "SMOL_VLA"' in message
    assert "RANDOM_NOISE" in message


def test_wrong_value_type_is_named():
    with pytest.raises(ConfigError, match=r"ai\.model\.control_rate_hz: expected a number"):
        compose_system_config("infer", ["ai.model.control_rate_hz=fast"])


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("ai.model.control_rate_hz=-5", r"ai\.model\.control_rate_hz = -5.0: must be > 0"),
        ("ai.model.max_input_age_ms=-1", r"ai\.model\.max_input_age_ms = -1.0: must be >= 0"),
        ("robot.joints.0.lower=4.0", r"robot\.joints\[0\] \(shoulder_pan\): lower 4.0 > upper 3.1416"),
        ("ai.model.random_noise.noise_lower_bound=2", r"noise_lower_bound 2.0 > noise_upper_bound 1.0"),
        ("ai.model.action_dim=3", r"ai\.model\.action_dim = 3 but robot\.joints has 7"),
        ("ai.model.output_msg_type=std_msgs/Bogus", r"output_msg_type 'std_msgs/Bogus' is not supported"),
        ("ai.model.trigger=ON_MESSAGE;ai.model.trigger_topic=", r"trigger_topic is required when trigger is ON_MESSAGE"),
        ("ai.model.trigger=ON_MESSAGE;ai.model.trigger_topic=/cam", r"trigger_topic '/cam' is not one of ai\.model\.input_topics"),
    ],
)
def test_out_of_range_values_say_which_and_why(override, expected):
    with pytest.raises(ConfigError, match=expected):
        compose_system_config("infer", override.split(";"))


def test_missing_required_fields_are_named():
    with pytest.raises(ConfigError, match="operation_mode is required; allowed: AI_INFERENCE"):
        finalize(parse_pbtxt("robot { name: 'x' }"))
    with pytest.raises(ConfigError, match="ai.model is required for AI_INFERENCE"):
        finalize(parse_pbtxt("operation_mode: AI_INFERENCE"))
    with pytest.raises(ConfigError, match=r"ai\.model\.type is required"):
        finalize(parse_pbtxt("operation_mode: AI_INFERENCE ai { model { action_dim: 2 } }"))
    with pytest.raises(ConfigError, match=r"robot\.joints\[1\]\.name is required"):
        finalize(parse_pbtxt("operation_mode: AI_INFERENCE robot { joints { name: 'a' } joints { } }"))


def test_finalize_is_idempotent():
    config = compose_system_config("infer")
    again = joshua_pb2.SystemConfig()
    again.CopyFrom(config)
    assert finalize(again) == config


def test_null_leaves_a_field_unset_but_is_a_value_inside_a_free_form_struct():
    """`steps: null` means "leave unset"; inside policy.overrides (a Struct of LeRobot config fields)
    null is LeRobot's None, e.g. ACT's pretrained_backbone_weights (no ImageNet download)."""
    message = compile_config({"ai": {"training": {"lerobot": {"steps": None, "policy": {
        "type": "act", "overrides": {"pretrained_backbone_weights": None, "chunk_size": 10}}}}}})
    assert not message.ai.training.lerobot.HasField("steps")
    assert message.ai.training.lerobot.policy.overrides["chunk_size"] == 10
    config = compose_system_config("train", ["backend=lerobot", "policy=act", "dataset.root=somewhere"])
    settings = config.ai.training.lerobot
    assert "pretrained_backbone_weights" in settings.policy.overrides.fields
    assert settings.policy.overrides.fields["pretrained_backbone_weights"].WhichOneof("kind") == "null_value"
