"""Ctrl-C and SIGTERM as one interrupt that no solver or worker can swallow.

:func:`install` (called by the ``twolink`` entry point) routes SIGINT and SIGTERM to one
handler that records the signal and raises ``KeyboardInterrupt``. Native solvers (CasADi with
IPOPT, OSQP) may catch that exception inside their callbacks and return a "stopped" status
instead, so every solve is followed by :func:`check`, which raises ``KeyboardInterrupt`` again
while a signal is pending. :func:`received` tells the entry point which signal stopped the run
(exit 130 for SIGINT, 143 for SIGTERM), and :func:`deferred` holds both signals back while a
run folder's files are swapped into place, so that the swap is never cut in half.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType

HANDLED = (signal.SIGINT, signal.SIGTERM)
_received: int | None = None
_raising = True
_previous_hook = sys.unraisablehook


def _handler(signum: int, _frame: FrameType | None) -> None:
    global _received
    if _received is None or _raising:  # the first signal decides the exit code
        _received = signum
    if _raising:
        raise KeyboardInterrupt


def _unraisable(unraisable: sys.UnraisableHookArgs) -> None:
    """Drop the ``KeyboardInterrupt`` of a signal that landed where it cannot be raised.

    A handler that runs inside a weakref callback or a ``__del__`` (an import's module-lock
    callback, say) has its exception printed as "Exception ignored" and lost. The signal is
    recorded all the same, and :func:`check` raises it again where it can be.
    """
    if isinstance(unraisable.exc_value, KeyboardInterrupt) and _received is not None:
        return
    _previous_hook(unraisable)


def install() -> None:
    """Route SIGINT and SIGTERM to the interrupt handler (main thread only; else a no-op)."""
    global _received
    _received = None
    if threading.current_thread() is not threading.main_thread():
        return
    global _previous_hook
    if sys.unraisablehook is not _unraisable:
        _previous_hook = sys.unraisablehook
        sys.unraisablehook = _unraisable
    for sig in HANDLED:
        signal.signal(sig, _handler)


@contextlib.contextmanager
def recorded_only() -> Iterator[None]:
    """For the block, a signal is recorded but raises nothing (the command's last line)."""
    global _raising
    _raising = False
    try:
        yield
    finally:
        _raising = True


def received() -> int | None:
    """The signal that interrupted the run (``signal.SIGINT`` or ``signal.SIGTERM``), or None."""
    return _received


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a signal arrived; call after every native solve.

    Raises:
        KeyboardInterrupt: while a SIGINT or SIGTERM is pending.
    """
    if _received is not None:
        raise KeyboardInterrupt


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back for the block; one that arrived meanwhile is raised after.

    Blocking them in this thread (``pthread_sigmask``) is not enough: a process-directed signal
    goes to any thread that does not block it (OpenBLAS starts some with numpy), and Python
    then runs the handler in the main thread all the same. So for the block the handlers only
    record, and the first signal recorded is raised again once the old handlers are back. The
    mask still matters to threads started in the block, which inherit it (the viewer's).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []

    def hold(signum: int, _frame: FrameType | None) -> None:
        caught.append(signum)

    old_handlers = {sig: signal.signal(sig, hold) for sig in HANDLED}
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, HANDLED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        for sig, handler in old_handlers.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        if caught:
            signal.raise_signal(caught[0])
