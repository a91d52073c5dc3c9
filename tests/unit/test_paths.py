"""The CLI kit's path rules on their own: one check of every input and output of a command
(:func:`distinct_paths`), names too long, files of the command's own (``ours``), and the
write through a symbolic link (``persist.atomic_write``)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import pytest

from shearzone_graph.cli.kit import (InputError, check_names, distinct_paths, file_kind,
                                     json_document_with, writable_file)
from shearzone_graph.persist import atomic_write


@pytest.fixture
def names(tmp_path):
    """Ways to name one existing file, and other files: name -> path."""
    (tmp_path / "a.toml").write_text("[scene]\n")
    (tmp_path / "b.toml").write_text("[scene]\n")
    (tmp_path / "sub").mkdir()
    os.link(tmp_path / "a.toml", tmp_path / "hard.toml")
    (tmp_path / "soft.toml").symlink_to("a.toml")
    (tmp_path / "sub" / "up.toml").symlink_to("../a.toml")
    return {"a": tmp_path / "a.toml", "relative a": Path(os.path.relpath(tmp_path / "a.toml")),
            "a through sub/..": tmp_path / "sub" / ".." / "a.toml",
            "hard link to a": tmp_path / "hard.toml", "link to a": tmp_path / "soft.toml",
            "link in sub to a": tmp_path / "sub" / "up.toml", "b": tmp_path / "b.toml",
            "new": tmp_path / "new.json", "new through sub/..": tmp_path / "sub" / ".." /
            "new.json", "other new": tmp_path / "other.json"}


SAME = {frozenset(x) for x in itertools.combinations(
    ["a", "relative a", "a through sub/..", "hard link to a", "link to a", "link in sub to a"],
    2)} | {frozenset(["new", "new through sub/.."])}


def test_every_pair_of_names_is_one_file_or_two(names):
    """Each pair as (read, write), (write, write) and (update, write): refused exactly when
    the two names are one file; two reads of one file, and an update alone, are fine."""
    for (n1, p1), (n2, p2) in itertools.combinations(names.items(), 2):
        same = frozenset([n1, n2]) in SAME
        for kw in ({"reads": {"the input": p1}, "writes": {"--out": p2}},
                   {"writes": {"--out": p2, "--json": p1}},
                   {"updates": {"--store": p1}, "writes": {"--out": p2}}):
            if same:
                with pytest.raises(InputError, match="is also"):
                    distinct_paths(**kw)
            else:
                distinct_paths(**kw)
        distinct_paths(reads={"one": p1, "two": p2})
    distinct_paths(updates={"--checkpoint": names["a"]})


def test_the_message_names_the_flag_first(names):
    with pytest.raises(InputError, match=r"^--json: .* is also the run's result.json"):
        distinct_paths(writes={"the run's result.json": names["new"], "--json": names["new"]})
    with pytest.raises(InputError, match=r"^--store: .* is also the grid"):
        distinct_paths(reads={"the grid": names["a"]}, updates={"--store": names["link to a"]})


@pytest.mark.parametrize("name, ok", [("x" * 255, True), ("x" * 256, False),
                                      ("é" * 127, True), ("é" * 128, False)])
def test_names_are_measured_in_bytes(tmp_path, name, ok):
    if ok:
        check_names(tmp_path / name, "--out")
        check_names(tmp_path / name / "y", "--out")
    else:
        for p in (tmp_path / name, tmp_path / name / "y.json", Path(name)):
            with pytest.raises(InputError, match=r"^--out: the name .* bytes long"):
                check_names(p, "--out")


@pytest.mark.parametrize("text, kind", [("[scene]\nR_s = 1\n", "text"),
                                        ('["a"]\n[scene]\n', "text"), ("[1, 2]", "json"),
                                        ('{"a": 1}', "json"), ("{broken", "text"), ("", "empty")])
def test_a_toml_file_that_starts_like_json_is_text(tmp_path, text, kind):
    p = tmp_path / "f"
    p.write_text(text)
    assert file_kind(p) == kind


def test_ours_decides_what_may_be_written_over(tmp_path):
    ours = ("a document of ours", json_document_with("scene", "version"))
    for text, allowed in [('{"scene": {}, "version": "1"}', True), ("", True),
                          ('{"name": "pkg", "version": "1"}', False), ("[scene]\n", False),
                          ('["scene", "version"]', False), ("\xff\xfe", False)]:
        p = tmp_path / "x.json"
        p.write_bytes(text.encode("latin-1"))
        if allowed:
            writable_file(p, "--json", ours=ours)
        else:
            with pytest.raises(InputError, match="not a document of ours; it is left as it is"):
                writable_file(p, "--json", ours=ours)
            assert p.read_bytes() == text.encode("latin-1")


def test_trailing_slash_is_a_folder(tmp_path):
    for p in (f"{tmp_path}/new/", f"{tmp_path}/"):
        with pytest.raises(InputError, match="ends with '/', so it names a folder"):
            writable_file(p, "--json")
    assert sorted(tmp_path.iterdir()) == []


def test_atomic_write_goes_through_links_and_keeps_the_mode(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old\n")
    target.chmod(0o640)
    (tmp_path / "a").symlink_to("real.txt")
    (tmp_path / "b").symlink_to("a")                    # a chain of links
    atomic_write(tmp_path / "b", "new\n")
    assert target.read_text() == "new\n" and (tmp_path / "b").is_symlink()
    assert (target.stat().st_mode & 0o777) == 0o640
    (tmp_path / "c").symlink_to("made/later.txt")       # to nothing yet
    (tmp_path / "made").mkdir()
    atomic_write(tmp_path / "c", "x")
    assert (tmp_path / "made" / "later.txt").read_text() == "x"
    long = tmp_path / ("y" * 255)                       # the temporary name stays short
    atomic_write(long, "z")
    assert long.read_text() == "z"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
