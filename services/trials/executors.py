"""Where a campaign's trials run: this process, a local spawn pool, or a Dask cluster.

Each is a :class:`concurrent.futures.Executor`; the campaign submits the same jobs to
any of them. A Dask cluster (``--cluster tcp://HOST:8786``) needs the ``cluster``
extra (``pip install -e '.[cluster]'``); a worker lost mid-trial has its trial run
again on another worker by the scheduler, and as trials are deterministic the rerun
gives the same result.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any

from shared.config import ConfigError

log = logging.getLogger("zencomp.campaign")
CONNECT_TIMEOUT_S = 30.0


class InProcess(Executor):
    """Runs each job at once in this process (one worker: no pool to start)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # the job's own error, raised again by result()
            future.set_exception(exc)
        return future


def _ignore_ctrl_c() -> None:
    """Pool workers ignore SIGINT: Ctrl-C reaches the whole process group, and the
    submitting process alone decides (it stops the pool and says what was kept)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def local_pool(workers: int) -> Iterator[Executor]:
    """``workers`` spawn-started processes (Zenoh and PyBullet do not survive fork)."""
    if workers <= 1:
        yield InProcess()
        return
    # no max_tasks_per_child: on Python 3.11 a pool whose worker retires that way can hang
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_ignore_ctrl_c)
    try:
        yield pool
    finally:  # on Ctrl-C too: queued trials are dropped, running ones end, workers exit
        pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def dask_cluster(address: str) -> Iterator[Executor]:
    """An executor on the Dask scheduler at ``address`` (its dashboard is logged)."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise ConfigError("--cluster needs Dask: pip install -e '.[cluster]'") from exc
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except OSError as exc:
        raise ConfigError(f"--cluster {address}: no Dask scheduler answers there ({exc}); "
                          "start one (docker compose --profile cluster up -d) or fix the "
                          "address") from exc
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        log.info("Dask scheduler %s, %d worker(s); dashboard %s", address, workers,
                 client.dashboard_link)
        yield client.get_executor(pure=False)
    finally:
        client.close()


def executor(workers: int, cluster: str = "") -> Any:
    """The campaign's executor: a Dask cluster if ``cluster`` names one, else local."""
    return dask_cluster(cluster) if cluster else local_pool(workers)
