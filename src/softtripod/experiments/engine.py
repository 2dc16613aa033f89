"""The study engine: closed-loop runs on a Dask ``distributed`` cluster.

:class:`Engine` is a context manager. With ``scheduler`` it connects to an existing cluster (the
address a ``dask scheduler`` prints, e.g. ``tcp://10.0.0.5:8786``); without, it starts a
``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1 (the scheduler's
HTTP server on a free loopback port, never a fixed one) and stops it on exit. The work functions must be picklable top-level functions; they
receive small picklable items (a scenario table, not a plant) and rebuild everything on the
worker, where meshes and FEM caches are kept per process (see
:func:`softtripod.simulation.fem_plant.shared_tripod`).

Three ways to run:

- :meth:`Engine.map` has the semantics of ``list(map(fn, items))``: results in order, the first
  exception raised by ``fn`` re-raised here (the other tasks are cancelled);
- :meth:`Engine.as_completed` yields a :class:`TaskResult` per item as each finishes, with the
  exception's text instead of raising, so that one failed run (or a worker that died) does not
  stop a study;
- :meth:`Engine.submit` and :meth:`Engine.wait_any` for pipelines whose later tasks depend on
  earlier results (``softtripod reproduce``).
"""

from __future__ import annotations

import dataclasses
import logging
import os
from typing import Any, Callable, Iterable, Iterator

from ..errors import ConfigError, ParameterError

__all__ = ["Engine", "TaskResult", "describe_failure", "engine_for", "WORKER_CONFIG"]

#: Dask settings of the local cluster's workers. Every periodic callback of a worker's event loop
#: takes the GIL from the run: the statistical profiler (every 10 ms), the loop's tick (20 ms), the
#: memory monitor (100 ms) and the system monitor (500 ms) together made a pure-Python run take
#: 44 % more CPU in a worker than in one process (benchmarks/bench_engine.py). A run is one task of
#: seconds, so its profile would tell nothing a run log does not, and 1-5 s is often enough for the
#: others.
WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    # Dask's default (64 KiB) makes glibc give freed memory back at once: the many small arrays
    # of a run are then mapped and faulted in again and again.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 128 * 2 ** 20,
}


def describe_failure(exc: BaseException) -> str:
    """The text recorded for a failed task: ``"TypeName: message"``.

    Parameters
    ----------
    exc : BaseException
        What the task raised (or the engine's error for a lost worker).
    """
    return f"{type(exc).__name__}: {exc}"


@dataclasses.dataclass
class TaskResult:
    """One finished task of :meth:`Engine.as_completed`.

    Parameters
    ----------
    index : int
        Position of the item in the input sequence.
    value : object
        What the function returned (None if it failed).
    error : str or None
        :func:`describe_failure` of what it raised, or None on success.
    """

    index: int
    value: Any = None
    error: str | None = None


