"""Every write stays in the user's paths, generated: each command with each of its outputs
pointed at each of its inputs (directly, through a symbolic link, through a hard link), at
its other outputs, at a file the user made (a TOML, someone else's JSON or CSV), at a path
ending in '/', at a name too long for the file system, and a corpus export into folders
holding the user's files. Every case: one line, status 2, no traceback, and no file in the
folder changed, made or removed (a snapshot of the tree and its hashes before and after).

Then what is allowed: writing again over a file the command wrote, through a symbolic link
(the link stays, its target is replaced), and a rerun with fewer replicas, which removes
only the files its manifest lists that still hold what it wrote.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from shearzone_graph.cli import main

SCENE = "[scene]\nR_s = 6\nH = 3\n[run]\nbands = 24\nseed = 3\n"
GRID = "[sweep]\nR_s = 6\nH = 3\nbands = 20\n"
RUN = ["run", "--replicas", "1", "--no-figure", "-q"]
LONG = "n" * 300


def _tree(root: Path) -> dict:
    """Every path under ``root`` with its hash (files), its target (links) or 'dir'."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            if p.is_symlink():
                out[p] = "link:" + os.readlink(p)
            elif p.is_dir():
                out[p] = "dir"
            else:
                out[p] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """Files the commands wrote: a store, an export, a --json, a checkpoint, a corpus."""
    d = tmp_path_factory.mktemp("made")
    (d / "scene.toml").write_text(SCENE)
    (d / "grid.toml").write_text(GRID)
    assert main(["sweep", str(d / "grid.toml"), "--store", str(d / "s.sqlite"), "--jobs", "1",
                 "-q"]) == 0
    assert main(["export", str(d / "s.sqlite"), "--out", str(d / "t.csv"), "-q"]) == 0
    assert main([*RUN, "-c", str(d / "scene.toml"), "--out", str(d / "o"),
                 "--json", str(d / "n.json"), "--checkpoint", str(d / "ck.npz")]) == 0
    assert main(["conformance", "export", str(d / "corpus"), "--quick", "-q"]) == 0
    return d


@pytest.fixture
def work(made, tmp_path):
    """A folder of inputs and earlier outputs, and the user's own files, to aim at."""
    import shutil

    w = tmp_path / "w"
    w.mkdir()
    for name in ("scene.toml", "grid.toml", "s.sqlite", "t.csv", "n.json", "ck.npz"):
        shutil.copy(made / name, w / name)
    shutil.copytree(made / "o", w / "o")
    (w / "user.toml").write_text('["a", "b"]\n[scene]\nR_s = 4\n')     # starts like JSON
    (w / "package.json").write_text('{"name": "mine", "version": "1"}\n')
    (w / "data.csv").write_text("x,y\n1,2\n")
    (w / "notes.txt").write_text("mine\n")
    (w / "link_scene.toml").symlink_to("scene.toml")
    (w / "link_store.sqlite").symlink_to("s.sqlite")
    os.link(w / "scene.toml", w / "hard_scene.toml")
    (w / "dangling.json").symlink_to("nowhere.json")
    return w


