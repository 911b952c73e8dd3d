"""Where a campaign's trials run: this process, a local spawn pool, or a Dask cluster.

Each is a :class:`concurrent.futures.Executor`, yielded with how many trials the
campaign keeps submitted at once (its window: trials are fed as others finish, so each
is journalled as it ends); the campaign submits the same jobs to any of them. Pool
workers exit when the campaign's process dies, however it dies. A Dask cluster
(``--cluster tcp://HOST:8786``) needs the ``cluster`` extra (``pip install -e
'.[cluster]'``); a worker lost mid-trial has its trial run again on another worker by
the scheduler, and as trials are deterministic the rerun gives the same result.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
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


PARENT_POLL_S = 0.5


def _watch_parent(parent_pid: int) -> None:
    """Exit this worker once the process that started it is gone (SIGKILL included:
    nothing else would tell a pool worker, and it would run on forever)."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def worker_init(parent_pid: int) -> None:
    """Pool workers ignore SIGINT (Ctrl-C reaches the whole process group, and the
    submitting process alone decides: it stops the pool and says what was kept), and
    exit when the submitting process dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="zencomp-parent-watch").start()


@contextmanager
def local_pool(workers: int) -> Iterator[tuple[Executor, int]]:
    """``workers`` spawn-started processes (Zenoh and PyBullet do not survive fork),
    fed two trials each; one worker is this process, fed one trial at a time."""
    if workers <= 1:
        yield InProcess(), 1
        return
    # no max_tasks_per_child: on Python 3.11 a pool whose worker retires that way can hang
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=worker_init, initargs=(os.getpid(),))
    try:
        yield pool, 2 * workers
    finally:  # on Ctrl-C too: queued trials are dropped, running ones end, workers exit
        pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def dask_cluster(address: str) -> Iterator[tuple[Executor, int]]:
    """An executor on the Dask scheduler at ``address`` (its dashboard is logged), fed
    two trials per worker thread it has when the campaign starts."""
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
        info = client.scheduler_info().get("workers", {})
        threads = sum(int(w.get("nthreads", 1)) for w in info.values())
        log.info("Dask scheduler %s, %d worker(s); dashboard %s", address, len(info),
                 client.dashboard_link)
        yield client.get_executor(pure=False), max(4, 2 * threads)
    finally:
        client.close()


def executor(workers: int, cluster: str = "") -> Any:
    """The campaign's executor: a Dask cluster if ``cluster`` names one, else local."""
    return dask_cluster(cluster) if cluster else local_pool(workers)
