"""Where the cases of a study run: one executor interface, three backends.

A backend runs ``fn(*job.args)`` for every :class:`Job` and yields one
:class:`Outcome` per job as it finishes, in the order they finish:

* :class:`SerialBackend` — one after the other, in this process;
* :class:`LokyBackend` — a local process pool
  (:func:`joblib.externals.loky.get_reusable_executor`): it needs no scheduler
  process, ports or dashboard, starts in well under a second and is reused by the
  next study of the session. A worker that dies breaks the pool, and every job not
  yet finished is then lost (loky cannot tell which one killed it);
* :class:`DaskBackend` — an existing Dask cluster (``distributed.Client(address)``,
  ``client.submit`` and ``as_completed``). Entering the backend connects, fast and
  before anything is written: :class:`~zerodyn.errors.ClusterError` when the
  scheduler does not answer or has no worker. Dask's nanny restarts a dead worker
  and retries its task, and gives up on that one job alone (``KilledWorker``); a
  scheduler that goes away, or a cluster without workers for
  :data:`WORKER_TIMEOUT_S`, ends the run with ``ClusterError`` after the jobs not
  finished have been reported lost.

A job's own errors are the function's business (a study's case function records
them and never raises); an outcome is *lost* only when the infrastructure failed.

Every worker process is prepared once, before its first job, by
:func:`warm_worker`: it loads the compiled kernels of the study's arms (built, if
needed, once by the parent, which hands its ``ZERODYN_CACHE_DIR`` to local workers)
and imports the modules a case needs, so that no job pays for them; it imports
neither sympy nor python-control. Local workers get one BLAS/OpenMP thread each: the
matrices are small, the parallelism is across jobs. Results come back to the parent,
which alone writes files, so Dask workers need no shared file system (they should
have ``ZERODYN_CACHE_DIR`` pointing to a warm cache; otherwise each host builds the
model once, under a file lock).
"""

from __future__ import annotations

import concurrent.futures
import os
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from zerodyn.errors import ClusterError
from zerodyn.studies.grid import SweepError

__all__ = ["Job", "Outcome", "Backend", "SerialBackend", "LokyBackend", "DaskBackend",
           "make_backend", "check_workers", "available_cores", "warm_worker",
           "describe_error", "HEARTBEAT_S", "WORKER_TIMEOUT_S", "FIRST_WORKER_TIMEOUT_S",
           "PROBE_TIMEOUT_S"]

#: Seconds between checks that a Dask cluster still has workers and a scheduler.
HEARTBEAT_S = 2.0
#: A Dask cluster without workers for this long is given up, s.
WORKER_TIMEOUT_S = 30.0
#: Seconds to wait for the first worker of a Dask cluster.
FIRST_WORKER_TIMEOUT_S = 60.0


@dataclass(frozen=True)
class Job:
    """One unit of a study.

    Attributes
    ----------
    key : str
        Identifies the job and names its record (letters, digits, ``-_.``).
    label : str
        How messages name it (``"EI2=30, m2=1.3"``).
    args : tuple
        Arguments of the study's function (picklable).
    """

    key: str
    label: str
    args: tuple


class Outcome(NamedTuple):
    """A finished job: its ``result``, or ``lost`` (why the infrastructure lost it).

    Parameters
    ----------
    job : Job
        The job that finished.
    result : object
        What the study's function returned for it; None when the job was lost.
    lost : str or None
        Why the backend lost the job (a worker died, the scheduler went away, the
        function raised in a worker), from :func:`describe_error`; None when
        ``result`` is the function's answer.
    """

    job: Job
    result: Any
    lost: str | None


def describe_error(exc: BaseException) -> str:
    """``"Type: message"`` of an exception, on one line's worth of text.

    Parameters
    ----------
    exc : BaseException
        The exception to describe.

    Returns
    -------
    str
        ``"ValueError: bad m2"``; the type's name alone when the message is empty.
    """
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def available_cores() -> int:
    """Cores this process may run on.

    Returns
    -------
    int
        The size of this process's CPU affinity set where the system has one, else
        ``os.cpu_count()`` (1 when unknown).
    """
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def check_workers(workers, scheduler) -> int | None:
    """The number of local workers asked for (None with a scheduler), checked.

    Parameters
    ----------
    workers : int or None
        Local worker processes; None: :func:`available_cores`.
    scheduler : str or None
        Address of a Dask scheduler.

    Returns
    -------
    int or None
        The number of local workers (``available_cores()`` for None); None with a
        scheduler.

    Raises
    ------
    SweepError
        ``workers`` with a scheduler, ``workers < 1``, a blank scheduler address, or
        a scheduler without ``dask[distributed]`` installed.
    """
    if scheduler is not None:
        if workers is not None:
            raise SweepError("workers does not apply with a scheduler: the Dask "
                             "cluster's workers run the cases")
        if not isinstance(scheduler, str) or not scheduler.strip():
            raise SweepError(f"scheduler = {scheduler!r} must be an address like "
                             "tcp://host:port")
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise SweepError("a scheduler address needs dask[distributed] "
                             "(pip install 'dask[distributed]')") from None
        return None
    if workers is None:
        return available_cores()
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) \
            or workers < 1:
        raise SweepError(f"workers = {workers!r} must be an integer >= 1")
    return int(workers)


