"""The band dynamics: invariants, reproducibility, resume, engines, burn-in."""

import numpy as np
import pytest

from shearzone_graph import Scene, Simulation, run_replicas, simulate
from shearzone_graph.dynamics import refresh_sites


def test_omega_bounds_and_directed_monotone():
    for paths in ["free", "directed"]:
        s = Scene(split_radius=20, fill_height=10, disorder=0.3, paths=paths)
        r = simulate(s, bands=300, rng=1)
        assert 0.0 <= r.omega.min() and r.omega.max() <= 1.0
        assert 0.0 <= r.occurrence.min() and r.occurrence.max() <= 1.0
        if paths == "directed":
            prof = r.omega[:, -1]
            assert np.all(np.diff(prof) <= 1e-15)


def test_same_seed_identical_different_seed_not():
    s = Scene(split_radius=15, fill_height=8)
    a, b, c = (simulate(s, bands=200, rng=k) for k in (7, 7, 8))
    np.testing.assert_array_equal(a.omega, b.omega)
    np.testing.assert_array_equal(a.costs, b.costs)
    assert not np.array_equal(a.costs, c.costs)
    assert a.seed == b.seed and a.seed["entropy"] == 7


@pytest.mark.parametrize("engine,paths", [("scipy", "free"), ("dag", "directed")])
def test_resume_equals_uninterrupted(tmp_path, engine, paths):
    s = Scene(split_radius=14, fill_height=9, paths=paths)
    whole = Simulation(s, engine=engine, rng=3)
    whole.run(150)
    part = Simulation(s, engine=engine, rng=3)
    part.run(70)
    ck = tmp_path / "run.npz"
    part.save(str(ck))
    del part
    resumed = Simulation.load(str(ck))
    resumed.run(80)
    a, b = whole.result(), resumed.result()
    np.testing.assert_array_equal(a.omega, b.omega)
    np.testing.assert_array_equal(a.occurrence, b.occurrence)
    np.testing.assert_array_equal(a.costs, b.costs)
    np.testing.assert_array_equal(whole.xi, resumed.xi)
    assert a.surface == b.surface and a.burn_in == b.burn_in


def test_simulate_resume_via_checkpoint(tmp_path):
    s = Scene(split_radius=10, fill_height=5)
    ck = str(tmp_path / "c.npz")
    simulate(s, bands=40, rng=2, checkpoint=ck)
    r = simulate(s, bands=100, rng=2, checkpoint=ck, resume=True)
    full = simulate(s, bands=100, rng=2)
    np.testing.assert_array_equal(r.costs, full.costs)
    with pytest.raises(ValueError, match="another scene"):
        simulate(s.replace(fill_height=6), bands=100, checkpoint=ck, resume=True)


def _pickled_npz(path):
    with open(path, "wb") as fh:
        np.savez(fh, meta=np.array([{"format": "shearzone-graph checkpoint"}], dtype=object))


def _foreign_npz(path):
    with open(path, "wb") as fh:
        np.savez(fh, xi=np.zeros(3))


def _truncated(path):
    Simulation(Scene(split_radius=6, fill_height=3), rng=1).save(str(path))
    path.write_bytes(path.read_bytes()[:200])


def _text_meta(path):
    with open(path, "wb") as fh:
        np.savez(fh, meta=np.array("not json {"))


@pytest.mark.parametrize("make,reason", [
    (lambda p: p.write_bytes(b"not a checkpoint"), "not an .npz archive"),
    (lambda p: p.write_bytes(b""), "not an .npz archive"),
    (_foreign_npz, "not written by shearzone-graph"),
    (_pickled_npz, "never loaded"),
    (_truncated, "damaged or truncated"),
    (_text_meta, "not JSON"),
])
def test_junk_or_foreign_checkpoint_is_one_line_and_never_unpickled(tmp_path, make, reason):
    from shearzone_graph.persist import CheckpointError

    bad = tmp_path / "bad.ckpt"
    make(bad)
    with pytest.raises(CheckpointError, match=reason) as exc:
        Simulation.load(str(bad))
    msg = str(exc.value)
    assert "\n" not in msg and "allow_pickle" not in msg and "pickle.load" not in msg
    assert str(bad) in msg


