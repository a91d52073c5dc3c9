"""An installed engine on the corpus: one worker process for all cases, each bounded as a command is.

``shearzone conformance check FOLDER --engine NAME`` runs the engine registered as ``NAME``
(a package engine or a plugin) on every case without starting Python once per case. One
worker process (``python -m shearzone_graph._conformance_worker NAME``) imports the package
and the engine once, then answers one case at a time: the parent writes a case folder on
its standard input, the worker reads ``scene.json`` and ``strength.npy`` (never the expected
band), solves with a fresh engine and writes the band in the protocol's lines (``cost
VALUE``, then ``r h`` per site) followed by a line ``--end--``; an exception of the engine
is a line ``error TYPE: MESSAGE`` for that case, and the worker goes on.

The isolation is a command's (:mod:`._conformance_engine`): the worker runs in a session and
process group of its own, each case is bounded by the same ``--timeout`` and the same output
bound, and what the engine prints itself goes to the worker's standard error (standard
output is kept for the answers). A case that times out, prints too much, or kills the worker
(a crash of compiled code) fails alone: the worker's process group is killed and a fresh
worker answers the next case. A case of a variant the engine declares it does not serve
(``Engine.unsupported``) is skipped, not failed.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time

from ._conformance_engine import STDERR_TAIL, EngineRun, stderr_tail
from ._signals import held

__all__ = ["EngineWorker", "END", "UNSUPPORTED", "main"]

#: The line that ends each answer of the worker.
END = b"--end--\n"
#: How an answer for a case the engine declares it cannot serve begins (the case is skipped).
UNSUPPORTED = "not served: "
_POLL = 0.1
_CHUNK = 1 << 16


class EngineWorker:
    """The parent's side: a worker process for engine ``name``, (re)started when needed.

    Parameters
    ----------
    name : str
        A registered engine name.
    """

    def __init__(self, name: str):
        self.name = name
        self.proc: subprocess.Popen | None = None
        self.started = 0          # worker processes started (one, unless a case killed one)
        self._out = bytearray()
        self._err = bytearray()

    # --- the process ------------------------------------------------------------------------
    def _start(self, timeout: float) -> str:
        """Start a worker and wait for it to load the engine; ``""`` or why it did not."""
        env = dict(os.environ)
        # the worker sees the modules this process sees (a plugin found through sys.path too)
        env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
        self._out, self._err = bytearray(), bytearray()
        with held():
            try:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "shearzone_graph._conformance_worker", self.name],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    start_new_session=True, env=env)
            except OSError as exc:
                return f"could not start the engine worker: {exc}"
        self.started += 1
        answer, problem = self._answer(timeout, 1 << 16, what="start")
        if problem:
            return problem
        if answer.strip() != b"ready":
            self.stop()
            return f"the engine worker did not start: {_first_line(answer)}"
        return ""

    def stop(self) -> None:
        """Kill the worker and everything in its process group, and reap it."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        for pipe in (proc.stdin, proc.stdout, proc.stderr):
            try:
                pipe.close()
            except OSError:
                pass

    def close(self) -> None:
        """Stop the worker (the check is over)."""
        self.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    # --- one answer -------------------------------------------------------------------------
    def _answer(self, timeout: float, max_output: int, what: str = "case") -> tuple:
        """``(answer bytes, problem)``: the worker's next answer, up to :data:`END`."""
        proc = self.proc
        deadline = time.monotonic() + timeout
        with selectors.DefaultSelector() as sel:
            sel.register(proc.stdout, selectors.EVENT_READ, self._out)
            sel.register(proc.stderr, selectors.EVENT_READ, self._err)
            while True:
                i = self._out.find(END)
                if i >= 0 and (i == 0 or self._out[i - 1:i] == b"\n"):
                    answer = bytes(self._out[:i])
                    del self._out[:i + len(END)]
                    return answer, ""
                if len(self._out) > max_output:
                    self.stop()
                    return b"", (f"more than {max_output} bytes on stdout, more than a band of "
                                 "this lattice needs: the engine worker was stopped")
                left = deadline - time.monotonic()
                if left <= 0:
                    self.stop()
                    return b"", (f"no answer within {timeout:g} s: the engine worker and every "
                                 "process in its group were killed")
                if not sel.get_map():
                    return b"", self._died(what)
                for key, _ in sel.select(min(left, _POLL)):
                    data = os.read(key.fd, _CHUNK)
                    if not data:
                        sel.unregister(key.fileobj)
                        continue
                    key.data.extend(data)
                    if key.data is self._err and len(self._err) > 2 * STDERR_TAIL:
                        del self._err[:-STDERR_TAIL]

    def _died(self, what: str) -> str:
        proc = self.proc
        proc.wait()
        rc = proc.returncode
        err = bytes(self._err)
        self.stop()
        if rc is not None and rc < 0:
            try:
                how = f"killed by {signal.Signals(-rc).name}"
            except ValueError:
                how = f"killed by signal {-rc}"
        else:
            how = f"exited {rc}"
        during = "while it started" if what == "start" else "during the case"
        return f"engine worker {how} {during}: {stderr_tail(err)}"

    def run(self, case_dir, timeout: float, max_output: int) -> EngineRun:
        """The engine's band of one case, as :func:`~._conformance_engine.run_engine` gives a
        command's: an :class:`EngineRun` whose ``stdout`` holds the protocol's lines.

        Parameters
        ----------
        case_dir : str or Path
            The case folder.
        timeout : float
            Seconds the case may take (a fresh worker's start is bounded separately, by
            the same number).
        max_output : int
            Bytes of output the band may need.

        Returns
        -------
        EngineRun
        """
        if self.proc is None:
            why = self._start(timeout)
            if why:
                return EngineRun(None, b"", bytes(self._err[-STDERR_TAIL:]), why)
        self._err.clear()
        try:
            self.proc.stdin.write(os.fsencode(str(case_dir)) + b"\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            return EngineRun(None, b"", b"", self._died("case"))
        answer, problem = self._answer(timeout, max_output)
        if problem:
            return EngineRun(None, b"", bytes(self._err[-STDERR_TAIL:]), problem)
        if answer.startswith(b"error "):
            return EngineRun(None, b"", b"", "engine raised " + _first_line(answer[6:]))
        if answer.startswith(b"unsupported "):
            return EngineRun(None, b"", b"", UNSUPPORTED + _first_line(answer[12:]))
        return EngineRun(0, answer, bytes(self._err[-STDERR_TAIL:]))


def _first_line(data: bytes) -> str:
    lines = data.decode("utf-8", "backslashreplace").strip().splitlines()
    return lines[0] if lines else "(nothing)"


# --- the worker ----------------------------------------------------------------------------
def _band_lines(name: str, case: str) -> str:
    import json

    import numpy as np

    from .engines import minimal_band
    from .scene import Scene

    with open(os.path.join(case, "scene.json")) as fh:
        scene = Scene.from_dict(json.load(fh)["scene"])
    u = np.load(os.path.join(case, "strength.npy"), allow_pickle=False)
    from .engines import get_engine

    eng = get_engine(name)                         # a fresh engine for every case
    why = eng.unsupported(scene)
    if why is not None:                            # declared: the case is not the engine's
        return f"unsupported engine {name!r} cannot serve this scene: {why}\n"
    band = minimal_band(scene, u, eng)
    return (f"cost {float(band.cost).hex()}\n"
            + "".join(f"{int(r)} {int(h)}\n" for r, h in band.sites))


def main(argv: list[str] | None = None) -> int:
    """The worker: load engine ``argv[0]``, then answer the case folders read from stdin."""
    argv = sys.argv[1:] if argv is None else argv
    out = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)                 # what the engine prints itself goes to stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # the parent stops the worker
    try:
        from .engines import get_engine

        get_engine(argv[0])
        # the band rule's compiled kernels are loaded now, before the first case's clock
        # starts (through the oracle: the engine under test meets its first lattice in a case)
        from .engines import minimal_band
        from .scene import Scene
        from .strength import strength_field

        tiny = Scene(split_radius=3, fill_height=2)
        minimal_band(tiny, strength_field(tiny, rng=0), "scipy")
    except Exception as exc:  # noqa: BLE001 - said to the parent, which fails the case
        text = str(exc).strip().splitlines()
        out.write(f"cannot load engine {argv[0]!r}: {type(exc).__name__}: "
                  f"{text[0] if text else ''}\n".encode() + END)
        return 3
    out.write(b"ready\n" + END)
    for line in sys.stdin.buffer:
        case = os.fsdecode(line.rstrip(b"\n"))
        try:
            text = _band_lines(argv[0], case)
        except Exception as exc:  # noqa: BLE001 - an engine that raises fails its case
            msg = str(exc).strip().splitlines()
            text = f"error {type(exc).__name__}: {msg[0] if msg else ''}\n"
        out.write(text.encode() + END)
    return 0


if __name__ == "__main__":   # pragma: no cover - run as the worker process
    sys.exit(main())
