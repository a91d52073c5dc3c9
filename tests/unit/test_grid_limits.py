"""Sweep grids and TOML files, generated: mixed types, huge sizes, huge replicas, long grids.

* an axis value of the wrong type is one line naming the axis and the value;
* a grid is counted from its axes: too many runs (or replicas) are refused before any point
  is planned, and so is a grid whose estimate exceeds ``budget.LIMIT_HOURS``, as ``run``
  refuses a run (``--long`` lets it through);
* the TOML integer rule is the package's (``options.check_count``): ``20.0`` is 20, ``20.5``
  is refused naming the field; a UTF-8 byte-order mark is dropped.
"""

import itertools

import pytest

from shearzone_graph import budget
from shearzone_graph.cli import main
from shearzone_graph.config import (MAX_SWEEP_POINTS, ConfigError, SweepGrid, load_toml,
                                    run_config, sweep_grid)

BASE = {"split_radius": 20, "height_ratio": 0.5, "bands": 50}
#: Values each axis refuses, beside one good value in a list (the order is both ways).
BAD = {"split_radius": ["x", 2.5, True, -3, 1e300, [1]],
       "fill_height": ["x", 2.5, False, 0],
       "height_ratio": ["x", -1.0, 0, True],
       "disorder": ["a", 1.5, -0.1, float("nan"), True],
       "stencil": [12, "8", 8.5],
       "paths": ["Free", 1, True],
       "cost_rule": ["mid", 0],
       "refresh": ["x", 3],
       "margin": ["x", 0, 2.5],
       "bands": ["x", 2.5, 0, True, 10**12],
       "engine": ["no-such-engine", 3]}
GOOD = {"fill_height": 10, "stencil": 8, "paths": "free", "cost_rule": "midpoint",
        "refresh": "nn", "margin": 5, "bands": 50, "engine": "scipy", "disorder": 0.5,
        "split_radius": 20, "height_ratio": 0.5}


def _grid(**axes) -> dict:
    t = dict(BASE, **axes)
    if "fill_height" in axes:
        t.pop("height_ratio")
    return {"sweep": t}


def _cases():
    for axis, bads in BAD.items():
        for bad, first in itertools.product(bads, (True, False)):
            yield axis, bad, ([bad, GOOD[axis]] if first else [GOOD[axis], bad])


@pytest.mark.parametrize("axis,bad,values", list(_cases()),
                         ids=lambda v: repr(v)[:20])
def test_a_mixed_axis_is_one_line_naming_the_axis_and_the_value(axis, bad, values):
    with pytest.raises(ConfigError) as got:
        sweep_grid(_grid(**{axis: values}))
    msg = str(got.value)
    assert "\n" not in msg and axis in msg, msg
    shown = repr(bad) if not isinstance(bad, float) or bad == bad else "nan"
    assert shown[:12] in msg or "<=" in msg, msg   # a huge number: by its limit


def test_a_grid_is_counted_from_its_axes_not_planned(monkeypatch):
    def planned(self):   # any planning here fails the test
        raise AssertionError("the grid was planned")

    monkeypatch.setattr(SweepGrid, "points", planned)
    big = {"split_radius": {"start": 20, "stop": 1019, "step": 1},
           "fill_height": {"start": 10, "stop": 1009, "step": 1}, "bands": 10}
    for sweep, runs in (({**big}, 10**6), ({**BASE, "replicas": 10**6}, 10**6),
                        ({**BASE, "replicas": MAX_SWEEP_POINTS + 1}, MAX_SWEEP_POINTS + 1),
                        ({**big, "disorder": [0.1, 0.2, 0.3]}, 3 * 10**6)):
        with pytest.raises(ConfigError) as got:
            sweep_grid({"sweep": sweep})
        msg = str(got.value)
        assert "\n" not in msg and (str(runs) in msg or str(MAX_SWEEP_POINTS) in msg), msg
    for spec in ({"start": 1, "stop": 2, "num": 10**9}, list(range(1, 200_002))):
        with pytest.raises(ConfigError, match="split_radius"):
            sweep_grid({"sweep": {**BASE, "split_radius": spec}})
    ok = sweep_grid({"sweep": {**big, "fill_height": {"start": 10, "stop": 109, "step": 1}}},
                    check_points=False)
    assert ok.size == MAX_SWEEP_POINTS


def test_a_grid_is_sampled_not_planned_for_its_estimate(monkeypatch):
    monkeypatch.setattr(SweepGrid, "points", lambda self: pytest.fail("planned"))
    g = sweep_grid({"sweep": {"split_radius": {"start": 20, "stop": 1019, "step": 1},
                              "fill_height": {"start": 10, "stop": 109, "step": 1},
                              "bands": 10}}, check_points=False)
    scenes, count = g.scene_sample(limit=50)
    assert count == 100_000 and len(scenes) == 50
    assert all(20 <= s.split_radius <= 1019 and 10 <= s.fill_height <= 109 for s in scenes)
    assert g.scene_sample(limit=50) == (scenes, count)          # seeded: the same sample
    small = sweep_grid({"sweep": {**BASE, "split_radius": [20, 30], "disorder": [0.5, 1.0]}},
                       check_points=False)
    scenes, count = small.scene_sample()
    assert count == 4 and sorted(s.split_radius for s in scenes) == [20, 20, 30, 30]


