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

Faults of the engine itself are kept apart from failures of the runs. Before connecting, the
scheduler's address is checked (:func:`check_scheduler_address`) and the server asked for Dask's
handshake within :data:`CONNECT_TIMEOUT_S` (:func:`probe_scheduler`: a port served by another
program, e.g. an HTTP server, would otherwise hang the client). A cluster without workers is
waited for at most :data:`NO_WORKER_TIMEOUT_S`. A lost scheduler or a cluster left without
workers stops the work: :meth:`Engine.as_completed` then yields the unfinished items as *lost*
(``TaskResult.lost``: not run, never a run's failure), :meth:`Engine.map` and
:meth:`Engine.wait_any` raise :class:`~softtripod.errors.EngineError`, each with one line naming
the address. A task whose worker died is retried by Dask on another worker (its
``allowed-failures``); one that killed its workers every time is lost too.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
import re
import socket
import time
from typing import Any, Callable, Iterable, Iterator

from ..errors import ConfigError, EngineError, ParameterError

__all__ = ["Engine", "TaskResult", "describe_failure", "engine_for", "WORKER_CONFIG",
           "check_scheduler_address", "probe_scheduler", "CONNECT_TIMEOUT_S",
           "NO_WORKER_TIMEOUT_S"]

#: Seconds a scheduler has to accept the connection and send Dask's handshake.
CONNECT_TIMEOUT_S = 10.0
#: Seconds a cluster may have no worker (at the start or after losing them all) before the work
#: stops; ``$SOFTTRIPOD_NO_WORKER_TIMEOUT_S`` overrides it.
NO_WORKER_TIMEOUT_S = 60.0
#: How often a waiting client checks the scheduler and its workers, s.
_POLL_S = 1.0

_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|"
                      r"[A-Za-z0-9_.-]+):(?P<port>[0-9]{1,5})/?$")


def check_scheduler_address(address: str) -> str:
    """``address`` if it is a Dask scheduler's address (``tcp://host:port``, ``tls://host:port``
    or ``host:port``), else ParameterError saying what is expected.

    Parameters
    ----------
    address : str
        What the user gave (``--scheduler``).
    """
    if not isinstance(address, str):
        raise ParameterError(f"a Dask scheduler address must be a string such as "
                             f"'tcp://host:8786'; got {address!r}")
    match = _ADDRESS.match(address.strip())
    hint = ("a Dask scheduler address such as tcp://host:8786 (the one 'dask scheduler' prints; "
            "not its dashboard's http:// address)")
    if match is None:
        raise ParameterError(f"expected {hint}; got {address!r}")
    scheme = (match["scheme"] or "tcp").lower()
    if scheme not in ("tcp", "tls"):
        raise ParameterError(f"expected {hint}; got {address!r} ({scheme}:// is not a Dask "
                             f"scheduler protocol)")
    if not 1 <= int(match["port"]) <= 65535:
        raise ParameterError(f"expected {hint}; got {address!r} (port out of 1-65535)")
    return address.strip()


