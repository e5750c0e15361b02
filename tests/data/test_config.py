"""record.yaml, the data_store options and the record presets compose into valid SystemConfigs;
bad DataStore settings fail with the field's path and what is allowed."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from joshua.config import ConfigError, finalize, load_pbtxt
from joshua.config.compose import compose_system_config
from joshua.proto import joshua_pb2

ENV = "+ai.data_store.environment_state="

DS = joshua_pb2.DataStoreConfig


@pytest.mark.parametrize(
    ("option", "fmt"),
    [("lerobot", DS.LEROBOT), ("huggingface", DS.HUGGINGFACE), ("parquet", DS.PARQUET), ("csv", DS.CSV), ("jsonl", DS.JSONL)],
)
def test_every_data_store_option_composes(option, fmt):
    config = compose_system_config("record", [f"data_store={option}", "robot=sim_arm"])
    store = config.ai.data_store
    assert config.operation_mode == joshua_pb2.DATA_COLLECTION
    assert store.format == fmt and store.base_path.endswith(f"sim_arm_{option}")
    assert store.metadata["robot_type"] == "sim_arm" and store.fps == 30
    assert store.storage.type == DS.Storage.LOCAL and store.control_topic == "/recorder/control"


def test_cloud_option_and_presets(repo_root):
    config = compose_system_config("record", ["data_store=lerobot_s3"])
    assert config.ai.data_store.storage.type == DS.Storage.CLOUD
    assert config.ai.data_store.storage.url == "s3://joshua-datasets/sim_arm_lerobot_s3"
    # the remote prefix follows the dataset: another base_path is another prefix
    other = compose_system_config("record", ["data_store=lerobot_s3", "ai.data_store.base_path=/data/demos_tuesday"])
    assert other.ai.data_store.storage.url == "s3://joshua-datasets/demos_tuesday"
    pinned = compose_system_config("record", ["data_store=lerobot_s3", "ai.data_store.storage.url=s3://b/exact"])
    assert pinned.ai.data_store.storage.url == "s3://b/exact"  # no trailing "/": taken as the dataset's own prefix
    presets = sorted((repo_root / "conf/presets").glob("record_*.pbtxt"))
    assert len(presets) >= 3
    for path in presets:
        preset = finalize(load_pbtxt(path))
        assert preset.operation_mode == joshua_pb2.DATA_COLLECTION and preset.ai.data_store.base_path


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["ai.data_store.fps=-5"], r"ai.data_store.fps = -5.0: must be > 0"),
        (["ai.data_store.fps=29.97"], r"whole number of frames per second"),
        (["ai.data_store.repo_id=nodash"], r"ai.data_store.repo_id 'nodash': expected 'owner/name'"),
        (["ai.data_store.base_path="], r"ai.data_store.base_path is required"),
        (["ai.data_store.teleop=joystick"], r"ai.data_store.teleop 'joystick' is not supported; allowed"),
        (["ai.data_store.video_codec=vp9"], r"video_codec 'vp9' is not supported"),
        (["ai.data_store.storage.type=CLOUD"], r"CLOUD storage needs a URL like s3://"),
        (["ai.data_store.storage.url=s3://b/p"], r"storage.type is LOCAL"),
        (["ai.data_store.control_topic=recorder"], r"must be an absolute topic name"),
        (["ai.data_store.episode_time_s=-1"], r"episode_time_s = -1.0: must be a finite number >= 0"),
        (["ai.data_store.frame_gap_policy=drop"], r"frame_gap_policy 'drop' is not supported; allowed: 'mark', 'discard'"),
        (["ai.data_store.on_interrupt=ask"], r"on_interrupt 'ask' is not supported; allowed: 'discard', 'save'"),
        (["ai.data_store.max_frame_gap_s=-0.1"], r"max_frame_gap_s = -0.1: must be a finite number >= 0"),
        (["ai.data_store.reset_service=sim/reset"], r"reset_service 'sim/reset' must be an absolute ROS name"),
        (["ai.data_store.discard_failed=true"], r"discard_failed needs ai.data_store.episode_info_topic"),
        ([ENV + "[{topic: box, msg_type: std_msgs/Float64MultiArray, names: [x]}]"],
         r"environment_state\[0\].topic 'box' must be an absolute topic name"),
        ([ENV + "[{topic: /box, msg_type: geometry_msgs/PoseStamped, names: [x]}]"],
         r"environment_state\[0\].msg_type 'geometry_msgs/PoseStamped' \(/box\) is not supported; allowed: "
         r"std_msgs/Float64MultiArray, geometry_msgs/PointStamped"),
        ([ENV + "[{topic: /box, msg_type: std_msgs/Float64MultiArray}]"], r"environment_state\[0\].names is empty \(/box\)"),
        ([ENV + "[{topic: /goal, msg_type: geometry_msgs/PointStamped, names: [x, y]}]"],
         r"environment_state\[0\].names has 2 names but a geometry_msgs/PointStamped holds 3 values"),
        ([ENV + "[{topic: /a, msg_type: std_msgs/Float64MultiArray, names: [x]}, "
                "{topic: /b, msg_type: geometry_msgs/PointStamped, names: [x, y, z]}]"],
         r"environment_state\[1\].names: 'x' is already a name of the environment state"),
    ],
)
def test_bad_data_store_values_name_the_field(overrides, message):
    with pytest.raises(ConfigError, match=message):
        compose_system_config("record", overrides)


def test_unknown_format_and_field_are_caught_with_suggestions():
    with pytest.raises(ConfigError, match=r"unknown Format value 'PARQET' \(did you mean \"PARQUET\"\?\)") as err:
        compose_system_config("record", ["ai.data_store.format=PARQET"])
    assert "allowed: LEROBOT, HUGGINGFACE, PARQUET, CSV, JSONL" in str(err.value)  # "unset" is not a choice
    assert "FORMAT_UNSPECIFIED" not in str(err.value)
    with pytest.raises(ConfigError, match=r"unknown field 'ai.data_store.fsp'.*did you mean \"fps\""):
        compose_system_config("record", ["+ai.data_store.fsp=30"])


def test_record_py_exits_2_on_a_bad_data_store(repo_root, tmp_path):
    env = {**os.environ, "COLUMNS": "250"}  # rich wraps log lines at the terminal width
    result = subprocess.run(
        [sys.executable, "record.py", "ai.data_store.teleop=joystick", f"hydra.run.dir={tmp_path}"],
        cwd=repo_root,
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert result.returncode == 2
    assert "ai.data_store.teleop 'joystick'" in result.stdout + result.stderr
