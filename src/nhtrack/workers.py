"""Worker processes that end with their parent, whatever ends it, and stay quiet on Ctrl-C.

:func:`worker_pool` is the process pool of ``nhtrack compare``. Its workers

1. are spawned with SIGINT ignored (:func:`quiet_spawn`: they inherit the
   disposition through ``exec``), so a Ctrl-C at
   the terminal, which reaches the whole process group, interrupts the parent
   alone: one line, not a traceback per worker;
2. ask the kernel to kill them when their parent dies (Linux
   ``PR_SET_PDEATHSIG``), and watch their parent's pid besides (any POSIX
   system), so a parent killed by SIGKILL leaves no idle worker holding its
   pipes;
3. run numba on one thread each: the pool fills the cores;
4. load the plugins their parent loaded (:func:`nhtrack.plugins.loaded`), so
   that a component named by a plugin builds in them too.

When the block that uses the pool fails or is interrupted, the queued tasks
are cancelled and the running workers terminated at once, instead of waiting
for them (``ProcessPoolExecutor.__exit__`` would).
"""
from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

from . import plugins

__all__ = ["worker_pool", "quiet_spawn", "PARENT_POLL_SECONDS"]

#: how often a worker checks that its parent is alive [s]
PARENT_POLL_SECONDS = 0.5
_PR_SET_PDEATHSIG = 1
_TRACKER_QUIET = "ignore::UserWarning:multiprocessing.resource_tracker"


def _die_with(parent: int) -> None:
    """Exit at once when ``parent`` is gone: the kernel's death signal where there is one, and a watcher."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_SECONDS)
        os._exit(1)

    if os.getppid() != parent:                      # died before we asked
        os._exit(1)
    threading.Thread(target=watch, name="nhtrack-parent-watch", daemon=True).start()


def _init_worker(parent: int, plugin_specs: tuple) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with(parent)
    import numba
    numba.set_num_threads(1)
    plugins.load_all(plugin_specs)


@contextlib.contextmanager
def quiet_spawn() -> Iterator[None]:
    """Worker processes created in this block ignore Ctrl-C: SIGINT is ignored here, a disposition they
    inherit through ``exec`` (a signal mask would not do: Python's process spawning resets it). A Ctrl-C
    pressed in the block itself is ignored too; keep it short (starting the workers, not running them)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and terminate the workers now (Python 3.11 has no public way to do so)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            p.terminate()
    for p in processes:
        with contextlib.suppress(OSError, ValueError, AttributeError, AssertionError):
            p.join(timeout=5)


@contextlib.contextmanager
def worker_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A spawned :class:`~concurrent.futures.ProcessPoolExecutor` of ``workers`` processes (see the module).

    Submit to it inside :func:`quiet_spawn`: a process pool starts its workers as tasks are submitted.
    """
    # spawned, not forked: a fork of a process whose numba threads (OpenMP) have run is unsafe
    context = multiprocessing.get_context("spawn")
    # the resource tracker (started with the pool) takes the warning options: after a SIGKILL of this process
    # it cleans the pool's semaphores as it should, without a warning that they "leaked"
    if _TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_QUIET)
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker,
                               initargs=(os.getpid(), plugins.loaded()), mp_context=context)
    try:
        yield pool
    except BaseException:
        _stop(pool)
        raise
    pool.shutdown(wait=True)


def dask_setup(worker: object) -> None:
    """Dask's preload hook (``LocalCluster(preload=["nhtrack.workers"])``): a worker of a local cluster that
    nhtrack starts ignores Ctrl-C (the client stops it). (It ends with its parent through Dask's own watch
    of its nanny's pipe; tests/test_faults.py kills a study's client and finds no worker left.)"""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
