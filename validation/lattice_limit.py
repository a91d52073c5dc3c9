"""The alpha = 1 lattice's own h_top at Fig. 4's heights: the limit beside the continuum.

    python -m validation.lattice_limit

At alpha = 1 every strength is u_max = r^2 (H - h): the band is the minimal path of a
deterministic field, the lattice version of the Unger model, and its end on the axis is
that lattice's h_top. The lattice differs from the continuum by its stencil (its
polygonal length; docs/continuum.md, "The lattice at alpha = 1"), so the difference
lattice - continuum at the same R_s, H and stencil is the lattice bias of h_top. This
command writes ``validation/lattice_limit.csv``: for every (R_s, H) of Fig. 4's full grid
in the closed range (H/R_s >= 0.8) and stencils 8 and 16, the band's kind, end and
h_top/R_s, with the continuum's h_top/R_s beside it. Fig. 4's analysis reads the table
(one solve per row, 0.1-10 s each; about a minute in all).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

TABLE = Path(__file__).with_name("lattice_limit.csv")
STENCILS = (8, 16)
#: the closed range of Fig. 4 (below it the band is open or at the switch)
MIN_X = 0.8


def rows(points, log=print) -> list[dict]:
    from shearzone_graph.continuum import unger_curves

    from .lattice_bias import lattice_band

    out = []
    for rs, h in points:
        cont = float(unger_curves([h / rs]).iloc[0]["htop_over_Rs"])
        for stencil in STENCILS:
            kind, end, cost, wall, sec = lattice_band(rs, h, stencil)
            htop = end[1] / rs if kind == "closed" else math.nan
            out.append(dict(stencil=stencil, split_radius=rs, fill_height=h, x=h / rs, kind=kind,
                            end_r=int(end[0]), end_h=int(end[1]), htop_over_Rs=htop,
                            continuum=cont, bias=htop - cont, touched_wall=bool(wall),
                            seconds=round(sec, 3)))
            log(f"  R_s={rs} H={h} stencil {stencil}: {kind}, end {end}, h_top/R_s {htop:.4f} "
                f"(continuum {cont:.4f}, {sec:.1f} s)")
    return out


def grid_points() -> list[tuple[int, int]]:
    from .entries import fig4_build

    pts = {(p.scene.split_radius, p.scene.fill_height) for p in fig4_build("full")}
    return sorted(p for p in pts if p[1] / p[0] >= MIN_X - 1e-9)


def read():
    """The committed table (a DataFrame), checked by ``validation.schema``."""
    from .schema import read_table

    return read_table(TABLE)


def main(argv=None) -> int:
    import pandas as pd

    t = pd.DataFrame(rows(grid_points(), log=lambda s: print(s, flush=True)))
    t.to_csv(TABLE, index=False)
    print(f"wrote {TABLE} ({len(t)} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
