"""How a command reports failure: an input mistake is one line and exit status 2; a sweep job that fails is recorded.

A run (``python -m flows.compose ...``) that meets an :class:`InputError` or :class:`ConfigError`
prints ``error: <message>`` and exits with status 2 (a :class:`ServiceError`, a VLM server that gave
no usable answer: status 3); other failures keep their traceback (they
are bugs to report). ``MESHON_TRACEBACK=1`` (or Hydra's ``HYDRA_FULL_ERROR=1``) shows the
traceback of input errors too. In a ``--multirun``, a job that fails does not stop the sweep: it
writes ``failed.json`` (its one-line reason) into its folder, which the sweep summary reports
(:mod:`flows.sweep`), and the sweep's exit status is 1.
"""

import logging
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from meshon.core.errors import ConfigError, InputError, ServiceError
from meshon.io.atomic import write_json

log = logging.getLogger("meshon.flows")

FAILED = "failed.json"  # a failed sweep job's record
T = TypeVar("T")


def one_line(error: BaseException) -> str:
    """``Type: message`` on one line (for tables and summaries)."""
    return " ".join(f"{type(error).__name__}: {error}".split()).replace("|", "/")


def traceback_requested() -> bool:
    return os.environ.get("MESHON_TRACEBACK") == "1" or os.environ.get("HYDRA_FULL_ERROR") == "1"


def run_command(body: Callable[[], T], job_dir: Path, multirun: bool) -> T | None:
    """Run the command's body with the reporting described in the module docstring."""
    try:
        return body()
    except Exception as error:
        if multirun:
            log.exception("job failed: %s", one_line(error))
            write_json(job_dir / FAILED, {"reason": one_line(error), "type": type(error).__name__})
            return None
        if isinstance(error, InputError | ConfigError | ServiceError) and not traceback_requested():
            print(f"error: {error}", file=sys.stderr)  # noqa: T201 - the one line the user reads
            raise SystemExit(3 if isinstance(error, ServiceError) else 2) from None
        raise
