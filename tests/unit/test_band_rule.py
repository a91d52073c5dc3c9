"""The band-rule suite of shearzone_graph/engine_suite/test_band_rule.py, run by ``make test``, and the
checkout's own check of docs/model.md's tie table (which needs the checkout's docs and
benchmarks, so it is not shipped).
"""

from shearzone_graph.engine_suite.test_band_rule import *  # noqa: F401,F403


def test_model_page_shows_the_measured_tie_table():
    """docs/model.md's tie table is recomputed from the committed CSV (docs are data)."""
    from pathlib import Path

    from benchmarks.ties import markdown

    root = Path(__file__).resolve().parents[2]
    page = (root / "docs" / "model.md").read_text()
    shown = page.split("<!-- ties-table -->\n")[1].split("<!-- /ties-table -->")[0]
    assert shown == markdown(root / "docs" / "figures" / "ties" / "ties.csv")
    # and the claims made in the text about it
    import pandas as pd

    d = pd.read_csv(root / "docs" / "figures" / "ties" / "ties.csv")
    share = d[d.ties == "share"]
    for _, g in share.groupby(["R_s", "paths", "cost_rule", "stencil"]):
        assert g.R_c.nunique() == 1 and g.W.nunique() == 1      # every engine, the same numbers
    default = d[(d.paths == "free") & (d.cost_rule == "midpoint") & (d.stencil == 8)]
    assert (default.tied_fraction == 0).all() and default.groupby("R_s").R_c.nunique().max() == 1
    arr = d[(d.paths == "free") & (d.cost_rule == "arrival") & (d.stencil == 8)]
    for R_s, g in arr.groupby("R_s"):
        t = {k: g[g.ties == k].iloc[0] for k in ("share", "canonical", "outer")}
        assert abs(t["outer"].R_c - t["canonical"].R_c - 2.0) < 1e-6
        assert abs(t["share"].W ** 2 - t["canonical"].W ** 2 - 4 / 3) < 0.1, R_s


