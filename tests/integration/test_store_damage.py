"""Damaged result stores, generated: bit flips at several pages, cuts at several places,
dropped tables and columns, wrong types and versions. Every damage that SQLite or the
store's own checks can see is refused in one line (status 2) by ``export``, ``sweep`` and
``sweep --dry-run``, before anything is computed, and the file is never changed; damage
that no check can see (a flip inside a stored number) gives no traceback either.

A new store that cannot be written (a file size limit standing in for a full disk) is
refused before any run, or removed again: never a 0-byte store left behind.
"""

from __future__ import annotations

import hashlib
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

import shearzone_graph
from shearzone_graph.cli import main
from shearzone_graph.store import ResultStore, StoreError

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
GRID = "[sweep]\nR_s = 8\nH = [3, 4]\nbands = 20\nreplicas = 2\nseed = 5\n"
#: The same grid and one more height: a sweep over it has one point to add to the store.
GRID_MORE = GRID.replace("H = [3, 4]", "H = [3, 4, 5]")


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A real small store (4 runs), written by the command."""
    d = tmp_path_factory.mktemp("good")
    (d / "g.toml").write_text(GRID)
    assert main(["sweep", str(d / "g.toml"), "--store", str(d / "s.sqlite"), "--jobs", "1",
                 "-q"]) == 0
    with ResultStore(d / "s.sqlite", readonly=True) as st:
        assert len(st) == 4 and st.integrity_check() == "ok"
    con = sqlite3.connect(d / "s.sqlite")
    page = con.execute("PRAGMA page_size").fetchone()[0]
    pages = con.execute("PRAGMA page_count").fetchone()[0]
    roots = dict(con.execute("SELECT name, rootpage FROM sqlite_master"))
    con.close()
    return d / "s.sqlite", page, pages, roots


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _flip(p: Path, at: int, n: int = 4) -> None:
    with open(p, "r+b") as fh:
        fh.seek(at)
        b = fh.read(n)
        fh.seek(at)
        fh.write(bytes(x ^ 0xFF for x in b))


def _sql(p: Path, script: str) -> None:
    con = sqlite3.connect(p)
    con.executescript(script)
    con.commit()
    con.close()


# what each damage is, and whether every check must see it ------------------------------
def _structural(good) -> dict:
    """Damage the store's checks must refuse: name -> function of the copy's path."""
    _, page, pages, roots = good
    cases = {
        "schema version as text": lambda p: _sql(p, "UPDATE schema SET version = 'abc'"),
        "schema version as a real": lambda p: _sql(p, "UPDATE schema SET version = 1.5"),
        "schema version a blob": lambda p: _sql(p, "UPDATE schema SET version = X'01'"),
        "schema version newer": lambda p: _sql(p, "UPDATE schema SET version = 99"),
        "schema record gone": lambda p: _sql(p, "DELETE FROM schema"),
        "schema table dropped": lambda p: _sql(p, "DROP TABLE schema"),
        "runs table dropped": lambda p: _sql(p, "PRAGMA foreign_keys = OFF; DROP TABLE runs"),
        "arrays table dropped": lambda p: _sql(p, "DROP TABLE arrays"),
        "a result column dropped": lambda p: _sql(p, "ALTER TABLE runs DROP COLUMN R_c"),
        "a scene column dropped": lambda p: _sql(p, "ALTER TABLE runs DROP COLUMN disorder"),
        "the blob column dropped": lambda p: _sql(p, "ALTER TABLE arrays DROP COLUMN npy"),
        "another program's id": lambda p: _sql(p, "PRAGMA application_id = 7"),
        "not SQLite": lambda p: _flip(p, 0, 16),
    }
    # the b-tree pages' headers: the page type, the first freeblock, the cell count
    for name, root in sorted(roots.items()):
        base = (root - 1) * page + (100 if root == 1 else 0)
        cases[f"{name} b-tree page {root} header flipped"] = \
            lambda p, at=base: _flip(p, at, 4)
    # whole pages flipped: every root, and pages spread over the file
    for pg in sorted({*roots.values(), *range(2, pages + 1, max(1, pages // 5))}):
        cases[f"page {pg} wholly flipped"] = lambda p, at=(pg - 1) * page: _flip(p, at, page)
    # pages other than the roots (overflow and leaf pages of the runs and their arrays)
    for pg in range(2, pages + 1, max(1, pages // 4)):
        if pg not in roots.values():
            cases[f"page {pg} header flipped"] = lambda p, at=(pg - 1) * page: _flip(p, at, 8)
    for frac in (0.1, 0.5, 0.9):   # cut inside the file: pages lost
        cases[f"cut at {frac:.0%}"] = lambda p, f=frac: os.truncate(
            p, (int(f * p.stat().st_size) // page) * page or page)
    cases["cut mid-page"] = lambda p: os.truncate(p, p.stat().st_size - page // 2)
    cases["cut in the header"] = lambda p: os.truncate(p, 50)
    return cases


def _anywhere(good, n: int = 24) -> dict:
    """Flips at offsets spread over the file: refused, or accepted without a traceback."""
    _, page, pages, _ = good
    size = page * pages
    return {f"flip at byte {at}": (lambda p, at=at: _flip(p, at, 2))
            for at in range(101, size - 2, size // n)}


def _refused(argv, capsys, path: Path) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, (argv, rc, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(path) in err, err
    return err


def test_every_structural_damage_is_refused_before_any_work(good, tmp_path, capsys,
                                                            monkeypatch):
    """export, sweep --dry-run and a sweep that would add a run: one line, status 2, the
    file unchanged, and no executor ever made (nothing computed, so nothing lost)."""
    from shearzone_graph import sweep as sweep_mod

    def no_compute(*a, **kw):
        raise AssertionError("a sweep began computing on a damaged store")

    monkeypatch.setattr(sweep_mod, "make_executor", no_compute)
    grid = tmp_path / "more.toml"
    grid.write_text(GRID_MORE)
    cases = _structural(good)
    assert len(cases) >= 20
    for name, damage in cases.items():
        p = tmp_path / f"{len(name)}-{abs(hash(name))}.sqlite"
        p.write_bytes(good[0].read_bytes())
        damage(p)
        before = _sha(p)
        for argv in (["export", str(p)], ["export", str(p), "--replicas"],
                     ["sweep", str(grid), "--store", str(p), "--dry-run"],
                     ["sweep", str(grid), "--store", str(p), "--jobs", "1"]):
            try:
                _refused(argv, capsys, p)
            except AssertionError as exc:
                raise AssertionError(f"{name}: {exc}") from None
            assert _sha(p) == before, f"{name}: {argv[0]} changed the file"
        assert sorted(x.name for x in tmp_path.iterdir() if x.name.startswith(p.name)) == \
            [p.name], f"{name}: a journal was left beside the store"
        p.unlink()


def test_flips_anywhere_give_no_traceback_and_a_refusal_changes_nothing(good, tmp_path,
                                                                         capsys):
    seen = set()
    for name, damage in _anywhere(good).items():
        p = tmp_path / "s.sqlite"
        p.write_bytes(good[0].read_bytes())
        damage(p)
        before = _sha(p)
        rc = main(["export", str(p)])
        out, err = capsys.readouterr()
        assert rc in (0, 2) and "Traceback" not in err, (name, err)
        if rc == 2:
            assert err.count("\n") == 1 and str(p) in err, (name, err)
        seen.add(rc)
        assert _sha(p) == before, name
    assert 2 in seen   # some flips land where the checks see them


def test_damage_found_after_opening_is_a_store_error(good, tmp_path):
    """A query that meets damage (the file changed under an open store) raises StoreError."""
    p = tmp_path / "s.sqlite"
    p.write_bytes(good[0].read_bytes())
    _, page, _, roots = good
    with ResultStore(p, readonly=True) as st:
        _flip(p, (roots["runs"] - 1) * page, 4)
        with pytest.raises(StoreError, match="cannot be read"):
            st.table()


def test_a_store_that_cannot_be_created_is_removed_again(tmp_path, monkeypatch):
    """SQLite failing while it writes a new store's schema (a full disk): one StoreError, and
    neither the file nor its journal is left; a file that was there before is kept."""
    def full(self):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(ResultStore, "_initialise", full)
    p = tmp_path / "new.sqlite"
    with pytest.raises(StoreError, match="cannot be created: database or disk is full; "
                                         "nothing is left behind"):
        ResultStore(p)
    assert list(tmp_path.iterdir()) == []
    p.write_bytes(b"")      # the user's empty file: not ours to remove
    with pytest.raises(StoreError, match="cannot be created"):
        ResultStore(p)
    assert p.exists()


def _limited(tmp_path, limit: int, argv) -> subprocess.CompletedProcess:
    code = ("import resource, signal, sys\n"
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
            f"resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))\n"
            "from shearzone_graph.cli import main\n"
            f"sys.exit(main({argv!r}))\n")
    return subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=120)


@pytest.mark.parametrize("limit", [0, 4096, 40_000])
def test_a_sweep_onto_a_full_disk_runs_nothing_and_leaves_no_store(tmp_path, limit):
    """RLIMIT_FSIZE stands in for a full disk: the sweep is refused in one line before any
    run is computed (the room the runs need is checked first), and no store is left."""
    (tmp_path / "g.toml").write_text(GRID)
    proc = _limited(tmp_path, limit, ["sweep", "g.toml", "--store", "s.sqlite", "--jobs", "1"])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "s.sqlite" in proc.stderr and "planned" not in proc.stdout, proc.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]


def test_creating_a_store_past_the_limit_leaves_nothing(tmp_path):
    """Past the room check (the API, no estimate): SQLite's own write error, one line."""
    code = ("import resource, signal, sys\n"
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))\n"
            "from shearzone_graph.store import ResultStore, StoreError\n"
            "try:\n    ResultStore('s.sqlite')\nexcept StoreError as e:\n    print(e)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, env={**os.environ, "PYTHONPATH": str(REPO)}, timeout=60)
    assert "cannot be created" in proc.stdout and "nothing is left behind" in proc.stdout, \
        proc.stdout + proc.stderr
    assert list(tmp_path.iterdir()) == []


