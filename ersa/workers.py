"""Worker processes that never outlive the command that started them.

A pool's workers ignore Ctrl-C (it reaches the whole process group, and the main process
ends them), end at once on SIGTERM, and die with their parent even when it is killed
with SIGKILL and has no chance to end them: on Linux through ``prctl(PR_SET_PDEATHSIG)``,
elsewhere through a thread that watches the parent's process id. (The death signal
follows the thread that started the worker: pools are made and used by one thread, the
caller's, so it lives as long as the pool is needed.)

:func:`fork_map` shares a batch between this process and forked children that inherit
everything built before (models, compiled steps, inputs): nothing is rebuilt or sent to
them, and their results come back as one pickle stream whose arrays travel out of band
through a memory file (protocol 5), mapped by the parent without a copy. What each
share cost (CPU time, page faults) is kept in :data:`LAST_SPLIT` for ``ersa bench``.
"""

from __future__ import annotations

import atexit
import gc
import mmap
import os
import pickle
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Sequence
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


_IN_WORKER = [False]  # set in every worker: a worker does not start workers of its own


def worker_init(parent: int) -> None:
    """Initializer of a pool worker whose parent is process ``parent``."""
    _IN_WORKER[0] = True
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
    # its manager thread closes the pool's wake-up pipe as it ends, and concurrent.futures'
    # exit hook writes to that pipe without a lock (CPython 3.11 checks, then writes): an
    # exit racing the thread's end printed an EBADF traceback, so it is ended here first
    manager = getattr(pool, "_executor_manager_thread", None)  # shutdown forgets it
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(5)
    if manager is not None and manager is not threading.current_thread():
        manager.join(5)


def can_fork() -> bool:
    """Whether :func:`fork_map` can fork here: on Linux (elsewhere fork is either missing
    or unsafe with the system's libraries), from the main thread of a process that is not
    itself a worker, with no other thread of the program's own running (a lock held by
    one would stay held in a child). Daemon threads do not count: they are background
    services that a child never waits for (e.g. Dask's offload thread, which stays once
    a Dask client has run)."""
    return (sys.platform.startswith("linux") and hasattr(os, "fork") and not _IN_WORKER[0]
            and threading.current_thread() is threading.main_thread()
            and not any(t is not threading.main_thread() and not t.daemon
                        for t in threading.enumerate()))


_ALIGN = 64  # bytes: each array of a result starts on a cache line
_ARENA: dict = {}  # in a forked child: its results file and the arrays made in it


