"""User-facing errors: one line naming the field, the bad value and what is allowed."""

from __future__ import annotations


class ConfigError(ValueError):
    """A config field holds a value outside what is allowed."""

    def __init__(self, field: str, value: object, allowed: str):
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"{field}={value!r} is invalid; allowed: {allowed}")
