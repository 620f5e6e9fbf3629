"""Worker processes for campaigns and library builds: set-up, and a pool that ends promptly.

A stop (Interrupted, KeyboardInterrupt, any exception) cancels what has not started and ends the
workers at once: `ProcessPoolExecutor`'s own exit waits for every queued job, which on a campaign
is hours. Jobs in flight are lost and redone on resume; finished ones were recorded as they came.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

PR_SET_PDEATHSIG = 1  # prctl(2): the signal a process receives when its parent dies
WORKER_TORCH_THREADS = 1  # campaign workers run side by side, one core each
WORKER_JOIN_S = 2.0  # how long an ended worker may take to go


def worker_setup() -> None:
    """Process setup of a campaign worker (pool initializer, Ray task): torch and the BLAS libraries
    on one thread, the terminal's Ctrl-C left to the coordinator (which ends the workers itself), a
    SIGTERM ending the worker quietly, and on Linux the worker dies with the campaign process (a
    killed campaign leaves no workers behind)."""
    # Ctrl-C ignored first: importing torch takes a second (more on a busy machine), and a SIGINT
    # in that window raised KeyboardInterrupt in the worker and printed its traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # a forked worker inherits the command line's SIGTERM / SIGHUP handlers, which turn the
    # coordinator's terminate() into an exception and a traceback in the worker
    for stop in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(stop, signal.SIG_DFL)
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(WORKER_TORCH_THREADS)
    # one BLAS thread as under Ray (which sets OMP_NUM_THREADS=1): a sum's order, and so a run's
    # numbers, must not depend on which executor ran it
    threadpool_limits(limits=WORKER_TORCH_THREADS)
    _die_with_parent()


def _die_with_parent() -> None:
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before the request was in place
        os._exit(1)


def run_in_pool(
    job: Callable[..., Any], arguments: Iterable[tuple], finished: Callable[[Any], None], workers: int
) -> None:
    """`job(*args)` for every args in worker processes; `finished(result)` in this process as each
    completes. On any exception here (a stop signal included) pending jobs are cancelled and the
    workers ended before it propagates."""
    pool = ProcessPoolExecutor(max_workers=workers, initializer=worker_setup)
    try:
        pending = {pool.submit(job, *args) for args in arguments}
        while pending:
            complete, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in complete:
                finished(future.result())
    except BaseException:
        processes = list(
            (getattr(pool, "_processes", None) or {}).values()
        )  # the executor keeps no public handle
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(WORKER_JOIN_S)
        raise
    pool.shutdown(wait=True)
