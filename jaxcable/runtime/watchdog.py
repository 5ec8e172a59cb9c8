"""The last line of defence against a silent hang: a computation that makes no progress ends the process.

An XLA:CPU program that deadlocks (every thread waiting, 0 % CPU: `jaxcable.solvers.sequential` removes
the one cause found) would otherwise wait forever.  `stall_guard` watches the process's CPU time (all
threads) from a daemon thread: while it advances, or while `heartbeat` is called, the work is alive, however
long it takes (a compile, a large sweep).  When the process has used less than 1 % of one core for
``JAXCABLE_STALL_S`` seconds (default 600; ``0`` switches the guard off) it prints one line on stderr,
naming what stalled and how to report it, and leaves with exit code 3 (``os._exit``: a deadlocked XLA
runtime cannot be unwound).  The ``jaxcable`` command runs every command inside it, except a Monte Carlo
study on Dask workers, whose process waits idle on other processes by design.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time

__all__ = ["stall_guard", "heartbeat", "stall_seconds", "STALL_EXIT_CODE", "STALL_ENV"]

STALL_ENV = "JAXCABLE_STALL_S"
STALL_EXIT_CODE = 3
_IDLE_FRACTION = 0.01  # of one core, over the whole window
_BEAT = {"at": 0.0}


def stall_seconds() -> float:
    """``$JAXCABLE_STALL_S`` (default 600 s; 0 or less: no guard); ValueError naming it otherwise."""
    raw = os.environ.get(STALL_ENV, "600")
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"{STALL_ENV}={raw!r} is invalid: give a number of seconds (0 switches it off)") from None


def heartbeat() -> None:
    """Progress that uses no CPU here (a chunk that came back): the guard's window starts again."""
    _BEAT["at"] = time.monotonic()


@contextlib.contextmanager
def stall_guard(what: str):
    """Run the block under the guard (module docstring); ``what`` names it in the line a stall prints."""
    limit = stall_seconds()
    if limit <= 0:
        yield
        return
    done = threading.Event()

    def watch():
        start, cpu = time.monotonic(), time.process_time()
        while not done.wait(min(limit / 10.0, 5.0)):
            now, used = time.monotonic(), time.process_time()
            if used - cpu > _IDLE_FRACTION * (now - start) or _BEAT["at"] > start:
                start, cpu = now, used  # alive: a new window
            elif now - start >= limit:
                line = (f"jaxcable: error: {what} made no progress for {now - start:.0f} s (the process idle at "
                        f"{100 * (used - cpu) / max(now - start, 1e-9):.1f} % CPU): a deadlock in the XLA:CPU "
                        f"runtime, stopped after {STALL_ENV}={limit:g} s; please report it with the command and "
                        "`jaxcable --version`\n")
                with contextlib.suppress(OSError):
                    os.write(2, line.encode())
                os._exit(STALL_EXIT_CODE)

    thread = threading.Thread(target=watch, name="jaxcable-stall-guard", daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join()
