"""Run options as one record (RunOptions), recorded in every result; one seed name, by keyword."""

from __future__ import annotations

import numpy as np
import pytest

from shearzone_graph import Scene, Simulation, run_replicas, simulate
from shearzone_graph.dynamics import ReplicaRun
from shearzone_graph.options import RunOptions

S = Scene(split_radius=8, fill_height=4)


@pytest.mark.parametrize("kw, field", [({"bands": 0}, "bands"), ({"bands": 2.5}, "bands"),
                                       ({"ties": "left"}, "ties"), ({"observe": "omega"},
                                                                    "observe"),
                                       ({"observe": ("omega", "speed")}, "observe"),
                                       ({"max_blocks": 1}, "max_blocks"),
                                       ({"engine": 3}, "engine")])
def test_options_are_checked_once_naming_the_field(kw, field):
    with pytest.raises(ValueError, match=field):
        RunOptions(**kw)


def test_every_result_records_its_options_and_tie_convention():
    res = simulate(S, bands=60, rng=1, ties="outer", max_blocks=8, progress=False)
    assert res.options == {"bands": 60, "engine": "scipy",
                           "observe": ["omega", "occurrence", "ends", "costs"], "ties": "outer",
                           "max_blocks": 8}
    assert res.to_dict()["options"]["ties"] == "outer"
    share = simulate(S, bands=60, rng=1, progress=False)
    assert share.options["ties"] == "share"
    run = run_replicas(S, bands=40, replicas=2, rng=3, ties="canonical")
    assert isinstance(run, ReplicaRun) and len(run.results) == 2
    assert all(r.options["ties"] == "canonical" for r in run.results)
    combined, results = run                      # still unpacks as before
    assert combined is run.combined and results is run.results


def test_options_record_equals_the_keywords():
    opts = RunOptions(bands=50, engine="scipy", ties="canonical", max_blocks=4)
    a = simulate(S, rng=2, options=opts, progress=False)
    b = simulate(S, bands=50, rng=2, ties="canonical", max_blocks=4, progress=False)
    assert np.array_equal(a.costs, b.costs) and a.options == b.options


def test_old_spellings_still_work_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="rng"):
        old = Simulation(S, seed=4)
    new = Simulation(S, rng=4)
    old.run(20, progress=False)
    new.run(20, progress=False)
    assert np.array_equal(old.result().costs, new.result().costs)
    with pytest.warns(DeprecationWarning, match="by position"):
        a = simulate(S, 30, "scipy", 5)
    assert np.array_equal(a.costs, simulate(S, bands=30, engine="scipy", rng=5).costs)
    with pytest.warns(DeprecationWarning, match="by position"):
        r = run_replicas(S, 20, 2, "scipy", 6)
    assert np.array_equal(r.results[1].costs, run_replicas(S, 20, 2, rng=6).results[1].costs)
    with pytest.raises(TypeError):
        Simulation(S, "scipy")                   # keyword-only: a mistake, not a shim


def test_a_checkpoint_of_another_tie_convention_is_refused(tmp_path):
    ck = str(tmp_path / "ck.npz")
    sim = Simulation(S, rng=1, ties="outer")
    sim.run(10, progress=False)
    sim.save(ck)
    with pytest.raises(ValueError, match="ties='outer'"):
        simulate(S, bands=20, checkpoint=ck, resume=True, progress=False)
    assert simulate(S, bands=20, checkpoint=ck, resume=True, ties="outer",
                    progress=False).options["ties"] == "outer"


def test_options_other_than_the_defaults_enter_the_store_key():
    from shearzone_graph.store import run_key
    from shearzone_graph.sweep import RunSpec, execute_run

    seed = {"entropy": 1, "spawn_key": [3, 0]}
    assert RunOptions().key_fields() == {}
    assert RunOptions(ties="outer").key_fields() == {"ties": "outer"}
    plain = run_key(S, 100, seed, "scipy", "0.1.0")
    assert run_key(S, 100, seed, "scipy", "0.1.0", options={}) == plain   # old keys stay
    assert run_key(S, 100, seed, "scipy", "0.1.0", options={"ties": "outer"}) != plain
    a = RunSpec(S, 30, "scipy", 1, (3, 0))
    b = RunSpec(S, 30, "scipy", 1, (3, 0), options=RunOptions(ties="outer").key_fields())
    assert a.key != b.key and RunSpec.from_dict(b.to_dict()).key == b.key
    assert execute_run(b.to_dict())[1].options["ties"] == "outer"
