"""The schemas of the validation's data files, and the one reader they are read through.

Every committed table of the validation (``docs/figures/validation/*.csv``,
``validation/*.csv``, ``docs/figures/accuracy/*.csv``, ``docs/figures/continuum/*.csv``)
and its JSON files (``history.json``, ``unger_transition.json``) is read here: a table by
:func:`read_table` against its :class:`Table` (columns by name: type, range, whether a
cell may be blank, whether the column is required), a JSON file by its own checker. A file
that does not hold what its schema says raises :class:`SchemaError`, one line naming the
file, the row (and its line in the file) and the field; ``guarded`` turns it into
``PROG: error: ...`` and status 2. Nothing here writes.

A history source ``COMMIT:FILE`` (:func:`parse_source`) names a commit (7 to 40 hex digits,
or a branch or tag name, with ``^``/``~N`` suffixes) and a file of the repository (relative,
without ``..``, not starting with ``-``, of a known suffix); :func:`git_show` reads it with
git such that neither part can be taken for an option.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import subprocess
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

from shearzone_graph.cli.kit import InputError

__all__ = ["SchemaError", "Col", "Table", "TABLES", "read_table", "read_json",
           "read_record", "history_doc", "transition_doc", "check_commit", "parse_source", "is_hex",
           "resolve", "git_show",
           "SOURCE_SUFFIXES"]


class SchemaError(InputError):
    """A data file that does not hold what its schema says (one line: file, row, field)."""


@dataclass(frozen=True)
class Col:
    """One column: ``kind`` "int" (an integral number; ``3.0`` is 3), "float", "bool"
    (True/False or 1/0) or "str"; ``blank`` cells allowed (read as NaN); a closed range
    ``[lo, hi]`` for numbers; ``choices`` for text."""

    kind: str = "float"
    blank: bool = False
    lo: float | None = None
    hi: float | None = None
    choices: tuple = ()


#: Every column name the tables use, with its type and range (a table may add or override).
COLUMNS: dict[str, Col] = {
    **{k: Col("int", lo=1) for k in ("split_radius", "fill_height", "R_s", "H", "bands",
                                     "bands_per_run", "bands_per_replica")},
    **{k: Col("int", lo=0) for k in ("replica", "end_r", "end_h", "dof", "flagged", "k",
                                     "too_short_runs")},
    **{k: Col("int", blank=True, lo=0) for k in ("bands_used", "n_blocks", "block_len")},
    "stencil": Col("int", choices=(8, 16)), "replicas": Col("int", blank=True, lo=1),
    "runs": Col("int", lo=1),
    "disorder": Col(lo=0.0, hi=1.0), "x": Col(lo=0.0), "H_over_Rs": Col(lo=0.0),
    "m": Col(lo=0.0, hi=1.0), "m_err": Col(lo=0.0), "m_within_err": Col(lo=0.0),
    "m_spread": Col(blank=True, lo=0.0), "burn_in": Col(lo=0.0),
    "tau_open": Col(blank=True, lo=0.0), "tau_end_r": Col(blank=True, lo=0.0),
    "wall_fraction": Col(blank=True, lo=0.0, hi=1.0), "wall_s": Col(blank=True, lo=0.0),
    "seconds": Col(blank=True, lo=0.0), "p": Col(blank=True, lo=0.0, hi=1.0),
    **{k: Col("bool", blank=True) for k in ("error_too_short", "stationary", "touched_wall",
                                            "within", "too_short")},
    **{k: Col("str", blank=True) for k in ("engine", "version", "notes", "label")},
    **{k: Col("str") for k in ("surface_status", "axis_status", "status")},
    **{k: Col("str", choices=("open", "closed")) for k in ("kind", "expected_kind",
                                                           "global_branch")},
}
#: The columns any number may fill (blank allowed): the measured values and their errors.
NUMBER = Col(blank=True)


@dataclass(frozen=True)
class Table:
    """A table's schema: the ``required`` columns and any ``columns`` that differ from
    :data:`COLUMNS` for it; other columns the file holds are checked by :data:`COLUMNS`
    where named there, and by :data:`NUMBER` where ``numbers`` lists them."""

    required: tuple
    columns: dict = field(default_factory=dict)
    numbers: tuple = ()
    min_rows: int = 1
    unique: tuple = ()   # columns that together name one row (a repeated row is refused)

    def col(self, name: str) -> Col | None:
        if name in self.columns:
            return self.columns[name]
        if name in COLUMNS:
            return COLUMNS[name]
        return NUMBER if name in self.numbers else None


def _t(required: str, numbers: str = "", unique: str = "", **columns) -> Table:
    return Table(tuple(required.split()), columns, tuple(numbers.split()),
                 unique=tuple(unique.split()))


#: A table without a schema of its own: its columns checked where :data:`COLUMNS` names them.
GENERIC = Table(())
#: The schema of each committed table, by file name.
TABLES: dict[str, Table] = {
    "fig5_runs.csv": _t("split_radius fill_height disorder x replica bands m m_err tau_open "
                        "burn_in bands_used n_blocks block_len error_too_short stationary "
                        "wall_fraction wall_s engine version notes",
                        unique="split_radius fill_height disorder replica"),
    "m_stationarity_runs.csv": _t("split_radius fill_height x k bands burn_in bands_used m m_err "
                                  "stationary m_first m_first_err m_second m_second_err "
                                  "tau_open_share tau_mean_xi tau_cost tau_end_r engine version "
                                  "wall_s",
                                  "m m_err m_first m_first_err m_second m_second_err "
                                  "tau_open_share tau_mean_xi tau_cost tau_end_r wall_s",
                                  unique="split_radius fill_height k", k=Col("int", lo=0)),
    "fig1.csv": _t("split_radius fill_height disorder m m_err bands burn_in wall_fraction"),
    "fig2.csv": _t("disorder split_radius fill_height x R_c R_c_err Rc_over_Rs Rc_err W W_err "
                   "surface_status m bands burn_in",
                   "R_c R_c_err Rc_over_Rs Rc_err W W_err"),
    "fig3.csv": _t("disorder split_radius fill_height x W W_err W_scaled W_scaled_err "
                   "surface_status bands burn_in",
                   "R_c W W_err W_scaled W_scaled_err W_within_err"),
    "fig4.csv": _t("split_radius fill_height x h_top h_top_err htop_over_Rs htop_err W_c "
                   "W_c_err axis_status bands burn_in",
                   "h_top h_top_err htop_over_Rs htop_err W_c W_c_err Wc_scaled"),
    "fig5.csv": _t("split_radius fill_height x m m_err bands burn_in"),
    "variants.csv": _t("variant x Rc_over_Rs Rc_err bands",
                       "Rc_over_Rs Rc_err empirical dev W W_err", variant=Col("str")),
    "claim_path_refresh.csv": _t("band mean_xi_nn mean_xi_path",
                                 "band mean_xi_nn mean_xi_path"),
    "profile_fit.csv": _t("profile split_radius fill_height x disorder bands status position "
                          "width from_start from_end max_dev",
                          "position width from_start from_end chi2 chi2_dof max_dev "
                          "max_dev_err half_gauss_width half_gauss_dev half_gauss_dev_err",
                          profile=Col("str", choices=("surface", "axis"))),
    "lattice_limit.csv": _t("stencil split_radius fill_height x kind end_r end_h "
                            "htop_over_Rs continuum bias touched_wall",
                            "htop_over_Rs continuum bias"),
    "unger_curves.csv": _t("H_over_Rs S_open Rc_over_Rs S_closed htop_over_Rs global_branch",
                           "S_open Rc_over_Rs S_closed htop_over_Rs"),
    "lattice_bias.csv": _t("quantity stencil R_s lattice", "H_over_Rs_nominal lattice "
                           "continuum difference cost_ratio",
                           quantity=Col("str"), lattice_end_r=Col("int", lo=-1),
                           lattice_end_h=Col("int", lo=-1)),
    "calibration.csv": _t("label estimator observable split_radius fill_height disorder bands",
                          "ratio ratio_err rms_error scatter",
                          estimator=Col("str"), observable=Col("str")),
    "calibration_runs.csv": _t("label estimator split_radius fill_height disorder bands k",
                               "R_c R_c_err W W_err W_c W_c_err h_top h_top_err m m_err "
                               "tau_slow block_len burn_in",
                               estimator=Col("str"), m=Col(blank=True, lo=0.0, hi=1.0),
                               m_err=Col(blank=True, lo=0.0)),
}

_BOOL = {"true": True, "false": False, "1": True, "0": False, "1.0": True, "0.0": False}
_NAN = {"", "nan", "NaN", "NA", "N/A", "null", "<NA>"}


def _cell(text: str, col: Col) -> str | None:
    """Why ``text`` is not a cell of ``col`` (None: it is)."""
    if text.strip() in _NAN:
        return None if col.blank else "the cell is blank"
    if col.kind == "str":
        if col.choices and text not in col.choices:
            return f"{text!r} is not one of {', '.join(map(str, col.choices))}"
        return None
    if col.kind == "bool":
        return None if text.strip().lower() in _BOOL else f"expected True or False, got {text!r}"
    try:
        v = float(text)
    except ValueError:
        want = "an integer" if col.kind == "int" else "a number"
        return f"expected {want}, got {text!r}"
    if not math.isfinite(v):
        return f"expected a finite number, got {text!r}"
    if col.kind == "int" and v != int(v):
        return f"expected an integer, got {text!r}"
    if col.choices and v not in col.choices:
        return f"{text!r} is not one of {', '.join(map(str, col.choices))}"
    if (col.lo is not None and v < col.lo) or (col.hi is not None and v > col.hi):
        lo = "-inf" if col.lo is None else f"{col.lo:g}"
        hi = "inf" if col.hi is None else f"{col.hi:g}"
        return f"{text!r} is outside [{lo}, {hi}]"
    return None


def _text(path: Path) -> str:
    """The file as UTF-8 text (a leading byte-order mark dropped), or SchemaError."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SchemaError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SchemaError(f"{path}: not UTF-8 text (byte {exc.start} is 0x{data[exc.start]:02x})"
                          "; damaged?") from None
    if "\x00" in text:
        raise SchemaError(f"{path}: holds a NUL character at offset {text.index(chr(0))}: "
                          "not a text table (damaged?)")
    return text