def probe_scheduler(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Check within ``timeout_s`` that ``address`` accepts a connection and speaks Dask.

    A Dask server sends its handshake (a msgpack map with "compression", "python" and
    "pickle-protocol") as soon as it accepts a connection; a server of another protocol (HTTP,
    SSH, ...) sends nothing or something else. For ``tls://`` only the connection is checked.

    Parameters
    ----------
    address : str
        A checked address (:func:`check_scheduler_address`).
    timeout_s : float
        Bound on the whole check, s.

    Raises
    ------
    ConfigError
        One line naming the address and what went wrong.
    """
    match = _ADDRESS.match(check_scheduler_address(address))
    host, port = match["host"].strip("[]"), int(match["port"])
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except OSError as exc:
        reason = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ConfigError(f"cannot reach the Dask scheduler at {address}: {reason}") from exc
    with sock:
        if (match["scheme"] or "tcp").lower() == "tls":
            return
        received = b""
        while b"pickle-protocol" not in received and len(received) < 4096:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            sock.settimeout(left)
            try:
                chunk = sock.recv(4096)
            except TimeoutError:
                break
            except OSError as exc:
                raise ConfigError(f"the Dask scheduler at {address} closed the connection "
                                  f"({exc.strerror or exc})") from exc
            if not chunk:
                break
            received += chunk
    if b"pickle-protocol" not in received:
        what = (f"it sent {received[:40]!r}" if received
                else f"no Dask handshake within {timeout_s:g} s")
        raise ConfigError(f"{address} does not answer as a Dask scheduler ({what}; is it the "
                          f"address 'dask scheduler' prints?)")


def _no_worker_timeout_s() -> float:
    text = os.environ.get("SOFTTRIPOD_NO_WORKER_TIMEOUT_S")
    if text is None:
        return NO_WORKER_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise ConfigError(f"$SOFTTRIPOD_NO_WORKER_TIMEOUT_S must be a number of seconds > 0; "
                          f"got {text!r}")
    return value


def _is_engine_fault(exc: BaseException) -> bool:
    """Whether a task's exception comes from the engine (cancelled, lost, worker killed)."""
    from concurrent.futures import CancelledError

    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    return isinstance(exc, (CancelledError, KilledWorker, CommClosedError, EngineError))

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
    lost : bool
        The engine lost the task (scheduler lost, no workers left, worker killed every time,
        cancelled): the item was not run, and ``error`` says why.
    exception : BaseException or None
        What the task raised (a run's failure, not the engine's), for :meth:`Engine.map`.
    """

    index: int
    value: Any = None
    error: str | None = None
    lost: bool = False
    exception: BaseException | None = dataclasses.field(default=None, repr=False, compare=False)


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
        self._quiet = None
        #: Why the engine stopped working (None while it works).
        self.lost: str | None = None

    @property
    def address(self) -> str:
        """The scheduler's address (the local cluster's once started)."""
        if self.scheduler is not None:
            return self.scheduler
        return getattr(self._cluster, "scheduler_address", "the local cluster")

    # ---- lifetime ---------------------------------------------------------------------------
    def __enter__(self) -> "Engine":
        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is not None:
            if not isinstance(self.scheduler, str) or not self.scheduler:
                raise ParameterError(f"The 'scheduler' parameter of Engine must be an address such "
                                     f"as 'tcp://host:8786'; got {self.scheduler!r}")
            try:
                check_scheduler_address(self.scheduler)
            except ParameterError as exc:
                raise ParameterError(f"The 'scheduler' parameter of Engine: {exc}") from None
            probe_scheduler(self.scheduler)
            self._quiet = _quiet_dask_logs()
            self._quiet.__enter__()
            try:
                self._client = Client(self.scheduler, timeout=f"{CONNECT_TIMEOUT_S:g}s")
                self._wait_for_workers()
            except BaseException as exc:
                self.close()
                if isinstance(exc, (OSError, TimeoutError)):
                    raise ConfigError(f"cannot reach the Dask scheduler at {self.scheduler}: "
                                      f"{exc}") from exc
                raise
            return self
        workers = (os.cpu_count() or 1) if self.workers is None else self.workers
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise ParameterError(f"The 'workers' parameter of Engine must be an integer >= 1; "
                                 f"got {self.workers!r}")
        self._quiet = _quiet_dask_logs()
        self._quiet.__enter__()
        try:
            with _interrupts_for_this_process_only():
                self._start_local(workers)
        except BaseException:
            self.close()      # a Ctrl-C delivered when the signal is unblocked, too
            raise
        return self

    def _start_local(self, workers: int) -> None:
        import dask
        from distributed import Client, LocalCluster

        try:
            with dask.config.set(WORKER_CONFIG):   # the nannies hand it to their workers
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, host="127.0.0.1",
                                             dashboard_address="127.0.0.1:0",
                                             silence_logs=logging.CRITICAL)
        except BaseException as exc:
            self.close()
            if not isinstance(exc, RuntimeError):
                raise
            # The workers are spawned: they import the main module again, so a script that starts
            # an Engine at import time (outside ``if __name__ == "__main__":``) cannot start them.
            raise ConfigError(f"the local Dask cluster did not start ({exc}); a script that "
                              f"starts an Engine must do so under 'if __name__ == \"__main__\":'"
                              ) from exc
        try:
            self._client = Client(self._cluster)
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect, and stop the local cluster if this engine started one.

        A second Ctrl-C while the cluster stops (a few seconds, bounded by Dask's timeouts) is
        ignored: interrupting the shutdown left Dask's atexit hook to print a traceback.
        """
        with _interrupts_for_this_process_only():
            self._close()

    def _close(self) -> None:
        client, cluster, quiet = self._client, self._cluster, self._quiet
        self._client = self._cluster = self._quiet = None
        try:
            if client is not None:
                with contextlib.suppress(Exception):   # a lost scheduler cannot be told goodbye
                    client.close(timeout=5)
        finally:
            try:
                if cluster is not None:
                    cluster.close()
            finally:
                if quiet is not None:
                    quiet.__exit__(None, None, None)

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

    def _health(self) -> str | None:
        """Why the cluster cannot run anything now (None: it can)."""
        client = self._client
        if client is None or client.status in ("closing", "closed", "connecting"):
            return f"lost the connection to the Dask scheduler at {self.address}"
        try:
            n = self.n_workers
        except Exception as exc:  # noqa: BLE001 - any failure to ask is a lost scheduler
            return f"lost the connection to the Dask scheduler at {self.address} ({exc})"
        return None if n > 0 else f"the Dask cluster at {self.address} has no workers"

    def _wait_for_workers(self) -> None:
        """Wait up to the no-worker timeout for a first worker (EngineError otherwise)."""
        timeout = _no_worker_timeout_s()
        deadline = time.monotonic() + timeout
        while True:
            problem = self._health()
            if problem is None:
                return
            if time.monotonic() >= deadline:
                raise EngineError(f"{problem} (waited {timeout:g} s)")
            time.sleep(min(_POLL_S, max(0.0, deadline - time.monotonic())))

    def _wait(self, futures, return_when: str):
        """``distributed.wait`` that gives up (EngineError, and sets :attr:`lost`) when the
        scheduler is lost or the cluster has had no worker for the no-worker timeout."""
        from distributed import wait

        timeout = _no_worker_timeout_s()
        unhealthy_since = None
        while True:
            try:
                done, pending = wait(futures, timeout=_POLL_S, return_when=return_when)
                if done:
                    return done, pending
            except TimeoutError:
                pass
            except Exception as exc:  # noqa: BLE001 - cancelled futures, a closed comm
                if not _is_engine_fault(exc) and not isinstance(exc, OSError):
                    raise
                self.lost = f"lost the connection to the Dask scheduler at {self.address}"
                raise EngineError(self.lost) from None
            unhealthy_since = self._unhealthy_since(unhealthy_since, timeout)

    def _unhealthy_since(self, since: float | None, timeout: float) -> float | None:
        """None while the cluster is healthy, else the monotonic time it became unhealthy (``since``
        if it already was); raises EngineError once it is lost or has been unhealthy ``timeout`` s."""
        problem = self._health()
        if problem is None:
            return None
        now = time.monotonic()
        since = now if since is None else since
        if problem.startswith("lost") or now - since >= timeout:
            self.lost = problem if problem.startswith("lost") else (
                f"{problem} (none for {timeout:g} s)")
            raise EngineError(self.lost)
        return since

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
        done, pending = self._wait(list(futures), "FIRST_COMPLETED")
        return list(done), list(pending)

    def cancel(self, futures) -> None:
        """Cancel ``futures`` that have not finished (finished ones are left alone).

        Parameters
        ----------
        futures : iterable of futures
            From :meth:`submit`.
        """
        futures = list(futures)
        if futures and self._client is not None and self.lost is None:
            with contextlib.suppress(Exception):   # nothing to cancel on a lost scheduler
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
        EngineError
            The engine lost the work (scheduler lost, no workers left).
        """
        items = list(items)
        out: list = [None] * len(items)
        for result in self.as_completed(fn, items):
            if result.lost:
                raise EngineError(result.error)
            if result.exception is not None:
                raise result.exception
            out[result.index] = result.value
        return out

    def as_completed(self, fn: Callable, items: Iterable) -> Iterator[TaskResult]:
        """``fn`` on every item; yields a :class:`TaskResult` per item in the order they finish.

        A task that raises gives a result with ``error`` set; the others go on. When the engine
        loses the work (see the module notes), every item not yet finished is yielded with
        ``lost`` set, and the iteration ends. Closing the iterator early (``break``, an
        exception, Ctrl-C) cancels the tasks not yet finished.

        Parameters
        ----------
        fn : callable
            A picklable top-level function of one argument.
        items : iterable
            Its picklable arguments.
        """
        futures = [self.submit(fn, item) for item in items]
        index = {future.key: i for i, future in enumerate(futures)}
        pending = set(futures)
        try:
            while pending:
                try:
                    done, pending = self._wait(pending, "FIRST_COMPLETED")
                except EngineError as exc:
                    for future in sorted(pending, key=lambda f: index[f.key]):
                        yield TaskResult(index[future.key], error=f"not run: {exc}", lost=True)
                    return
                done = sorted(done, key=lambda f: index[f.key])
                for n, future in enumerate(done):
                    i = index[future.key]
                    try:
                        result = TaskResult(i, value=self.result(future))
                    except EngineError as exc:
                        rest = done[n:] + sorted(pending, key=lambda f: index[f.key])
                        for lost in rest:
                            yield TaskResult(index[lost.key], error=f"not run: {exc}", lost=True)
                        return
                    except Exception as exc:  # noqa: BLE001 - recorded, the study goes on
                        if _is_engine_fault(exc):
                            why = " ".join(describe_failure(exc).split())   # one line
                            result = TaskResult(i, error=f"not run: the engine at {self.address} "
                                                         f"lost it ({why})", lost=True)
                        else:
                            result = TaskResult(i, error=describe_failure(exc), exception=exc)
                    future.release()
                    yield result
        finally:
            self.cancel(pending)

    def result(self, future):
        """``future.result()``, giving up (EngineError, and :attr:`lost` set) as :meth:`wait_any`
        does: a finished task's result lives on its worker, and fetching it from a worker that
        died waits for a recomputation that a cluster without workers never does.

        Parameters
        ----------
        future : distributed.Future
            From :meth:`submit`.

        Raises
        ------
        Exception
            What the task raised.
        EngineError
            The engine lost it.
        """
        timeout = _no_worker_timeout_s()
        unhealthy_since = None
        while True:
            try:
                return future.result(timeout=_POLL_S)
            except TimeoutError:
                pass
            unhealthy_since = self._unhealthy_since(unhealthy_since, timeout)


@contextlib.contextmanager
def _interrupts_for_this_process_only():
    """Ignore SIGINT while the local cluster spawns its worker processes.

    Ctrl-C in a terminal signals the whole process group: worker processes still importing
    printed KeyboardInterrupt tracebacks, and the half-started cluster was closed by an atexit
    hook with another. A signal ignored when a process is spawned stays ignored in it (Python
    keeps an inherited SIG_IGN), so the workers never see the terminal's Ctrl-C; this process
    gets its handler back once the cluster is up (a Ctrl-C during those seconds of start-up is
    lost: press it again), and then closes the cluster itself (130, one line). A signal mask
    would not do: Dask's event-loop thread, which spawns the workers, unblocks it.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@contextlib.contextmanager
def _quiet_dask_logs():
    """Keep Dask's own log lines (reconnection attempts, lost-connection errors) off stderr: the
    engine reports a lost scheduler itself, in one line."""
    import distributed  # noqa: F401 - configures its loggers first, so that this overrides them

    # asyncio's too: a result fetch abandoned on a lost worker leaves a task whose exception
    # ("Task exception was never retrieved") asyncio logs when the task is collected
    names = ["distributed", "asyncio"] + [name for name in logging.root.manager.loggerDict
                                          if name.startswith("distributed.")]
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        import gc

        gc.collect()     # the abandoned tasks are collected (and their logs dropped) now
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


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