def _cases(w: Path) -> dict:
    """name -> argv: every command x every (input, output) collision and hostile output."""
    sc, gr, st = str(w / "scene.toml"), str(w / "grid.toml"), str(w / "s.sqlite")
    o = str(w / "o")
    run = [*RUN, "-c", sc, "--out", o]
    cases = {}
    # run: each output at each input, and at each other output
    for out_flag in ("--json", "--checkpoint"):
        for what, target in (("the config", sc), ("a link to the config", w / "link_scene.toml"),
                             ("a hard link to the config", w / "hard_scene.toml"),
                             ("the run's result.json", w / "o" / "result.json"),
                             ("the run's field.csv", w / "o" / "field.csv")):
            cases[f"run {out_flag} at {what}"] = [*run, out_flag, str(target)]
    cases["run --json at the checkpoint"] = [*run, "--json", str(w / "ck.npz"),
                                             "--checkpoint", str(w / "ck.npz")]
    (w / "link_ck.npz").symlink_to("ck.npz")
    cases["run --json at the checkpoint, through a link"] = [
        *run, "--json", str(w / "link_ck.npz"), "--checkpoint", str(w / "ck.npz")]
    (w / "o2").mkdir()
    (w / "o2" / "result.json").write_text(SCENE)       # a config where --out writes
    cases["run --out holding the config as its result.json"] = [
        *RUN, "-c", str(w / "o2" / "result.json"), "--out", str(w / "o2")]
    (w / "o3" / "replica_1").mkdir(parents=True)
    (w / "o3" / "replica_1" / "field.csv").write_text(SCENE)
    cases["run --replicas 2 --out holding the config as replica_1/field.csv"] = [
        "run", "--replicas", "2", "--bands", "48", "--no-figure", "-q",
        "-c", str(w / "o3" / "replica_1" / "field.csv"), "--out", str(w / "o3")]
    # run: outputs onto the user's files, odd paths
    for what, target in (("a TOML that starts like JSON", w / "user.toml"),
                         ("the grid", w / "grid.toml"), ("someone's JSON", w / "package.json"),
                         ("a CSV", w / "data.csv"), ("a text file", w / "notes.txt"),
                         ("a store", w / "s.sqlite"),
                         ("a new folder (trailing slash)", str(w / "newdir") + "/"),
                         ("an existing folder (trailing slash)", str(w / "o") + "/"),
                         ("a name too long", w / f"{LONG}.json"),
                         ("a folder with a name too long", w / LONG / "x.json")):
        cases[f"run --json at {what}"] = [*run, "--json", str(target)]
    cases["run --out with a name too long"] = [*RUN, "-c", sc, "--out", str(w / LONG)]
    cases["run --checkpoint at the user's TOML"] = [*run, "--checkpoint", str(w / "user.toml")]
    # sweep: the store at the grid, through a link, and a long name
    cases["sweep --store at the grid"] = ["sweep", gr, "--store", gr, "--jobs", "1"]
    (w / "link_grid.sqlite").symlink_to("grid.toml")
    cases["sweep --store at a link to the grid"] = ["sweep", gr, "--store",
                                                    str(w / "link_grid.sqlite"), "--jobs", "1"]
    cases["sweep --store with a name too long"] = ["sweep", gr, "--store",
                                                   str(w / f"{LONG}.sqlite")]
    cases["sweep with a grid name too long"] = ["sweep", str(w / f"{LONG}.toml")]
    (w / "self.toml").write_text(GRID + 'store = "self.toml"\n')
    cases["sweep whose grid names itself as the store"] = ["sweep", str(w / "self.toml")]
    # export: the table at the store, onto the user's files, odd paths
    (w / "store_link.csv").symlink_to("s.sqlite")
    for what, target in (("the store", st), ("a link to the store", w / "link_store.sqlite"),
                         ("a .csv link to the store", w / "store_link.csv"),
                         ("a CSV of the user's", w / "data.csv"),
                         ("a new folder (trailing slash)", str(w / "new") + "/"),
                         ("a name too long", w / f"{LONG}.csv")):
        cases[f"export --out at {what}"] = ["export", st, "--out", str(target)]
    cases["export of a store with a name too long"] = ["export", str(w / f"{LONG}.sqlite")]
    cases["export --out a CSV of the user's, as csv"] = ["export", st, "--out",
                                                        str(w / "notes.txt"), "--format", "csv"]
    cases["continuum --out at a CSV of the user's"] = ["continuum", "--out", str(w / "data.csv"),
                                                       "--num", "1"]
    cases["continuum --out at the export"] = ["continuum", "--out", str(w / "t.csv"),
                                              "--num", "1"]
    return cases


