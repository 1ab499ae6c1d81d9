"""Errors raised on bad user input and bad configuration; each message names the file or key and the problem."""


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
