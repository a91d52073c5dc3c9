"""Where independent jobs are computed: this process, a local process pool, or a Dask cluster.

One small interface, :class:`Executor`, serves every place that runs
independent jobs: sweeps (:func:`~shearzone_graph.sweep.run_sweep`), replicas
of one scene (:func:`~shearzone_graph.dynamics.run_replicas`) and the
validation entries. ``imap_unordered(fn, items)`` yields ``(item, value,
error)`` as each job finishes; callers that need order sort by the item.
Jobs take and return picklable objects and depend only on their item, so
results never depend on the executor, the number of workers or scheduling.
"""

from __future__ import annotations

import ast
import os
import re
import sys
import warnings
from collections.abc import Callable, Iterable, Iterator
from functools import partial

from ._signals import held, interrupt_behind

__all__ = ["Executor", "LocalExecutor", "DaskExecutor", "ExecutorError", "make_executor",
           "unguarded_main_call", "scheduler_address", "SCHEDULER_SCHEMES",
           "available_cpus"]


class ExecutorError(ValueError):
    """The executor cannot start (no Dask installed, scheduler unreachable)."""


def _indexed(fn: Callable, pair: tuple):
    return fn(pair[1])


class Executor:
    """Where jobs are computed.

    ``imap_unordered(fn, items)`` yields ``(item, value, error)`` as each job
    finishes, in any order; exactly one of ``value``/``error`` is ``None``.
    Use it as a context manager so that workers are stopped on exit.
    """

    name = "executor"

    def imap_unordered(self, fn: Callable, items: Iterable) -> Iterator[tuple]:
        """Yield ``(item, fn(item), None)`` or ``(item, None, exception)`` per item."""
        raise NotImplementedError  # pragma: no cover - interface

    def map(self, fn: Callable, items: Iterable) -> list:
        """``[fn(item) for item in items]`` computed by this executor, in the items' order.

        Parameters
        ----------
        fn : callable
            A picklable function of one item.
        items : iterable
            Picklable items.

        Returns
        -------
        list
            The values, in the order of ``items``.

        Raises
        ------
        Exception
            The first error of a job to fail; the remaining jobs are cancelled.
        """
        items = list(items)
        values: list = [None] * len(items)
        for (i, _), value, error in self.imap_unordered(partial(_indexed, fn),
                                                        list(enumerate(items))):
            if error is not None:
                raise error
            values[i] = value
        return values

    def close(self) -> None:
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _is_main_test(test) -> bool:
    """Whether an ``if`` tests ``__name__ == "__main__"`` (either way round)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    return (any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides)
            and any(isinstance(x, ast.Constant) and x.value == "__main__" for x in sides))


def unguarded_main_call() -> tuple[str, int] | None:
    """``(script, line)`` if this call comes from a script's top-level code outside an
    ``if __name__ == "__main__":`` block, else None.

    A worker process started by the fork server (or by spawn) imports the main script
    again; code at its top level that starts workers then runs once more in every
    worker, which multiprocessing stops with "An attempt has been made to start a new
    process before the current process has finished its bootstrapping phase". Notebooks,
    ``python -c`` and guarded scripts give None.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if main is None or not path or not os.path.isfile(path):
        return None
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "<module>"
                                     and frame.f_globals is vars(main)):
        frame = frame.f_back
    if frame is None:
        return None
    line = frame.f_lineno
    try:
        with open(path, "rb") as fh:
            tree = ast.parse(fh.read())
    except (OSError, SyntaxError, ValueError):
        return None
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_main_test(node.test) \
                and node.lineno <= line <= (node.end_lineno or node.lineno):
            return None
    return path, line


