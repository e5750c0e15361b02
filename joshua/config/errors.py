"""The one error type for bad configuration: it always names where (field path or file:line:col)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration value, field or file is wrong; the message says where and what is allowed."""
