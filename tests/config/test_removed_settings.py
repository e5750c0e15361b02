"""Settings that were removed fail with a ConfigError that names them and says what they did and
what replaced them, from every way an old config reaches us: a Hydra override or YAML, a saved
system_config.pbtxt, a task's solver block."""

from __future__ import annotations

import pytest
from google.protobuf import descriptor_pb2

from joshua.config.compose import compose_system_config
from joshua.config.errors import ConfigError
from joshua.config.pbtxt import parse_pbtxt
from joshua.config.removed import REMOVED_FIELDS
from joshua.proto import joshua_pb2


def test_the_proto_reserves_exactly_the_removed_fields():
    for full_name, removed in REMOVED_FIELDS.items():
        proto = descriptor_pb2.DescriptorProto()
        joshua_pb2.DESCRIPTOR.message_types_by_name[full_name.split(".")[-1]].CopyToProto(proto)
        assert set(removed) <= set(proto.reserved_name), full_name
    ppo = descriptor_pb2.DescriptorProto()
    joshua_pb2.PPOConfig.DESCRIPTOR.CopyToProto(ppo)
    assert set(ppo.reserved_name) == set(REMOVED_FIELDS["joshua.PPOConfig"])


@pytest.mark.parametrize(("field", "kept"), [
    ("stacked_trunks", "The stacked MLP (the default) is now the only layout"),
    ("flat_params", "The flat vector (the default) is now the only form"),
    ("recompute_advantages", "scheme: brax recomputes them per minibatch"),
    ("advantage_form", "scheme: cleanrl uses gae, scheme: brax uses vtrace; set algo.scheme instead"),
    ("policy_distribution", "scheme: brax the tanh-normal; set algo.scheme instead"),
    ("network_init", "scheme: brax lecun_uniform; set algo.scheme instead"),
])
def test_an_old_config_setting_a_removed_field_names_it(field, kept):
    text = f"operation_mode: TRAINING\nai {{\n  training {{\n    ppo {{\n      {field}: true\n    }}\n  }}\n}}\n"
    with pytest.raises(ConfigError) as pbtxt_error:
        parse_pbtxt(text, "old/system_config.pbtxt")
    message = str(pbtxt_error.value)
    assert message.startswith("old/system_config.pbtxt:5:") and f"the setting {field!r} was removed" in message
    assert kept in message and "Delete it from the config" in message
    with pytest.raises(ConfigError, match=rf"ai\.training\.ppo\.{field}: the setting '{field}' was removed"):
        compose_system_config("train", ["task=reach", f"+algo.{field}=false"])


def test_the_removed_solver_option_names_itself():
    from joshua.envs import make_env

    task = compose_system_config("train", ["task=reach", "++ai.training.task.solver.unroll_linesearch=true"]
                                 ).ai.training.task
    with pytest.raises(ConfigError, match=r"task\.solver\.unroll_linesearch: the setting was removed; it unrolled "
                                          r"the Newton line search"):
        make_env(task)
