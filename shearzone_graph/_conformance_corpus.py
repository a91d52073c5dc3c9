"""Reading a conformance corpus with every file checked: a damaged corpus is named, never run.

:func:`read_corpus` reads ``corpus.json`` and every case it lists, and checks
each file against the layout that ``shearzone conformance export`` writes: the
format numbers, the fields of ``scene.json`` and ``expected.json`` and their
types, ``strength.npy`` against the scene's lattice, ``strength.txt`` against
``strength.npy`` (value for value), and the expected band against the field
(its cost re-summed along its sites), and then every case file against the
SHA-256 that ``corpus.json`` lists for it (``files``), so an edit that leaves a
file consistent (a scene's ``split_radius`` and ``r_max`` changed together) is
found too. The first problem raises one :class:`CorpusError` naming the file,
the case and what is wrong. Every read is bounded by what the case can hold, so
a device or a huge file is refused, not read.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .band import path_cost
from .scene import SCENE_FIELD_NAMES, Scene

__all__ = ["FORMAT", "CASE_FILES", "CorpusError", "Case", "Corpus", "read_corpus",
           "corpus_files", "sha256_file"]

#: Version of the corpus files' layout (2: corpus.json lists each case file's SHA-256).
FORMAT = 2
#: The files of every case folder.
CASE_FILES = ("scene.json", "strength.npy", "strength.txt", "expected.json")
#: Relative agreement required between an expected cost and its sites re-summed on the field
#: (the oracle sums forward, :func:`path_cost` pairwise; subnormal fields round coarsely).
_RESUM_RTOL = 1e-9
_INDEX_BYTES = 16 << 20
_SCENE_BYTES = 1 << 16


class CorpusError(ValueError):
    """A corpus file that is missing, unreadable or inconsistent.

    Parameters
    ----------
    file : str or Path
        The file (or case folder) at fault.
    case : str or None
        The case it belongs to (None for ``corpus.json``).
    message : str
        What is wrong, with the value found.
    """

    def __init__(self, file, case: str | None, message: str):
        self.file, self.case, self.message = str(file), case, message
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.file + (f" (case {self.case!r})" if self.case is not None else "")
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class Case:
    """One checked case: its folder, scene and the oracle's band (``cost``, ``sites``)."""

    name: str
    folder: Path
    scene: Scene
    cost: float
    sites: list
    tied_ends: list
    version: str


@dataclass(frozen=True)
class Corpus:
    """A checked corpus: its folder, the package version that wrote it, and its cases."""

    folder: Path
    version: str
    cases: list

    def versions(self) -> set:
        """Every package version named by ``corpus.json`` and the case files.

        Returns
        -------
        set of str
        """
        return {self.version} | {c.version for c in self.cases}


def _clip(value, n: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= n else f"{text[:n]}... ({len(text)} characters)"


def _read_bytes(path: Path, case, limit: int, what: str = "file") -> bytes:
    if not path.exists():
        raise CorpusError(path, case, f"{what} is missing")
    if not path.is_file():
        raise CorpusError(path, case, f"{what} is not a regular file")
    try:
        with open(path, "rb") as f:
            data = f.read(limit + 1)
    except OSError as exc:
        raise CorpusError(path, case, f"cannot be read: {exc.strerror or exc}") from None
    if len(data) > limit:
        raise CorpusError(path, case, f"larger than the {limit} bytes this file can need")
    return data


def _read_json(path: Path, case, limit: int) -> dict:
    data = _read_bytes(path, case, limit)
    try:
        d = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise CorpusError(path, case, f"not UTF-8 (byte {data[exc.start]:#04x} at offset "
                                      f"{exc.start})") from None
    except ValueError as exc:
        raise CorpusError(path, case, f"not JSON: {exc}") from None
    if not isinstance(d, dict):
        raise CorpusError(path, case, f"must hold a JSON object, got {_json_type(d)}")
    return d


def _json_type(v) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean",
            type(None): "null"}.get(type(v), "a number")


def _get(d: dict, key: str, kinds, what: str, path, case):
    if key not in d:
        raise CorpusError(path, case, f"{key!r} is missing")
    v, kinds = d[key], kinds if isinstance(kinds, tuple) else (kinds,)
    if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
        raise CorpusError(path, case, f"{key!r} must be {what}, got {_clip(v)}")
    return v


def _check_header(d: dict, path, case) -> str:
    """The ``format`` (must be :data:`FORMAT`) and ``version`` of a corpus file."""
    fmt = d.get("format")
    if fmt != FORMAT or isinstance(fmt, bool):
        raise CorpusError(path, case, f"format {_clip(fmt)}; this version reads format {FORMAT}")
    return _get(d, "version", str, "a version string", path, case)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _pairs(d: dict, key: str, path, case, shape, nonempty: bool = True) -> list:
    v = _get(d, key, list, "a list of [r, h] pairs", path, case)
    for i, p in enumerate(v):
        if not (isinstance(p, list) and len(p) == 2 and all(map(_is_int, p))):
            raise CorpusError(path, case, f"{key!r}[{i}] must be an [r, h] pair of integers, "
                                          f"got {_clip(p)}")
        if not (0 <= p[0] < shape[0] and 0 <= p[1] < shape[1]):
            raise CorpusError(path, case, f"{key!r}[{i}] = {p} lies off the lattice "
                                          f"(r < {shape[0]}, h < {shape[1]})")
    if nonempty and not v:
        raise CorpusError(path, case, f"{key!r} is empty")
    return v


