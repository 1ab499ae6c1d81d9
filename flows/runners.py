"""The Prefect task runner of a flow, from ``task_runner`` in the config (worker processes, threads, or Dask for a cluster).

The stages are Python-bound between their native kernels, so threads share one core (the GIL):
``processes`` runs the stages of different examples in worker processes, one per core. Each worker
caps its native thread pools (torch, OpenMP, BLAS) at ``threads_per_worker``, so two workers on two
cores do not oversubscribe them, and sends MeshOn's log records (``meshon.*``) to this process, where
they reach the same handlers (console and Hydra's log file) as the flow's own; Prefect's own records
take Prefect's way. A task whose cache key an earlier task of the flow is still computing waits for
it in the flow's process, not in a worker, and then reads its result from the cache: two stage chains
that reach the same pose (MeshOn's keys hold what a stage starts from) compute what follows once,
while the other worker runs something else.
"""

import concurrent.futures
import contextvars
import functools
import inspect
import logging
import logging.handlers
import multiprocessing
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from typing import Any

import prefect
from prefect.logging.handlers import APILogHandler
from prefect.settings import get_current_settings
from prefect.task_runners import ProcessPoolTaskRunner, TaskRunner

WAITING_THREADS = 4096  # at most this many submitted tasks wait for their upstream results at once
LIBRARY_LOGGER = "meshon"  # the loggers whose records the workers send to the flow's process (meshon.*)
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")  # read when a library loads
# What LoggingProcessPoolTaskRunner relies on of Prefect's ProcessPoolTaskRunner beyond its public API (as of
# Prefect 3.9): methods it overrides or wraps (with their parameters, self left out) and attributes it reads or sets.
# An upgrade of Prefect that changes them must fail loudly, not leave an override that nothing calls.
PREFECT_METHODS = {
    "_resolve_futures_and_submit": ("task", "task_run_id", "parameters", "wait_for", "dependencies", "context", "env"),
    "_forward_subprocess_messages": (),
}
PREFECT_ATTRIBUTES = ("_max_workers", "_resolver_executor", "_initializer", "_initargs")


def prefect_internals_changed(runner_class: type = ProcessPoolTaskRunner) -> list[str]:
    """What of :data:`PREFECT_METHODS` and :data:`PREFECT_ATTRIBUTES` ``runner_class`` no longer has as expected
    (empty: all of it)."""
    problems = []
    for name, expected in PREFECT_METHODS.items():
        method = getattr(runner_class, name, None)
        if not callable(method):
            problems.append(f"no method {name}")
            continue
        parameters = tuple(inspect.signature(method).parameters)[1:]
        if parameters != expected:
            problems.append(f"{name}{parameters} instead of {name}{expected}")
    runner = runner_class(max_workers=1)
    problems.extend(f"no attribute {name}" for name in PREFECT_ATTRIBUTES if not hasattr(runner, name))
    return problems


@functools.cache
def _check_prefect_internals() -> None:
    problems = prefect_internals_changed()
    if problems:
        raise RuntimeError(f"task_runner.name=processes: flows/runners.py relies on internals of Prefect's "
                           f"ProcessPoolTaskRunner that Prefect {prefect.__version__} changed ({'; '.join(problems)}); "
                           "update LoggingProcessPoolTaskRunner, or use task_runner.name=threads or dask")


def _initialize_worker(records: Any, level: int, threads: int) -> None:
    """In each worker process, before it runs a task: native threads capped, MeshOn's log records to ``records``."""
    if threads > 0:
        for name in THREAD_VARIABLES:
            os.environ[name] = str(threads)
        import torch

        from meshon.contact.threads import limit_ipc_threads

        torch.set_num_threads(threads)
        limit_ipc_threads(threads)  # ipctk's TBB reads no variable: its order-free checks would take every core
    # on MeshOn's own logger: Prefect configures the root logger again when a worker sets up a task run
    library = logging.getLogger(LIBRARY_LOGGER)
    library.addHandler(logging.handlers.QueueHandler(records))
    library.setLevel(level)
    library.propagate = False  # printed and written once, by the flow's process


