"""Where independent work runs: here, in forked processes on the other cores, or on a Ray cluster.

The stages take no process decisions: a stage with independent parts (the two halves of the IK,
the checks beside the analysis, the variants of a sweep) takes an ``executor`` and hands it calls.
Every executor has the shape of :class:`concurrent.futures.Executor`: ``submit(fn, *args)``
returns a :class:`~concurrent.futures.Future` whose ``result()`` is ``fn``'s value or raises what
``fn`` raised, and whose ``cancel()`` stops the call if it still runs; ``map``, ``shutdown`` and
``with`` as in the standard library; ``workers`` says how many calls run at once and ``name``
what runs them.

- :class:`SerialExecutor` (the library's default) runs each call at once, here.
- :class:`ForkingExecutor` (the command line's) runs each call in a forked child process: the
  child inherits everything by fork (the cell model, placo's solver, the arrays) and only the
  value crosses back. A child that submits runs its calls inline (no grandchildren), and so does
  a machine with one core or without fork.
- :class:`RayExecutor` runs each call as a Ray task (the optional ``sweep`` extra: ``pip install
  -e ".[sweep]"``): the function and its arguments are pickled, so it suits calls of plain data
  (a cell file's path, overrides), not calls that share this process's objects.

All run every call with BLAS on one thread (:func:`one_blas_thread`): the work already runs one
process per core, and BLAS threads on top of them only compete for the cores.

The futures of a forked call or a Ray task are collected when asked for (no thread waits for
them): :func:`wait_first` and :func:`map_unordered` wait on any executor's futures.
:func:`robotpolish.runtime.graph.run_graph` runs a small dependency graph of named tasks on an
executor.
"""

from __future__ import annotations

import concurrent.futures as cf
import ctypes
import ctypes.util
import gc
import logging
import multiprocessing as mp
import os
import resource
import shutil
import signal
import socket
import time
import weakref
from multiprocessing.connection import wait
from typing import Any, Callable, Iterable, Iterator, TypeVar

from threadpoolctl import threadpool_limits

from robotpolish.errors import RobotpolishError
from robotpolish.runtime import heavy, ray_cluster

T = TypeVar("T")
Future = cf.Future
Say = Callable[[str], None]


def one_blas_thread():
    """A context in which BLAS (OpenBLAS under numpy and scipy) runs on one thread."""
    return threadpool_limits(limits=1, user_api="blas")


def _quiet(msg: str) -> None:
    pass


# --------------------------------------------------------------------------- the interface


class Executor(cf.Executor):
    """The executors' common part: :meth:`map` keeps at most :attr:`workers` calls running.

    Attributes:
        name: what runs the calls (``serial``, ``fork``, ``ray``).
        workers: how many calls run at once.
    """

    name = "serial"
    _workers = 1

    def __init__(self) -> None:
        self._shut = False

    @property
    def workers(self) -> int:
        return self._workers

    def _check_open(self) -> None:
        if self._shut:
            raise RuntimeError("cannot submit a call after shutdown")

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """No more calls."""
        self._shut = True

    def terminate(self) -> None:
        """No more calls, and the calls still running stopped at once (the process is told to end)."""
        self.shutdown(wait=False, cancel_futures=True)

    def map(self, fn: Callable[..., T], *iterables: Iterable[Any], timeout: float | None = None,
            chunksize: int = 1) -> Iterator[T]:
        """``fn(*args)`` for each ``args`` of ``zip(*iterables)``, in order, at most
        :attr:`workers` running at once (``timeout`` and ``chunksize`` are not used)."""
        ready: dict[int, T] = {}
        nxt = 0
        for i, value in map_unordered(self, fn, zip(*iterables)):
            ready[i] = value
            while nxt in ready:
                yield ready.pop(nxt)
                nxt += 1


class SerialExecutor(Executor):
    """Runs every call at once, in this process."""

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        self._check_open()
        f: Future[T] = Future()
        try:
            with one_blas_thread():
                value = fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - raised at result(), like a forked call's
            f.set_exception(exc)
        else:
            f.set_result(value)
        return f


class _Collected(Future):
    """A future whose outcome is collected when asked for (:meth:`_collect`), not pushed by a thread."""

    def _collect(self, timeout: float | None) -> None:  # pragma: no cover - interface
        """Set the outcome if it arrives within ``timeout`` [s] (None: wait for it)."""
        raise NotImplementedError

    @classmethod
    def _wait_any(cls, futures: list, timeout: float | None) -> None:  # pragma: no cover - interface
        """Return once one of ``futures`` (of this class, unfinished) has its outcome, or after ``timeout`` [s]."""
        raise NotImplementedError

    def done(self) -> bool:
        if not super().done():
            self._collect(0)
        return super().done()

    def result(self, timeout: float | None = None):
        if not super().done():
            self._collect(timeout)
        return super().result(timeout=0)

    def exception(self, timeout: float | None = None):
        if not super().done():
            self._collect(timeout)
        return super().exception(timeout=0)


