"""Typed exceptions of the flight core (they subclass built-ins, as python-control does)."""


class ConfigError(ValueError):
    """A configuration value is missing, out of range or inconsistent. Raised at start, never in the loop."""
