"""docs/validation.md is what ``python -m validation.report`` builds from the committed CSVs.

Each entry's ``parameters`` and ``claims`` are regraded from its CSV (the JSON keeps only
the run record: points, bands, compute, version), and the page, the preamble's
``{{SOURCE PATH FORMAT}}`` fields included, is built from those regraded records. The
committed JSON must equal the regrade and the committed page must equal the build,
character by character; the mutation tests below change one number of a temporary copy
of the data and check that this comparison then fails.
"""

import json
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest

from validation.report import _FIELD, _lookup, fill, page, stale

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "figures" / "validation"
PREAMBLE = ROOT / "validation" / "preamble.md"
PAGE = ROOT / "docs" / "validation.md"


def test_page_is_the_committed_data(monkeypatch):
    monkeypatch.chdir(ROOT)          # the page links figures relative to docs/
    assert stale(DATA, ROOT / "docs", PREAMBLE, PAGE.read_text()) == [], \
        "run `python -m validation.regrade NAME` and `python -m validation.report`"


def test_preamble_fields_are_filled_from_the_data():
    text = PREAMBLE.read_text()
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


# --- no number in the preamble's prose that is not a field --------------------------------
#: Digits the prose may hold outside fields: names, not measurements. Figure numbers
#: ("Fig. 3"), the paper's exponents and fractions (2/3, 1/2, R_s^(-1/nu)), names with
#: digits (file names, the chi2 statistic, variants such as free/midpoint/8, stencil 8, the
#: alpha = 1 limit), commands in backticks and quotations in double quotes.
ALLOWED = re.compile(r"`[^`]*`|\"[^\"\n]{1,80}\"|Fig\. [1-5]|Figs\. 3 and 5|\b[12]/[23]\b|"
                     r"-1/nu|1/nu|\(-1/2\)|chi2|fig[1-5](\.\w+)?|\bfig[1-5]\b|\b\w+/\w+/(8|16)\b|"
                     r"stencil[- ](8|16)\b|alpha = 1\b")


def coordinates(src: Path = DATA) -> set[float]:
    """The grid's coordinates in the committed tables (R_s, H, H/R_s, alpha, replica):
    a number that names a point of the data is a name, and it must be one of those."""
    out = set()
    for f in src.glob("*.csv"):
        t = pd.read_csv(f)
        for col in ("split_radius", "fill_height", "disorder", "x", "replica"):
            if col in t:
                out |= {round(float(v), 4) for v in t[col].dropna()}
        if {"split_radius", "fill_height"} <= set(t):
            out |= {round(float(v), 4) for v in t["fill_height"] / t["split_radius"]}
    return out


def prose_digits(text: str, names: set[float] = frozenset()) -> list[str]:
    """Tokens with a digit left in ``text`` once fields, the allowed names and the
    coordinates ``names`` of the data are removed."""
    bare = ALLOWED.sub(" ", _FIELD.sub(" ", text))

    def named(tok: str) -> bool:
        core = tok.strip("()[],;:.!?*")
        try:
            return round(float(core), 4) in names
        except ValueError:
            return False
    return [t for t in re.findall(r"\S*\d\S*", bare) if not named(t)]


def test_no_number_in_the_preamble_outside_a_field():
    found = prose_digits(PREAMBLE.read_text(), coordinates())
    assert found == [], f"literal numbers in validation/preamble.md: {found}; make them fields"


def test_the_digit_check_can_fail():
    assert prose_digits("x_c = {{fig5 parameters.fss.x_inf .4f}} (Fig. 5, R_s^(2/3))") == []
    assert prose_digits("about 6-13 independent samples") == ["6-13"]
    assert prose_digits("at R_s = 300 and 301", {300.0}) == ["301"]
    assert prose_digits("`--jobs 2` and \"2 err\" at stencil 8, free/arrival/16") == []
    assert 1200.0 in coordinates() and 0.725 in coordinates()


# --- mutations: a changed number makes the page test fail ---------------------------------
@pytest.fixture
def copy(tmp_path, monkeypatch):
    """A copy of the committed data and page in ``tmp_path`` (docs/ with its figures)."""
    docs = tmp_path / "docs"
    shutil.copytree(DATA, docs / "figures" / "validation")
    monkeypatch.chdir(ROOT)
    return docs / "figures" / "validation", docs


def _stale(src, docs):
    return stale(src, docs, PREAMBLE, PAGE.read_text())


def test_the_copy_is_not_stale(copy):
    assert _stale(*copy) == []


