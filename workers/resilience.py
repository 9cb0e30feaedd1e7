"""What keeps a worker alive and bounded: transient database errors retried with jittered
backoff, a hard time limit on a job, a memory cap on a process. No database calls of its own."""

from __future__ import annotations

import logging
import os
import random
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout

from service.store.db import error_text

__all__ = ["Backoff", "JobTimeout", "WorkerStopping", "attempt", "is_transient", "limit_memory", "lower_priority",
           "retrying",
           "time_limit"]

log = logging.getLogger("knitshell.worker")
T = TypeVar("T")


def is_transient(exc: BaseException) -> bool:
    """A database error that waiting can cure: lost or refused connections, locks, pool timeouts."""
    if isinstance(exc, OperationalError | InterfaceError | PoolTimeout):
        return True
    return isinstance(exc, DBAPIError) and bool(exc.connection_invalidated)


class Backoff:
    """Jittered exponential waits: 0.2 s doubling to ``cap`` s, each x U(0.5, 1.5)."""

    def __init__(self, first: float = 0.2, cap: float = 10.0) -> None:
        self.first, self.cap, self.failures = first, cap, 0

    def next(self) -> float:
        wait = min(self.cap, self.first * 2 ** self.failures) * random.uniform(0.5, 1.5)
        self.failures += 1
        return wait

    def reset(self) -> None:
        self.failures = 0


def retrying(fn: Callable[[], T], stop: threading.Event, what: str) -> T | None:
    """``fn()``, retried while it fails with a transient database error; None once stopped (the
    first try runs even when already stopping: a computed result is still stored)."""
    backoff = Backoff()
    while True:
        ok, value = attempt(fn, stop, backoff, what)
        if ok or stop.is_set():
            return value


def attempt(fn: Callable[[], T], stop: threading.Event, backoff: Backoff, what: str) -> tuple[bool, T | None]:
    """One try of ``fn()``: (True, its value), or (False, None) after a transient database error
    and a jittered wait (the caller's loop goes round again)."""
    try:
        value = fn()
    except Exception as exc:
        if not is_transient(exc):
            raise
        wait = backoff.next()
        log.warning("%s: database unavailable (%s); retrying in %.1f s", what,
                    error_text(exc), wait)
        stop.wait(wait)
        return False, None
    backoff.reset()
    return True, value


class JobTimeout(BaseException):  # noqa: N818 - named for what happened
    """A job ran past ``job_timeout_seconds``. A BaseException, like KeyboardInterrupt: the engine's
    own ``except Exception`` (a solve never raises) must not swallow it."""


class WorkerStopping(BaseException):  # noqa: N818 - named for what happens
    """A second stop signal while a job runs: the job is given back to the queue (its attempt not counted) and
    the worker exits now. A BaseException, so that no ``except Exception`` stores it as the job's failure."""


@contextmanager
def time_limit(seconds: float | None, what: str = "job",
               setting: str = "KNITSHELL_JOB_TIMEOUT_SECONDS") -> Iterator[None]:
    """Raise JobTimeout in this (main) thread once ``seconds`` have passed (a real-time interval
    timer; the engine returns to Python between its compiled chunks, so the signal lands within
    milliseconds). No limit off the main thread or when ``seconds`` is None."""
    if not seconds or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(_signum: int, _frame: object) -> None:
        raise JobTimeout(f"the {what} ran past its time limit of {seconds:g} s ({setting})")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def lower_priority(niceness: int) -> None:
    """Run this process ``niceness`` steps below the one that started it (os.nice): the API beside the workers
    on one host answers first, the workers compute with the CPU left over. A host that refuses (a container
    without the right) leaves the priority as it is."""
    if niceness > 0:
        try:
            os.nice(niceness)
        except OSError:
            pass


def limit_memory(megabytes: int | None) -> None:
    """Cap this process' address space (RLIMIT_AS): a job that needs more fails with MemoryError,
    stored as its error, instead of swapping the host."""
    if megabytes:
        import resource

        cap = megabytes * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
