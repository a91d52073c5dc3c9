"""docs/accuracy.md's reference and recommendation tables are the committed accuracy.json."""

import json
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "figures" / "accuracy"


def test_reference_and_recommendation_rows_are_the_committed_numbers():
    page = (ROOT / "docs" / "accuracy.md").read_text()
    rec = json.loads((DATA / "accuracy.json").read_text())
    for r in rec["reference"]:
        row = (f"| {r['stencil']} | {r['Rc']:.4f} ± {r['Rc_err']:.4f} | {r['W']:.3f} ± "
               f"{r['W_err']:.3f} | {r['seconds']:.1f} |")
        assert row in page, row
    for r in rec["recommendation"]:
        pct = f"{r['target'] * 100:g}%"
        ach = f"{r['achieved'] * 100:.2g}%"
        secs = f"{r['seconds']:.2g}"
        row = (f"| {pct} | {r['split_radius']} | {r['bands']} | {r['stencil']} | {r['engine']} | "
               f"{secs} | {ach} |")
        assert row in page, row


def test_engines_agree_in_every_row():
    """With the band rule the engine changes only the time (the page says so)."""
    d = pd.read_csv(DATA / "accuracy.csv")
    t = d[d["role"] == "trial"].pivot_table(index=["split_radius", "bands", "stencil"],
                                            columns="engine", values="Rc")
    assert (t["scipy"] == t["incremental"]).all()
