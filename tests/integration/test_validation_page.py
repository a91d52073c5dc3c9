"""docs/validation.md is what ``python -m validation.report`` builds from the committed files.

The claims table, the runs table and the figures' parameter tables come from each
entry's committed JSON and CSV, and the preamble's numbers are ``{{ENTRY PATH FORMAT}}``
fields filled from the same JSON: rebuilding the page and comparing it character by
character binds every such number to the committed data.
"""

from pathlib import Path

import pytest

from validation.report import _lookup, fill, page

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "figures" / "validation"


def test_page_is_the_committed_data(monkeypatch):
    monkeypatch.chdir(ROOT)          # the page links figures relative to docs/
    want = page(DATA, ROOT / "docs", ROOT / "validation" / "preamble.md")
    got = (ROOT / "docs" / "validation.md").read_text()
    assert got == want, "docs/validation.md is stale: run `python -m validation.report`"


def test_preamble_fields_are_filled_from_the_json():
    text = (ROOT / "validation" / "preamble.md").read_text()
    assert "{{" in text                    # the preamble does use fields
    assert "{{" not in fill(text, DATA)    # and every one of them resolves


def test_fields_name_one_claim_or_fail():
    rec = {"claims": [{"claim": "Fig. 9: a", "ours": 1.5}, {"claim": "Fig. 9: ab", "ours": 2.0}],
           "parameters": {"x": [{"k": 3.0}]}}
    assert _lookup(rec, "claims[=Fig. 9: a].ours") == 1.5
    assert _lookup(rec, "claims[ab].ours") == 2.0
    assert _lookup(rec, "parameters.x.0.k") == 3.0
    assert _lookup(rec, "parameters.x[k=3].k") == 3.0
    with pytest.raises(KeyError, match="2 claims match"):
        _lookup(rec, "claims[Fig. 9].ours")
