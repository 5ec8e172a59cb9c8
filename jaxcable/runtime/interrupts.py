"""Interrupts that never crash the process and never leave a file behind.

`handle_interrupts` (the ``jaxcable`` command runs inside it) replaces Python's SIGINT and SIGTERM
handling.  Python's default SIGINT handler raises ``KeyboardInterrupt`` wherever the main thread is.
During an XLA compilation (seconds, for every new program) that is inside JAX's
``backend.compile_and_load``: the C++ compiler checks for pending signals, runs the handler and lets the
exception out mid-compile, with XLA's compiler threads still at work.  Measured with
``jaxcable sweep sweeps/tension_sweep.toml`` interrupted 6, 7, 8 and 9 s in (no compilation cache):
a 70-240 line traceback every time, then exit 0 (the interrupt swallowed), -2, and twice a
segmentation fault (-11) during the interpreter's teardown, the traceback ending in
``compile_and_load``.  Instead, the handler here

1. runs the registered clean-ups (`on_exit`: the temporaries of files being written),
2. prints one line ``jaxcable: interrupted`` on stderr, and
3. leaves with ``os._exit(128 + signal)`` (130 for SIGINT, 143 for SIGTERM), unwinding nothing and
   skipping the teardown, so XLA's threads never see a half-destroyed interpreter.

Inside `deferred` (the renames that publish a set of finished files) a signal is only recorded, and
acted on when the block ends, so a set of outputs is either all there or not at all.  A signal that
was ignored when the process started (``SIG_IGN``: a background job of a script) stays ignored.
"""

from __future__ import annotations

import contextlib
import os
import signal

__all__ = ["handle_interrupts", "deferred", "on_exit", "interrupt_exit_code"]

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_CLEANUPS: list = []
_STATE = {"depth": 0, "pending": None}


def on_exit(cleanup) -> None:
    """Run ``cleanup()`` (no arguments, must not raise) before an interrupted process leaves."""
    _CLEANUPS.append(cleanup)


def interrupt_exit_code(signum: int) -> int:
    """The exit code of a process stopped by ``signum``: 128 + its number, as shells report it."""
    return 128 + int(signum)


def _leave(signum: int) -> None:
    for cleanup in _CLEANUPS:
        with contextlib.suppress(Exception):
            cleanup()
    with contextlib.suppress(OSError):
        os.write(2, b"jaxcable: interrupted\n")
    os._exit(interrupt_exit_code(signum))


def _handler(signum, frame) -> None:
    if _STATE["depth"]:
        _STATE["pending"] = signum
        return
    _leave(signum)


@contextlib.contextmanager
def handle_interrupts():
    """SIGINT and SIGTERM end the process cleanly (see the module docstring) while the block runs; the
    previous handlers come back afterwards.  Outside the main thread it does nothing."""
    try:
        previous = {s: signal.getsignal(s) for s in _SIGNALS}
        for s, handler in previous.items():
            if handler is not signal.SIG_IGN:
                signal.signal(s, _handler)
    except ValueError:  # not the main thread: signals cannot be handled here
        yield
        return
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextlib.contextmanager
def deferred():
    """A signal that arrives inside the block is acted on when the block ends."""
    _STATE["depth"] += 1
    try:
        yield
    finally:
        _STATE["depth"] -= 1
        if not _STATE["depth"] and _STATE["pending"] is not None:
            signum, _STATE["pending"] = _STATE["pending"], None
            if signal.getsignal(signum) is _handler:
                _leave(signum)
            signal.raise_signal(signum)
