"""Where sweep trials run: a local process pool (default) or Ray (a local instance or a cluster).

An executor maps a picklable top-level function over items and yields ``(index, result)`` as
trials finish, in any order, so the caller can commit each finished trial at once. Closing it
(``with``) cancels what has not started; a Ctrl-C in the caller does the same.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from echinus.util import cores
from echinus.util import validation as v

EXECUTORS = ("local", "ray")


def _worker_init() -> None:
    # Ctrl-C reaches the whole process group: only the parent handles it (it commits, then stops us).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LocalExecutor:
    """A pool of ``jobs`` worker processes (fork on Linux: workers start in milliseconds and share the
    loaded core); ``jobs=1`` runs in this process (no pickling, easiest to debug)."""

    name = "local"

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = cores.jobs(jobs)  # bounded: --jobs 100000 would fork 100000 workers
        self._pool: Any = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._pool is not None:
            if exc[0] is not None:  # interrupted: the running trials' results would be dropped, stop them now
                for proc in list(getattr(self._pool, "_processes", {}).values()):
                    proc.terminate()
            self._pool.shutdown(wait=exc[0] is None, cancel_futures=True)
            self._pool = None

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if self.jobs == 1:
            for i, it in enumerate(items):
                yield i, fn(it)
            return
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        ctx = mp.get_context("fork") if sys.platform.startswith("linux") else mp.get_context()
        self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=_worker_init)
        # Keep only a few trials queued per worker, so an interrupt leaves little to cancel.
        todo = iter(enumerate(items))
        running: dict[Any, int] = {}

        def fill() -> None:
            while len(running) < 2 * self.jobs:
                nxt = next(todo, None)
                if nxt is None:
                    return
                running[self._pool.submit(fn, nxt[1])] = nxt[0]

        fill()
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in done:
                yield running.pop(f), f.result()
            fill()


class RayExecutor:
    """Ray tasks: ``address=None`` starts a local Ray instance with ``jobs`` CPUs (no dashboard);
    an address (``ray://host:10001`` or ``auto``) joins a running cluster, whose nodes need echinus
    installed. A Ray instance this executor started is shut down when it closes."""

    name = "ray"

    def __init__(self, jobs: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise v.ConfigError("--executor ray needs Ray: pip install 'echinus[ray]'") from None
        self._ray = ray
        self.address = address
        self.jobs = int(jobs) if jobs else None
        self._started = False
        self._refs: list[Any] = []

    def __enter__(self) -> RayExecutor:
        if not self._ray.is_initialized():
            if self.address:
                self._ray.init(address=self.address, log_to_driver=False)
            else:
                self._ray.init(num_cpus=self.jobs or cores.available(), include_dashboard=False, log_to_driver=False)
            self._started = True
        return self

    def __exit__(self, *exc: Any) -> None:
        for r in self._refs:  # what is still pending is cancelled, not left running on the cluster
            try:
                self._ray.cancel(r, force=True)
            except Exception:  # noqa: BLE001 - already finished or gone
                pass
        self._refs = []
        if self._started:
            self._ray.shutdown()
            self._started = False

    def imap_unordered(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=1)(fn)
        index: dict[Any, int] = {}
        for i, it in enumerate(items):
            r = remote.remote(it)
            index[r] = i
        self._refs = list(index)
        pending = list(index)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            self._refs = pending
            for r in done:
                yield index[r], ray.get(r)


def check_jobs(kind: str = "local", jobs: int | None = None, address: str | None = None) -> None:
    """The executor's arguments, checked before any work (make_executor checks the same)."""
    if kind not in EXECUTORS:
        raise v.ConfigError(f"--executor = {kind!r} is unknown; allowed: {', '.join(EXECUTORS)}")
    if kind == "local":
        if address:
            raise v.ConfigError("--address is for --executor ray only")
        cores.jobs(jobs)
    elif jobs is not None:  # a cluster may have more CPUs than this machine: only the sign is checked
        v.integer(jobs, "--jobs", 0, 1_000_000)


def make_executor(kind: str = "local", jobs: int | None = None, address: str | None = None) -> Any:
    """An executor by name (``local`` or ``ray``)."""
    if kind == "local":
        if address:
            raise v.ConfigError("--address is for --executor ray only")
        return LocalExecutor(jobs)
    if kind == "ray":
        return RayExecutor(jobs, address)
    raise v.ConfigError(f"--executor = {kind!r} is unknown; allowed: {', '.join(EXECUTORS)}")


__all__ = ["EXECUTORS", "LocalExecutor", "RayExecutor", "check_jobs", "make_executor"]
