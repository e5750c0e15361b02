"""Compile plain config data (Hydra's composed tree) into a `SystemConfig` message.

json_format.ParseDict does the conversion; before it runs, the dict is walked against the message
descriptors so that an unknown field or enum value is reported with its dotted path and the
closest valid name, rather than protobuf's bare "has no field named" message.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

from google.protobuf import json_format
from google.protobuf.descriptor import Descriptor, EnumDescriptor, FieldDescriptor
from google.protobuf.message import Message

from joshua.config.errors import ConfigError
from joshua.config.removed import MOVED_KEYS, moved_key_error, removed_field_error
from joshua.proto import joshua_pb2

# Hydra's key for a class path; stored in the proto field `target` of the same message.
HYDRA_TARGET_KEY = "_target_"
# Top-level key listing Hydra-only alias keys that compile_config drops (see compile_config).
ALIASES_KEY = "_aliases_"
_FREE_FORM_TYPES = {"google.protobuf.Struct", "google.protobuf.Value", "google.protobuf.ListValue"}


def closest(name: str, choices: list[str]) -> str:
    """' (did you mean "x"?)' for the nearest choice, or '' when nothing is close."""
    match = difflib.get_close_matches(name, choices, n=1, cutoff=0.6)
    return f' (did you mean "{match[0]}"?)' if match else ""


def _field_names(descriptor: Descriptor) -> list[str]:
    return [f.name for f in descriptor.fields]


def _check_enum(value: Any, enum: EnumDescriptor, path: str) -> None:
    if isinstance(value, bool):
        raise ConfigError(f"{path}: expected a {enum.name} name, got boolean {value}")
    if isinstance(value, int):
        return  # open proto3 enums take any number (plugin model types live at >= 1000)
    if not isinstance(value, str):
        raise ConfigError(f"{path}: expected a {enum.name} name, got {type(value).__name__} {value!r}")
    names = [v.name for v in enum.values]
    if value not in names:
        # the 0 value of a proto3 enum (FORMAT_UNSPECIFIED, ...) means "unset": not a choice to offer
        offered = [v.name for v in enum.values if not (v.number == 0 and v.name.endswith("UNSPECIFIED"))]
        raise ConfigError(
            f"{path}: unknown {enum.name} value {value!r}{closest(value, offered)}; "
            f"allowed: {', '.join(offered)}"
        )


def _check_scalar(value: Any, field: FieldDescriptor, path: str) -> None:
    kind = field.type
    if kind == FieldDescriptor.TYPE_ENUM:
        _check_enum(value, field.enum_type, path)
    elif kind == FieldDescriptor.TYPE_BOOL:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true/false, got {value!r}")
    elif kind == FieldDescriptor.TYPE_STRING:
        if not isinstance(value, str):
            raise ConfigError(f"{path}: expected a string, got {type(value).__name__} {value!r}")
    elif kind in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{path} = {value}: expected a finite number")
    elif kind != FieldDescriptor.TYPE_BYTES:  # the integer types
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        unsigned = kind in (
            FieldDescriptor.TYPE_UINT32,
            FieldDescriptor.TYPE_UINT64,
            FieldDescriptor.TYPE_FIXED32,
            FieldDescriptor.TYPE_FIXED64,
        )
        if unsigned and value < 0:
            raise ConfigError(f"{path}: must be >= 0, got {value}")


def _check_value(value: Any, field: FieldDescriptor, path: str) -> None:
    if value is None:
        return  # null means "leave unset"; dropped before parsing
    if field.type == FieldDescriptor.TYPE_MESSAGE:
        if field.message_type.full_name in _FREE_FORM_TYPES:
            return
        if not isinstance(value, Mapping):
            raise ConfigError(
                f"{path}: expected a {field.message_type.name} mapping, got {type(value).__name__} {value!r}"
            )
        check_fields(value, field.message_type, path)
    else:
        _check_scalar(value, field, path)


def check_fields(data: Mapping[str, Any], descriptor: Descriptor, path: str = "") -> None:
    """Raise ConfigError at the first key, type or enum value that `descriptor` does not accept."""
    fields = descriptor.fields_by_name
    for key, value in data.items():
        name = "target" if key == HYDRA_TARGET_KEY else key
        here = f"{path}.{key}" if path else str(key)
        field = fields.get(name)
        if field is None:
            removed = removed_field_error(descriptor.full_name, str(key), here)
            if removed is not None:
                raise removed
            raise ConfigError(
                f"unknown field {here!r} in {descriptor.name}{closest(str(key), _field_names(descriptor))}; "
                f"valid fields: {', '.join(_field_names(descriptor))}"
            )
        if value is None:
            continue  # null means "leave unset" (a YAML key listed only to be overridable); dropped before parsing
        if field.message_type is not None and field.message_type.GetOptions().map_entry:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{here}: expected a mapping, got {value!r}")
            value_field = field.message_type.fields_by_name["value"]
            for map_key, map_value in value.items():
                _check_value(map_value, value_field, f"{here}.{map_key}")
        elif field.is_repeated:
            if not isinstance(value, list | tuple):
                raise ConfigError(f"{here}: expected a list, got {type(value).__name__} {value!r}")
            for i, item in enumerate(value):
                _check_value(item, field, f"{here}[{i}]")
        else:
            _check_value(value, field, here)


def _to_proto_keys(data: Mapping[str, Any], descriptor: Descriptor) -> dict[str, Any]:
    """Rename `_target_` to `target` and drop nulls ("leave unset"), recursively."""
    out = {}
    for key, value in data.items():
        name = "target" if key == HYDRA_TARGET_KEY else key
        if value is not None:
            out[name] = _proto_value(value, descriptor.fields_by_name.get(name))
    return out


def _proto_value(value: Any, field: FieldDescriptor | None) -> Any:
    message = field.message_type if field is not None else None
    if message is None or message.full_name in _FREE_FORM_TYPES:
        # scalars as they are; inside a free-form Struct (policy overrides, solver settings) a null
        # is a value, e.g. a LeRobot config field set to None, and is kept
        return value
    if message.GetOptions().map_entry:
        entry = message.fields_by_name["value"]
        return {k: _proto_value(v, entry) for k, v in value.items() if v is not None}
    if field.is_repeated:
        return [_to_proto_keys(v, message) for v in value]
    return _to_proto_keys(value, message)


def dict_to_message(data: Mapping[str, Any], message: Message) -> Message:
    """Fill `message` from `data`, with path-aware errors; returns the message."""
    check_fields(data, message.DESCRIPTOR)
    try:
        json_format.ParseDict(_to_proto_keys(data, message.DESCRIPTOR), message)
    except json_format.ParseError as err:  # anything the walk above did not foresee
        raise ConfigError(f"{message.DESCRIPTOR.name}: {err}") from err
    return message


def compile_config(cfg: Any) -> joshua_pb2.SystemConfig:
    """Hydra DictConfig (or a plain dict) → SystemConfig. Hydra's own `hydra` key is ignored."""
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        data = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)
    else:
        data = dict(cfg)
    data.pop("hydra", None)
    # Top-level command-line aliases (e.g. train.yaml's `seed`, `resume`, `algo`): their values
    # were interpolated into SystemConfig fields above, so the alias keys themselves are dropped.
    for alias in data.pop(ALIASES_KEY, None) or []:
        data.pop(alias, None)
    for old in MOVED_KEYS:  # e.g. an experiment YAML that still sets `backend: {learning_rate: ...}`
        if old in data:
            value = data[old]
            sub = next(iter(value), "<key>") if isinstance(value, Mapping) and value else "<key>"
            raise moved_key_error(f"{old}.{sub}")
    return dict_to_message(data, joshua_pb2.SystemConfig())


def message_to_dict(message: Message) -> dict[str, Any]:
    """SystemConfig → plain dict with proto field names (the shape Hydra YAML uses)."""
    return json_format.MessageToDict(message, preserving_proto_field_name=True)