def test_a_short_grid_is_not_probed(monkeypatch):
    monkeypatch.setattr(budget, "probe", lambda *a, **k: pytest.fail("probed"))
    g = sweep_grid({"sweep": {**BASE, "replicas": 3}})
    cost = budget.sweep(g, workers=2)
    assert cost.measured == 0 and cost.seconds < budget.SAY_SECONDS


def _args(long=False):
    import types

    return types.SimpleNamespace(long=long, verbosity=0, grid="g.toml")


def test_a_grid_of_years_is_refused_before_any_run_as_run_refuses(tmp_path, capsys,
                                                                  monkeypatch):
    """Bands of a small lattice, so many that the grid takes years: refused in one line
    naming the grid, its runs and --long; no store is made, nothing planned."""
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = 20\nH = [10, 12]\nbands = 1000000000\nreplicas = 50\n")
    store = tmp_path / "s.sqlite"
    monkeypatch.setattr(SweepGrid, "points", lambda self: pytest.fail("planned"))
    assert main(["sweep", str(g), "--store", str(store), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "100 runs" in err and "more than 24 h" in err and "--long" in err, err
    assert not store.exists()
    # the same rule and override as `run`: --long lets it through
    from shearzone_graph.cli import sweep as cli_sweep
    from shearzone_graph.executor import LocalExecutor

    grid = sweep_grid(g, check_points=False)
    with LocalExecutor(1) as ex:
        cli_sweep._weigh_sweep(_args(long=True), grid, ex)
        with pytest.raises(Exception, match="more than 24 h"):
            cli_sweep._weigh_sweep(_args(long=False), grid, ex)


def test_a_huge_dry_run_is_refused_at_once(tmp_path, capsys, monkeypatch):
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = {start = 20, stop = 1019, step = 1}\n"
                 "H = {start = 10, stop = 1009, step = 1}\nbands = 100\n")
    monkeypatch.setattr(SweepGrid, "points", lambda self: pytest.fail("planned"))
    assert main(["sweep", str(g), "--dry-run", "--store", str(tmp_path / "s.sqlite")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "1000000 runs" in err


# --- TOML -------------------------------------------------------------------------------
@pytest.mark.parametrize("value,ok", [("20.0", 20), ("20", 20), ("2e1", 20), ("20.5", None),
                                      ('"20"', None), ("true", None), ("nan", None),
                                      ("inf", None), ("-20.0", None), ("0.0", None)])
def test_one_integer_rule_in_every_toml_field(tmp_path, value, ok):
    """``bands``, ``seed``, ``replicas``, ``R_s``, ``H`` and a range's ``num``: an integral
    float is the integer, anything else is refused naming the field (as ``simulate``)."""
    import shearzone_graph as szg

    cases = {"bands": f"[scene]\nR_s = 20\nH = 10\n[run]\nbands = {value}\n",
             "seed": f"[scene]\nR_s = 20\nH = 10\n[run]\nseed = {value}\nbands = 5\n",
             "split_radius": f"[scene]\nR_s = {value}\nH = 5\n[run]\nbands = 5\n",
             "fill_height": f"[scene]\nR_s = 40\nH = {value}\n[run]\nbands = 5\n"}
    for field, text in cases.items():
        p = tmp_path / f"{field}.toml"
        p.write_text(text)
        if field == "seed" and value == "0.0":
            assert run_config(str(p)).seed == 0
            continue
        if ok is None:
            with pytest.raises(ConfigError) as got:
                run_config(str(p))
            assert field in str(got.value) and "\n" not in str(got.value)
            continue
        if field == "seed" and ok is not None:
            assert run_config(str(p)).seed == ok
            continue
        c = run_config(str(p))
        got = {"bands": c.bands, "split_radius": c.scene.split_radius,
               "fill_height": c.scene.fill_height}[field]
        assert got == ok and type(got) is int
    grids = {"replicas": f"[sweep]\nR_s = 20\nH = 10\nbands = 5\nreplicas = {value}\n",
             "bands": f"[sweep]\nR_s = 20\nH = 10\nbands = [{value}]\n",
             "num": f"[sweep]\nR_s = 20\nheight_ratio = {{start = 0.2, stop = 0.5, num = {value}}}"
                    "\nbands = 5\n"}
    for field, text in grids.items():
        p = tmp_path / f"grid_{field}.toml"
        p.write_text(text)
        if ok is None:
            with pytest.raises(ConfigError) as got:
                sweep_grid(p)
            assert field in str(got.value) and "\n" not in str(got.value)
        else:
            g = sweep_grid(p)
            assert (g.replicas if field == "replicas" else g.axes["bands"][0]
                    if field == "bands" else len(g.axes["height_ratio"])) == ok
    # the Python side: the same rule
    if ok is not None:
        assert szg.RunOptions(bands=float(ok)).bands == ok


def test_a_byte_order_mark_is_dropped(tmp_path):
    p = tmp_path / "scene.toml"
    p.write_bytes(b"\xef\xbb\xbf[scene]\nR_s = 20\nH = 10\n[run]\nbands = 50\n")
    assert load_toml(p) == {"scene": {"R_s": 20, "H": 10}, "run": {"bands": 50}}
    assert run_config(str(p)).bands == 50
    p.write_bytes(b"\xef\xbb\xbf\xef\xbb\xbf[scene]\n")     # a second one is a character
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_toml(p)
