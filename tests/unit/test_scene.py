import math

import numpy as np
import pytest

from shearzone_graph import Scene


def test_defaults_and_derived_lattice():
    s = Scene(split_radius=20, fill_height=10)
    assert (s.disorder, s.stencil, s.paths, s.cost_rule, s.refresh) == (0.5, 8, "free", "midpoint", "nn")
    assert s.r_max == 20 + max(4, 2, math.ceil(10 / 2))
    assert s.shape == (s.r_max + 1, 11)
    assert s.source == (20, 0)


def test_directed_lattice_stops_at_split_radius():
    s = Scene(split_radius=20, fill_height=10, paths="directed")
    assert s.r_max == 20 and s.shape == (21, 11)


@pytest.mark.parametrize("field, value", [("margin", 3), ("outer_radius", 25)])
def test_a_directed_scene_refuses_the_free_lattice_s_fields(field, value):
    """The same directed lattice with and without a margin would be two scenes (two hashes,
    two run keys, two rows of a sweep): refused, naming the field and the value."""
    with pytest.raises(ValueError, match=rf"{field}={value}.*directed paths stop at r = R_s"):
        Scene(split_radius=20, fill_height=10, paths="directed", **{field: value})
    assert Scene(split_radius=20, fill_height=10, **{field: value}).paths == "free"


def test_outer_wall_and_margin():
    assert Scene(split_radius=5, fill_height=3, outer_radius=9).r_max == 9
    assert Scene(split_radius=5, fill_height=3, margin=1).r_max == 6


def test_u_max_and_targets():
    s = Scene(split_radius=3, fill_height=2, margin=1)
    u = s.u_max()
    assert u[2, 0] == 4 * 2 and u[3, 1] == 9 * 1
    assert np.all(u[0] == 0) and np.all(u[:, -1] == 0)
    t = s.target_mask()
    assert t[0].all() and t[:, -1].all() and t.sum() == s.shape[1] + s.shape[0] - 1


def test_moves():
    assert len(Scene(split_radius=3, fill_height=2).moves) == 8
    assert len(Scene(split_radius=3, fill_height=2, stencil=16).moves) == 16
    d8 = {tuple(m) for m in Scene(split_radius=3, fill_height=2, paths="directed").moves}
    assert d8 == {(-1, 0), (0, 1), (-1, 1)}
    d16 = {tuple(m) for m in Scene(split_radius=3, fill_height=2, paths="directed", stencil=16).moves}
    assert d16 == {(-1, 0), (0, 1), (-1, 1), (-1, 2), (-2, 1)}


@pytest.mark.parametrize("field,value", [
    ("split_radius", -3), ("split_radius", 0), ("split_radius", 2.5), ("split_radius", "4"),
    ("fill_height", 0), ("fill_height", -1), ("disorder", 1.5), ("disorder", -0.1),
    ("disorder", float("nan")), ("disorder", float("inf")), ("disorder", "0.5"),
    ("stencil", 4), ("stencil", True), ("paths", "diagonal"), ("cost_rule", "mean"),
    ("refresh", "all"), ("margin", 0), ("outer_radius", 3),
])
def test_invalid_fields_name_field_and_value(field, value):
    kw = dict(split_radius=5, fill_height=3)
    kw[field] = value
    with pytest.raises(ValueError) as exc:
        Scene(**kw)
    msg = str(exc.value)
    assert field in msg and repr(value) in msg


def test_integral_float_accepted_and_frozen():
    s = Scene(split_radius=5.0, fill_height=3)
    assert s.split_radius == 5 and isinstance(s.split_radius, int)
    with pytest.raises(AttributeError):   # dataclasses.FrozenInstanceError
        s.split_radius = 6


def test_dict_round_trip_and_unknown_keys():
    s = Scene(split_radius=7, fill_height=4, disorder=0.43, stencil=16, paths="directed")
    assert Scene.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="colour"):
        Scene.from_dict({**s.to_dict(), "colour": 1})


def test_a_scene_is_valid_on_any_machine_and_the_work_is_refused_where_it_starts(monkeypatch):
    """A Scene is valid by the model's rules alone (it holds no array); a run that would not
    fit in memory is refused where it starts, in one line."""
    from shearzone_graph import Simulation, simulate
    from shearzone_graph.sizing import LatticeTooLarge

    s = Scene(split_radius=100_000, fill_height=100_000)
    assert s.n_sites > 10**10          # nothing allocated
    for start in (lambda: Simulation(s), lambda: simulate(s, bands=10)):
        with pytest.raises(LatticeTooLarge, match="GiB allowed"):
            start()
    small = Scene(split_radius=30, fill_height=15)
    monkeypatch.setenv("SHEARZONE_MEMORY_LIMIT", "64K")
    with pytest.raises(LatticeTooLarge, match="SHEARZONE_MEMORY_LIMIT"):
        Simulation(small)
    monkeypatch.setenv("SHEARZONE_MEMORY_LIMIT", "off")
    assert Simulation(small).n == 0
    monkeypatch.setenv("SHEARZONE_MEMORY_LIMIT", "lots")
    with pytest.raises(ValueError, match="SHEARZONE_MEMORY_LIMIT.*'lots'"):
        Simulation(small)