def result_array(shape: tuple[int, ...]):
    """An uninitialised float64 array for a large result (a run's states and outputs).

    In a child of :func:`fork_map` it lives in the child's results file, so that sending
    it back copies nothing; anywhere else it is ``numpy.empty(shape)``.
    """
    import numpy as np

    if not _ARENA:
        return np.empty(shape)
    count = 1
    for n in shape:
        count *= int(n)
    size = max(mmap.PAGESIZE, -(-8 * count // mmap.PAGESIZE) * mmap.PAGESIZE)
    fd, offset = _ARENA["fd"], _ARENA["end"]
    os.ftruncate(fd, offset + size)
    region = mmap.mmap(fd, size, offset=offset)
    array = np.frombuffer(region, dtype=np.float64, count=count).reshape(shape)
    # the mapping is kept until the child ends, so that its addresses are never reused
    # by another array that _send would take for this one
    _ARENA["regions"].append((array.ctypes.data, size, offset, region))
    _ARENA["end"] = offset + size
    return array


def _results_file() -> int:
    """A file descriptor of an anonymous file for a child's arrays: never linked into a
    folder, so nothing is left behind whatever happens to either process."""
    if hasattr(os, "memfd_create"):
        return os.memfd_create("ersa-results", os.MFD_CLOEXEC)
    handle = tempfile.TemporaryFile()
    fd = os.dup(handle.fileno())
    handle.close()
    return fd


def _send(fd: int, pipe: int, results: list) -> None:
    """Write ``results`` for the parent: their arrays into file ``fd``, the rest (and the
    layout of the arrays) as a pickle stream into ``pipe``."""
    import numpy as np

    buffers: list[pickle.PickleBuffer] = []
    data = pickle.dumps(results, protocol=5, buffer_callback=buffers.append)
    regions = _ARENA.get("regions", [])
    layout, end, copies = [], _ARENA.get("end", 0), []
    for buffer in buffers:
        raw = buffer.raw()
        address = np.frombuffer(raw, dtype=np.uint8).ctypes.data if raw.nbytes else 0
        found = [offset + address - start for start, size, offset, _ in regions
                 if start <= address and address + raw.nbytes <= start + size]
        if found:  # made by result_array: already in the file
            layout.append((found[0], raw.nbytes))
            continue
        start = -(-end // _ALIGN) * _ALIGN
        layout.append((start, raw.nbytes))
        copies.append((start, raw))
        end = start + raw.nbytes
    os.ftruncate(fd, max(end, _ARENA.get("end", 0)))
    for start, raw in copies:
        done = 0
        while done < raw.nbytes:
            done += os.pwrite(fd, raw[done:], start + done)
    _write_all(pipe, pickle.dumps(("ok", data, layout), protocol=5))


def _write_all(pipe: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(pipe, view):]


def _receive(fd: int, message: bytes):
    """The results of a child from its pipe ``message`` and its array file ``fd``. The
    arrays are private (copy-on-write) mappings of the file: writable, never copied."""
    kind, data, layout = pickle.loads(message)
    if kind != "ok":
        raise data
    size = os.fstat(fd).st_size
    if not layout or size == 0:
        return pickle.loads(data, buffers=[b"" for _ in layout])
    mapped = memoryview(mmap.mmap(fd, size, flags=mmap.MAP_PRIVATE,
                                  prot=mmap.PROT_READ | mmap.PROT_WRITE))
    return pickle.loads(data, buffers=[mapped[start:start + n] for start, n in layout])


def _read_all(pipe: int) -> bytes:
    parts = []
    while chunk := os.read(pipe, 1 << 20):
        parts.append(chunk)
    return b"".join(parts)


def _child(function: Callable, items: Sequence, share: Sequence[int], fd: int, pipe: int,
           parent: int) -> None:
    """The body of a forked child: its share of the items, sent back; it never returns."""
    code = 1
    try:
        # no cyclic collection in a short-lived child: each would write to every object
        # it inherited, and so copy their pages from the parent's (freed at the exit)
        gc.disable()
        worker_init(parent)
        _ARENA.update(fd=fd, end=0, regions=[])
        try:
            before = _usage()
            results = [function(items[i]) for i in share]
            _send(fd, pipe, (results, _usage(before)))
            # the end of the pipe now, not at the exit: the exit first tears down this
            # address space (about 8 ms at 300 s in (b2)), which the parent need not wait for
            os.close(pipe)
        except BaseException as exc:  # noqa: BLE001 - every failure goes to the parent
            try:
                message = pickle.dumps(("error", exc, None), protocol=5)
            except Exception:  # noqa: BLE001 - an exception that does not pickle
                message = pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: "
                                                              f"{exc}"), None))
            _write_all(pipe, message)
        code = 0
    finally:
        os._exit(code)