def test_forced_band_ensemble_is_that_band():
    # One cheap route: the column r = R_s straight up; everything else is
    # prohibitively strong (u scaled by 1e6 through the disorder range).
    s = Scene(split_radius=6, fill_height=4, disorder=0.0, margin=2)
    sim = Simulation(s, rng=0)
    sim.xi[:] = 1.0
    sim.xi[6, :] = 1e-9
    u = s.u_max() * 1e6
    u[6, :] = s.u_max()[6, :] * 1e-9
    u[s.target_mask()] = 0.0
    sim.graph.set_strength(u)
    # Refresh would redraw the corridor; check the first band's field instead
    # and an ensemble of forced bands: all bands equal the corridor.
    band = sim.engine.solve(sim.graph)
    assert band.sites.tolist() == [[6, h] for h in range(5)]
    from shearzone_graph.observables import band_omega2
    w = band_omega2(s, band.sites) / 2
    assert np.all(w[:6] == 1.0) and np.all(w[6] == 0.5) and np.all(w[7:] == 0.0)


def test_deterministic_alpha_one_runs_one_band():
    s = Scene(split_radius=30, fill_height=15, disorder=1.0)
    r = simulate(s, bands=500, rng=0)
    assert r.bands == 1 and r.deterministic and r.burn_in == 0
    assert r.m == 1.0 and r.m_err == 0.0
    assert set(np.unique(r.omega)) <= {0.0, 0.5, 1.0}


def test_refresh_sites_rules():
    s = Scene(split_radius=5, fill_height=4, margin=2, refresh="path")
    sites = np.array([[5, 0], [5, 1], [4, 2]])
    path = refresh_sites(s, sites)
    assert len(path) == 3
    nn = refresh_sites(s.replace(refresh="nn"), sites)
    nnn = refresh_sites(s.replace(refresh="nnn"), sites)
    assert set(path) < set(nn) < set(nnn)
    # (5,0) has no neighbour below the bottom: clipped
    assert len(nn) == len(set(nn))


def test_observe_subset_pays_only_for_what_is_asked():
    s = Scene(split_radius=10, fill_height=5)
    r = simulate(s, bands=50, rng=1, observe=("costs",))
    assert r.omega is None and r.occurrence is None and r.costs is not None
    assert r.surface.status == "not_measured"


def test_replicas_independent_of_jobs():
    s = Scene(split_radius=10, fill_height=5)
    c1, r1 = run_replicas(s, bands=60, replicas=3, rng=11, jobs=1)
    c2, r2 = run_replicas(s, bands=60, replicas=3, rng=11, jobs=2)
    for a, b in zip(r1, r2):
        np.testing.assert_array_equal(a.costs, b.costs)
    assert c1 == c2 or all(np.isnan(c1[k]) and np.isnan(c2[k]) for k in c1 if c1[k] != c2[k])
    assert len({tuple(r.costs[:5]) for r in r1}) == 3


@pytest.mark.slow
def test_independent_runs_agree_within_their_errors(full):
    """Two seeds: R_c, W and m agree within 4 combined errors.

    Tolerance: |a - b| < 4 sqrt(err_a^2 + err_b^2) (false alarm ~6e-5 per
    quantity if the errors are right). The fastest engine: every engine gives the
    same bands, exactly (tests/unit/test_band_rule.py), so the engine is not what
    is tested here.
    """
    n = 20000 if full else 3000
    s = Scene(split_radius=30, fill_height=15, disorder=0.43, paths="directed")
    a = simulate(s, bands=n, engine="auto", rng=100)
    b = simulate(s, bands=n, engine="auto", rng=200)
    for f in ("position", "width"):
        va, vb = getattr(a.surface, f), getattr(b.surface, f)
        ea, eb = getattr(a.surface, f + "_err"), getattr(b.surface, f + "_err")
        assert abs(va - vb) < 4 * np.hypot(ea, eb), (f, va, vb, ea, eb)
    assert abs(a.m - b.m) <= 4 * np.hypot(a.m_err, b.m_err) + 1e-12


