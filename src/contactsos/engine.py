"""The distributed engine: a `dask.distributed` Client for the work that splits into
independent tasks — sweep points (`sweep`), chunks of simulated trajectories (`simcheck`)
and the trial values of a parallel bisection (`analysis.kary`).

`engine` yields the Client given, one connected to a scheduler address (an error within
CONNECT_SECONDS when none answers, not a hang), or a LocalCluster of single-threaded
workers, one per core. The workers are non-daemonic: the solver runs in a child process of
its worker. Workers start by spawning, so a script that starts a local cluster runs under
`if __name__ == "__main__":`."""

from __future__ import annotations

import contextlib
import ctypes
import os

from .errors import ContactSOSError

__all__ = ["engine", "completed", "tune_worker", "CONNECT_SECONDS"]

CONNECT_SECONDS = 5          # a scheduler that does not answer by then is unreachable
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3          # glibc's mallopt parameters
_tuned = False


@contextlib.contextmanager
def engine(client=None, scheduler: str | None = None, workers: int | None = None):
    """A dask.distributed Client (module docstring). `client` may itself be an address."""
    import dask
    from distributed import Client, LocalCluster
    if isinstance(client, str):
        client, scheduler = None, client
    if client is not None:
        yield client
        return
    if scheduler:
        try:
            remote = Client(scheduler, timeout=CONNECT_SECONDS)
        except (OSError, TimeoutError) as exc:
            raise ContactSOSError(f"scheduler {scheduler}: no Dask scheduler answered "
                                  f"within {CONNECT_SECONDS} s ({exc})") from None
        with remote:
            yield remote
        return
    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.worker.daemon": False}), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                         dashboard_address=":0") as cluster, Client(cluster) as local:
        yield local


def completed(futures):
    """The futures' results as they finish; every future not yet finished is cancelled
    however the loop ends (Ctrl-C, an error, a caller that stops early)."""
    from distributed import as_completed
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        for future in futures:
            future.cancel()


def tune_worker() -> None:
    """Called by every task at its start, once per process: a Dask nanny starts its workers
    with MALLOC_TRIM_THRESHOLD_=65536, which also freezes glibc's mmap threshold at
    128 KiB, so that every numpy array of the sampled checks is a fresh mmap whose pages
    fault in — a program's trial took 10 s on a worker against 6 s in a plain process
    (docs/benchmarks.md, 2026-12-18). Heap allocation up to 32 MiB, trimmed past
    256 MiB, gives the plain process's speed back."""
    global _tuned
    if _tuned or "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return
    _tuned = True
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:              # not glibc: nothing to undo
        return
    libc.mallopt(M_MMAP_THRESHOLD, 32 << 20)
    libc.mallopt(M_TRIM_THRESHOLD, 256 << 20)

