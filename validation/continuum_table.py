"""The continuum (alpha = 1, Unger) curves that the entries compare with, tabulated once.

    python -m validation.continuum_table

Solving the continuum model takes about a second per H/R_s, so the entries read
``validation/unger_curves.csv`` (this command writes it) instead of solving it
in every run: the H/R_s of every claim (Figs. 2 and 4, both forms) and a grid for
the plotted curves. ``tests/integration/test_validation.py`` re-solves some rows and compares.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .common import pd
from .schema import read_table

TABLE = Path(__file__).with_name("unger_curves.csv")
TRANSITION = Path(__file__).with_name("unger_transition.json")
# claim points of Figs. 2 and 4, and plot grids of the open (Fig. 2) and closed (Fig. 4) branch
CLAIM_X = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 1.0, 1.2, 1.5, 2.0, 2.5)
PLOT_X = tuple(np.round(np.arange(0.02, 0.75, 0.04), 6)) + tuple(np.round(np.arange(0.75, 2.65, 0.1), 6))


def grid() -> list[float]:
    return sorted({round(float(x), 6) for x in CLAIM_X + PLOT_X})


def write(path: Path = TABLE) -> pd.DataFrame:
    from shearzone_graph import unger_curves

    t = unger_curves(grid())
    t.to_csv(path, index=False)
    from shearzone_graph.continuum import unger_transition

    TRANSITION.write_text(json.dumps(dataclasses.asdict(unger_transition()), indent=2) + "\n")
    return t


def transition() -> SimpleNamespace:
    """The committed continuum transition (``unger_transition()``'s fields; ~20 s to solve)."""
    from .schema import read_json, transition_doc

    return SimpleNamespace(**transition_doc(read_json(TRANSITION), str(TRANSITION)))


LATTICE_BIAS = Path(__file__).resolve().parents[1] / "docs" / "figures" / "continuum" / \
    "lattice_bias.csv"


def lattice_switch(stencil: int = 8) -> tuple[float, int]:
    """The alpha = 1 lattice's own switch H/R_s at the largest R_s measured, and that R_s.

    From the committed ``docs/figures/continuum/lattice_bias.csv``
    (``python -m validation.lattice_bias``): the midpoint between the last open and the
    first closed integer H, over R_s.
    """
    t = read_table(LATTICE_BIAS)
    t = t[(t["quantity"] == "switch") & (t["stencil"] == stencil)]
    if t.empty:
        raise KeyError(f"no stencil-{stencil} switch in {LATTICE_BIAS.name}")
    row = t.sort_values("R_s").iloc[-1]
    return float(row["lattice"]), int(row["R_s"])


def curves() -> pd.DataFrame:
    """The committed table (columns as ``shearzone_graph.unger_curves`` returns them)."""
    return read_table(TABLE)


def at(x: float, column: str) -> float:
    """The tabulated continuum value of ``column`` at ``H/R_s = x`` (exactly a tabulated x)."""
    t = curves()
    hit = t[np.isclose(t["H_over_Rs"], x, rtol=0, atol=1e-9)]
    if hit.empty:
        raise KeyError(f"H/R_s = {x:g} is not in {TABLE.name}: add it to CLAIM_X and run "
                       "python -m validation.continuum_table")
    return float(hit[column].iloc[0])


if __name__ == "__main__":
    print(write())