def check_table_text(text: str, schema: Table, where: str) -> None:
    """Check the CSV ``text`` against ``schema``; ``where`` names it in the error."""
    if not text.strip():
        raise SchemaError(f"{where}: empty (no header and no rows)")
    if not text.endswith("\n"):
        raise SchemaError(f"{where}: the last line does not end (no newline after it): "
                          "the file is cut short?")
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = next(reader)
        dup = sorted({h for h in header if header.count(h) > 1})
        if dup:
            raise SchemaError(f"{where}: line 1: the column {dup[0]!r} appears twice")
        missing = [c for c in schema.required if c not in header]
        if missing:
            raise SchemaError(f"{where}: no column {missing[0]!r} (a required column; the "
                              f"header has {len(header)} columns)")
        cols = [(i, h, schema.col(h)) for i, h in enumerate(header)]
        key_at = [header.index(c) for c in schema.unique]
        seen: dict = {}
        rows = 0
        for cells in reader:
            if not cells:
                continue                      # a blank line, as pandas skips it
            rows += 1
            at = f"{where}: row {rows} (line {reader.line_num})"
            if len(cells) != len(header):
                raise SchemaError(f"{at}: {len(cells)} fields, the header has {len(header)}")
            for i, name, col in cols:
                if col is not None:
                    why = _cell(cells[i], col)
                    if why:
                        raise SchemaError(f"{at}, {name}: {why}")
            if key_at:
                key = tuple(float(cells[i]) for i in key_at)
                if key in seen:
                    raise SchemaError(f"{at}: repeats row {seen[key]} (the same "
                                      f"{', '.join(schema.unique)})")
                seen[key] = rows
    except csv.Error as exc:
        raise SchemaError(f"{where}: line {reader.line_num}: not CSV: {exc}") from None
    if rows < schema.min_rows:
        raise SchemaError(f"{where}: {rows} rows; at least {schema.min_rows} expected")