def _case_name(v, i: int, path) -> str:
    if not isinstance(v, str) or not v.isprintable() or v in ("", ".", "..") or \
            any(c in v for c in "/\\"):
        raise CorpusError(path, None, f"'cases'[{i}] = {_clip(v)} is not a case folder name")
    return v


def read_corpus(folder) -> Corpus:
    """``folder``'s corpus, every case read and checked; raises :class:`CorpusError`.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`~shearzone_graph.conformance.export_corpus`.

    Returns
    -------
    Corpus
    """
    root = Path(folder)
    path = root / "corpus.json"
    index = _read_json(path, None, _INDEX_BYTES)
    version = _check_header(index, path, None)
    names = [_case_name(v, i, path) for i, v in
             enumerate(_get(index, "cases", list, "a list of case names", path, None))]
    seen = set()
    for name in names:
        if name in seen:
            raise CorpusError(path, None, f"case {name!r} is listed twice")
        seen.add(name)
    files = _get(index, "files", dict, "an object of file names and their SHA-256", path, None)
    for rel, digest in files.items():
        if not (isinstance(digest, str) and _SHA256.fullmatch(digest)):
            raise CorpusError(path, None, f"'files'[{_clip(rel)}] must be a SHA-256 in hex, "
                                          f"got {_clip(digest)}")
    return Corpus(root, version, [read_case(root, name, files) for name in names])


_SHA256 = re.compile(r"[0-9a-f]{64}")


