"""Secrets never reach disk or the tracker: redaction of everything a run writes about its config.

Credentials belong in the environment or fsspec's usual sources (AWS_ACCESS_KEY_ID /
AWS_SECRET_ACCESS_KEY, ~/.aws/credentials, a profile named in `storage.options.profile`, ...): s3fs
and the other fsspec backends read them when the options leave them out. A credential written
into the config still works for this run, but every copy the run writes (system_config.pbtxt,
the tracker's params, checkpoint metadata, Hydra's .hydra/ files) carries `REDACTED` instead. A
loaded .pbtxt whose option says `REDACTED` drops it, so the backend falls back to those sources.

Secret-looking: a map key or field name that names a credential (key, secret, token, password,
...), or a value shaped like one (an AWS key id, a private key block, a hub/GitHub token, the
password in `scheme://user:password@host`).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from google.protobuf import json_format

from joshua.proto import joshua_pb2

REDACTED = "REDACTED"
_EXACT_NAMES = {"key", "secret", "token", "password", "passwd", "pwd", "credentials", "auth"}
_NAME_PARTS = ("secret", "password", "passwd", "token", "credential", "api_key", "apikey", "access_key",
               "private_key", "account_key", "sas", "session_key", "connection_string", "client_secret")
_VALUE_PATTERNS = (
    re.compile(r"\b(AKIA|ASIA)[A-Z0-9]{16}\b"),                      # AWS access key id
    re.compile(r"-----BEGIN [A-Z ]*PRIVATE KEY-----"),
    re.compile(r"\b(hf|gh[pousr]|glpat|xox[abpr]|sk)[-_][A-Za-z0-9_-]{20,}\b"),  # hub / GitHub / Slack / API tokens
)
_URL_PASSWORD = re.compile(r"(?P<head>[a-z][a-z0-9+.-]*://[^/\s:@]+:)(?P<password>[^@\s/]+)(?P<tail>@)", re.I)


def secret_name(name: str) -> bool:
    """A key that names a credential (`secret`, `aws_secret_access_key`, `client_kwargs.token`)."""
    last = name.lower().rsplit(".", 1)[-1]
    return last in _EXACT_NAMES or any(part in last for part in _NAME_PARTS)


def _secret_override(key: str) -> bool:
    """A Hydra override's key that sets a credential: a credential-like name anywhere, or a bare
    `key` / `token` ... inside one of the free maps (elsewhere `key` is a schema field)."""
    last = key.lower().rsplit(".", 1)[-1]
    in_free_map = any(".".join(path) in key for path in _FREE_MAPS) or ".options." in key
    return any(part in last for part in _NAME_PARTS) or (last in _EXACT_NAMES and in_free_map)


def redact_value(value: str) -> str:
    """`value` with any credential-shaped part replaced (a URL keeps everything but its password)."""
    if any(p.search(value) for p in _VALUE_PATTERNS):
        return REDACTED
    return _URL_PASSWORD.sub(lambda m: f"{m['head']}{REDACTED}{m['tail']}", value)


def redact_data(data: Any, name: str = "", by_name: bool = True) -> Any:
    """Plain data (dicts, lists, strings) with secret-looking entries redacted; a new object.
    `by_name`: a string under a credential-named key is redacted whatever it looks like (for free
    maps such as fsspec options; proto fields are named by the schema, so only their values count)."""
    if isinstance(data, dict):
        return {k: redact_data(v, str(k), by_name) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return type(data)(redact_data(v, name, by_name) for v in data)
    if isinstance(data, str):
        if by_name and name and secret_name(name) and data and data != REDACTED:
            return REDACTED
        if "=" in data and not name:  # a Hydra override "a.b.secret=value"
            key, _, value = data.partition("=")
            if value and _secret_override(key.lstrip("+~")):
                return f"{key}={REDACTED}"
        return redact_value(data)
    return data


# Free-form maps (and Structs) of the config whose keys are the user's, not the schema's: a
# credential-named key there is redacted by its name alone.
_FREE_MAPS = {("ai", "data_store", "storage", "options"), ("ai", "data_store", "metadata"), ("ai", "tracking", "tags"),
              ("ai", "model", "custom_params")}


def _redact_tree(data: Any, path: tuple[str, ...] = ()) -> Any:
    if path in _FREE_MAPS:
        return redact_data(data, by_name=True)
    if isinstance(data, dict):
        return {k: _redact_tree(v, (*path, str(k))) for k, v in data.items()}
    if isinstance(data, list):
        return [_redact_tree(v, path) for v in data]
    return redact_data(data, by_name=False)


def redact_config(config: joshua_pb2.SystemConfig) -> joshua_pb2.SystemConfig:
    """A copy of `config` with every secret-looking string (map entries and Struct values included)
    replaced by REDACTED; `config` itself keeps its values for the run."""
    data = json_format.MessageToDict(config, preserving_proto_field_name=True)
    return json_format.ParseDict(_redact_tree(data), joshua_pb2.SystemConfig())


def _flatten(data: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(data, list):
        out = {}
        for i, v in enumerate(data):
            out.update(_flatten(v, f"{prefix}[{i}]"))
        return out
    return {prefix: data}


def secret_fields(config: joshua_pb2.SystemConfig) -> list[str]:
    """Dotted paths of the values `redact_config` replaces (to warn about them once)."""
    data = json_format.MessageToDict(config, preserving_proto_field_name=True)
    before, after = _flatten(data), _flatten(_redact_tree(data))
    return [k for k, v in before.items() if after.get(k) != v]


def drop_redacted(config: joshua_pb2.SystemConfig) -> list[str]:
    """Remove storage options that a written file carries as REDACTED (the backend then reads the
    credential from its usual sources); returns the dropped keys."""
    options = config.ai.data_store.storage.options
    dropped = [k for k, v in options.items() if v == REDACTED]
    for key in dropped:
        del options[key]
    return dropped


def redact_yaml_files(folder: str | Path) -> None:
    """Rewrite Hydra's .hydra/*.yaml in `folder` with secrets redacted (they are tracker artifacts):
    config trees as the SystemConfig is, override lists by their keys and values."""
    import yaml

    for file in Path(folder).glob("*.yaml"):
        data = yaml.safe_load(file.read_text())
        clean = _redact_tree(data) if isinstance(data, dict) else redact_data(data, by_name=False)
        if clean != data:
            file.write_text(yaml.safe_dump(clean, sort_keys=False))
