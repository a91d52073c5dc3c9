"""``shearzone validate`` and ``shearzone bench``: the checkout's tools, run in a subprocess.

The tool (``python -m validation``, ``python -m benchmarks``) owns its arguments and
its ``--help``; it gets the program name ``shearzone COMMAND`` (:data:`~.kit.PROG_ENV`)
and says when it handles interrupts (:data:`~.kit.READY_ENV`), so an interrupt reaches
it once it can answer with its own one line.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from .._signals import held
from .kit import PROG_ENV, READY_ENV, InputError

__all__ = ["PASSTHROUGH", "add_tools", "checkout", "cmd_bench", "cmd_validate", "run_tool"]


def checkout(tool: str) -> Path | None:
    """The source tree holding ``tool/__main__.py`` beside this package, if there is one."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / tool / "__main__.py").is_file() else None


def _parent_death_signal():
    """Linux: a function that, called in a child before exec, gives it SIGKILL when this
    process dies (``PR_SET_PDEATHSIG``; the tools run in their own process group). Looked up
    here, in the parent: the child, between fork and exec, imports nothing."""
    if sys.platform != "linux":
        return None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def die_with_parent() -> None:  # pragma: no cover - runs in the child, before exec
        prctl(1, signal.SIGKILL)
        if os.getppid() != parent:   # the parent had already gone: nobody would stop us
            os._exit(1)

    return die_with_parent


def run_tool(tool: str, command: str, argv: list[str]) -> int:
    """``python -m TOOL ARGV`` of the checkout, with the program name ``shearzone COMMAND``.

    The tool runs in the caller's working folder, so its relative paths (``--out o/b``) are
    the user's, as for every other subcommand; the checkout is found through ``PYTHONPATH``,
    and ``-P`` keeps a folder of the same name in the working folder from shadowing it.
    The tool runs in its own process group, so an interrupt reaches this
    process alone, which passes it on: to a tool that is ready (it answers
    with its own one line), or, while the tool is still starting up, by
    stopping it (this process then says ``interrupted``).
    """
    root = checkout(tool)
    if root is None:
        raise InputError(f"no checkout: {tool}/ is not beside the package in "
                         f"{Path(__file__).resolve().parents[2]}; it lives in the source tree "
                         "(git clone, then pip install -e .)")
    fd, ready_name = tempfile.mkstemp(prefix=f"shearzone-{tool}-", suffix=".ready")
    os.close(fd)
    ready = Path(ready_name)
    ready.unlink()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    env[PROG_ENV] = f"shearzone {command}"
    env[READY_ENV] = str(ready)
    proc = None
    try:
        try:
            # Held while the child starts: an interrupt raised inside Popen (in its wait for
            # the exec, or in an at-fork handler) would leave a started child unknown to
            # this process, to run to its end after "interrupted". Held, it acts below.
            with held():
                proc = subprocess.Popen([sys.executable, "-P", "-m", tool, *argv],
                                        env=env, process_group=0,
                                        preexec_fn=_parent_death_signal())
            rc = proc.wait()
        except KeyboardInterrupt as exc:
            if proc is None:
                raise
            if not ready.exists():
                proc.kill()
                proc.wait()
                raise
            proc.send_signal(getattr(exc, "signum", signal.SIGINT))
            try:
                rc = proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
    finally:
        ready.unlink(missing_ok=True)
    return 128 - rc if rc < 0 else rc


def cmd_validate(args) -> int:
    """``python -m validation`` of the checkout (the paper's figures and claims)."""
    return run_tool("validation", "validate", args.rest)


def cmd_bench(args) -> int:
    """``python -m benchmarks`` of the checkout (the engines timed side by side)."""
    return run_tool("benchmarks", "bench", args.rest)


def add_tools(sub, common) -> None:
    sub.add_parser("validate", add_help=False,
                   help="the paper's figures and claims (python -m validation of a checkout)",
                   description="Runs python -m validation in the checkout with these "
                               "arguments: list | run [NAME ...] [--form quick|full] "
                               "[--out DIR]; shearzone validate --help lists them.")
    sub.add_parser("bench", add_help=False,
                   help="engine benchmarks (python -m benchmarks of a checkout)",
                   description="Runs python -m benchmarks in the checkout with these "
                               "arguments; shearzone bench --help lists them.")


#: Subcommands whose arguments belong to a tool run in a subprocess.
PASSTHROUGH = {"validate": cmd_validate, "bench": cmd_bench}
