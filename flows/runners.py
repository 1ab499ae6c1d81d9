"""The Prefect task runner of a flow, from ``task_runner`` in the config (threads by default, Dask for a cluster)."""

from typing import Any


def make_task_runner(cfg: dict) -> Any:
    """``threads``: Prefect's ThreadPoolTaskRunner(max_workers); ``dask``: prefect-dask's DaskTaskRunner.

    Dask workers are separate processes: give them a Prefect server to talk to (``prefect server
    start`` and ``PREFECT_API_URL``), otherwise each starts its own temporary one.
    """
    name = cfg["name"]
    if name == "threads":
        from prefect.task_runners import ThreadPoolTaskRunner

        return ThreadPoolTaskRunner(max_workers=cfg["max_workers"])
    if name == "dask":
        try:
            from prefect_dask import DaskTaskRunner
        except ImportError as error:
            raise ImportError("task_runner.name=dask needs prefect-dask: pip install -e '.[dask]'") from error
        if cfg.get("address"):
            return DaskTaskRunner(address=cfg["address"])
        return DaskTaskRunner(cluster_kwargs={"n_workers": cfg["n_workers"], "threads_per_worker": 1})
    raise ValueError(f"task_runner.name must be 'threads' or 'dask', got {name!r}")