def read_table(path, schema: Table | str | None = None, **read_csv):
    """The table at ``path`` as a DataFrame, after checking it against its schema.

    Parameters
    ----------
    path : str or Path
    schema : Table or str, optional
        A :class:`Table`, or a key of :data:`TABLES` (default: the file's name).
    **read_csv
        Passed to ``pandas.read_csv`` (the table is read as pandas reads the file).

    Raises
    ------
    SchemaError
        The file is missing, unreadable, not UTF-8, not CSV, lacks a required column, or a
        cell is not of its column's type or range.
    """
    import pandas as pd

    path = Path(path)
    spec = schema if isinstance(schema, Table) else TABLES.get(schema or path.name, GENERIC)
    text = _text(path)
    check_table_text(text, spec, str(path))
    return pd.read_csv(io.StringIO(text), **read_csv)


def read_json(path) -> object:
    """The JSON document at ``path`` (SchemaError if it cannot be read or parsed)."""
    text = _text(Path(path))
    try:
        return json.loads(text)
    except ValueError as exc:
        raise SchemaError(f"{path}: not JSON: {exc}") from None
    except RecursionError:
        raise SchemaError(f"{path}: not JSON: nested too deeply") from None


# --- JSON documents -----------------------------------------------------------------------
def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _need(obj: dict, key: str, kind, what: str, where: str):
    """``obj[key]``, of ``kind`` ("number": a finite number); ``where``: "FILE" or
    "FILE: FIELD", named in the error."""
    if key not in obj:
        raise SchemaError(f"{where}: no {key!r}")
    v = obj[key]
    ok = _number(v) if kind == "number" else isinstance(v, kind)
    if not ok or (isinstance(v, str) and not v.strip()):
        at = f"{where}.{key}" if ": " in where else f"{where}: {key}"
        raise SchemaError(f"{at}: expected {what}, got {_short(v)}")
    return v


