"""The distributed engine: a `dask.distributed` Client for the work that splits into
independent tasks — sweep points (`sweep`), chunks of simulated trajectories (`simcheck`)
and the trial values of a parallel bisection (`analysis.bisection`).

`engine` yields the Client given, one connected to a scheduler address (an error within
CONNECT_SECONDS when none answers, not a hang), or a LocalCluster of single-threaded
workers, one per core. The workers are non-daemonic: the solver runs in a child process of
its worker. Workers start by spawning, so a script that starts a local cluster runs under
`if __name__ == "__main__":`."""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import threading

from .errors import ContactSOSError

__all__ = ["engine", "optional", "completed", "workers_of", "tune_worker", "CONNECT_SECONDS"]

CONNECT_SECONDS = 5          # a scheduler that does not answer by then is unreachable
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3          # glibc's mallopt parameters
ADDRESS = re.compile(r"((tcp|tls|ws|wss|ucx)://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}")
_tuned = False


@contextlib.contextmanager
def engine(client=None, scheduler: str | None = None, workers: int | None = None):
    """A dask.distributed Client (module docstring). `client` may itself be an address."""
    import dask
    from distributed import Client, LocalCluster
    if isinstance(client, str):
        client, scheduler = None, client
    if scheduler is not None and not (isinstance(scheduler, str)
                                      and ADDRESS.fullmatch(scheduler.strip())):
        raise ContactSOSError(f"a scheduler address such as tcp://HOST:8786, got "
                              f"{scheduler!r}")
    if client is not None:
        yield client
        return
    if scheduler:
        with _connected(Client, scheduler) as remote:
            yield remote
        return
    if workers is not None and not (isinstance(workers, int) and workers >= 1):
        raise ContactSOSError(f"workers must be an integer ≥ 1, got {workers!r}")
    n = workers or os.cpu_count() or 1
    with dask.config.set({"distributed.worker.daemon": False}), \
            LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                         dashboard_address=":0") as cluster, Client(cluster) as local:
        yield local


def optional(client):
    """`engine(client)` when a client (or an address) is given, else a context that yields
    None: for the calls that run here unless they are handed a cluster."""
    return contextlib.nullcontext(None) if client is None else engine(client)


def _connected(Client, address):
    """A Client of the scheduler at `address`, or a ContactSOSError within about
    CONNECT_SECONDS: the connection runs in a thread that is abandoned when the address
    accepts but never answers (a port that is not a Dask scheduler)."""
    box: dict = {}

    def connect():
        try:
            box["client"] = Client(address, timeout=CONNECT_SECONDS)
        except Exception as exc:      # reported below, with the address
            box["error"] = exc
    thread = threading.Thread(target=connect, daemon=True)
    thread.start()
    thread.join(CONNECT_SECONDS + 2)
    if "client" not in box:
        why = box.get("error")
        detail = f"{type(why).__name__}: {why}" if why is not None else "no answer"
        raise ContactSOSError(f"scheduler {address}: no Dask scheduler answered within "
                              f"{CONNECT_SECONDS} s ({detail})")
    return box["client"]


def workers_of(client) -> int:
    """How many workers the client's cluster has, waiting up to CONNECT_SECONDS for the
    first; a ContactSOSError for something that is not a Client, or a cluster without any
    (tasks would wait forever)."""
    if not callable(getattr(client, "scheduler_info", None)):
        raise ContactSOSError(f"client must be a dask.distributed Client or a scheduler "
                              f"address, got {type(client).__name__}")
    if not client.scheduler_info().get("workers"):
        try:
            client.wait_for_workers(1, timeout=CONNECT_SECONDS)
        except (TimeoutError, OSError):
            raise ContactSOSError(f"the Dask cluster has no workers (waited "
                                  f"{CONNECT_SECONDS} s): start some, e.g. `dask worker "
                                  "ADDRESS`") from None
    return len(client.scheduler_info()["workers"])


def completed(futures):
    """The futures' results as they finish; every future not yet finished is cancelled
    however the loop ends (Ctrl-C, an error, a caller that stops early)."""
    from distributed import as_completed
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        for future in futures:
            if not future.done():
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

