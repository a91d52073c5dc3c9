"""``shearzone run`` reports calibrated errors by default: independent replicas and their spread."""

import json

import pytest

from shearzone_graph import Scene
from shearzone_graph.cli import DEFAULT_REPLICAS, NUMBER_KEYS, main
from shearzone_graph.dynamics import run_replicas

BASE = ["--split-radius", "12", "--fill-height", "6", "--disorder", "0.5", "--bands", "240",
        "--seed", "3", "--no-figure"]


def test_run_defaults_to_replicas_equal_to_the_api(tmp_path, capsys):
    rc = main(["run", *BASE, "--out", str(tmp_path / "o"), "--json", str(tmp_path / "n.json")])
    assert rc == 0
    printed = capsys.readouterr().out
    assert f"{DEFAULT_REPLICAS} replicas x {240 // DEFAULT_REPLICAS} bands" in printed
    assert f"spread of {DEFAULT_REPLICAS} independent replicas" in printed
    comb, _ = run_replicas(Scene(12, 6, disorder=0.5), bands=240 // DEFAULT_REPLICAS,
                           replicas=DEFAULT_REPLICAS, rng=3)
    nums = json.loads((tmp_path / "n.json").read_text())
    for k in NUMBER_KEYS:
        want = comb[k]
        assert (nums[k] is None) if want != want else nums[k] == pytest.approx(want, rel=1e-12), k
    assert nums["replicas"] == DEFAULT_REPLICAS and nums["bands"] == 240
    doc = json.loads((tmp_path / "o" / "result.json").read_text())
    assert doc["combined"] == nums and len(doc["replicas"]) == DEFAULT_REPLICAS
    for i in range(DEFAULT_REPLICAS):
        assert (tmp_path / "o" / f"replica_{i}" / "result.json").exists()


def test_jobs_do_not_change_the_numbers(tmp_path):
    for j in ("1", "2"):
        assert main(["run", *BASE, "--replicas", "2", "--jobs", j, "-q", "--out",
                     str(tmp_path / j), "--json", str(tmp_path / f"{j}.json")]) == 0
    a, b = (json.loads((tmp_path / f"{j}.json").read_text()) for j in ("1", "2"))
    assert a == b


@pytest.mark.parametrize("flags, words", [
    (["--replicas", "2", "--checkpoint", "c.npz"], ("--checkpoint", "--replicas 1")),
    (["--replicas", "200", "--bands", "300"], ("--bands", "replicas")),
    (["--replicas", "0"], ("--replicas", "0")),
])
def test_replica_flags_refused_in_one_line(tmp_path, capsys, flags, words):
    assert main(["run", *BASE, "--out", str(tmp_path / "o"), *flags]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words), err
    assert not (tmp_path / "o").exists()
