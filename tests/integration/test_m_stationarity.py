"""validation.m_stationarity: the long-run design, run by run, and its report (tiny scenes)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import validation.m_stationarity as ms
from validation.schema import SchemaError, read_table


@pytest.fixture
def tiny(tmp_path, monkeypatch):
    """The module's design shrunk to R_s = 20 (two runs of 300 bands), writing under tmp_path."""
    data = tmp_path / "data"
    data.mkdir()
    # a per-run table of 12 000-band replicas to compare with: two made-up replicas at the point
    pd.DataFrame({"split_radius": [20, 20], "fill_height": [15, 15], "disorder": [0.0, 0.0],
                  "x": [0.75, 0.75], "replica": [0, 1], "bands": [300, 300], "m": [0.5, 0.6],
                  "m_err": [0.1, 0.1], "tau_open": [5.0, 5.0], "burn_in": [32, 32],
                  "bands_used": [268, 268], "n_blocks": [16, 16], "block_len": [16, 16],
                  "error_too_short": [False, False], "stationary": [True, True],
                  "wall_fraction": [0.0, 0.0], "wall_s": [1.0, 1.0], "engine": ["scipy"] * 2,
                  "version": ["0"] * 2, "notes": ["", ""]}).to_csv(data / "fig5_runs.csv",
                                                                   index=False)
    monkeypatch.setattr(ms, "LONG", 300)
    monkeypatch.setattr(ms, "DESIGN", ((20, 15, 2),))
    monkeypatch.setattr(ms, "DATA", data)
    monkeypatch.setattr(ms, "RUNS", data / "m_stationarity_runs.csv")
    monkeypatch.setattr(ms, "SERIES_DIR", data / "m_stationarity")
    return tmp_path


def test_each_run_is_one_row_and_a_rerun_does_only_what_is_missing(tiny):
    work = tiny / "work"
    assert ms.main(["run", "--only", "R20_H15_k0", "--work", str(work)]) == 0
    d = read_table(ms.RUNS, "m_stationarity_runs.csv")
    assert list(d["k"]) == [0]
    assert ms.main(["run", "--work", str(work)]) == 0      # only k1 is left to run
    d = read_table(ms.RUNS, "m_stationarity_runs.csv")
    assert sorted(d["k"]) == [0, 1] and (d["bands"] == 300).all()
    # the halves split the kept bands: their mean is the run's m (same bands, same weights)
    s = np.load(ms.SERIES_DIR / "R20_H15_k0.npz")["open_share"].astype(float)
    row = d[d["k"] == 0].iloc[0]
    kept = s[int(row["burn_in"]):]
    a, b = np.array_split(kept, 2)
    assert row["m_first"] == pytest.approx(a.mean(), abs=1e-6)
    assert row["m_second"] == pytest.approx(b.mean(), abs=1e-6)
    assert (row["m_first"] * len(a) + row["m_second"] * len(b)) / len(kept) == \
        pytest.approx(kept.mean(), abs=1e-6)


def test_the_report_compares_the_long_runs_with_the_replicas(tiny):
    assert ms.main(["run", "--work", str(tiny / "work")]) == 0
    rep = ms.report()
    row = rep.iloc[0]
    d = read_table(ms.RUNS, "m_stationarity_runs.csv")
    assert row["long_runs"] == 2 and row["replicas_12000"] == 2
    assert row["m_long"] == pytest.approx(d["m"].mean())
    assert row["m_12000"] == pytest.approx(0.55)
    assert row["slowest"] in ms.SLOW


def test_a_damaged_runs_table_is_refused_in_one_line(tiny, capsys):
    ms.RUNS.write_text("split_radius,fill_height\n20,x\n")
    with pytest.raises(SchemaError):
        ms.done_tags()
    assert ms.main(["plan"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "m_stationarity_runs.csv" in err[0]
