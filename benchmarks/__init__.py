"""Benchmarks of shearzone-graph (outside the package, like scipy's ``benchmarks/``).

Run from a checkout::

    python -m benchmarks [--sizes 30 90 150 300 600] [--out DIR] [--markdown FILE] [--quick]
    python -m benchmarks scale --sizes 600 2400 [--out DIR]      # one band per engine, peak memory
    python -m benchmarks run --split-radius 1200 --fill-height 900 --bands 10000
    python -m benchmarks replicas --split-radius 300 --replicas 4   # 1 job against 2 jobs
    python -m benchmarks transition --sizes 600 1200 --baseline dfc32c9   # alpha = 0, Fig. 5
    python -m benchmarks doc                # docs/speed.md from docs/figures/speed/*.json

``shearzone bench ...`` runs the same in a subprocess (program name
``shearzone bench``). Everything timed is the package's public API:
``minimal_band`` for one-shot calls, ``Simulation.step``
(:func:`shearzone_graph.step.step`) for the band step and ``run_replicas`` for
replicas; nothing here re-implements the loop.

Like every ``shearzone`` tool, a bad value or an unwritable output path gets
one line and exit status 2 before any work starts, an interrupt one line and
130, and progress lines go to stderr when it is a terminal.
"""

from __future__ import annotations

__all__ = ["SUBCOMMANDS", "main"]

#: subcommand -> module of this package with ``build_parser(prog)`` and ``run(args, prog, argv)``
SUBCOMMANDS = {"engines": "engines", "scale": "scale", "run": "longrun",
               "replicas": "replicas", "transition": "transition", "doc": "speeddoc"}


def main(argv=None, prog: str | None = None) -> int:
    """Run a benchmark; ``argv`` as on the command line (a subcommand, or the engines suite).

    Parameters
    ----------
    argv : list of str, optional
    prog : str, optional
        Program name shown in usage lines and errors (default ``$SHEARZONE_PROG``,
        else ``python -m benchmarks``).

    Returns
    -------
    int
        Exit status: 0, 2 for a bad value (one line on stderr), 128 + signal on an interrupt.
    """
    import importlib
    import sys

    from shearzone_graph.cli.kit import guarded, tool_prog

    prog = prog or tool_prog("python -m benchmarks")
    argv = list(sys.argv[1:] if argv is None else argv)
    sub = argv[0] if argv and argv[0] in SUBCOMMANDS else None
    rest = argv[1:] if sub else argv
    full = f"{prog} {sub}" if sub and sub != "engines" else prog

    def work() -> int:
        mod = importlib.import_module(f".{SUBCOMMANDS[sub or 'engines']}", __name__)
        parser = mod.build_parser(full)
        try:
            args = parser.parse_args(rest)
        except SystemExit as exc:   # --help, or a usage error (one line, status 2)
            return int(exc.code or 0)
        return mod.run(args, full, rest)   # the command recorded: full + rest

    return guarded(full, work)
