"""Benchmarks of shearzone-graph (outside the package, like scipy's ``benchmarks/``).

Run from a checkout::

    python -m benchmarks [--sizes 30 90 150 300 600] [--out DIR] [--markdown FILE] [--quick]
    python -m benchmarks scale --sizes 600 2400 [--out DIR]      # one band per engine, peak memory
    python -m benchmarks run --split-radius 1200 --fill-height 900 --bands 10000

``shearzone bench ...`` calls :func:`main` with the same arguments. Everything
timed is the package's public API: ``minimal_band`` for one-shot calls and
``Simulation.step`` (:func:`shearzone_graph.step.step`) for the band step;
nothing here re-implements the loop.
"""

from __future__ import annotations

__all__ = ["main"]


def main(argv=None, prog: str = "python -m benchmarks") -> int:
    """Run a benchmark; ``argv`` as on the command line (``scale``, ``run`` or the engines suite).

    Parameters
    ----------
    argv : list of str, optional
    prog : str
        Program name shown in ``--help`` (``shearzone bench`` from the CLI).

    Returns
    -------
    int
        Exit status.
    """
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "scale":
        from .scale import main_scale
        return main_scale(argv[1:], prog=f"{prog} scale")
    if argv and argv[0] == "run":
        from .scale import main_run
        return main_run(argv[1:], prog=f"{prog} run")
    if argv and argv[0] == "engines":
        argv = argv[1:]
    from .engines import main_engines
    return main_engines(argv, prog=prog)