class Engine:
    """A Dask ``distributed`` client for the lifetime of a ``with`` block.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``). None starts a local cluster.
    workers : int, optional
        Worker processes of the local cluster (default: ``os.cpu_count()``); one thread each,
        since every run is a single-threaded numpy/numba loop. Ignored with ``scheduler``.

    Examples
    --------
    >>> with Engine(workers=2) as engine:          # doctest: +SKIP
    ...     squares = engine.map(pow2, [1, 2, 3])
    """

    def __init__(self, scheduler: str | None = None, workers: int | None = None):
        self.scheduler = scheduler
        self.workers = workers
        self._client = None
        self._cluster = None

    # ---- lifetime ---------------------------------------------------------------------------
    def __enter__(self) -> "Engine":
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or not self.scheduler:
                raise ParameterError(f"The 'scheduler' parameter of Engine must be an address such "
                                     f"as 'tcp://host:8786'; got {self.scheduler!r}")
            try:
                self._client = Client(self.scheduler, timeout="20s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(f"cannot reach the Dask scheduler at {self.scheduler}: {exc}") from exc
            return self
        workers = (os.cpu_count() or 1) if self.workers is None else self.workers
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise ParameterError(f"The 'workers' parameter of Engine must be an integer >= 1; "
                                 f"got {self.workers!r}")
        try:
            with dask.config.set(WORKER_CONFIG):   # the nannies hand it to their workers
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, host="127.0.0.1",
                                             dashboard_address="127.0.0.1:0",
                                             silence_logs=logging.CRITICAL)
        except RuntimeError as exc:
            # The workers are spawned: they import the main module again, so a script that starts
            # an Engine at import time (outside ``if __name__ == "__main__":``) cannot start them.
            raise ConfigError(f"the local Dask cluster did not start ({exc}); a script that "
                              f"starts an Engine must do so under 'if __name__ == \"__main__\":'"
                              ) from exc
        try:
            self._client = Client(self._cluster)
        except BaseException:
            self._cluster.close()
            raise
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect, and stop the local cluster if this engine started one."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        try:
            if client is not None:
                client.close()
        finally:
            if cluster is not None:
                cluster.close()

    @property
    def client(self):
        """The ``distributed.Client`` (inside the ``with`` block only)."""
        if self._client is None:
            raise ConfigError("the Engine is not running: use it as 'with Engine(...) as engine:'")
        return self._client

    @property
    def n_workers(self) -> int:
        """Workers currently connected to the scheduler."""
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    # ---- running ----------------------------------------------------------------------------
    def submit(self, fn: Callable, *args):
        """Start ``fn(*args)`` on a worker; returns its future (see :meth:`wait_any`).

        Parameters
        ----------
        fn : callable
            A picklable top-level function.
        *args
            Its picklable arguments.
        """
        return self.client.submit(fn, *args, pure=False)

    def wait_any(self, futures) -> tuple[list, list]:
        """Block until at least one of ``futures`` has finished; returns (finished, pending).

        Parameters
        ----------
        futures : iterable of futures
            From :meth:`submit`.
        """
        from distributed import wait

        done, pending = wait(list(futures), return_when="FIRST_COMPLETED")
        return list(done), list(pending)

    def cancel(self, futures) -> None:
        """Cancel ``futures`` that have not finished (finished ones are left alone).

        Parameters
        ----------
        futures : iterable of futures
            From :meth:`submit`.
        """
        futures = list(futures)
        if futures and self._client is not None:
            self._client.cancel(futures)

    def map(self, fn: Callable, items: Iterable) -> list:
        """``list(map(fn, items))`` on the workers: results in input order.

        Parameters
        ----------
        fn : callable
            A picklable top-level function of one argument.
        items : iterable
            Its picklable arguments.

        Raises
        ------
        Exception
            The first exception raised by ``fn``, unchanged (the other tasks are cancelled).
        """
        futures = [self.submit(fn, item) for item in items]
        try:
            return self.client.gather(futures)
        finally:
            self.cancel(futures)

    def as_completed(self, fn: Callable, items: Iterable) -> Iterator[TaskResult]:
        """``fn`` on every item; yields a :class:`TaskResult` per item in the order they finish.

        A task that raises (or whose worker died) gives a result with ``error`` set; the others
        go on. Closing the iterator early (``break``, an exception, Ctrl-C) cancels the tasks not
        yet finished.

        Parameters
        ----------
        fn : callable
            A picklable top-level function of one argument.
        items : iterable
            Its picklable arguments.
        """
        from distributed import as_completed

        futures = [self.submit(fn, item) for item in items]
        index = {future.key: i for i, future in enumerate(futures)}
        try:
            for future in as_completed(futures):
                i = index[future.key]
                try:
                    yield TaskResult(i, value=future.result())
                except Exception as exc:  # noqa: BLE001 - recorded, the study goes on
                    yield TaskResult(i, error=describe_failure(exc))
                future.release()
        finally:
            self.cancel(futures)


def engine_for(workers: int, scheduler: str | None = None) -> "Engine | None":
    """The engine of a command's runs: None (every run in this process) for one local worker and
    no scheduler, else an :class:`Engine` (not yet started: use it as a context manager).

    Parameters
    ----------
    workers : int
        Worker processes of a local cluster (``--jobs`` / ``--workers``).
    scheduler : str, optional
        Address of an existing cluster's scheduler.
    """
    if workers <= 1 and scheduler is None:
        return None
    return Engine(scheduler, workers)