class _ToLoggers:
    """A QueueListener handler: each record goes to the handlers its logger has here (console, Hydra's log file), as if
    it had been logged here, except Prefect's API handlers: the worker has sent it to the API already."""

    level = logging.NOTSET

    def handle(self, record: logging.LogRecord) -> None:
        logger: logging.Logger | None = logging.getLogger(record.name)
        if logger is None or not logger.isEnabledFor(record.levelno):
            return
        while logger is not None:
            for handler in logger.handlers:
                if not isinstance(handler, APILogHandler) and record.levelno >= handler.level:
                    handler.handle(record)
            logger = logger.parent if logger.propagate else None


class LoggingProcessPoolTaskRunner(ProcessPoolTaskRunner):
    """Prefect's ProcessPoolTaskRunner whose workers cap their native threads and log through this process."""

    records: Any = None  # the workers' log records, while the runner runs (a queue cannot be pickled)
    listener: logging.handlers.QueueListener | None = None
    in_worker = False  # a copy unpickled in a worker process (see __enter__)
    exported: dict[str, str | None] = {}  # noqa: RUF012 - replaced, never mutated: environment values before __enter__

    def __init__(self, max_workers: int | None = None, threads_per_worker: int = 0) -> None:
        _check_prefect_internals()
        super().__init__(max_workers=max_workers)
        self.threads_per_worker = threads_per_worker
        self.computing: dict[str, concurrent.futures.Future] = {}  # cache key -> done when its latest task ends
        self.computing_lock = threading.Lock()

    def duplicate(self) -> "LoggingProcessPoolTaskRunner":  # a flow run gets a copy of the flow's runner
        copy = type(self)(max_workers=self._max_workers, threads_per_worker=self.threads_per_worker)
        copy.in_worker = self.in_worker
        return copy

    def __enter__(self) -> "LoggingProcessPoolTaskRunner":
        if self.in_worker:
            # Prefect enters a copy of the flow's runner around every task a worker runs (for tasks the task would
            # submit; MeshOn's submit none): no pools, queues or threads of its own (they cost 0.3 s a task)
            TaskRunner.__enter__(self)
            return self
        # the flow's Prefect settings (its API server, the store's result folder) are context-local: export them
        # while the runner runs, for its worker processes (else each boots a temporary server of its own)
        settings = get_current_settings().to_environment_variables(exclude_unset=True)
        self.exported = {k: os.environ.get(k) for k in settings}
        os.environ.update(settings)
        self.context = contextvars.copy_context()  # the flow's settings, for the forwarding thread
        self.records = multiprocessing.get_context("spawn").Queue()  # spawn: the runner's own start method
        self.listener = logging.handlers.QueueListener(self.records, _ToLoggers())
        self.listener.start()
        self._initializer = _initialize_worker
        self._initargs = (self.records, logging.getLogger().getEffectiveLevel(), self.threads_per_worker)
        super().__enter__()
        # Prefect waits for a task's upstream results in a pool of max_workers threads before it hands the task to a
        # worker: a stage chain's waiting tasks would fill that pool and keep ready stages of other chains (and so a
        # worker) idle. One waiting thread per pending task (threads start on demand).
        assert self._resolver_executor is not None
        self._resolver_executor.shutdown()
        self._resolver_executor = ThreadPoolExecutor(max_workers=WAITING_THREADS, thread_name_prefix="meshon-upstream")
        return self

    def _resolve_futures_and_submit(self, task: Any, task_run_id: Any, parameters: dict[str, Any], wait_for: Any,
                                    dependencies: Any, context: dict[str, Any], env: dict[str, str]) -> Any:
        # Prefect's, in a waiting thread of the flow's process: a task whose cache key an earlier one is computing
        # waits here for it (then finds its result cached), so that no worker idles on the store's lock of the key
        key = self._cache_key(task, parameters)
        done: concurrent.futures.Future = concurrent.futures.Future()
        earlier = None
        if key is not None:
            with self.computing_lock:
                earlier, self.computing[key] = self.computing.get(key), done
        if earlier is not None:
            concurrent.futures.wait([earlier])
        try:
            future = super()._resolve_futures_and_submit(task, task_run_id, parameters, wait_for, dependencies,
                                                         context, env)
        except BaseException:
            done.set_result(None)
            raise
        future.add_done_callback(lambda _: done.set_result(None))
        return future

    @staticmethod
    def _cache_key(task: Any, parameters: dict[str, Any]) -> str | None:
        """The task's cache key from its resolved parameters (MeshOn's key functions read the task's name and its
        parameters only); None for a task without one, one told to refresh its cache, or a failed upstream."""
        from prefect.utilities.engine import resolve_inputs_sync

        if task.cache_key_fn is None or task.refresh_cache:
            return None
        try:
            resolved = resolve_inputs_sync(parameters, return_data=True, max_depth=-1)
        except Exception:  # noqa: BLE001 - a failed upstream: Prefect reports it when it resolves them itself
            return None
        return task.cache_key_fn(SimpleNamespace(task=task, parameters=resolved), resolved)

    def _forward_subprocess_messages(self) -> None:
        # Prefect's thread that sends the workers' events and logs to the API: a new thread starts from Prefect's
        # import-time settings (no API URL: it would boot a temporary server of its own), so run it in the flow's
        self.context.run(super()._forward_subprocess_messages)

    def __exit__(self, *exc: Any) -> None:
        if self.in_worker:
            TaskRunner.__exit__(self, *exc)
            return
        try:
            super().__exit__(*exc)
        finally:
            if self.listener is not None:
                self.listener.stop()
            self.records = self.listener = None
            for key, value in self.exported.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
            self.exported = {}

    def __getstate__(self) -> dict[str, Any]:  # a flow run's context carries its runner into the workers
        local = ("records", "listener", "_initargs", "exported", "context", "computing", "computing_lock")
        state = {k: v for k, v in self.__dict__.items() if k not in local}
        return {**state, "in_worker": True}