def _wait_others(futures: list, timeout: float | None) -> None:
    cf.wait(futures, timeout=timeout, return_when=cf.FIRST_COMPLETED)


def wait_first(futures: Iterable[Future]) -> Future:
    """One finished future of ``futures`` (the first finished in their order; waits for one)."""
    futures = list(futures)
    if not futures:
        raise ValueError("no futures to wait for")
    while True:
        for f in futures:
            if f.done():
                return f
        kinds: dict[Callable, list] = {}
        for f in futures:
            kinds.setdefault(type(f)._wait_any if isinstance(f, _Collected) else _wait_others, []).append(f)
        # one kind (the usual case): wait on it; several: look at each in turn
        for waiter, group in kinds.items():
            waiter(group, None if len(kinds) == 1 else 0.01)


def map_unordered(executor, fn: Callable[..., T], items: Iterable[tuple]) -> Iterator[tuple[int, T]]:
    """``(index, fn(*items[index]))`` as each call ends, at most ``executor.workers`` running at
    once; the calls still running are cancelled when the caller stops early or a call fails."""
    todo = enumerate(items)
    running: dict[Future, int] = {}
    try:
        while True:
            for i, args in todo:
                running[executor.submit(fn, *args)] = i
                if len(running) >= max(1, executor.workers):
                    break
            if not running:
                return
            f = wait_first(running)
            i = running.pop(f)
            yield i, f.result()
    finally:
        for f in running:
            f.cancel()


# --------------------------------------------------------------------------- forked processes


def _die_with_parent(parent: int) -> None:
    """Ask Linux to end this child when its parent ends (a parent killed by SIGKILL leaves no
    orphan computing, or blocked on a pipe nobody reads)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the children are daemons, ended at a normal exit
        return
    if os.getppid() != parent:  # the parent ended before the request
        os._exit(1)


def _child(conn, fn, args, kwargs, parent):
    # SIGTERM ends a child at once: the parent's handler (raise where the program is) inherited by
    # fork would have it report an error down a pipe nobody reads any more, and block there. It
    # came blocked from the fork (:class:`_Forked`): one sent before this line is delivered now,
    # to the default action, not lost between the two handlers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})
    _die_with_parent(parent)
    # the objects inherited from the parent are left out of this child's garbage collections: a
    # full collection would walk (and write to, so copy) every page of the parent's heap
    gc.freeze()
    try:
        with one_blas_thread():
            conn.send(("ok", fn(*args, **kwargs)))
    except BaseException as exc:  # noqa: BLE001 - handed to the parent, which raises it
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle
            conn.send(("error", RobotpolishError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


#: how long a cancelled child is given to end on SIGTERM before SIGKILL [s]
CANCEL_WAIT = 5.0


class _Forked(_Collected):
    """A call running in a forked child; its value comes back down a pipe."""

    def __init__(self, ctx, fn, args, kwargs):
        super().__init__()
        parent, child = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(child, fn, args, kwargs, os.getpid()), daemon=True)
        # the child starts with SIGTERM blocked, until it has the default action (:func:`_child`)
        blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
        try:
            self._proc.start()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        child.close()
        self._conn = parent

    def _collect(self, timeout: float | None) -> None:
        if not self._conn.poll(timeout):
            return
        try:
            kind, value = self._conn.recv()
        except EOFError:
            self._proc.join()
            self.set_exception(RobotpolishError(f"a worker process stopped (exit status {self._proc.exitcode}); "
                                                "see the message above"))
            return
        finally:
            self._conn.close()
        self._proc.join()
        if kind == "error":
            self.set_exception(value)
        else:
            self.set_result(value)

    @classmethod
    def _wait_any(cls, futures: list, timeout: float | None) -> None:
        wait([f._conn for f in futures], timeout)

    def cancel(self) -> bool:
        if not super(_Collected, self).done() and self._proc.is_alive():
            self._conn.close()  # a child writing its value meets a closed pipe, not a reader that never comes
            self._proc.terminate()
            self._proc.join(CANCEL_WAIT)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join()
        return super().cancel()


def can_fork() -> bool:
    """Whether this machine forks and has a second core to give a child."""
    return (os.cpu_count() or 1) >= 2 and "fork" in mp.get_all_start_methods()


class ForkingExecutor(Executor):
    """Runs every call in a forked child process (inline in a child, or without fork).

    Making one puts this process's BLAS on one thread as well, for the rest of the process: the
    work done here goes on beside the children, one process per core.
    """

    name = "fork"

    def __init__(self) -> None:
        super().__init__()
        self._pid = os.getpid()
        self._workers = (os.cpu_count() or 1) if can_fork() else 1
        self._blas = one_blas_thread()  # applied now, for the rest of this process
        self._calls: weakref.WeakSet[_Forked] = weakref.WeakSet()

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        self._check_open()
        if self.workers < 2 or os.getpid() != self._pid:
            return SerialExecutor().submit(fn, *args, **kwargs)
        call = _Forked(mp.get_context("fork"), fn, args, kwargs)
        self._calls.add(call)
        return call

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """No more calls; ``cancel_futures`` stops the children still running, ``wait`` waits for
        the others."""
        self._shut = True
        for call in list(self._calls):
            if cancel_futures:
                call.cancel()
            elif wait and not call.cancelled():
                call.exception()


# --------------------------------------------------------------------------- Ray


def _ray_call(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` in a Ray worker, BLAS on one thread."""
    with one_blas_thread():
        return fn(*args, **kwargs)


