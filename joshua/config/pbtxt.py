"""Read and write `.pbtxt` (protobuf text format): the file that is the source of truth for a run."""

from __future__ import annotations

import logging
import re
from pathlib import Path

from google.protobuf import text_format

from joshua.config.compile import closest
from joshua.config.errors import ConfigError
from joshua.config.removed import removed_field_error
from joshua.config.secrets import drop_redacted, redact_config
from joshua.proto import joshua_pb2

log = logging.getLogger(__name__)
SYSTEM_CONFIG_FILENAME = "system_config.pbtxt"
_HEADER = "# JOSHUA AI SystemConfig (proto/joshua.proto). Run it again: ./run.sh --config {path}\n"
_UNKNOWN_FIELD = re.compile(r'Message type "([\w.]+)" has no field named "(\w+)"')
_LOCATION = re.compile(r"^(\d+):(\d+) : (.*)$", re.S)


def _pool_message(full_name: str):
    from google.protobuf import descriptor_pool

    return descriptor_pool.Default().FindMessageTypeByName(full_name)


def _explain(detail: str) -> str:
    """Add the closest valid field name to protobuf's unknown-field message."""
    match = _UNKNOWN_FIELD.search(detail)
    if not match:
        return detail
    message_name, field = match.groups()
    try:
        names = [f.name for f in _pool_message(message_name).fields]
    except KeyError:
        return detail
    return f'unknown field "{field}" in {message_name.split(".")[-1]}{closest(field, names)}; valid fields: {", ".join(names)}'


def parse_pbtxt(text: str, source: str = "<string>") -> joshua_pb2.SystemConfig:
    """Parse SystemConfig text; errors say `source:line:col: what`."""
    message = joshua_pb2.SystemConfig()
    try:
        text_format.Parse(text, message)
    except text_format.ParseError as err:
        line, col = err.GetLine(), err.GetColumn()
        detail = str(err)
        located = _LOCATION.match(detail)
        if located:
            line, col, detail = int(located.group(1)), int(located.group(2)), located.group(3)
        unknown = _UNKNOWN_FIELD.search(detail)
        removed = unknown and removed_field_error(unknown.group(1), unknown.group(2), f"{source}:{line}:{col}")
        if removed:
            raise removed from err
        raise ConfigError(f"{source}:{line}:{col}: {_explain(detail)}") from err
    return message


def load_pbtxt(path: str | Path) -> joshua_pb2.SystemConfig:
    """Parse a .pbtxt file; storage options it carries as REDACTED are dropped (the storage backend
    then reads those credentials from the environment or its config files)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file (expected a SystemConfig .pbtxt)")
    config = parse_pbtxt(path.read_text(), str(path))
    dropped = drop_redacted(config)
    if dropped:
        log.info("%s: storage options %s were redacted when written; taken from the environment / fsspec's "
                 "credential sources instead", path, ", ".join(dropped))
    return config


def to_pbtxt(message: joshua_pb2.SystemConfig) -> str:
    return text_format.MessageToString(message)


def save_pbtxt(message: joshua_pb2.SystemConfig, path: str | Path) -> Path:
    """Write the message atomically (tmp + rename), so a crash never leaves half a config; secrets
    are redacted (joshua/config/secrets.py)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(_HEADER.format(path=path) + to_pbtxt(redact_config(message)))
    tmp.replace(path)
    return path