class LocalExecutor(Executor):
    """A local process pool of ``jobs`` workers; ``jobs=1`` computes in this process.

    The workers are forked from a fork server that first imports ``preload``: by
    default the sweep and :mod:`shearzone_graph._forkserver`, which loads what
    every worker of a run needs (the libraries, numba's set-up and its cached
    kernels) once, in the fork server, instead of once per worker.
    """

    name = "local"

    def __init__(self, jobs: int | None = None,
                 preload: tuple[str, ...] = ("shearzone_graph.sweep", "shearzone_graph._forkserver")):
        self.jobs = max(1, int(jobs or available_cpus()))
        self.preload = tuple(preload)
        self._pool = None

    def imap_unordered(self, fn, items):
        items = list(items)
        serial = self.jobs == 1 or len(items) <= 1
        where = None if serial else unguarded_main_call()
        if where is not None:
            script, line = where
            warnings.warn_explicit(
                "worker processes would run this script's top level again, so the jobs run "
                "one after another in this process; to use several cores, put the work "
                "under 'if __name__ == \"__main__\":'", RuntimeWarning, script, line)
            serial = True
        if serial:
            for it in items:
                try:
                    v = fn(it)
                except Exception as exc:  # noqa: BLE001 - reported per run by the caller
                    interrupt = interrupt_behind(exc)
                    if interrupt is not None:   # an interrupt, disguised: not a failed run
                        raise interrupt from None
                    yield it, None, exc
                else:
                    yield it, v, None
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Not fork: this process may hold threads (tqdm's monitor, BLAS, Dask),
        # and forking a threaded process can deadlock. The fork server imports
        # the package once and forks clean workers from it.
        if "forkserver" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(list(self.preload))
        else:  # pragma: no cover - Windows, macOS without forkserver
            ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(items)), mp_context=ctx)
        try:
            # a worker half-started when an interrupt unwinds this process would be left
            # to fail on its own, with a traceback, after this process has gone
            with held(block_sigint=True):
                futs = {self._pool.submit(fn, it): it for it in items}
            for f in as_completed(futs):
                exc = f.exception()
                yield futs[f], (None if exc else f.result()), exc
        except BaseException:
            # interrupted (Ctrl-C, SIGTERM) or closed early: stop the workers now rather
            # than let them finish runs whose results nobody will store
            self._terminate()
            raise
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None

    def _terminate(self) -> None:
        pool = self._pool
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:   # gone before this process exits and frees what they share
            proc.join(timeout=5)
        pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None

    def close(self) -> None:
        self._terminate()

    def describe(self) -> str:
        return f"local process pool, {self.jobs} worker(s)"


#: The address schemes of a Dask scheduler that ``shearzone sweep`` can reach, and what each is.
SCHEDULER_SCHEMES = {"tcp": "TCP", "tls": "TCP with TLS (Dask's TLS settings give the keys)",
                     "ws": "a websocket", "wss": "a websocket with TLS"}
#: The port of a scheduler address that names none (Dask's own default).
DEFAULT_SCHEDULER_PORT = 8786

_HOST_LABEL = re.compile(r"(?!-)[A-Za-z0-9_-]{1,63}(?<!-)")


def scheduler_address(text: str) -> str:
    """``text`` checked as a Dask scheduler address, in full: ``SCHEME://HOST:PORT``.

    The scheme is one of :data:`SCHEDULER_SCHEMES` (``tcp`` if none is given); the host a
    name, an IPv4 address or an IPv6 address in brackets (``tcp://[::1]:8786``); the port
    1 to 65535 (:data:`DEFAULT_SCHEDULER_PORT` if none). Nothing is contacted.

    Raises
    ------
    ValueError
        One line saying what is wrong (``inproc://`` and ``ucx://`` are refused: the first
        lives inside one process, the second needs UCX, which the package does not support).
    """
    import ipaddress

    shown = repr(text[:80]) + ("..." if len(text) > 80 else "")
    if not text or not text.isprintable() or any(c.isspace() for c in text):
        raise ValueError(f"{shown} is not an address: give SCHEME://HOST:PORT, e.g. "
                         "tcp://head:8786")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    scheme = scheme.lower()
    kinds = ", ".join(f"{k}://" for k in SCHEDULER_SCHEMES)
    if scheme == "inproc":
        raise ValueError(f"{shown}: an inproc:// scheduler lives inside one Python process; "
                         f"a sweep reaches one over {kinds}")
    if scheme == "ucx":
        raise ValueError(f"{shown}: ucx:// needs UCX (distributed-ucxx), which shearzone "
                         f"sweep does not support; use {kinds}")
    if scheme not in SCHEDULER_SCHEMES:
        raise ValueError(f"{shown}: unknown scheme {scheme + '://'!r}; use {kinds}")
    if rest.startswith("["):
        host, close, port = rest[1:].partition("]")
        if not close or (port and not port.startswith(":")):
            raise ValueError(f"{shown}: an IPv6 address goes in brackets, then :PORT "
                             "(tcp://[::1]:8786)")
        port = port[1:] if port else ""
        try:
            ipaddress.IPv6Address(host)
        except ValueError:
            raise ValueError(f"{shown}: {host!r} is not an IPv6 address") from None
        where = f"[{host}]"
    else:
        if rest.count(":") > 1:
            raise ValueError(f"{shown}: an IPv6 address goes in brackets (tcp://[::1]:8786)")
        host, colon, port = rest.partition(":")
        if colon and not port:
            raise ValueError(f"{shown}: no port after ':'; give one in 1..65535 or none "
                             f"({DEFAULT_SCHEDULER_PORT})")
        if not host:
            raise ValueError(f"{shown}: no host; give SCHEME://HOST:PORT, e.g. "
                             "tcp://head:8786")
        if len(host) > 253 or not all(_HOST_LABEL.fullmatch(x) for x in host.split(".")):
            raise ValueError(f"{shown}: {host!r} is not a host name or an IP address")
        where = host
    if not port:
        port = str(DEFAULT_SCHEDULER_PORT)
    if not (port.isascii() and port.isdigit()) or not 1 <= int(port) <= 65535:
        raise ValueError(f"{shown}: the port must be a number in 1..65535, got {port!r}")
    return f"{scheme}://{where}:{int(port)}"