# --- the field table ---------------------------------------------------------------------
def test_field_table_is_the_dataclass():
    """Every field of the Scene dataclass is in SCENE_FIELDS, with a kind, a help line and a
    flag that parses; and a scene with every field away from its default survives
    to_dict/from_dict and the flags."""
    import argparse
    from dataclasses import fields

    from shearzone_graph.scene import SCENE_FIELDS, add_scene_arguments, scene_arguments

    table = {f.name: f for f in SCENE_FIELDS}
    init = [f.name for f in fields(Scene) if f.init]
    assert [n for n in init if n not in table] == [], "a Scene field without a SceneField"
    assert list(table) == init
    p = argparse.ArgumentParser()
    add_scene_arguments(p)
    flags = {a.dest: a.option_strings for a in p._actions}
    for f in SCENE_FIELDS:
        assert f.kind in ("int", "real", "choice", "number_choice"), f
        assert f.help.strip(), f
        assert flags[f.name] == [f.flag] == ["--" + f.name.replace("_", "-")], f
        assert f.column in ("INTEGER", "REAL", "TEXT"), f
        assert bool(f.choices) == (f.kind in ("choice", "number_choice")), f
    # every field given a value other than its default, in three scenes (margin and
    # outer_radius exclude each other, and both exclude directed paths)
    a = Scene(split_radius=13, fill_height=7, disorder=0.25, stencil=16, paths="free",
              cost_rule="arrival", refresh="nnn", margin=3)
    b = a.replace(margin=None, outer_radius=21)
    c = a.replace(margin=None, paths="directed")
    for f in SCENE_FIELDS:
        assert f.required or any(getattr(sc, f.name) != f.default for sc in (a, b, c)), f.name
    for sc in (a, b, c):
        assert Scene.from_dict(sc.to_dict()) == sc
        assert Scene.from_dict(dict(sc.fields())) == sc
        argv = [x for f in SCENE_FIELDS if getattr(sc, f.name) is not None
                for x in (f.flag, str(getattr(sc, f.name)))]
        got = scene_arguments(p.parse_args(argv))
        assert Scene(**{k: v for k, v in got.items() if v is not None}) == sc
    # directed paths: the free-only fields are refused, not dropped
    for f in SCENE_FIELDS:
        if f.free_only:
            with pytest.raises(ValueError, match=f.name):
                Scene(split_radius=13, fill_height=7, paths="directed", **{f.name: 30})


def test_field_table_generates_files_store_and_flags():
    import argparse

    from shearzone_graph import config, store
    from shearzone_graph.scene import (SCENE_ALIASES, SCENE_FIELDS, add_scene_arguments,
                                       scene_arguments)

    names = [f.name for f in SCENE_FIELDS]
    assert [c for c, _ in store.SCENE_COLUMNS if c in names] == names
    assert dict(store.SCENE_COLUMNS)["disorder"] == "REAL"
    assert [a for a in config.GRID_AXES if a in names] == names
    assert SCENE_ALIASES == {"R_s": "split_radius", "H": "fill_height", "alpha": "disorder"}
    # every field is a flag, and the flags make the scene they describe
    p = argparse.ArgumentParser()
    add_scene_arguments(p)
    want = Scene(split_radius=12, fill_height=5, disorder=0.25, stencil=16, paths="free",
                 cost_rule="arrival", refresh="nnn", outer_radius=20)
    argv = []
    for f in SCENE_FIELDS:
        v = getattr(want, f.name)
        if v is not None:
            argv += [f.flag, str(v)]
    got = scene_arguments(p.parse_args(argv))
    assert Scene(**{k: v for k, v in got.items() if v is not None}) == want
    assert scene_arguments(p.parse_args([])) == dict.fromkeys(names)
    # and the TOML spellings
    c = config.run_config(overrides={"split_radius": 12, "fill_height": 5})
    assert c.scene == Scene(12, 5)


def test_describe():
    assert Scene(60, 30).describe() == ("R_s = 60, H = 30 (H/R_s = 0.5), alpha = 0.5; free paths, "
                                        "stencil 8, midpoint cost, refresh nn")
    d = Scene(10, 7, disorder=0.0, paths="directed", stencil=16, refresh="path").describe()
    assert d == ("R_s = 10, H = 7 (H/R_s = 0.7), alpha = 0; directed paths, stencil 16, "
                 "midpoint cost, refresh path")
    assert Scene(5, 3, outer_radius=9).describe().endswith("refresh nn, outer radius 9")