#: the longest one ``ray.wait`` waits [s]: a signal's Python handler runs when it returns
_RAY_WAIT = 0.2


class _RayTask(_Collected):
    """A call running as a Ray task."""

    def __init__(self, ray, ref, cancel_remote: bool = True):
        super().__init__()
        self._ray, self._ref, self._cancel_remote = ray, ref, cancel_remote

    def _collect(self, timeout: float | None) -> None:
        ready, _ = self._ray.wait([self._ref], num_returns=1, timeout=_RAY_WAIT if timeout is None else timeout)
        while not ready and timeout is None:
            ready, _ = self._ray.wait([self._ref], num_returns=1, timeout=_RAY_WAIT)
        if not ready:
            return
        try:
            value = self._ray.get(self._ref)
        except self._ray.exceptions.RayTaskError as exc:  # what the call raised, as its own type
            self.set_exception(exc.as_instanceof_cause())
        except Exception as exc:  # noqa: BLE001 - a worker that died, a cancelled task
            self.set_exception(exc)
        else:
            self.set_result(value)

    @classmethod
    def _wait_any(cls, futures: list, timeout: float | None) -> None:
        # at most _RAY_WAIT at a time: Python runs a signal's handler (SIGTERM) between two waits only
        futures[0]._ray.wait([f._ref for f in futures], num_returns=1,
                             timeout=_RAY_WAIT if timeout is None else min(timeout, _RAY_WAIT))

    def cancel(self) -> bool:
        """Cancelled here; on a cluster this process did not start also in Ray (a local cluster's
        tasks end with it: Ray's driver can abort shutting down just after ``ray.cancel``)."""
        if self._cancel_remote and not super(_Collected, self).done():
            self._ray.cancel(self._ref, force=True)
        return super().cancel()


