"""Where the runs execute: `local` (a thread per parallel run on this machine; each run is its own
process tree) or `dask` (a Dask distributed cluster; one run per worker process at a time).

Both give `submit(fn, *args) -> future` and `as_completed(futures)` yielding finished futures whose
`.result()` is the run's record. Ray is not supported (docs/architecture.md §9 says why).
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from ellipsoid_map.errors import ConfigError

EXECUTORS = ("local", "ray", "dask")


class LocalExecutor:
    def __init__(self, workers: int) -> None:
        self._pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="run")

    def submit(self, fn: Callable[..., Any], *args: Any) -> cf.Future:
        return self._pool.submit(fn, *args)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        return cf.as_completed(list(futures))

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A Dask client: to the scheduler at `address`, or to a LocalCluster of `workers` processes.

    Each worker runs one task at a time (a run already uses the node's cores), so `--workers`
    on a cluster is set by how many workers each node's `dask worker` starts (`--nworkers`).
    """

    def __init__(self, workers: int, address: str | None = None) -> None:
        from distributed import Client, LocalCluster

        self._cluster = None
        if address is None:
            self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(address, timeout="20s")
            except OSError as exc:
                raise ConfigError(f"--scheduler {address}: cannot connect ({exc})") from None

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        # pure=False: a retry of the same run must execute again, not reuse the cached failure
        return self._client.submit(fn, *args, pure=False, retries=0)

    def as_completed(self, futures: Iterable[Any]) -> Iterator[Any]:
        from distributed import as_completed

        return iter(as_completed(list(futures)))

    def close(self) -> None:
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(name: str, workers: int, scheduler: str | None = None) -> LocalExecutor | DaskExecutor:
    if name not in EXECUTORS:
        raise ConfigError(f"--executor {name!r}: expected one of {', '.join(EXECUTORS)}")
    if workers < 1:
        raise ConfigError(f"--workers {workers}: need at least 1")
    if name == "ray":
        raise ConfigError("--executor ray: not supported; use --executor dask (docs/architecture.md §9)")
    if name == "local":
        if scheduler is not None:
            raise ConfigError("--scheduler needs --executor dask")
        return LocalExecutor(workers)
    return DaskExecutor(workers, scheduler)