def sha256_file(path: Path) -> str:
    """The SHA-256 of a file's bytes, in hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def corpus_files(index: dict) -> list[str]:
    """The files of a corpus, relative to its folder, as its ``corpus.json`` (``index``)
    names them: ``corpus.json``, each listed case's :data:`CASE_FILES`, and the case files
    its ``files`` lists. Names that are not case folder names are left out (what a corpus
    export may replace, and only that)."""
    cases = index.get("cases") if isinstance(index, dict) else None
    files = index.get("files") if isinstance(index, dict) else None
    names = list(cases) if isinstance(cases, list) else []
    if isinstance(files, dict):
        names += [k.split("/")[0] for k in files if isinstance(k, str) and k.count("/") == 1
                  and k.split("/")[1] in CASE_FILES]
    out = {"corpus.json"}
    for name in names:
        try:
            _case_name(name, 0, "corpus.json")
        except CorpusError:
            continue
        out |= {f"{name}/{f}" for f in CASE_FILES}
    return sorted(out)


def read_case(root, name: str, files: dict | None = None) -> Case:
    """The case ``name`` of the corpus in ``root``, every file checked.

    Parameters
    ----------
    root : str or Path
        The corpus folder.
    name : str
        The case's folder name, as listed in ``corpus.json``.
    files : dict, optional
        ``corpus.json``'s ``files``: each case file must be listed with the SHA-256 of its
        bytes (checked after its contents). None: not checked.

    Returns
    -------
    Case
    """
    folder = Path(root) / name
    if not folder.is_dir():
        raise CorpusError(folder, name, "the case folder listed in corpus.json is missing"
                          if not folder.exists() else "not a folder")
    scene, version = _read_scene(folder / "scene.json", name)
    u = _read_strength(folder, name, scene)
    path = folder / "expected.json"
    # a band visits each site at most once: about 20 bytes of JSON per site, bounded generously
    exp = _read_json(path, name, _SCENE_BYTES + 64 * scene.n_sites)
    if _check_header(exp, path, name) != version:
        raise CorpusError(path, name, f"version {exp['version']!r}, but scene.json's is "
                                      f"{version!r}")
    text = _get(exp, "cost", (str, int, float), "a decimal number", path, name)
    try:
        cost = float(text)
    except ValueError:
        raise CorpusError(path, name, f"'cost' must be a decimal number, got {_clip(text)}") \
            from None
    hexa = _get(exp, "cost_hex", str, "a float.hex string", path, name)
    try:
        cost_hex = float.fromhex(hexa)
    except ValueError:
        raise CorpusError(path, name, f"'cost_hex' must be a float.hex string, got "
                                      f"{_clip(hexa)}") from None
    if not (math.isfinite(cost_hex) and cost_hex >= 0):
        raise CorpusError(path, name, f"'cost_hex' {hexa} is not a finite cost >= 0")
    if cost != cost_hex:
        raise CorpusError(path, name, f"'cost' {text} and 'cost_hex' {hexa} are different "
                                      "numbers")
    sites = _pairs(exp, "sites", path, name, scene.shape)
    if tuple(sites[0]) != scene.source:
        raise CorpusError(path, name, f"'sites' starts at {sites[0]}, not at the split point "
                                      f"{list(scene.source)}")
    tied = _pairs(exp, "tied_ends", path, name, scene.shape, nonempty=False)
    end = _get(exp, "end", list, "an [r, h] pair", path, name)
    if end != sites[-1]:
        raise CorpusError(path, name, f"'end' {_clip(end)} is not the last site {sites[-1]}")
    _get(exp, "kind", str, "a string", path, name)
    resum = path_cost(scene, u, sites)
    if abs(resum - cost) > _RESUM_RTOL * max(abs(cost), abs(resum)) + len(sites) * 2.0 ** -1070:
        raise CorpusError(path, name, f"'cost' {text} is not the cost of 'sites' on "
                                      f"strength.npy ({resum!r}): the band and the field "
                                      "do not belong together")
    if files is not None:
        for f in CASE_FILES:
            want = files.get(f"{name}/{f}")
            if want is None:
                raise CorpusError(folder / f, name, "is not listed in corpus.json's 'files'")
            try:
                got = sha256_file(folder / f)
            except OSError as exc:
                raise CorpusError(folder / f, name, f"cannot be read: {exc.strerror or exc}") \
                    from None
            if got != want:
                raise CorpusError(folder / f, name, f"its SHA-256 is {got[:16]}..., not the "
                                                    f"{want[:16]}... corpus.json lists: the file "
                                                    "was changed after the export")
    return Case(name, folder, scene, cost, sites, tied, version)


def _read_scene(path: Path, name: str) -> tuple[Scene, str]:
    d = _read_json(path, name, _SCENE_BYTES)
    version = _check_header(d, path, name)
    fields = _get(d, "scene", dict, "an object of scene fields", path, name)
    missing = [k for k in (*SCENE_FIELD_NAMES, "r_max") if k not in fields]
    if missing:
        raise CorpusError(path, name, f"'scene' lacks {', '.join(map(repr, missing))}")
    try:
        scene = Scene.from_dict(fields)
    except (TypeError, ValueError) as exc:
        raise CorpusError(path, name, f"'scene': {exc}") from None
    if fields["r_max"] != scene.r_max or not _is_int(fields["r_max"]):
        raise CorpusError(path, name, f"'r_max' is {_clip(fields['r_max'])}, but the scene's "
                                      f"lattice has r_max {scene.r_max}")
    return scene, version


def _read_strength(folder: Path, name: str, scene: Scene) -> np.ndarray:
    """``strength.npy``, checked against the lattice, and ``strength.txt`` against it."""
    path = folder / "strength.npy"
    data = _read_bytes(path, name, (1 << 16) + 8 * scene.n_sites)
    try:
        u = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise CorpusError(path, name, f"not a .npy array: {exc}") from None
    if u.shape != scene.shape or u.dtype != np.float64:
        raise CorpusError(path, name, f"a {u.dtype} array of shape {u.shape}; the scene needs "
                                      f"float64 of shape {scene.shape}")
    if not (np.isfinite(u).all() and (u >= 0).all()):
        raise CorpusError(path, name, "holds NaN, infinite or negative strengths")
    path = folder / "strength.txt"
    # 17 significant digits, an exponent and a sign: at most 24 characters and a space per value
    data = _read_bytes(path, name, 64 + 32 * scene.n_sites)
    try:
        lines = data.decode("ascii").split("\n")
    except UnicodeDecodeError as exc:
        raise CorpusError(path, name, f"not ASCII text (byte {data[exc.start]:#04x} at offset "
                                      f"{exc.start})") from None
    n_r, n_h = scene.shape
    if lines[0].split() != [str(n_r), str(n_h)]:
        raise CorpusError(path, name, f"line 1: expected 'n_r n_h' = '{n_r} {n_h}' (the "
                                      f"scene's lattice), got {_clip(lines[0])}")
    if len(lines) < n_r + 1 or any(ln.strip() for ln in lines[n_r + 1:]):
        raise CorpusError(path, name, f"expected {n_r} lines of values after the first, "
                                      f"got {sum(1 for ln in lines[1:] if ln.strip())}")
    for r in range(n_r):
        row = lines[r + 1].split()
        if len(row) != n_h:
            raise CorpusError(path, name, f"line {r + 2}: expected {n_h} values, got {len(row)}")
        for h, tok in enumerate(row):
            try:
                x = float(tok)
            except ValueError:
                x = None
            if x != u[r, h]:
                shown = "not a number" if x is None else f"strength.npy holds {u[r, h]!r}"
                raise CorpusError(path, name, f"line {r + 2}, value {h + 1} (r = {r}, h = {h}): "
                                              f"{_clip(tok)}, but {shown}; strength.txt and "
                                              "strength.npy must hold the same field")
    return u
