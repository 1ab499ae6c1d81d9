"""Errors raised on bad user input and bad configuration; each message names the file or key and the problem."""

from typing import Any, Literal

Switch = Literal["auto", "true", "false"]
SWITCHES: dict[Any, Switch] = {"auto": "auto", True: "true", "true": "true", False: "false", "false": "false"}


class InputError(ValueError):
    """An input file (example, mesh, region) is missing, unreadable or inconsistent."""


class ConfigError(ValueError):
    """A configuration value is out of range or inconsistent with another one."""


def require(condition: bool, message: str) -> None:
    """Raise :class:`ConfigError` with ``message`` unless ``condition`` holds."""
    if not condition:
        raise ConfigError(message)


class ServiceError(RuntimeError):
    """A remote service (a VLM server) gave no usable answer; the message names the agent, the server and the reason."""


def switch(value: Any, key: str) -> Switch:
    """An ``auto | true | false`` setting named ``key`` (YAML reads true/false as booleans); ConfigError otherwise."""
    word = value.lower() if isinstance(value, str) else value
    require(isinstance(word, bool | str) and word in SWITCHES, f"{key} must be auto, true or false, got {value!r}")
    return SWITCHES[word]
