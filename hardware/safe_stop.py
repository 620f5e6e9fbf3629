"""The safe stop on any ending: SIGTERM, SIGHUP, SIGINT, interpreter exit.

While a plant is open its `close()` (hold, then torque off, each confirmed by read-back) must run
however the process ends: `timeout`, a systemd stop or a closed SSH session send SIGTERM / SIGHUP,
whose default action kills Python without running any `finally`. The first open plant installs a
handler for each signal (the previous handlers are kept and put back when the last plant closes);
`atexit` is the second line for a normal exit or an uncaught exception.
"""

from __future__ import annotations

import atexit
import signal
import sys
import threading
import weakref
from typing import Any, Protocol

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)


class Stoppable(Protocol):
    stopping: bool

    def close(self) -> None: ...

    def stop_summary(self) -> str: ...


_open: weakref.WeakSet[Any] = weakref.WeakSet()
_previous: dict[int, Any] = {}
_atexit_registered = False


def register(plant: Stoppable) -> None:
    """Guard `plant` until `release(plant)`: a stop signal or the interpreter's exit closes it."""
    global _atexit_registered
    if not _atexit_registered:
        atexit.register(close_all)
        _atexit_registered = True
    if not _open and not _previous and threading.current_thread() is threading.main_thread():
        # signal handlers can only be installed from the main thread; elsewhere atexit alone guards
        for signum in STOP_SIGNALS:
            _previous[signum] = signal.signal(signum, _on_signal)
    _open.add(plant)


def release(plant: Stoppable) -> None:
    """Stop guarding `plant`; when no plant is left open, the previous handlers come back."""
    _open.discard(plant)
    if not _open and _previous and threading.current_thread() is threading.main_thread():
        for signum, handler in _previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)
        _previous.clear()


def close_all() -> list[str]:
    """Close every open plant; one summary line each."""
    lines = []
    for plant in list(_open):
        if plant.stopping:
            continue
        plant.close()
        lines.append(plant.stop_summary())
    return lines


def _on_signal(signum: int, frame: Any) -> None:
    if any(p.stopping for p in list(_open)):
        return  # a stop is already under way in this process: let it finish
    name = signal.Signals(signum).name
    for line in close_all():
        print(f"bpm-control: {name}: {line}", file=sys.stderr, flush=True)
    raise SystemExit(128 + signum)
