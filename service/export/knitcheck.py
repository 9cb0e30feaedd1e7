"""Run knitout programs on the independent interpreter (knitout-interpreter 0.1.8, CMU's rules on
a virtual V-bed) on a machine as wide as the profile; report errors and warnings.

Each program runs in its own child process (spawned, so a crash or a timeout cannot take the
caller down). Python 3.11's ``isinstance`` against runtime protocols recomputes the protocol's
attributes on every call and dominates the interpreter's time; the child caches that pure
function of the class (what Python 3.12 does itself), which changes nothing the interpreter
decides. The interpreter runs about 3,000 instructions a second even so: a full-size pavilion
section (2.9 million) takes about a quarter of an hour.
"""

from __future__ import annotations

import collections
import multiprocessing as mp
import os
import tempfile
import time
from collections.abc import Callable
from typing import Any

__all__ = ["CHECK_NICE", "INTERPRETER", "validate_programs"]

INTERPRETER = "knitout-interpreter 0.1.8 (virtual-knitting-machine 0.0.31, knit-graphs 0.1.4)"


CHECK_NICE = 10
"""The interpreter processes run this many steps below the process that asks for the check (os.nice): a check
is minutes to a quarter of an hour of CPU a section, and it goes after the API's requests and the workers'
designs on a host they share (a key flooding checked exports cannot slow the others' requests)."""


def _init() -> None:
    try:
        os.nice(CHECK_NICE)
    except OSError:  # a host that refuses leaves the priority as it is
        pass
    import functools
    import typing

    typing._get_protocol_attrs = functools.lru_cache(maxsize=None)(typing._get_protocol_attrs)  # type: ignore[attr-defined]


def _run(text: str, needle_count: int) -> dict[str, Any]:
    import warnings

    from knitout_interpreter.knitout_execution import Knitout_Executer
    from knitout_interpreter.knitout_execution_structures.Knitout_Knitting_Machine import (
        Knitout_Knitting_Machine,
        Knitout_Machine_Specification,
    )

    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "program.k")
        with open(path, "w") as fh:
            fh.write(text)
        machine: Knitout_Knitting_Machine = Knitout_Knitting_Machine(
            Knitout_Machine_Specification(needle_count=needle_count))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                executer = Knitout_Executer(path, machine)
            except Exception as exc:  # the interpreter's verdict, whatever its class
                return {"ok": False, "error": f"{type(exc).__name__}: {exc}".strip()[:2000],
                        "seconds": time.perf_counter() - start, "warnings": _summary(caught)}
    return {"ok": True, "error": None, "carriage_passes": int(executer.execution_time),
            "needles_used": [executer.left_most_position, executer.right_most_position],
            "seconds": time.perf_counter() - start, "warnings": _summary(caught)}


def _summary(caught: list[Any]) -> dict[str, Any]:
    counts = collections.Counter(w.category.__name__ for w in caught)
    return {"count": len(caught), "by_kind": dict(counts),
            "first": [" ".join(str(w.message).split())[:300] for w in caught[:5]]}


def validate_programs(programs: dict[str, str], needle_count: int, *, processes: int | None = None,
                      timeout: float | None = None,
                      progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """{"status", "interpreter", "needle_count", "programs": {name: result}}; status "passed" or
    "failed". ``progress(done, total)`` is called about once a second while the programs run; when
    it raises, the interpreter processes are killed at once and the exception goes on (a caller
    that nobody waits for any more stops the check). ``timeout`` bounds the whole check, s."""
    workers = max(1, min(len(programs), processes or os.cpu_count() or 1))
    results: dict[str, Any] = {}
    pool = mp.get_context("spawn").Pool(workers, initializer=_init)
    try:
        pending = {name: pool.apply_async(_run, (text, needle_count)) for name, text in programs.items()}
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            running = [r for r in pending.values() if not r.ready()]
            if progress is not None:
                progress(len(pending) - len(running), len(pending))
            if not running or (deadline is not None and time.monotonic() > deadline):
                break
            running[0].wait(1.0)
        for name, r in pending.items():
            if not r.ready():
                results[name] = {"ok": False, "error": f"the check ran past its limit of {timeout:g} s"}
                continue
            try:
                results[name] = r.get()
            except Exception as exc:  # the child died or could not run the program
                results[name] = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
    finally:
        pool.terminate()  # kills any interpreter still running (a stop, a timeout, an error)
        pool.join()
    ok = all(r["ok"] for r in results.values())
    return {"status": "passed" if ok else "failed", "interpreter": INTERPRETER, "needle_count": needle_count,
            "programs": results}
