"""Where the tasks run: in this process, a local process pool, or a Dask cluster (one interface:
``submit``, ``wait_first``, ``close``, ``description`` and ``runner_pid``; each is a context manager that
cancels what is left when the block raises), and the one wait loop the runner and the pirate studies
share (:func:`drain`)."""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as futures_wait
from typing import Callable, Hashable

from .config import ExperimentError


__all__ = ["check_executor_args", "make_executor", "drain"]


class _Executor:
    """What the executors share: ``with executor:`` closes it, cancelling the tasks left on an exception."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_exc) -> None:
        self.close(cancel=exc_type is not None)

    def close(self, cancel: bool = False) -> None:
        pass


class _Inline(_Executor):
    """Runs each task at submission, in this process."""

    runner_pid = None

    def __init__(self) -> None:
        self.description = f"inline (this process, {socket.gethostname()}:{os.getpid()})"

    def submit(self, fn, *args) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except Exception as exc:  # reported per run, like a worker's failure
            fut.set_exception(exc)
        return fut

    def wait_first(self, futures):
        return futures_wait(futures, return_when=FIRST_COMPLETED)


def _ignore_interrupts() -> None:
    """A pool worker's initializer: Ctrl-C is the runner's to handle (it stops the workers), so that
    the workers of a stopped run print no tracebacks of their own."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _LocalPool(_Executor):
    """A pool of worker processes on this machine (forkserver or spawn, never fork).

    Workers ignore Ctrl-C; when the runner stops (Ctrl-C or an error) it cancels the queued tasks and
    terminates the workers: their records are fsync-ed line by line, so a run stopped mid-episode resumes
    from its last complete line.
    """

    def __init__(self, workers: int) -> None:
        self.runner_pid = os.getpid()  # workers stop when this process is gone
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self.pool = ProcessPoolExecutor(max_workers=int(workers), mp_context=ctx, initializer=_ignore_interrupts)
        self.description = f"local process pool ({int(workers)} worker{'s' if workers != 1 else ''}, {ctx.get_start_method()})"

    def submit(self, fn, *args) -> Future:
        return self.pool.submit(fn, *args)

    def wait_first(self, futures):
        return futures_wait(futures, return_when=FIRST_COMPLETED)

    def close(self, cancel: bool = False) -> None:
        if not cancel:
            self.pool.shutdown(wait=True)
            return
        processes = list(getattr(self.pool, "_processes", {}).values())  # before shutdown forgets them
        self.pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            if p.is_alive():
                p.terminate()
        for p in processes:
            p.join(timeout=5)


class _Dask(_Executor):
    """A Dask distributed cluster (``dask.distributed.Client``)."""

    runner_pid = None  # the scheduler cancels the tasks of a client that went away

    def __init__(self, scheduler) -> None:
        try:
            from dask.distributed import Client
        except ImportError:  # pragma: no cover - a dependency
            raise ExperimentError("--scheduler needs dask[distributed]; pip install 'dask[distributed]'") from None
        if isinstance(scheduler, Client):
            self.client, self._own = scheduler, False
        else:
            try:
                self.client, self._own = Client(str(scheduler), timeout=20), True
            except (OSError, TimeoutError) as exc:
                raise ExperimentError(
                    f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one with 'dask scheduler' and "
                    f"workers with 'dask worker ADDRESS'"
                ) from None
        n = len(self.client.scheduler_info().get("workers", {}))
        self.description = f"dask ({self.client.scheduler.address}, {n} worker{'s' if n != 1 else ''})"

    def submit(self, fn, *args):
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, futures):
        from dask.distributed import wait

        res = wait(list(futures), return_when="FIRST_COMPLETED")
        return set(res.done), set(res.not_done)

    def close(self, cancel: bool = False) -> None:
        if self._own:
            self.client.close()


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_executor_args(workers: int | None, scheduler) -> None:
    """Raise :class:`ExperimentError` for both a worker count and a scheduler, or a bad worker count."""
    if workers is not None and scheduler is not None:
        raise ExperimentError("give either workers (a local pool) or a Dask scheduler, not both")
    if workers is not None and (int(workers) != workers or workers < 0):
        raise ExperimentError(f"workers must be an integer >= 0, got {workers!r}")


def make_executor(workers: int | None = None, scheduler=None):
    """The executor of ``workers`` (None: one per core; 0: inline, in this process) or of a Dask
    ``scheduler`` (an address or a ``dask.distributed.Client``).

    Raises
    ------
    ExperimentError
        Both given, a bad worker count, or an unreachable scheduler.
    """
    check_executor_args(workers, scheduler)
    if scheduler is not None:
        return _Dask(scheduler)
    return _Inline() if workers == 0 else _LocalPool(workers or _default_workers())


def drain(executor, pending: dict, on_result: Callable[[Hashable, object], None],
          on_failure: Callable[[Hashable, Exception], None] | None = None) -> None:
    """Wait for the tasks of ``pending`` (``future -> label``) and hand each its outcome as it finishes.

    ``on_result(label, result)`` may submit further tasks into ``pending`` (a pretrained observer's
    runs); they are waited for too.  A task that raised goes to ``on_failure(label, exception)``, so that
    one failure does not stop the others; without ``on_failure`` the exception propagates.
    """
    while pending:
        done, _ = executor.wait_first(list(pending))
        for fut in done:
            label = pending.pop(fut)
            try:
                res = fut.result()
            except Exception as exc:
                if on_failure is None:
                    raise
                on_failure(label, exc)
                continue
            on_result(label, res)