def warm_worker(n_links: tuple = (2,)) -> None:
    """Prepare a worker process once: load the compiled kernels of the arms with
    ``n_links`` links and import the modules of a case (neither sympy nor
    python-control). An error here is left for the jobs to record.

    Parameters
    ----------
    n_links : tuple of int
        The numbers of links of the arms whose compiled kernels to load.
    """
    try:
        import zerodyn.analysis.stability  # noqa: F401
        import zerodyn.task  # noqa: F401
        from zerodyn.model import load_kernels

        for n in n_links:
            load_kernels(n_links=int(n))
    except Exception:
        pass


class Backend:
    """The executor interface: ``with backend: for outcome in backend.run(fn, jobs)``.

    Attributes
    ----------
    name : str
        ``'serial'``, ``'loky (N workers)'`` or ``'dask <address>'``.
    """

    name = "backend"

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        return None

    def run(self, fn: Callable, jobs: Sequence[Job]) -> Iterator[Outcome]:
        """Run ``fn(*job.args)`` for every job; yield each outcome as it finishes.

        Parameters
        ----------
        fn : callable
            The study's function, called as ``fn(*job.args)`` (picklable for a
            backend with worker processes).
        jobs : sequence of Job
            The jobs to run.

        Yields
        ------
        Outcome
            One per job, in the order the jobs finish (not the order of ``jobs``).
        """
        raise NotImplementedError


class SerialBackend(Backend):
    """Every job in this process, one after the other."""

    name = "serial"

    def run(self, fn, jobs):
        """Run ``fn(*job.args)`` for every job in turn, in this process.

        An exception of ``fn`` propagates (a job is never lost here).

        Parameters
        ----------
        fn : callable
            The study's function.
        jobs : sequence of Job
            The jobs to run, in order.

        Yields
        ------
        Outcome
            One per job, in the order of ``jobs``.
        """
        for job in jobs:
            yield Outcome(job, fn(*job.args), None)


def _worker_env() -> dict:
    from zerodyn.symbolic.codegen import cache_dir

    env = {"ZERODYN_CACHE_DIR": str(cache_dir())}
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env[name] = os.environ.get(name, "1")
    return env


class LokyBackend(Backend):
    """A local pool of ``workers`` processes, each warmed once by :func:`warm_worker`.

    Parameters
    ----------
    workers : int
        Number of worker processes.
    n_links : tuple of int
        The arms whose kernels each worker loads.
    """

    def __init__(self, workers: int, *, n_links: tuple = (2,)):
        self.workers, self.n_links = int(workers), tuple(n_links)
        self.name = f"loky ({self.workers} workers)"

    def run(self, fn, jobs):
        """Run ``fn(*job.args)`` for every job in the pool of worker processes.

        A job whose worker raised or died is yielded as lost (its error in
        ``Outcome.lost``); an interruption cancels the pending jobs and stops the
        workers.

        Parameters
        ----------
        fn : callable
            The study's function (picklable).
        jobs : sequence of Job
            The jobs to run.

        Yields
        ------
        Outcome
            One per job, as each finishes.
        """
        from joblib.externals.loky import get_reusable_executor

        executor = get_reusable_executor(max_workers=self.workers, env=_worker_env(),
                                         initializer=warm_worker,
                                         initargs=(self.n_links,))
        futures = {executor.submit(fn, *job.args): job for job in jobs}
        pending = set(futures)
        try:
            while pending:
                finished, pending = concurrent.futures.wait(
                    pending, return_when=concurrent.futures.FIRST_COMPLETED)
                for fut in finished:
                    try:
                        result = fut.result()
                    except Exception as exc:
                        yield Outcome(futures[fut], None, describe_error(exc))
                    else:
                        yield Outcome(futures[fut], result, None)
        except BaseException:
            # the shutdown fails the pending futures itself (cancelling them first made
            # its manager thread raise InvalidStateError: CANCELLED), and that thread
            # can still trip over the work items being dropped (KeyError) while the
            # pool is killed: its errors after an abandoned pool are no news
            _silence_loky_manager()
            executor.shutdown(wait=False, kill_workers=True)
            raise


