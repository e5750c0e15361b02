"""`ai.training.distributed`: validation errors that name the field, the mapping onto
`jax.distributed.initialize` arguments, and the Hydra path into it. (The two-process run itself is
in test_sharding.py.)"""

from __future__ import annotations

import pytest

from joshua.config.compose import compose_system_config
from joshua.config.errors import ConfigError
from joshua.config.validate import validate_distributed
from joshua.proto import joshua_pb2
from joshua.train.distributed import enabled, initialize_from_config, initialize_kwargs, is_primary


def _dist(**fields) -> joshua_pb2.DistributedConfig:
    return joshua_pb2.DistributedConfig(**fields)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"num_processes": 2}, "ai.training.distributed.coordinator_address is required"),
        ({"num_processes": 2, "process_id": 2, "coordinator_address": "10.0.0.1:1234"},
         "ai.training.distributed.process_id = 2: must be < ai.training.distributed.num_processes = 2"),
        ({"num_processes": 2, "coordinator_address": "10.0.0.1"}, "expected host:port"),
        ({"num_processes": 2, "coordinator_address": "10.0.0.1:99999"}, "expected host:port"),
        ({"coordinator_address": "10.0.0.1:1234"}, "ai.training.distributed.num_processes is required"),
        ({"num_processes": 2, "coordinator_address": "h:1", "local_device_ids": [0, 0]}, "must be unique"),
        ({"num_processes": 2, "coordinator_address": "h:1", "initialization_timeout_s": -1},
         "initialization_timeout_s = -1"),
    ],
)
def test_invalid_settings_name_the_field(fields, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        validate_distributed(_dist(**fields))


@pytest.mark.parametrize(
    "fields",
    [{}, {"num_processes": 2, "process_id": 1, "coordinator_address": "node0:1234"},
     {"num_processes": 2, "coordinator_address": "[::1]:1234"}, {"auto_detect": True},
     {"auto_detect": True, "num_processes": 4}],
)
def test_valid_settings(fields):
    validate_distributed(_dist(**fields))


def test_kwargs_explicit_fields_win_and_empty_ones_are_left_to_jax():
    explicit = initialize_kwargs(_dist(coordinator_address="node0:1234", num_processes=2, process_id=1,
                                       local_device_ids=[1], initialization_timeout_s=60))
    assert explicit == {"coordinator_address": "node0:1234", "num_processes": 2, "process_id": 1,
                        "local_device_ids": [1], "initialization_timeout": 60,
                        "cluster_detection_method": "deactivate"}
    slurm = initialize_kwargs(_dist(auto_detect=True))
    assert slurm == {"coordinator_address": None, "num_processes": None, "process_id": None,
                     "local_device_ids": None}  # every value from JAX's env vars / cluster detection
    assert not enabled(_dist()) and enabled(_dist(auto_detect=True)) and enabled(_dist(num_processes=2))


def test_single_process_is_a_no_op():
    assert initialize_from_config(joshua_pb2.TrainingConfig()) is False
    assert is_primary()


def test_hydra_override_reaches_the_message_and_is_validated():
    ok = compose_system_config("train", [
        "task=reach", "+ai.training.distributed={coordinator_address: '10.0.0.1:1234', num_processes: 2, "
                      "process_id: 1, local_device_ids: [1]}"])
    dist = ok.ai.training.distributed
    assert (dist.coordinator_address, dist.num_processes, dist.process_id, list(dist.local_device_ids)) == (
        "10.0.0.1:1234", 2, 1, [1])
    with pytest.raises(ConfigError, match=r"ai\.training\.distributed\.process_id = 3"):
        compose_system_config("train", ["task=reach", "+ai.training.distributed={coordinator_address: "
                                        "'10.0.0.1:1234', num_processes: 2, process_id: 3}"])
