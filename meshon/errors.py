"""Errors raised on bad user input; each message names the file and the problem."""


class InputError(ValueError):
    """An input file (example, mesh, region) is missing, unreadable or inconsistent."""
