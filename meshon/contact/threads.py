"""ipctk's threads: its sums on ``ipc_threads`` (1: reproducible to the bit), the answers no thread order changes on all.

ipctk's parallel sums (barrier values, gradients, Hessians) and the order of the contact sets it builds
vary with the order its threads take, so Steps 3 and 4 run them on one thread (``ipc_threads: 1``).
Some of its answers cannot vary: whether a shape crosses itself or a straight motion is free of contacts
(booleans), the smallest distance in a set (a minimum), whether a contact set is empty, and whether a
collision-free step size is the whole step (1: every candidate's CCD then ran with the whole step as its
bound, whatever the order, so they all ran exactly as on one thread). Those run on ``ipc_check_threads``
(0: every core) through :func:`order_free`; a set that is not empty or a step that is cut short is
computed again on ``ipc_threads``, so every answer is the one a run on ``ipc_threads`` alone gives, bit for
bit. On the Step-4 benchmark's band the own pairs' sets are empty and their steps free, and these calls
take about half the time on 2 cores.
"""

import os
from collections.abc import Callable
from typing import TypeVar

import ipctk

T = TypeVar("T")

_requested: dict[str, int | None] = {"sums": None, "checks": None}  # as last set (None: not set, TBB's default)
_limit = {"cores": 0}  # at most this many threads in this process (0: the cores it may use)


def _cores() -> int:
    """The cores this process may use and its limit allows (read without touching ipctk's setting: a stage running in
    another thread of this process keeps its thread count throughout)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return min(cores, _limit["cores"]) if _limit["cores"] > 0 else cores


def ipc_thread_counts() -> tuple[int, int]:
    """ipctk's threads for (its sums and sets, its order-free answers), as last set and limited."""
    cores = _cores()
    sums = _requested["sums"]
    checks = sums if _requested["checks"] is None else _requested["checks"]
    return (min(sums, cores) if sums else cores), (min(checks, cores) if checks else cores)


def limit_ipc_threads(cores: int) -> None:
    """At most ``cores`` ipctk threads in this process from now on, for its sums and its order-free answers alike
    (0: no limit): a worker process's share of the machine when several run side by side."""
    _limit["cores"] = max(cores, 0)
    ipctk.set_num_threads(ipc_thread_counts()[0])


def set_ipc_threads(threads: int, check_threads: int | None = None) -> None:
    """ipctk's threads for what follows: ``threads`` for its sums and contact sets (0: every core; 1 makes them,
    and so the stages, reproducible), ``check_threads`` for the answers no thread order changes (default: the same).
    Both at most the cores this process may use (and :func:`limit_ipc_threads` allows)."""
    _requested["sums"], _requested["checks"] = threads, check_threads
    ipctk.set_num_threads(ipc_thread_counts()[0])


def order_free(call: Callable[[], T], free: Callable[[T], bool] | None = None) -> T:
    """``call()`` (ipctk work) on the check threads; its answer if ``free`` accepts it (an answer every thread order
    gives; default: any), else ``call()`` again on the sums' threads (the answer a run on them alone gives)."""
    sums, checks = ipc_thread_counts()
    if checks == sums:
        return call()
    before = ipctk.get_num_threads()
    ipctk.set_num_threads(checks)
    try:
        answer = call()
    finally:
        ipctk.set_num_threads(before)
    if free is None or free(answer):
        return answer
    return call()