@pytest.mark.slow
def test_nn_stationary_path_not(full):
    """Drift test of stats.stationarity; its threshold z = 4 was set from nn z <= 3.6 and
    path z >= 5.6 measured at this size (4 seeds, 3000 and 6000 bands)."""
    n = 20000 if full else 6000
    s = Scene(split_radius=30, fill_height=20, refresh="nn")
    # the fastest engine: its bands are the oracle's (tests/unit/test_band_rule.py)
    nn = simulate(s, bands=n, rng=5, observe=("costs",), engine="incremental")
    path = simulate(s.replace(refresh="path"), bands=n, rng=5, observe=("costs",),
                    engine="incremental")
    assert nn.stationary, nn.stationarity
    assert nn.burn_in < n // 2
    assert not path.stationary, path.stationarity
    assert any("not stationary" in x for x in path.notes)


# --- checkpoints do what a user means -----------------------------------------------------
def test_bands_is_the_total_and_a_fuller_checkpoint_says_so(tmp_path):
    s = Scene(split_radius=10, fill_height=5)
    ck = str(tmp_path / "c.ckpt")
    simulate(s, bands=80, rng=2, checkpoint=ck)
    sim = Simulation.load(ck)
    assert sim.run_to(100) == 20 and sim.n == 100 and not sim.notes
    sim.save(ck)
    sim = Simulation.load(ck)
    assert sim.run_to(30) == 0 and sim.n == 100
    (note,) = sim.notes
    assert "already holds 100 bands, more than the 30 asked for" in note
    assert note in sim.result().notes
    # a fresh run never carries such a note
    assert not any("checkpoint" in n for n in simulate(s, bands=30, rng=2).notes)


def test_engine_recorded_is_the_engine_used(tmp_path):
    s = Scene(split_radius=10, fill_height=5, paths="directed")
    ck = str(tmp_path / "c.ckpt")
    simulate(s, bands=60, rng=4, engine="scipy", checkpoint=ck)
    # nothing more to run on dag: every band is still scipy's
    r = simulate(s, bands=60, rng=4, engine="dag", checkpoint=ck, resume=True)
    assert r.engine == "scipy" and r.engines == {"scipy": 60}
    r = simulate(s, bands=90, rng=4, engine="dag", checkpoint=ck, resume=True)
    assert r.engine == "scipy+dag" and r.engines == {"scipy": 60, "dag": 30}
    # the bands are the same whichever stateless engine computed them
    np.testing.assert_array_equal(r.costs, simulate(s, bands=90, rng=4).costs)
    assert simulate(s, bands=30, rng=4, engine="dag").engine == "dag"


