"""Part of a vector environment's rooms in a worker process, so both cores step rooms.

A :class:`Shard` holds a vector environment of its own in one spawned worker (a process
pool of one, which keeps it between calls) and runs its methods there, one call at a
time, while the caller steps its own rooms. The worker exits when the process that
started it dies, however it dies (the campaigns' pool workers' watch).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor
from importlib import import_module
from typing import Any

from services.trials.executors import worker_init

_env: Any = None  # the worker's vector environment


def _open(cls_ref: str, num_envs: int, kwargs: dict) -> None:
    global _env
    module, name = cls_ref.split(":")
    _env = getattr(import_module(module), name)(num_envs=num_envs, **kwargs)


def _call(method: str, args: tuple, kwargs: dict) -> Any:
    return getattr(_env, method)(*args, **kwargs)


class Shard:
    """``num_envs`` rooms of the vector environment class ``cls`` in a worker."""

    def __init__(self, cls: type, num_envs: int, kwargs: dict) -> None:
        self.num_envs = num_envs
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=worker_init, initargs=(os.getpid(),))
        try:
            self._pool.submit(_open, f"{cls.__module__}:{cls.__qualname__}", num_envs,
                              kwargs).result()
        except BaseException:
            self._pool.shutdown(wait=True, cancel_futures=True)
            raise

    def submit(self, method: str, *args: Any, **kwargs: Any) -> Future:
        """Call the worker's environment's ``method``; its result (or error) comes later."""
        return self._pool.submit(_call, method, args, kwargs)

    def close(self) -> None:
        """Close the worker's environment and let the worker exit."""
        try:
            self.submit("close").result()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