def _one_line_refusal(name, argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, f"{name}: status {rc}\n{err}"
    assert err.count("\n") == 1 and "Traceback" not in err, f"{name}:\n{err}"
    assert err.startswith("shearzone"), f"{name}: {err}"


def test_no_output_is_an_input_another_output_or_a_file_of_the_users(work, capsys):
    cases = _cases(work)
    assert len(cases) >= 35
    for name, argv in cases.items():
        before = _tree(work)
        _one_line_refusal(name, argv, capsys)
        after = _tree(work)
        assert after == before, f"{name}: changed {sorted(set(after.items()) ^ set(before.items()))}"


def _small_corpus(made: Path, dest: Path, n: int = 4) -> Path:
    """A copy of the exported corpus cut to its first ``n`` cases, as the export lists them."""
    import shutil

    index = json.loads((made / "corpus" / "corpus.json").read_text())
    index["cases"] = index["cases"][:n]
    index["files"] = {k: v for k, v in index.get("files", {}).items()
                      if k.split("/")[0] in index["cases"]}
    dest.mkdir()
    for case in index["cases"]:
        shutil.copytree(made / "corpus" / case, dest / case)
    (dest / "corpus.json").write_text(json.dumps(index))
    return dest


def _corpus_folders(made: Path, w: Path) -> dict:
    """name -> a FOLDER to export the corpus into, holding the user's files."""
    out = {}
    f = w / "thesis"
    f.mkdir()
    (f / "thesis.tex").write_text("\\documentclass{article}\n")
    (f / "corpus.json").write_text("{}")
    out["a folder with corpus.json and the user's thesis"] = f
    f = w / "with_cases"
    f.mkdir()
    (f / "thesis.tex").write_text("mine\n")
    (f / "corpus.json").write_text(json.dumps({"cases": ["a"]}))
    (f / "a").mkdir()
    (f / "a" / "scene.json").write_text("mine\n")
    out["a folder with a corpus.json listing a case, and the user's thesis"] = f
    c = _small_corpus(made, w / "corpus_plus")
    (c / "notes.md").write_text("mine\n")
    out["a corpus with the user's notes beside it"] = c
    c = _small_corpus(made, w / "corpus_inside")
    case = json.loads((c / "corpus.json").read_text())["cases"][3]
    (c / case / "my_engine_output.txt").write_text("mine\n")
    out["a corpus with the user's file inside a case"] = c
    c = _small_corpus(made, w / "corpus_sub")
    (c / "extra").mkdir()
    out["a corpus with an empty folder of the user's"] = c
    (w / "corpus_link").symlink_to(w / "corpus_plus")
    out["a symbolic link to a folder"] = w / "corpus_link"
    out["a name too long"] = w / LONG
    return out


def test_a_corpus_export_never_replaces_the_users_files(made, work, capsys):
    for name, folder in _corpus_folders(made, work).items():
        before = _tree(work)
        _one_line_refusal(name, ["conformance", "export", str(folder), "--quick"], capsys)
        assert _tree(work) == before, name


def test_a_corpus_export_replaces_its_own_corpus_and_nothing_else(made, work, capsys):
    import shutil

    c = work / "corpus"
    shutil.copytree(made / "corpus", c)
    case = json.loads((c / "corpus.json").read_text())["cases"][0]
    (c / case / "scene.json").write_text("edited\n")     # its own file, edited: replaced
    (work / "beside.txt").write_text("mine\n")
    assert main(["conformance", "export", str(c), "--quick", "-q"]) == 0
    assert _tree(c) == {c / p.relative_to(made / "corpus"): h
                        for p, h in _tree(made / "corpus").items()}
    assert (work / "beside.txt").read_text() == "mine\n"
    assert not [p for p in work.iterdir() if p.name.startswith(".")]   # no .part, no .old


def test_writing_again_over_its_own_outputs_is_allowed(work, capsys):
    sc, st = str(work / "scene.toml"), str(work / "s.sqlite")
    assert main([*RUN, "-c", sc, "--out", str(work / "o"), "--json", str(work / "n.json"),
                 "--checkpoint", str(work / "ck.npz")]) == 0
    assert main(["export", st, "--out", str(work / "t.csv"), "-q"]) == 0
    assert json.loads((work / "n.json").read_text())["scene"]["split_radius"] == 6


def test_a_symlinked_output_is_written_through(work, capsys):
    """--json at a link: the link stays a link, its target gets the new document."""
    target = work / "real.json"
    target.write_text("")                            # empty: nothing to lose
    (work / "link.json").symlink_to("real.json")
    assert main([*RUN, "-c", str(work / "scene.toml"), "--out", str(work / "o"),
                 "--json", str(work / "link.json")]) == 0
    assert (work / "link.json").is_symlink() and os.readlink(work / "link.json") == "real.json"
    assert json.loads(target.read_text())["scene"]["fill_height"] == 3
    assert not [p for p in work.iterdir() if p.name.startswith(".tmp-")]
    # a link to nothing makes its target: a checkpoint linked to where it should go
    assert main([*RUN, "-c", str(work / "scene.toml"), "--out", str(work / "o"),
                 "--checkpoint", str(work / "dangling.json"), "--json",
                 str(work / "n.json")]) == 0
    assert (work / "dangling.json").is_symlink() and (work / "nowhere.json").is_file()
    st = work / "s.sqlite"
    (work / "t_link.csv").symlink_to("t.csv")
    assert main(["export", str(st), "--out", str(work / "t_link.csv"), "-q"]) == 0
    assert (work / "t_link.csv").is_symlink() and (work / "t.csv").read_text().startswith("key,")


def test_a_rerun_with_fewer_replicas_removes_only_its_own_old_files(work, capsys):
    out = work / "reps"
    sc = str(work / "scene.toml")
    base = ["run", "-c", sc, "--out", str(out), "--bands", "48", "-q"]
    assert main([*base, "--replicas", "4"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["figure.png", "replica_0", "replica_1",
                                                     "replica_2", "replica_3", "result.json"]
    (out / "replica_3" / "mine.txt").write_text("mine\n")      # the user's, kept
    (out / "replica_2" / "bands.csv").write_text("edited\n")   # changed since: kept
    assert main([*base, "--replicas", "2", "--no-figure"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["replica_0", "replica_1", "replica_2",
                                                     "replica_3", "result.json"]
    assert sorted(p.name for p in (out / "replica_0").iterdir()) == [
        "axis_profile.csv", "bands.csv", "field.csv", "result.json", "surface_profile.csv"]
    assert [p.name for p in (out / "replica_3").iterdir()] == ["mine.txt"]
    assert [p.name for p in (out / "replica_2").iterdir()] == ["bands.csv"]
    capsys.readouterr()
    (out / "replica_3" / "mine.txt").unlink()
    (out / "replica_2" / "bands.csv").unlink()
    assert main([*base, "--replicas", "1", "--no-figure", "-v"]) == 0
    said = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == [
        "axis_profile.csv", "bands.csv", "field.csv", "replica_2", "replica_3", "result.json",
        "surface_profile.csv"], said      # the empty folders of the user's edits stay
    doc = json.loads((out / "result.json").read_text())
    assert set(doc["files"]) == {"axis_profile.csv", "bands.csv", "field.csv",
                                 "surface_profile.csv"}


def test_a_rerun_says_which_changed_files_it_kept(work, capsys):
    out = work / "reps2"
    base = ["run", "-c", str(work / "scene.toml"), "--out", str(out), "--bands", "48",
            "--no-figure"]
    assert main([*base, "--replicas", "3", "-q"]) == 0
    (out / "replica_2" / "field.csv").write_text("edited\n")
    capsys.readouterr()
    assert main([*base, "--replicas", "2"]) == 0
    said = capsys.readouterr().out.splitlines()
    assert any(ln.startswith("note     kept") and "replica_2/field.csv" in ln for ln in said)
    assert sorted(p.name for p in (out / "replica_2").iterdir()) == ["field.csv"]