def _probe(address: str, timeout: float, connection_args: dict) -> None:
    """Connect to ``address`` and finish Dask's handshake within ``timeout`` seconds, or raise
    :class:`ExecutorError` (distributed waits for the handshake's answer without a limit: a
    port that accepts and never answers held a sweep past 110 s)."""
    import asyncio

    from distributed.comm import connect

    async def attempt():
        comm = await connect(address, timeout=timeout, **connection_args)
        await comm.close()

    def run():
        # distributed's connect gives up at ``timeout`` when nothing accepts; a little later,
        # a connection still in its handshake is one that was accepted and never answered
        asyncio.run(asyncio.wait_for(attempt(), timeout + min(1.0, timeout / 10)))

    try:
        try:
            asyncio.get_running_loop()
        except RuntimeError:       # no loop in this thread: the usual case
            run()
        else:                      # called from a running loop (a notebook): in a thread
            import concurrent.futures

            with concurrent.futures.ThreadPoolExecutor(1) as pool:
                pool.submit(run).result()
    except asyncio.TimeoutError:
        raise ExecutorError(f"--scheduler: {address!r} accepted the connection but gave no "
                            f"answer within {timeout:g} s; is it a Dask scheduler?") from None
    except (OSError, ValueError) as exc:
        raise ExecutorError(f"--scheduler: cannot connect to {address!r} within {timeout:g} s "
                            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
                            ) from None
    except Exception as exc:  # noqa: BLE001 - a server that answers, but not as Dask does
        raise ExecutorError(f"--scheduler: {address!r} did not answer as a Dask scheduler "
                            f"({type(exc).__name__}: {str(exc)[:200]})") from None


class DaskExecutor(Executor):
    """A Dask ``distributed`` cluster at ``address`` (or an existing ``client``).

    The workers need shearzone-graph installed (same version: the version is
    part of every run's key). Needs the ``dask`` extra. The address is checked first
    (:func:`scheduler_address`); the connection, Dask's handshake included, must be made
    within ``timeout`` seconds (default ``SHEARZONE_SCHEDULER_TIMEOUT``, 20 s).
    """

    name = "dask"

    def __init__(self, address: str | None = None, client=None, timeout: float | str | None = None):
        if client is None:
            try:
                address = scheduler_address(address or "")
            except ValueError as exc:
                raise ExecutorError(f"--scheduler: {exc}") from None
        try:
            import distributed
        except ImportError:
            raise ExecutorError("--scheduler needs Dask: pip install 'shearzone-graph[dask]' "
                                "(or pip install 'dask[distributed]')") from None
        self._distributed = distributed
        self._own = client is None
        if client is None:
            if timeout is None:
                from .environment import value

                timeout = value("SHEARZONE_SCHEDULER_TIMEOUT")
            from dask.utils import parse_timedelta

            seconds = float(parse_timedelta(timeout, "s"))
            args = distributed.security.Security().get_connection_args("client")
            if address.split("://")[0] in ("tls", "wss") and args.get("ssl_context") is None:
                raise ExecutorError(
                    f"--scheduler: {address!r} needs TLS, and Dask's TLS settings give no keys "
                    "(distributed.comm.tls.ca-file, .client.cert and .client.key in the Dask "
                    "configuration, or DASK_DISTRIBUTED__COMM__TLS__CA_FILE and the like)")
            _probe(address, seconds, args)
            try:
                client = distributed.Client(address, timeout=seconds)
            except Exception as exc:  # noqa: BLE001 - any failure to connect is one line
                first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ExecutorError(f"--scheduler: cannot connect to {address!r} ({first})") \
                    from None
        self.client = client
        self.address = address or getattr(client.scheduler, "address", "?")

    def imap_unordered(self, fn, items):
        items = list(items)
        if not items:
            return
        # pure=False: two equal specs are still two tasks (never merged by Dask).
        futs = [self.client.submit(fn, it, pure=False) for it in items]
        index = {f.key: it for f, it in zip(futs, items)}
        try:
            for f in self._distributed.as_completed(futs):
                try:
                    v = f.result()
                except Exception as exc:  # noqa: BLE001 - reported per run by the caller
                    yield index[f.key], None, exc
                else:
                    yield index[f.key], v, None
                f.release()
        finally:
            for f in futs:
                if not f.done():
                    f.cancel()

    def close(self) -> None:
        if self._own:
            self.client.close()

    def describe(self) -> str:
        return f"Dask cluster at {self.address}"


def make_executor(jobs: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor the CLI flags ask for: Dask if ``scheduler`` is given, else local."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(jobs)