class RayExecutor(Executor):
    """Runs every call as a Ray task (one CPU each) on a local cluster it starts (``num_cpus``
    workers, default one per core) or on the cluster at ``address``; the cluster starts (or is
    joined) at the first call or the first look at :attr:`workers`, and :meth:`shutdown` ends what
    it started or joined. A Ray session already open in this process is used as it is and left
    open. With ``address``, robotpolish and the files the calls read must exist at the same paths
    on every node. An ImportError without Ray.

    A local cluster keeps its logs and sockets in a folder of its own (short enough for a Unix
    socket's path), removed at :meth:`shutdown`; :meth:`terminate` kills it without Ray
    (:mod:`robotpolish.runtime.ray_cluster`). This process keeps its own SIGTERM handler (Ray's
    would exit with status 15 and leave the cluster running). With ``fallback``, a local cluster
    that cannot start (e.g. under a memory limit) leaves the calls to this process, saying so.
    """

    name = "ray"

    def __init__(self, address: str | None = None, *, num_cpus: int | None = None, say: Say | None = None,
                 fallback: bool = False):
        super().__init__()
        self._ray = heavy.ray()
        self.address, self.num_cpus, self.say, self.fallback = address, num_cpus, say or _quiet, fallback
        self._remote: Any = None
        self._serial: SerialExecutor | None = None
        self._owned = False
        self._temp_dir: str | None = None
        self._roots: set[int] = set()  # the processes the local cluster's start added below this one
        self._workers = 0
        self.start_seconds = 0.0  # [s] to start or join the cluster

    def _start(self) -> None:
        if self._remote is not None or self._serial is not None:
            return
        self._check_open()
        ray = self._ray
        self._owned = not ray.is_initialized()
        if self._owned:
            t = time.perf_counter()
            try:
                self._init()
            except RobotpolishError:
                raise
            except Exception as exc:  # Ray's own errors have no common root
                self._end()
                if self.address or not self.fallback:
                    raise RobotpolishError(f"the Ray cluster did not start: {_first_line(exc)}") from None
                self.say(f"engine: the local Ray cluster did not start ({_first_line(exc)}): running serially "
                         "in this process")
                self.name, self._serial, self._workers = "serial", SerialExecutor(), 1
                return
            self.start_seconds = time.perf_counter() - t
        self._workers = int(ray.cluster_resources().get("CPU", 1))
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
        where = (f"the Ray cluster at {self.address}" if self.address else "a local Ray cluster") if self._owned \
            else "the Ray session already open"
        self.say(f"engine: {where}, {self._workers} CPU"
                 + (f" (started in {self.start_seconds:.1f} s)" if self._owned else ""))

    def _init(self) -> None:
        """``ray.init`` of a local cluster in its own folder, or of the one at the address (which
        must answer first: Ray itself retries an address that does not for minutes)."""
        options = {"include_dashboard": False, "log_to_driver": False, "logging_level": logging.WARNING,
                   "configure_logging": True}
        handler = signal.getsignal(signal.SIGTERM)
        try:
            if self.address:
                _check_address(self.address)
                self._ray.init(address=self.address, **options)
            else:
                _check_address_space()
                self._temp_dir = ray_cluster.ray_temp_dir()
                before = set(ray_cluster.descendants(os.getpid()))
                self._ray.init(num_cpus=self.num_cpus or os.cpu_count() or 1, _temp_dir=self._temp_dir, **options)
                self._roots = set(ray_cluster.descendants(os.getpid())) - before
        finally:
            if handler is not None:
                signal.signal(signal.SIGTERM, handler)

    @property
    def workers(self) -> int:
        self._start()
        return self._workers

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> Future[T]:
        self._start()
        self._check_open()
        if self._serial is not None:
            return self._serial.submit(fn, *args, **kwargs)
        return _RayTask(self._ray, self._remote.remote(fn, *args, **kwargs), cancel_remote=not self._roots)

    def terminate(self) -> None:
        """No more calls; a local cluster this executor started is killed with what runs on it, its
        folder removed, without a call to Ray (whose driver can abort there): this process's Ray
        session is then gone, and the process must end (:func:`ray_cluster.session_abandoned`)."""
        self._shut = True
        if not (self._owned and self._roots):
            return self._end()
        ray_cluster.kill_cluster(self._roots, self._temp_dir)
        ray_cluster.mark_abandoned()
        self._owned, self._temp_dir, self._roots = False, None, set()

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        """No more calls; ends the cluster this executor started or joined (what still runs with it)
        and removes the local cluster's folder."""
        self._shut = True
        self._end()

    def _end(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned, self._roots = False, set()
        if self._temp_dir:
            shutil.rmtree(self._temp_dir, ignore_errors=True)
            self._temp_dir = None


def _check_address(address: str, timeout: float = 5.0) -> None:
    """Refuse a ``host:port`` Ray address where nothing answers within ``timeout`` [s]."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", a ray:// client address: Ray decides
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise RobotpolishError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc})") from None


#: the address space [bytes] below which a local Ray cluster is not started: under an address-space
#: limit (``ulimit -v``) of 6 and 8 GiB Ray 2.61's raylet crashed or its start timed out after 40 s;
#: under 12 GiB it started (measured on a 2-core Linux machine; no Ray documentation states a minimum)
RAY_MIN_ADDRESS_SPACE = 12 * 2**30


def _check_address_space() -> None:
    """Raise OSError where this process's address-space limit is below :data:`RAY_MIN_ADDRESS_SPACE`."""
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY and soft < RAY_MIN_ADDRESS_SPACE:
        raise OSError(f"no local Ray cluster under an address-space limit below {RAY_MIN_ADDRESS_SPACE / 2**30:.0f} "
                      f"GiB; this process has {soft / 2**30:.1f} GiB (ulimit -v)")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:200]


def make_executor(engine: str = "auto", address: str | None = None, say: Say | None = None) -> Executor:
    """The executor named ``engine``: ``ray`` (an error without Ray), ``fork``, ``serial``, or
    ``auto`` (Ray when installed, else serial, saying so). ``address`` joins a Ray cluster (needs Ray)."""
    say = say or _quiet
    if engine not in ("auto", "ray", "fork", "serial"):
        raise RobotpolishError(f"unknown engine {engine!r}; expected auto, ray, fork or serial")
    if engine in ("serial", "fork"):
        if address:
            raise RobotpolishError("--address joins a Ray cluster: it needs --engine ray or auto")
        ex: Executor = SerialExecutor() if engine == "serial" else ForkingExecutor()
        say("engine: serial, in this process" if ex.workers == 1 else f"engine: {ex.workers} forked processes")
        return ex
    try:
        return RayExecutor(address, say=say, fallback=engine == "auto")
    except ImportError:
        if engine == "ray" or address:
            raise RobotpolishError('Ray is not installed: pip install -e ".[sweep]" (or use --engine serial)') \
                from None
        say('engine: Ray is not installed (pip install -e ".[sweep]"): running serially in this process')
        return SerialExecutor()