def _short(v) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


#: The suffixes a history source may name, and what each can hold.
SOURCE_SUFFIXES = {".md": "text", ".py": "text", ".txt": "text", ".toml": "text",
                   ".csv": "records", ".json": "records"}
_HEX = re.compile(r"[0-9a-fA-F]{7,40}(?:[~^][0-9]{0,3})*")
_REF = re.compile(r"[A-Za-z0-9][A-Za-z0-9._/-]{0,99}(?:[~^][0-9]{0,3})*")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,99}")


def check_commit(commit, where: str = "commit") -> str:
    """``commit`` if it names a commit as :func:`parse_source` says, else SchemaError."""
    if not isinstance(commit, str) or not (
            _HEX.fullmatch(commit) or (_REF.fullmatch(commit) and ".." not in commit
                                       and not commit.endswith((".lock", "/", ".")))):
        raise SchemaError(f"{where}: {_short(commit)} is not a commit (7-40 hex digits, or a "
                          "branch or tag name, with ^ or ~N after it)")
    return commit


def parse_source(spec, where: str = "source") -> tuple[str, str]:
    """``(commit, path)`` of a history source ``COMMIT:FILE``, or SchemaError.

    The commit is 7 to 40 hex digits or a branch or tag name, either followed by ``^`` or
    ``~N`` suffixes; the path is relative to the repository, has no ``..`` part, does not
    start with ``-`` and ends in one of :data:`SOURCE_SUFFIXES`. Neither can be an option.
    """
    if not isinstance(spec, str) or ":" not in spec:
        raise SchemaError(f"{where}: expected COMMIT:FILE, got {_short(spec)}")
    commit, path = spec.split(":", 1)
    check_commit(commit, where)
    p = PurePosixPath(path)
    bad = ("it is empty" if not path else
           "it starts with '-'" if path.startswith("-") else
           "it is absolute" if path.startswith(("/", "\\")) or p.is_absolute() else
           "it has a '..' part" if ".." in p.parts else
           "it has a backslash or a control character"
           if "\\" in path or any(not c.isprintable() for c in path) else
           "it is not a file path" if path != str(p) or path.endswith("/") else "")
    if bad:
        raise SchemaError(f"{where}: {path!r} is not a file of the repository: {bad}")
    if p.suffix not in SOURCE_SUFFIXES:
        raise SchemaError(f"{where}: {path!r}: a source is a {', '.join(SOURCE_SUFFIXES)} "
                          f"file, not {p.suffix or 'a file without a suffix'}")
    return commit, path


def _git(root, *args) -> subprocess.CompletedProcess | None:
    try:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                              check=False, stdin=subprocess.DEVNULL)
    except OSError:
        return None


def is_hex(commit: str) -> bool:
    """Whether ``commit`` is a hex commit name (with ``^``/``~N`` after it), not a ref."""
    return bool(_HEX.fullmatch(commit))


def resolve(root, commit: str) -> str | None:
    """The full hex name of ``commit`` (checked by :func:`check_commit`) in the repository
    ``root``, as ``git rev-parse --verify --end-of-options`` gives it; None where git, the
    repository or the commit is missing."""
    check_commit(commit)
    got = _git(root, "rev-parse", "--verify", "--quiet", "--end-of-options",
               f"{commit}^{{commit}}")
    if got is None or got.returncode != 0:
        return None
    sha = got.stdout.decode("ascii", "replace").strip()
    return sha if re.fullmatch(r"[0-9a-f]{40}|[0-9a-f]{64}", sha) else None