def test_a_changed_parameter_fails(copy):
    """fig5.json's x_c at the largest size edited: its CSV regrades to another number."""
    src, docs = copy
    rec = json.loads((src / "fig5.json").read_text())
    fit = max(rec["parameters"]["fits"], key=lambda f: f["split_radius"])
    fit["x_c"] += 0.01
    (src / "fig5.json").write_text(json.dumps(rec, indent=2))
    assert any("fig5.json parameters.fits" in p and "x_c" in p for p in _stale(src, docs))


def test_a_changed_claim_fails(copy):
    src, docs = copy
    rec = json.loads((src / "fig4.json").read_text())
    rec["claims"][1]["verdict"] = "reproduced" if rec["claims"][1]["verdict"] != "reproduced" \
        else "contradicted"
    (src / "fig4.json").write_text(json.dumps(rec, indent=2))
    assert any("fig4.json claims[1].verdict" in p for p in _stale(src, docs))


def _preamble(text):
    return text[:text.index("Generated by `python -m validation.report`")]


def test_a_changed_csv_value_fails_and_moves_the_prose(copy):
    """One h_top of fig4.csv shifted (the point behind the H/R_s = 0.8 claim): the page
    differs, and so does its preamble, whose "Verdicts changed" row states that claim."""
    src, docs = copy
    t = pd.read_csv(src / "fig4.csv")
    i = t.index[(t["split_radius"] == 300) & (t["fill_height"] == 240)][0]
    t.loc[i, "h_top"] -= 0.07 * 300
    t.to_csv(src / "fig4.csv", index=False)
    problems = _stale(src, docs)
    assert any(p.startswith("fig4.json claims") for p in problems)
    assert "docs/validation.md is not what `python -m validation.report` builds" in problems
    assert _preamble(page(src, docs, PREAMBLE)) != _preamble(PAGE.read_text())


def test_a_changed_calibration_fails(tmp_path, monkeypatch):
    """The caveat's single-run ratios are read from docs/figures/accuracy/calibration.csv."""
    from validation import page_facts

    acc = tmp_path / "accuracy"
    shutil.copytree(ROOT / "docs" / "figures" / "accuracy", acc)
    t = pd.read_csv(acc / "calibration.csv")
    t.loc[t["estimator"] == "single", "ratio"] *= 1.2
    t.to_csv(acc / "calibration.csv", index=False)
    monkeypatch.setattr(page_facts, "ACCURACY", acc)
    monkeypatch.chdir(ROOT)
    assert _preamble(page(DATA, ROOT / "docs", PREAMBLE)) != _preamble(PAGE.read_text())


# --- the quoted earlier states: history.json, checked against git where the clone has it ---
def test_a_changed_history_value_fails(copy):
    """The 'old' column reads docs/figures/validation/history.json: a changed value there
    changes the page."""
    src, docs = copy
    doc = json.loads((src / "history.json").read_text())
    doc["states"]["before_regrade"]["values"]["fig5_x"]["value"] = 0.7438
    (src / "history.json").write_text(json.dumps(doc))
    assert _stale(src, docs) == ["docs/validation.md is not what `python -m validation.report` builds"]


def _history_in_clone() -> bool:
    from validation import history

    return not history.check(DATA, ROOT)[1]


HISTORY_SKIP = ("the commits that docs/figures/validation/history.json quotes are not in this "
                "clone (a shallow clone?); clone the full history to check them against git")


@pytest.mark.skipif(not _history_in_clone(), reason=HISTORY_SKIP)
def test_history_is_what_git_holds():
    from validation import history

    problems, missing = history.check(DATA, ROOT)
    assert problems == [] and missing == []


@pytest.mark.skipif(not _history_in_clone(), reason=HISTORY_SKIP)
def test_the_history_check_can_fail(tmp_path):
    """A value that is not in its source's context, one that its source's path does not
    hold, and a context that is not in the file: each is a problem."""
    from validation import history

    doc = json.loads((DATA / "history.json").read_text())
    vals = doc["states"]["before_regrade"]["values"]
    vals["fig5_x"]["value"] = 0.7339
    vals["fig2_rc_a0_x06"]["value"] += 1e-6
    vals["fig4_wc_k"]["context"] = "no such passage"
    (tmp_path / "history.json").write_text(json.dumps(doc))
    problems, _ = history.check(tmp_path, ROOT)
    assert len(problems) == 3
    assert any("fig5_x" in p and "not a number of" in p for p in problems)
    assert any("fig2_rc_a0_x06" in p and "is 0.72" in p for p in problems)
    assert any("fig4_wc_k" in p and "not in the file" in p for p in problems)


def test_history_command_bad_source_is_one_line(tmp_path, capsys):
    from validation import history

    assert history.main(["--src", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "cannot read history.json" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "history.json").write_text("{not json")
    assert history.main(["--src", str(tmp_path)]) == 2