def make_task_runner(cfg: dict) -> Any:
    """``processes``: Prefect's ProcessPoolTaskRunner (``max_workers`` processes of ``threads_per_worker`` native threads);
    ``threads``: its ThreadPoolTaskRunner(max_workers); ``dask``: prefect-dask's DaskTaskRunner.

    Dask workers are separate processes: give them a Prefect server to talk to (``prefect server
    start`` and ``PREFECT_API_URL``), otherwise each starts its own temporary one.
    """
    name = cfg["name"]
    if name == "processes":
        return LoggingProcessPoolTaskRunner(max_workers=cfg["max_workers"], threads_per_worker=cfg["threads_per_worker"])
    if name == "threads":
        from prefect.task_runners import ThreadPoolTaskRunner

        if cfg["max_workers"] != 1:
            from meshon.contact.threads import limit_ipc_threads

            # stages side by side in one process share ipctk's one thread setting: one stage's order-free checks on
            # every core would run another's sums there too, whose last bits then vary
            limit_ipc_threads(1)
        return ThreadPoolTaskRunner(max_workers=cfg["max_workers"])
    if name == "dask":
        try:
            from prefect_dask import DaskTaskRunner
        except ImportError as error:
            raise ImportError("task_runner.name=dask needs prefect-dask: pip install -e '.[dask]'") from error
        if cfg.get("address"):
            return DaskTaskRunner(address=cfg["address"])
        return DaskTaskRunner(cluster_kwargs={"n_workers": cfg["n_workers"], "threads_per_worker": 1})
    raise ValueError(f"task_runner.name must be 'processes', 'threads' or 'dask', got {name!r}")
