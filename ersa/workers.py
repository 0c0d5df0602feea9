"""Worker processes that never outlive the command that started them.

A pool's workers ignore Ctrl-C (it reaches the whole process group, and the main process
ends them), end at once on SIGTERM, and die with their parent even when it is killed
with SIGKILL and has no chance to end them: on Linux through ``prctl(PR_SET_PDEATHSIG)``,
elsewhere through a thread that watches the parent's process id. (The death signal
follows the thread that started the worker: pools are made and used by one thread, the
caller's, so it lives as long as the pool is needed.)
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor

_PR_SET_PDEATHSIG = 1  # linux/prctl.h

WORKERS_PER_CORE = 4
"""A pool has at most this many processes per core: more only cost memory and start-up."""


def check_workers(workers: int | None) -> None:
    """Refuse a number of worker processes below 1 or above :data:`WORKERS_PER_CORE` per
    core of this machine (``None``: the default)."""
    from ersa.errors import InputError

    limit = WORKERS_PER_CORE * (os.cpu_count() or 1)
    if workers is not None and not 1 <= workers <= limit:
        raise InputError(f"workers must be 1 to {limit} ({WORKERS_PER_CORE} per core), got "
                         f"{workers}", "workers")


def _die_with_parent(parent: int) -> None:
    """Make this process end when process ``parent`` does."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0:
                if os.getppid() != parent:  # the parent died before prctl took effect
                    os._exit(1)
                return
        except (OSError, AttributeError):  # no libc to call: watch instead
            pass

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="ersa-parent-watch", daemon=True).start()


def worker_init(parent: int) -> None:
    """Initializer of a pool worker whose parent is process ``parent``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the parent's handler is inherited
    _die_with_parent(parent)


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes set up by :func:`worker_init`."""
    return ProcessPoolExecutor(workers, initializer=worker_init, initargs=(os.getpid(),))


def stop_pool(pool: ProcessPoolExecutor, finished: bool) -> None:
    """Shut ``pool`` down; unless its work ``finished`` (an error or a signal), terminate its
    workers rather than wait for their tasks, so that none outlives the main process."""
    if finished:
        pool.shutdown()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())  # no public handle
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(5)