def git_show(root, commit: str, path: str) -> bytes | None:
    """The bytes of ``path`` at ``commit`` in the repository ``root``; None where git, the
    commit or the file is missing. ``commit`` and ``path`` are checked by
    :func:`parse_source` first, the commit is resolved to its hex name after
    ``--end-of-options``, and the file is asked for as ``HEX:PATH``: no value reaches git
    as an option."""
    commit, path = parse_source(f"{commit}:{path}")
    sha = resolve(root, commit)
    if sha is None:
        return None
    got = _git(root, "cat-file", "blob", f"{sha}:{path}")
    return got.stdout if got is not None and got.returncode == 0 else None


def history_doc(doc, where: str) -> dict:
    """Check a ``history.json`` document; returns it.

    ``{"states": {STATE: {"source": SRC, "values": {NAME: V}}}}``, each ``V`` an object with
    a finite number ``value``, an optional ``source`` of its own, and either a ``path``
    (into a .json or .csv source) or a ``context`` (a passage of a text source).
    """
    if not isinstance(doc, dict):
        raise SchemaError(f"{where}: expected an object, got {type(doc).__name__}")
    states = _need(doc, "states", dict, "an object of states", where)
    for sname, st in states.items():
        at = f"{where}: states.{sname}"
        if not _NAME.fullmatch(sname):
            raise SchemaError(f"{at}: a state's name is letters, digits and '_'")
        if not isinstance(st, dict):
            raise SchemaError(f"{at}: expected an object, got {_short(st)}")
        src = _need(st, "source", str, "COMMIT:FILE", at)
        parse_source(src, f"{at}.source")
        values = _need(st, "values", dict, "an object of values", at)
        for name, v in values.items():
            vat = f"{at}.values.{name}"
            if not _NAME.fullmatch(name):
                raise SchemaError(f"{vat}: a value's name is letters, digits and '_'")
            if not isinstance(v, dict):
                raise SchemaError(f"{vat}: expected an object, got {_short(v)}")
            _need(v, "value", "number", "a finite number", vat)
            vsrc = _need(v, "source", str, "COMMIT:FILE", vat) if "source" in v else src
            _, path = parse_source(vsrc, f"{vat}.source")
            holds = SOURCE_SUFFIXES[PurePosixPath(path).suffix]
            if ("path" in v) == ("context" in v):
                raise SchemaError(f"{vat}: needs either a 'path' (into a JSON or CSV "
                                  "source) or a 'context' (a passage of its source)")
            if "path" in v:
                _need(v, "path", str, "a path such as claims[NAME].ours", vat)
                if holds != "records":
                    raise SchemaError(f"{vat}.path: {path!r} is not a JSON or CSV file: "
                                      "give a 'context' there")
            else:
                _need(v, "context", str, "a passage of the source", vat)
    return doc


#: The fields of ``unger_transition.json`` (``shearzone_graph.continuum.unger_transition``).
TRANSITION_FIELDS = ("switch", "closed_appears", "open_vanishes", "Rc_at_switch",
                     "htop_at_switch", "Rc_at_vanish", "htop_at_appear")


def transition_doc(doc, where: str) -> dict:
    """Check an ``unger_transition.json`` document: every field a finite number."""
    if not isinstance(doc, dict):
        raise SchemaError(f"{where}: expected an object, got {type(doc).__name__}")
    for k in TRANSITION_FIELDS:
        _need(doc, k, "number", "a finite number", where)
    return {k: doc[k] for k in TRANSITION_FIELDS}


def read_record(path) -> dict:
    """An entry's record ``NAME.json`` (its run record, parameters and claims): an object
    whose ``form`` is quick or full, whose ``claims`` (if any) are a list of objects."""
    doc = read_json(path)
    where = str(path)
    if not isinstance(doc, dict):
        raise SchemaError(f"{where}: expected an object, got {type(doc).__name__}")
    if doc.get("form") not in ("quick", "full"):
        raise SchemaError(f"{where}: form: expected 'quick' or 'full', got "
                          f"{_short(doc.get('form'))}")
    claims = doc.get("claims", [])
    if not isinstance(claims, list) or not all(isinstance(c, dict) for c in claims):
        raise SchemaError(f"{where}: claims: expected a list of objects, got {_short(claims)}")
    return doc
