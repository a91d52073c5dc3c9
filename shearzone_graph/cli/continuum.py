"""``shearzone continuum``: the alpha = 1 Unger-model curves as CSV, computed on a pool."""

from __future__ import annotations

import sys

from .kit import (InputError, csv_table_with, float_between, int_at_least, show_progress,
                  writable_file)
from .outputs import atomic_write

__all__ = ["CONTINUUM_MAX_HEIGHTS", "add_continuum", "cmd_continuum", "continuum_task"]

#: The most heights ``--num`` asks for.
CONTINUUM_MAX_HEIGHTS = 10_000
_CONTINUUM_COLUMNS = ("H_over_Rs", "S_open", "Rc_over_Rs", "S_closed", "htop_over_Rs",
                      "global_branch")


def continuum_task(height):
    """One height's row of :func:`~shearzone_graph.continuum.unger_curves`, or, for
    ``None``, the transition (so a pool computes it beside the curves)."""
    from .. import continuum

    if height is None:
        return continuum.unger_transition()
    return tuple(continuum.unger_curves([height]).iloc[0])


def cmd_continuum(args) -> int:
    """``shearzone continuum --out CSV``: the curves, the switch and the hysteresis range."""
    import numpy as np
    import pandas as pd

    from ..executor import LocalExecutor

    if args.min > args.max:
        raise InputError(f"--min {args.min:g} is above --max {args.max:g}: the range is "
                         "reversed")
    if args.min == args.max and args.num > 1:
        raise InputError(f"--min = --max = {args.min:g} is an empty range for --num "
                         f"{args.num}; give --num 1 or a wider range")
    out = writable_file(args.out, "--out", suffixes=(".csv",), replaces=("text",),
                        ours=("a table written by shearzone continuum",
                              csv_table_with(*_CONTINUUM_COLUMNS)))
    heights = [float(h) for h in np.linspace(args.min, args.max, args.num)]
    bar = None
    if show_progress(args):
        from tqdm.auto import tqdm

        bar = tqdm(total=len(heights) + 1, desc="heights", unit="H", leave=False)
    rows, transition = {}, None
    # The transition does not depend on the heights: computed once per process (an API user
    # calling main() again, or a test, has it already).
    rays = sys.modules.get("shearzone_graph.continuum.rays")
    if rays is not None and rays.unger_transition.cache_info().currsize:
        transition = rays.unger_transition()
    tasks = heights if transition is not None else [None, *heights]
    if bar is not None:
        bar.total = len(tasks)
    # The heights are independent: a pool computes them in parallel (results do not
    # depend on the number of workers), the transition alongside.
    with LocalExecutor(args.jobs, preload=("shearzone_graph.continuum.rays",)) as ex:
        try:
            for height, value, error in ex.imap_unordered(continuum_task, tasks):
                if error is not None:
                    raise error
                if height is None:
                    transition = value
                else:
                    rows[height] = value
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
    df = pd.DataFrame([rows[h] for h in heights], columns=_CONTINUUM_COLUMNS)
    atomic_write(out, df.to_csv(index=False))
    t = transition
    if args.verbosity >= 0:
        print(f"wrote {len(df)} rows to {out}; switch H/R_s = {t.switch:.6f}, hysteresis "
              f"[{t.closed_appears:.6f}, {t.open_vanishes:.6f}]")
    return 0


def add_continuum(sub, common) -> None:
    from ..continuum import RATIO_RANGE

    lo, hi = RATIO_RANGE
    c = sub.add_parser("continuum", parents=[common],
                       help="the alpha = 1 Unger-model curves (CSV)",
                       description="The continuum (Unger) model's open and closed bands "
                                   "against H/R_s, written as CSV, and its switch point and "
                                   f"hysteresis range. H/R_s in [{lo:g}, {hi:g}], the range "
                                   "the solver is validated for.")
    c.add_argument("--out", required=True, metavar="CSV", help="CSV file to write")
    c.add_argument("--min", type=float_between(lo, hi), default=lo, metavar="H/R_S",
                   help=f"smallest H/R_s (default {lo:g})")
    c.add_argument("--max", type=float_between(lo, hi), default=hi, metavar="H/R_S",
                   help=f"largest H/R_s (default {hi:g})")
    c.add_argument("--num", type=int_at_least(1, CONTINUUM_MAX_HEIGHTS), default=150,
                   metavar="N", help="number of heights, evenly spaced (default 150)")
    c.add_argument("--jobs", "-j", type=int_at_least(1), default=None, metavar="N",
                   help="worker processes (default: one per CPU)")
    c.set_defaults(func=cmd_continuum)