def fork_map(function: Callable, items: Sequence, workers: int = 2) -> list:
    """``[function(item) for item in items]``, shared between this process and
    ``workers - 1`` forked children, in order, with the same results.

    The children inherit everything ``function`` uses as it is at the call (built models,
    compiled code, inputs): nothing is pickled to them. Each child runs every
    ``workers``-th item and returns its results through :func:`_send`; this process runs
    the first share meanwhile. Children die with this process, ignore Ctrl-C (this
    process ends them) and are ended on any error here. Where :func:`can_fork` says no,
    or there is one item or worker, the items run here one after the other.

    Every share runs with the cyclic garbage collector off: a collection writes to every
    object it visits, whose pages the fork made copy-on-write. This process does not
    wait for the children's exits, which tear down their copies of this address space:
    a child ends its pipe once its results are written, and is reaped at the next call,
    by :func:`reap_children` or at the exit. What the shares cost is left in
    :data:`LAST_SPLIT`.

    Examples
    --------
    >>> fork_map(lambda x: x * x, [1, 2, 3, 4, 5])
    [1, 4, 9, 16, 25]
    """
    items = list(items)
    workers = min(int(workers), len(items))
    if workers <= 1 or not can_fork():
        return [function(item) for item in items]
    shares = [range(k, len(items), workers) for k in range(workers)]
    for stream in (sys.stdout, sys.stderr):  # or a child would write them once more
        stream.flush()
    parent = os.getpid()
    reap_children()
    start = _usage()
    children: list[dict] = []  # per child: its results file, its pipe, its pid until reaped
    try:
        for share in shares[1:]:
            child = {"fd": _results_file(), "share": share, "pid": None}
            children.append(child)
            child["pipe"], write_end = os.pipe()
            try:
                with warnings.catch_warnings():
                    # Python 3.12+ warns of any other OS thread: here only OpenBLAS's idle
                    # pool (which OpenBLAS itself resets in a child); no thread of ours runs
                    warnings.simplefilter("ignore", DeprecationWarning)
                    child["pid"] = os.fork()
                if child["pid"] == 0:
                    os.close(child["pipe"])
                    _child(function, items, share, child["fd"], write_end, parent)
            finally:
                if child["pid"] != 0:
                    os.close(write_end)  # or this process would never see the child's EOF
        forked = _usage()
        results: list = [None] * len(items)
        collecting = gc.isenabled()
        gc.disable()
        try:
            for i in shares[0]:
                results[i] = function(items[i])
        finally:
            if collecting:
                gc.enable()
        LAST_SPLIT.clear()
        LAST_SPLIT.update(fork=(forked[0] - start[0], forked[1] - start[1]),
                          shares=[_usage(forked)])
        for child in children:
            message = _read_all(child["pipe"])
            if not message:
                status = os.waitpid(child["pid"], 0)[1]
                child["pid"] = None
                raise RuntimeError(f"a worker process ended without its results "
                                   f"({_status_text(status)})")
            got, usage = _receive(child["fd"], message)  # a child's error is raised here
            _EXITING.append(child["pid"])  # it has sent everything: reaped later
            child["pid"] = None
            LAST_SPLIT["shares"].append(usage)
            for i, result in zip(child["share"], got, strict=True):
                results[i] = result
        return results
    finally:
        for child in children:
            if child["pid"]:  # an error or a signal here: end the child, not wait for it
                try:
                    os.kill(child["pid"], signal.SIGKILL)
                    os.waitpid(child["pid"], 0)
                except (ProcessLookupError, ChildProcessError):
                    pass
            os.close(child["fd"])
            if "pipe" in child:
                os.close(child["pipe"])


LAST_SPLIT: dict = {}
"""What the last forked :func:`fork_map` cost: ``fork``, this process's to fork its
children, and ``shares``, each share's own (this process's first, then each child's), as
(CPU time [s], minor page faults). A share's CPU time excludes the fork, a child's
start-up and the hand-over of its results: ``ersa bench`` (b2) reports them apart."""

_EXITING: list[int] = []  # children of fork_map that sent their results and are ending


def reap_children() -> None:
    """Wait for the children of :func:`fork_map` that sent their results and may still be
    ending (their CPU times count in ``RUSAGE_CHILDREN`` only once reaped)."""
    while _EXITING:
        try:
            os.waitpid(_EXITING.pop(), 0)
        except ChildProcessError:  # reaped by someone else's wait()
            pass


atexit.register(reap_children)


def _usage(since: tuple[float, int] | None = None) -> tuple[float, int]:
    """This process's CPU time [s] and minor page faults, or their growth ``since``."""
    import resource

    use = resource.getrusage(resource.RUSAGE_SELF)
    now = (use.ru_utime + use.ru_stime, use.ru_minflt)
    return now if since is None else (now[0] - since[0], now[1] - since[1])


def _status_text(status: int) -> str:
    if os.WIFSIGNALED(status):
        return f"signal {os.WTERMSIG(status)}"
    return f"exit code {os.waitstatus_to_exitcode(status)}"
