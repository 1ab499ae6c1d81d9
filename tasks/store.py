"""The store shared by runs, processes, machines and users: one folder per computed result, one lock per key.

Layout: ``<store>/stages/<stage>/<key>/`` (a stage's artifacts and ``record.json``),
``<store>/evaluations/<key>/``, ``<store>/prefect/`` (Prefect's cache records) and
``<store>/locks/`` (one lock file per key). A result folder appears in one rename when it is
complete (:func:`meshon.io.atomic.atomic_directory`); computing it holds its key's lock, so two
processes that start the same stage at once compute it once: the second waits, then reads the
first one's record. The locks are ``flock`` locks (the ``filelock`` package): the kernel releases
them when their process dies, so a killed run never blocks the next one. On a filesystem
without ``flock`` filelock falls back to lock files, which a killed run leaves behind (remove
the ``.lock`` file it names). Files and folders are created as the umask allows: with a group
umask (``umask 002``) and a setgid store folder, the whole group shares the store.
"""

import contextlib
import json
import logging
import os
import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout

from meshon.io.atomic import atomic_directory, remove_temporaries

log = logging.getLogger("meshon.tasks")

LOCKS = "locks"


@contextlib.contextmanager
def key_lock(store: str | Path, kind: str, name: str, key: str) -> Iterator[None]:
    """Hold the lock of one result (``kind``: stages or evaluations; ``name``: the stage) while computing it."""
    path = Path(store) / LOCKS / kind / name / f"{key}.lock"
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = FileLock(path)
    try:
        lock.acquire(timeout=0)
    except Timeout:
        log.info("%s %s: another process is computing it; waiting for %s", name, key, path)
        tic = time.perf_counter()
        lock.acquire()
        log.info("%s %s: waited %.1f s", name, key, time.perf_counter() - tic)
    try:
        yield
    finally:
        lock.release()


def compute_once(store: str | Path, kind: str, name: str, key: str, out: Path, record_file: str,
                 compute: Callable[[Path], dict[str, Any]]) -> dict[str, Any]:
    """The record of result ``out``: read if another process has written it, else ``compute(folder)``
    under the key's lock, with its artifacts written into ``folder`` and published as ``out`` in one rename."""
    with key_lock(store, kind, name, key):
        if (out / record_file).is_file():  # computed meanwhile by another process on the same store
            log.info("%s: computed by another run, reused from %s", name, out)
            return json.loads((out / record_file).read_text())
        remove_temporaries(out)  # left by a run that was killed while writing it
        with atomic_directory(out) as folder:
            return compute(folder)


def _flow_run_id() -> str | None:
    """The Prefect flow run this code runs in (a task in a worker process knows its flow run too), or None."""
    from prefect.runtime import flow_run

    return flow_run.get_id()


def provenance() -> dict[str, Any]:
    """Who computes a result: host, process, flow run and time (recorded in its record)."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "flow_run": _flow_run_id(), "time": time.time()}


def computed_here(record: dict[str, Any]) -> bool:
    """Whether this run computed ``record`` (in this process or in its task runner's workers), else another run
    did and this one reused it."""
    who = record.get("computed_by") or {}
    run = _flow_run_id()
    if run is not None and who.get("flow_run") is not None:
        return who["flow_run"] == run
    return who.get("host") == socket.gethostname() and who.get("pid") == os.getpid()
