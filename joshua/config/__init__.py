"""One config truth: Hydra YAML or .pbtxt in, a validated `SystemConfig` message out."""

from joshua.config.compile import compile_config, dict_to_message, message_to_dict
from joshua.config.errors import ConfigError
from joshua.config.pbtxt import SYSTEM_CONFIG_FILENAME, load_pbtxt, parse_pbtxt, save_pbtxt, to_pbtxt
from joshua.config.validate import finalize, validate

__all__ = [
    "SYSTEM_CONFIG_FILENAME",
    "ConfigError",
    "compile_config",
    "dict_to_message",
    "finalize",
    "load_pbtxt",
    "message_to_dict",
    "parse_pbtxt",
    "save_pbtxt",
    "to_pbtxt",
    "validate",
]