def test_validate_refuses_a_damaged_validation_store_first(good, tmp_path, capsys):
    pytest.importorskip("validation", reason="shearzone validate needs the checkout's "
                                             "validation/ package")
    out = tmp_path / "v"
    out.mkdir()
    p = out / "validation.sqlite"
    p.write_bytes(good[0].read_bytes())
    _sql(p, "ALTER TABLE runs DROP COLUMN R_c")
    before = _sha(p)
    from validation.__main__ import main as vmain

    rc = vmain(["run", "fig1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "lacks the column R_c" in err, err
    assert _sha(p) == before
    assert sorted(x.name for x in out.iterdir()) == ["validation.sqlite"]   # no quick/ made


def test_height_ratio_is_the_runs_own_and_coinciding_points_are_said(tmp_path, capsys):
    """R_s = 50 and height_ratio = [0.001, 0.01] both give H = 1: one run, whose exported
    height_ratio is its own H/R_s = 0.02 (the grid's asked ratio stays in its config)."""
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = 50\nheight_ratio = [0.001, 0.01]\nbands = 5\nalpha = 1.0\n")
    store = tmp_path / "s.sqlite"
    assert main(["sweep", str(g), "--store", str(store), "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert "1 grid point is the same run as another" in out, out
    assert main(["export", str(store), "--out", str(tmp_path / "t.csv"), "-q"]) == 0
    import pandas as pd

    t = pd.read_csv(tmp_path / "t.csv")
    assert len(t) == 1 and t["fill_height"][0] == 1
    assert t["height_ratio"][0] == pytest.approx(0.02)
    with ResultStore(store, readonly=True) as st:
        (key,) = st.keys()
        assert st.get(key)["config"]["values"]["height_ratio"] == 0.001


@pytest.mark.parametrize("damage", ["schema version as text", "runs table dropped",
                                    "schema version newer"])
def test_the_validation_extend_tool_refuses_a_damaged_store_in_one_line(good, tmp_path, damage):
    """``python -m validation.extend`` opens its store through the same checks, under the CLI
    kit: one line, status 2, the store unchanged."""
    import shutil

    p = tmp_path / "v.sqlite"
    shutil.copy(good[0], p)
    _structural(good)[damage](p)
    before = _sha(p)
    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "validation.extend", "fig5", "--store", str(p),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          cwd=repo, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert str(p) in proc.stderr and _sha(p) == before
