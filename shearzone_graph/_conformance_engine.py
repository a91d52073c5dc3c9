"""Running an external engine on one case, bounded in time and output, and reading its band.

:func:`run_engine` starts ``ARGV CASE_DIR`` in a session (and process group)
of its own, reads its standard output up to a bound and keeps the tail of its
standard error, and when it ends, times out or prints too much, kills whatever
is left in its process group: children it started do not outlive the case.
:func:`read_band_output` reads the protocol's ``cost VALUE`` and ``r h`` lines
and names the line it could not read.
"""

from __future__ import annotations

import os
import re
import selectors
import signal
import subprocess
import time
from dataclasses import dataclass

from ._signals import held

__all__ = ["EngineRun", "run_engine", "read_band_output", "clip"]

#: Bytes of standard error kept (the tail) for the messages.
STDERR_TAIL = 1 << 16
_CHUNK = 1 << 16
_POLL = 0.1     # seconds between looks at whether the engine has exited
_INT = re.compile(r"[+-]?[0-9]+")


@dataclass(frozen=True)
class EngineRun:
    """What one run of the engine gave.

    ``problem`` says why the run gave no usable output (it could not start, it
    timed out, it printed too much) or is empty; ``returncode`` is the exit
    status (negative: the signal that ended it), None if the engine was stopped.
    """

    returncode: int | None
    stdout: bytes
    stderr: bytes
    problem: str = ""

    def failure(self) -> str:
        """Why this run fails its case before its output is read ("" if it does not).

        Returns
        -------
        str
        """
        if self.problem:
            return self.problem
        if self.returncode == 0:
            return ""
        rc = self.returncode
        if rc is not None and rc < 0:
            try:
                name = signal.Signals(-rc).name
            except ValueError:
                name = f"signal {-rc}"
            what = f"engine killed by {name} (status {rc})"
        else:
            what = f"engine exited {rc}"
        return f"{what}: {stderr_tail(self.stderr)}"


def clip(text: str, n: int = 80) -> str:
    """``text`` cut to about ``n`` characters, saying how long it was.

    Parameters
    ----------
    text : str
    n : int

    Returns
    -------
    str
    """
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def stderr_tail(data: bytes, lines: int = 3, n: int = 240) -> str:
    """The last few non-blank lines of ``data``, joined by `` | `` and cut to ``n`` characters.

    Characters that do not print (terminal escapes, a carriage return) are shown escaped.

    Parameters
    ----------
    data : bytes
    lines : int
    n : int

    Returns
    -------
    str
    """
    kept = [ln.strip() for ln in data.decode("utf-8", "backslashreplace").splitlines()
            if ln.strip()][-lines:]
    if not kept:
        return "nothing on stderr"
    text = "".join(c if c.isprintable() else ascii(c)[1:-1] for c in " | ".join(kept))
    return text if len(text) <= n else "..." + text[-n:]


def _exited(proc: subprocess.Popen) -> bool:
    """Has ``proc`` exited? Not reaped: its process group stays safe to signal."""
    try:
        return os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None
    except ChildProcessError:
        return True


def _stop(proc: subprocess.Popen) -> None:
    """Kill every process left in ``proc``'s group, then reap ``proc`` and close its pipes."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()
    for pipe in (proc.stdout, proc.stderr):
        pipe.close()


def run_engine(argv: list, case_dir, timeout: float, max_output: int) -> EngineRun:
    """Run ``argv + [case_dir]``, bounded by ``timeout`` seconds and ``max_output`` bytes.

    Parameters
    ----------
    argv : list of str
        The engine's command, already split.
    case_dir : str or Path
        Appended as the last argument.
    timeout : float
        Seconds the engine may take.
    max_output : int
        Bytes of standard output it may print.

    Returns
    -------
    EngineRun
    """
    proc = None
    case_arg = str(case_dir)
    if case_arg.startswith("-"):   # a folder named "-x" is a folder, never an engine's option
        case_arg = os.path.join(".", case_arg)
    try:
        with held():   # an interrupt while it starts acts once the engine is known, below
            try:
                proc = subprocess.Popen([*argv, case_arg], stdin=subprocess.DEVNULL,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        start_new_session=True)
            except (OSError, ValueError) as exc:
                return EngineRun(None, b"", b"", f"could not start the engine: {exc}")
        out, err, problem = _collect(proc, timeout, max_output)
    finally:
        if proc is not None:   # reaped only here: until then its process group is its own
            _stop(proc)
    return EngineRun(None if problem else proc.returncode, out, err, problem)


def _collect(proc: subprocess.Popen, timeout: float, max_output: int) -> tuple:
    """``(stdout, stderr tail, problem)`` of ``proc``, which is left unreaped."""
    late = (f"no answer within {timeout:g} s: the engine and every process in its group "
            "were killed")
    deadline = time.monotonic() + timeout
    out, err = bytearray(), bytearray()
    problem, exited = "", False
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ, out)
        sel.register(proc.stderr, selectors.EVENT_READ, err)
        while sel.get_map() and not problem:
            left = deadline - time.monotonic()
            if left <= 0:
                problem = late
                break
            # once the engine has exited, what it wrote is in the pipes: read that, no more
            # (a child of the engine may hold them open)
            events = sel.select(0 if exited else min(left, _POLL))
            if exited and not events:
                break
            for key, _ in events:
                data = os.read(key.fd, _CHUNK)
                if not data:
                    sel.unregister(key.fileobj)
                    continue
                buf = key.data
                buf += data
                if buf is err and len(err) > 2 * STDERR_TAIL:
                    del err[:-STDERR_TAIL]
                elif buf is out and len(out) > max_output:
                    problem = (f"more than {max_output} bytes on stdout, more than a band of "
                               "this lattice needs: the engine was stopped")
                    break
            exited = exited or _exited(proc)
    # both pipes closed: the engine has exited or is about to; it still has the time left
    pause = 0.001
    while not (problem or exited or _exited(proc)):
        if time.monotonic() >= deadline:
            problem = late
        else:
            time.sleep(pause)
            pause = min(2 * pause, _POLL)
    return bytes(out), bytes(err[-STDERR_TAIL:]), problem


def read_band_output(text: str) -> tuple[float, list]:
    """``(cost, sites)`` from an engine's output: a line ``cost VALUE``, then ``r h`` lines.

    Blank lines are skipped; ``VALUE`` is decimal or ``float.hex``.

    Parameters
    ----------
    text : str
        The engine's standard output.

    Returns
    -------
    tuple
        ``(cost, [[r, h], ...])``.

    Raises
    ------
    ValueError
        Naming the first line that does not read, what was expected there, and
        what it held.
    """
    cost, sites = None, []
    for i, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if cost is None:
            if len(parts) == 2 and parts[0] == "cost":
                try:
                    cost = (float.fromhex(parts[1]) if parts[1].lstrip("+-").startswith("0x")
                            else float(parts[1]))
                    continue
                except ValueError:
                    pass
            raise ValueError(f"line {i}: expected 'cost VALUE' (a decimal or float.hex number), "
                             f"got {clip(line)!r}")
        if len(parts) == 2 and all(_INT.fullmatch(p) for p in parts):
            sites.append([int(parts[0]), int(parts[1])])
            continue
        what = "a second 'cost' line" if parts[0] == "cost" else repr(clip(line))
        raise ValueError(f"line {i}: expected 'r h' (two integers), got {what}")
    if cost is None:
        raise ValueError("no 'cost VALUE' line: the output is empty")
    return cost, sites