@pytest.mark.parametrize("signum", ["SIGINT", "SIGTERM"])
def test_interrupt_writes_the_checkpoint_first(tmp_path, signum):
    import os
    import signal

    sig = getattr(signal, signum)
    s = Scene(split_radius=10, fill_height=5)
    ck = str(tmp_path / "c.ckpt")
    sim = Simulation(s, rng=6)
    solve = sim.engine.solve
    calls = []

    def solve_then_signal(graph):
        calls.append(1)
        if len(calls) == 37:  # the signal arrives in the middle of band 37
            os.kill(os.getpid(), sig)
        return solve(graph)

    sim.state.engine.solve = solve_then_signal
    old = signal.signal(signal.SIGTERM, lambda n, f: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.run(500, checkpoint=ck, checkpoint_every=1e9)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert sim.n == 37 and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    resumed = Simulation.load(ck)
    assert resumed.n == 37
    resumed.run_to(120)
    whole = simulate(s, bands=120, rng=6)
    np.testing.assert_array_equal(resumed.result().costs, whole.costs)
    np.testing.assert_array_equal(resumed.result().omega, whole.omega)


def test_interrupt_without_checkpoint_is_immediate():
    import os
    import signal

    sim = Simulation(Scene(split_radius=10, fill_height=5), rng=6)
    solve = sim.engine.solve

    def solve_then_signal(graph):
        os.kill(os.getpid(), signal.SIGINT)
        return solve(graph)

    sim.state.engine.solve = solve_then_signal
    with pytest.raises(KeyboardInterrupt):
        sim.run(50)
    assert sim.n == 0


# --- impossible fits are not numbers --------------------------------------------------------
@pytest.mark.parametrize("kind,x,centre,width,name", [
    ("axis", np.arange(61.0), 147.92, 60.0, "h_top = 147.92"),   # H = 60: a top above the surface
    ("surface", np.arange(41.0), -15.18, 10.0, "R_c = -15.18"),  # a zone inside the axis
])
def test_fit_centre_off_the_lattice_is_withheld(kind, x, centre, width, name):
    from shearzone_graph.fits import erf_profile, fit_profile, fit_profile_blocks

    y = erf_profile(x, centre, width)
    f = fit_profile(x, y, kind)
    assert f.status == "at_boundary"
    assert np.isnan([f.position, f.width, f.position_err, f.width_err]).all()
    assert name[:-1] in f.reason and "outside the lattice" in f.reason
    fb = fit_profile_blocks(x, [y, y, y], kind=kind)
    assert np.isnan(fb.position) and fb.reason == f.reason
    # a zone inside the lattice keeps its numbers and has no reason
    g = fit_profile(x, erf_profile(x, x[len(x) // 2], 4.0), kind)
    assert g.status == "ok" and np.isfinite(g.position) and g.reason == ""


def test_impossible_fit_is_null_in_json_csv_and_store(tmp_path):
    import csv
    import json

    from shearzone_graph.persist import json_value
    from shearzone_graph.store import ResultStore

    # alpha = 0, H/R_s = 2/3: most bands are open (m near 0.9), so the axis
    # profile never falls to 1/2 inside 0 <= h <= H; the erf puts h_top above H
    s = Scene(split_radius=12, fill_height=8, disorder=0.0)
    r = simulate(s, bands=300, rng=1)
    assert r.axis.reason and np.isnan(r.axis.position)
    assert r.summary()["h_top"] != r.summary()["h_top"]
    assert any(n.startswith("axis fit [") for n in r.notes)
    assert json.loads(json.dumps(json_value(r.summary())))["h_top"] is None
    with ResultStore(tmp_path / "s.sqlite") as st:
        st.put("k", r, {"bands": 300})
        assert st.get("k")["h_top"] is None
        df = st.table()
    df.to_csv(tmp_path / "t.csv", index=False)
    row = next(csv.DictReader(open(tmp_path / "t.csv")))
    assert row["h_top"] == "" and row["axis_status"] == r.axis.status


# --- the public face ----------------------------------------------------------------------
def test_import_is_lazy_and_the_api_small():
    import subprocess
    import sys

    code = ("import sys, shearzone_graph as s; "
            "print(len(s.__all__), 'numpy' in sys.modules, 'scipy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    n, numpy_loaded, scipy_loaded = out.stdout.split()
    assert int(n) <= 25 and numpy_loaded == "False" and scipy_loaded == "False"
    import shearzone_graph as szg

    for name in szg.__all__:
        assert getattr(szg, name) is not None
    with pytest.warns(DeprecationWarning, match="shearzone_graph.observables"):
        from shearzone_graph import band_omega2  # noqa: F401
    with pytest.raises(AttributeError):
        szg.no_such_name  # noqa: B018


def test_version_is_defined_once():
    from importlib.metadata import version

    from shearzone_graph import __version__
    from shearzone_graph._version import __version__ as v

    assert __version__ == v == version("shearzone-graph")