def _silence_loky_manager() -> None:
    """From now on, drop the uncaught errors of loky's executor manager thread (the
    thread of a pool this process has given up; every other thread's go to the
    previous :func:`threading.excepthook`)."""
    import threading

    previous = threading.excepthook
    if getattr(previous, "_zerodyn_loky", False):
        return

    def hook(args):
        if args.thread is not None and args.thread.name == "ExecutorManagerThread":
            return
        previous(args)

    hook._zerodyn_loky = True
    threading.excepthook = hook


class _quiet_dask:
    """Silence the distributed, tornado and asyncio loggers while a study talks to a
    cluster: a scheduler that dies makes them print tracebacks; the study reports it
    in one line instead."""

    names = ("distributed", "tornado", "asyncio")

    def __enter__(self):
        import logging

        loggers = [logging.getLogger(n) for n in self.names] + [
            logging.getLogger(n) for n in list(logging.root.manager.loggerDict)
            if n.split(".")[0] in self.names]
        self._disabled = {lg: lg.disabled for lg in loggers}
        for lg in loggers:
            lg.disabled = True
        return self

    def __exit__(self, *exc):
        for lg, disabled in self._disabled.items():
            lg.disabled = disabled


#: Seconds a scheduler address has to connect and to send its handshake.
PROBE_TIMEOUT_S = 5.0
#: Largest first message accepted as a Dask handshake, bytes (one is about 300).
_HANDSHAKE_MAX_BYTES = 1 << 20


def _probe(address: str, scheme: str, host: str, port: int) -> None:
    """Refuse, within :data:`PROBE_TIMEOUT_S` each for connecting and answering, an
    address where nothing listens (:class:`ClusterError`, a failure) or where
    something else than a Dask scheduler listens (:class:`SweepError`, bad input).

    A Dask TCP listener writes its handshake as soon as it accepts a connection
    (``distributed.comm.core.Listener.on_connection``), one message framed as every
    message of ``distributed.comm.tcp``: an unsigned 64-bit little-endian length,
    then that many bytes. An HTTP server (the dashboard port) says nothing until it
    is asked; another service's greeting read as that length is absurd (an SSH
    banner gave the client 3 EiB to allocate). TLS speaks first from the client, so
    a ``tls://`` address is only connected to.
    """
    import struct

    try:   # a dead address fails here in well under a second instead of 20 s
        sock = socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S)
    except OSError as exc:
        raise ClusterError(f"cannot connect to the Dask scheduler at {address}: "
                           f"{exc.strerror or describe_error(exc)}") from None
    with sock:
        if scheme != "tcp":
            return
        head = b""
        try:
            while len(head) < 8:
                chunk = sock.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
        except OSError:                  # socket.timeout included
            pass
    not_dask = (f"scheduler = {address!r} does not answer as a Dask scheduler")
    if len(head) < 8:
        raise SweepError(f"{not_dask}: no handshake within {PROBE_TIMEOUT_S:g} s (an "
                         "HTTP server such as the dashboard port says nothing until "
                         "asked); give the scheduler's tcp:// address")
    (size,) = struct.unpack("<Q", head)
    if not 0 < size <= _HANDSHAKE_MAX_BYTES:
        raise SweepError(f"{not_dask}: its first message announces {size} bytes, not "
                         "a handshake; give the scheduler's tcp:// address")


