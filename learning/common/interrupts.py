"""Stop requests for long work (training, campaigns): SIGINT / SIGTERM / SIGHUP become an
`Interrupted` exception, so that what finished is recorded and the process ends promptly.

Two ways to take them: `raise_at_once` (a coordinator waiting on workers: the exception comes out
of the wait) or at the next safe point (a training loop asks `requested()` between episodes and
checkpoints there, so that a resume repeats exactly what an unbroken run would do).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class Interrupted(Exception):
    """A stop signal arrived. `progress` says what was kept (set by whoever recorded it)."""

    def __init__(self, signum: int, progress: str = "") -> None:
        super().__init__(f"interrupted by {signal.Signals(signum).name}")
        self.signum, self.progress = signum, progress

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


_requested: list[int] = []  # the signals received while a context is active


def requested() -> int | None:
    """The stop signal received at a safe point's request (None: carry on)."""
    return _requested[0] if _requested else None


@contextmanager
def stop_requests(raise_at_once: bool) -> Iterator[None]:
    """Within the block, a stop signal raises Interrupted at once or is kept for `requested()`;
    a second signal while the first is being handled raises at once either way. The previous
    handlers come back after the block. Outside the main thread this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        first = not _requested
        _requested.append(signum)
        if raise_at_once or not first:
            raise Interrupted(signum)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
        _requested.clear()
