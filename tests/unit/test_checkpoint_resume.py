"""Checkpoints that are sound resume: every kind of run continues from its checkpoint bit
for bit, the options asked for are checked against the run's, and a checkpoint path that is
a symbolic link is written through.

(Damaged and tampered checkpoints are tests/unit/test_checkpoints.py's.)
"""

from __future__ import annotations

import numpy as np
import pytest

from shearzone_graph import Scene, simulate
from shearzone_graph.dynamics import Simulation

SCENE = Scene(split_radius=6, fill_height=3)
OBSERVE = ("omega", "occurrence", "ends", "costs", "lengths")
OPTS = {"observe": OBSERVE, "max_blocks": 2}
FIRST, TOTAL, SEED = 11, 17, 3
CLI_SCENE = ["--split-radius", "6", "--fill-height", "3"]


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    path = tmp_path_factory.mktemp("clean") / "clean.npz"
    Simulation(SCENE, rng=SEED, **OPTS).run(FIRST, checkpoint=str(path), progress=False)
    return (path.read_bytes(),)


# --- every kind of run resumes ------------------------------------------------------------------
RUNS = {
    "default": ({}, {}),
    "ends only": ({}, {"observe": ("ends",)}),
    "omega only": ({}, {"observe": ("omega",)}),
    "occurrence and lengths": ({}, {"observe": ("occurrence", "lengths")}),
    "ties canonical, 2 blocks": ({}, {"ties": "canonical", "max_blocks": 2}),
    "ties outer": ({}, {"ties": "outer"}),
    "deterministic": ({"disorder": 1.0}, {}),
    "alpha 0": ({"disorder": 0.0}, {}),
    "directed, dag": ({"paths": "directed"}, {"engine": "dag"}),
    "directed, dag-numba": ({"paths": "directed"}, {"engine": "dag-numba"}),
    "incremental": ({}, {"engine": "incremental"}),
    "16-stencil, arrival": ({"stencil": 16, "cost_rule": "arrival"}, {}),
    "refresh path": ({"refresh": "path"}, {}),
    "refresh nnn, wall": ({"refresh": "nnn", "outer_radius": 7}, {}),
    "wide, 2 blocks": ({"split_radius": 9, "fill_height": 2}, {"max_blocks": 2}),
}


@pytest.mark.parametrize("name", list(RUNS))
def test_every_kind_of_run_resumes_bit_for_bit(name, tmp_path):
    """The schema refuses no sound checkpoint: each run, stopped at several points and
    resumed, gives the uninterrupted run's bands and fields."""
    from shearzone_graph.engines import EngineUnavailable

    scene_kw, opts = RUNS[name]
    scene = SCENE.replace(**scene_kw)
    try:
        straight = simulate(scene, bands=40, rng=SEED, progress=False, **opts)
    except EngineUnavailable as exc:   # pragma: no cover - numba missing
        pytest.skip(f"{exc}; install numba")
    for stop in (1, 2, 7, 23):
        p = tmp_path / f"at{stop}.npz"
        simulate(scene, bands=stop, rng=SEED, progress=False, checkpoint=str(p), **opts)
        res = simulate(scene, bands=40, rng=SEED, progress=False, checkpoint=str(p),
                       resume=True, **opts)
        assert res.bands == straight.bands and res.burn_in == straight.burn_in, stop
        for k in ("omega", "occurrence", "costs", "ends_r", "mean_xi"):
            a, b = getattr(res, k), getattr(straight, k)
            assert (a is None and b is None) or np.array_equal(a, b), (stop, k)
        assert res.per_band.keys() == straight.per_band.keys()
        assert all(np.array_equal(res.per_band[k], straight.per_band[k]) for k in res.per_band)


# --- the options asked for ----------------------------------------------------------------------
@pytest.mark.parametrize("option,asked,held", [
    ("observe", {"observe": ("omega",)}, "observe=('omega', 'occurrence', 'ends', 'costs', "
                                         "'lengths'), not observe=('omega',)"),
    ("max_blocks", {"max_blocks": 8}, "max_blocks=2, not max_blocks=8"),
    ("ties", {"ties": "outer"}, "ties='share', not ties='outer'"),
])
def test_resume_with_other_options_is_refused_naming_both_values(clean, tmp_path, option, asked,
                                                                  held):
    data = clean[0]
    p = tmp_path / "c.npz"
    p.write_bytes(data)
    with pytest.raises(ValueError) as exc:
        simulate(SCENE, bands=TOTAL, checkpoint=str(p), resume=True, progress=False,
                 **{**OPTS, **asked})
    msg = str(exc.value)
    assert "\n" not in msg and str(p) in msg and held in msg, msg
    assert p.read_bytes() == data


def test_resume_checks_the_options_asked_for_before_reading_the_checkpoint(clean, tmp_path):
    p = tmp_path / "c.npz"
    p.write_bytes(clean[0])
    with pytest.raises(ValueError, match="observe must be among"):
        simulate(SCENE, bands=TOTAL, checkpoint=str(p), resume=True, observe=("x",))


# --- symbolic links -----------------------------------------------------------------------------
def test_a_checkpoint_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link.npz"
    link.symlink_to("real/ck.npz")        # dangling: the target is made
    sim = Simulation(SCENE, rng=SEED)
    sim.run(4, checkpoint=str(link), progress=False)
    assert link.is_symlink() and (real / "ck.npz").is_file()
    first = (real / "ck.npz").read_bytes()
    (real / "ck.npz").chmod(0o640)
    sim.run(3, checkpoint=str(link), progress=False)
    assert link.is_symlink() and (real / "ck.npz").read_bytes() != first
    assert (real / "ck.npz").stat().st_mode & 0o777 == 0o640
    assert sorted(p.name for p in real.iterdir()) == ["ck.npz"]   # no temporary file left
    assert Simulation.load(str(link)).n == 7


def test_the_cli_writes_a_symlinked_checkpoint_through(tmp_path):
    from shearzone_graph.cli import main

    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "ck.npz"
    base = ["run", *CLI_SCENE, "-q", "--no-figure"]
    assert main([*base, "--bands", "10", "--checkpoint", str(target),
                 "--out", str(tmp_path / "o1")]) == 0
    link = tmp_path / "link.npz"
    link.symlink_to(target)
    assert main([*base, "--bands", "20", "--checkpoint", str(link),
                 "--out", str(tmp_path / "o2")]) == 0
    assert link.is_symlink() and link.resolve() == target.resolve()
    assert Simulation.load(str(target)).n == 20


def test_json_through_a_symlink_is_written_through(tmp_path):
    """Every atomic write goes through persist.write_target: ``--json`` too."""
    import json

    from shearzone_graph.cli import main

    target = tmp_path / "real.json"
    target.write_text("")   # empty: a --json only ever replaces an empty file or its own
    link = tmp_path / "link.json"
    link.symlink_to(target.name)
    assert main(["run", *CLI_SCENE, "-q", "--no-figure", "--replicas", "1", "--bands", "10",
                 "--out", str(tmp_path / "o"), "--json", str(link)]) == 0
    assert link.is_symlink() and json.loads(target.read_text())["bands"] == 10