def _connect(address: str):
    """A ``distributed.Client`` on a scheduler that answers and has a worker; raises
    :class:`ClusterError` fast (before any file is written) otherwise."""
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host = port = None
    if parts.scheme not in ("tcp", "tls") or not host or not port:
        raise SweepError(f"scheduler = {address!r} must be an address like "
                         "tcp://host:port")
    _probe(address, parts.scheme, host, port)
    from distributed import Client

    with _quiet_dask():
        try:
            client = Client(address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise ClusterError(f"cannot connect to the Dask scheduler at {address}: "
                               f"{describe_error(exc)}") from None
        try:
            client.wait_for_workers(1, timeout=FIRST_WORKER_TIMEOUT_S)
        except (TimeoutError, OSError):
            client.close(timeout=5)
            raise ClusterError(f"the Dask scheduler at {address} has no workers "
                               f"(waited {FIRST_WORKER_TIMEOUT_S:g} s)") from None
    return client


class DaskBackend(Backend):
    """The workers of an existing Dask cluster, each warmed once by
    :func:`warm_worker`.

    Parameters
    ----------
    address : str
        ``tcp://host:port`` of the scheduler.
    n_links : tuple of int
        The arms whose kernels each worker loads.
    """

    def __init__(self, address: str, *, n_links: tuple = (2,)):
        self.address, self.n_links = address, tuple(n_links)
        self.name = f"dask {address}"
        self._client = None

    def __enter__(self):
        # quiet from the connection to the closing of the client: a scheduler that
        # went away makes the client log tracebacks while it closes
        self._quiet = _quiet_dask().__enter__()
        try:
            self._client = _connect(self.address)
        except BaseException:
            self._quiet.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc):
        try:
            if self._client is not None:
                try:
                    self._client.close(timeout=5)
                except Exception:
                    pass
                self._client = None
        finally:
            self._quiet.__exit__(None, None, None)

    def run(self, fn, jobs):
        """Run ``fn(*job.args)`` for every job on the Dask cluster.

        Each worker is warmed first (:func:`warm_worker`); a job the cluster lost
        (its worker died, the scheduler went away) is yielded as lost.

        Parameters
        ----------
        fn : callable
            The study's function (picklable).
        jobs : sequence of Job
            The jobs to run.

        Yields
        ------
        Outcome
            One per job, as each finishes.

        Raises
        ------
        RuntimeError
            The backend has not been entered (``with backend:``).
        """
        from distributed import as_completed

        client = self._client
        if client is None:
            raise RuntimeError("enter the DaskBackend (with backend: ...) before running")
        address = client.scheduler.address
        futures = {}
        try:
            warm = [client.submit(warm_worker, self.n_links, workers=[w],
                                  allow_other_workers=False, pure=False,
                                  key=f"zerodyn-warm-{os.urandom(4).hex()}")
                    for w in client.scheduler_info()["workers"]]
            client.gather(warm, errors="skip")
            del warm
            for job in jobs:
                fut = client.submit(fn, *job.args, pure=False,
                                    key=f"zerodyn-{job.key}-{os.urandom(4).hex()}")
                futures[fut.key] = (fut, job)
            no_workers_since = None
            ready = as_completed([f for f, _ in futures.values()], loop=client.loop)
            last_beat = time.monotonic()
            while futures:
                finished = ready.next_batch(block=False) if ready.has_ready() else []
                for fut in finished:
                    job = futures.pop(fut.key)[1]
                    try:
                        # bounded: a result whose worker died before it was fetched
                        # is recomputed by the scheduler, and would be waited for
                        # forever
                        result = fut.result(timeout=WORKER_TIMEOUT_S)
                    except TimeoutError:
                        fut.cancel()
                        yield Outcome(job, None, "its result could not be fetched "
                                      f"within {WORKER_TIMEOUT_S:g} s (the worker "
                                      "holding it died)")
                        continue
                    except Exception as exc:
                        if client.status != "running":     # lost with the scheduler
                            futures[fut.key] = (fut, job)
                            raise ClusterError(f"the Dask scheduler at {address} "
                                               "went away") from None
                        yield Outcome(job, None, describe_error(exc))
                    else:
                        yield Outcome(job, result, None)
                    fut.release()
                if finished:
                    continue
                time.sleep(0.05)
                if time.monotonic() - last_beat < HEARTBEAT_S:
                    continue
                last_beat = time.monotonic()
                # heartbeat: is the scheduler alive, does it still have workers?
                if client.status != "running":
                    raise ClusterError(f"the Dask scheduler at {address} went away")
                try:
                    n_workers = len(client.nthreads())
                except (OSError, TimeoutError):
                    raise ClusterError(f"the Dask scheduler at {address} went "
                                       "away") from None
                if n_workers:
                    no_workers_since = None
                elif no_workers_since is None:
                    no_workers_since = time.monotonic()
                elif time.monotonic() - no_workers_since > WORKER_TIMEOUT_S:
                    raise ClusterError(f"the Dask cluster at {address} has had no "
                                       f"workers for {WORKER_TIMEOUT_S:g} s")
        except ClusterError as exc:
            left = list(futures.values())
            futures.clear()
            try:
                client.cancel([f for f, _ in left])
            except Exception:
                pass
            for _, job in left:
                yield Outcome(job, None, str(exc))
            raise
        except BaseException:
            if futures:
                client.cancel([f for f, _ in futures.values()])
            raise


def make_backend(workers: int | None, scheduler: str | None, n_jobs: int, *,
                 n_links: tuple = (2,)) -> Backend:
    """The backend for ``n_jobs`` jobs: Dask with a scheduler, serial for one worker
    or at most one job, otherwise a local pool of ``min(workers, n_jobs)`` processes.

    Parameters
    ----------
    workers : int or None
        The value :func:`check_workers` returned (None with a scheduler).
    scheduler : str or None
        Address of a Dask scheduler; None for local workers.
    n_jobs : int
        How many jobs the study will run.
    n_links : tuple of int
        The numbers of links of the arms whose kernels the workers load.

    Returns
    -------
    Backend
        A :class:`DaskBackend`, :class:`SerialBackend` or :class:`LokyBackend`.
    """
    if scheduler is not None:
        return DaskBackend(scheduler, n_links=n_links)
    if workers is None or workers == 1 or n_jobs <= 1:
        return SerialBackend()
    return LokyBackend(min(workers, n_jobs), n_links=n_links)
