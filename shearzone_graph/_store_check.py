"""Checking a result store file before it is used: whose it is, its schema, its integrity.

:func:`inspect_store` looks at an existing file through a read-only connection and
raises one :class:`StoreError` naming the file and what is wrong: not SQLite,
another program's database, no schema record, a schema version that is not a
number or is newer than this package, a table or a column of the schema missing,
or pages that SQLite's ``PRAGMA quick_check`` finds damaged. The file is never
changed. :class:`Reading` does the same for a query that meets damage later.
"""

from __future__ import annotations

import os
import sqlite3
import stat
from pathlib import Path

__all__ = ["StoreError", "inspect_store", "store_exists", "one_line", "Reading"]

_SQLITE_MAGIC = b"SQLite format 3\x00"


class StoreError(ValueError):
    """The store file cannot be used; the message says why. The file is left untouched."""


def one_line(text: str, n: int = 160) -> str:
    """``text`` on one line (SQLite's findings span lines), at most ``n`` characters."""
    text = " ".join(str(text).split())
    return text if len(text) <= n else text[:n] + "..."


def _check_tables(where: str, conn, tables: set, table_columns: dict) -> None:
    """Every table of the schema, with every column, or a :class:`StoreError` naming them."""
    for table, columns in table_columns.items():
        if table not in tables:
            raise StoreError(f"{where} has no {table} table (the file is damaged or was "
                             "edited); left untouched")
        have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
        missing = [c for c in columns if c not in have]
        if missing:
            raise StoreError(f"{where}: its {table} table lacks the column"
                             f"{'s' if len(missing) > 1 else ''} {one_line(', '.join(missing))} "
                             "(the file is damaged or was edited); left untouched")


def inspect_store(path: Path, timeout: float, application_id: int, schema_version: int,
                  table_columns, oldest: int = 1) -> int:
    """Check that ``path`` is an intact store of this schema; raise :class:`StoreError` if not.

    An SQLite file with no tables at all passes (a new store is written into it).

    Parameters
    ----------
    path : Path
        An existing, non-empty regular file.
    timeout : float
        Seconds to wait for another process's lock.
    application_id, schema_version : int
        What the file must say it is.
    table_columns : callable
        ``table_columns(version)``: the ``{table: columns}`` a file of that schema version
        must have.
    oldest : int
        The oldest schema version the package migrates (an older one is refused).

    Returns
    -------
    int
        The file's schema version (``schema_version`` for an empty SQLite file, which
        a new store is written into).
    """
    where = f"store {str(path)!r}"
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(_SQLITE_MAGIC))
    except OSError as exc:
        raise StoreError(f"{where} cannot be read: {exc.strerror or exc}") from None
    if head != _SQLITE_MAGIC:
        raise StoreError(f"{where} is not an SQLite database (written by another "
                         "program?); left untouched")
    try:
        ro = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True,
                             timeout=timeout)
    except sqlite3.Error as exc:
        raise StoreError(f"{where} cannot be opened: {exc}") from None
    try:
        app = ro.execute("PRAGMA application_id").fetchone()[0]
        tables = {r[0] for r in ro.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if app != application_id:
            if not tables:
                return schema_version  # an empty SQLite file: ours to initialise
            raise StoreError(f"{where} is an SQLite database written by another program "
                             f"(application_id {app}, tables "
                             f"{one_line(', '.join(sorted(tables)))}); left untouched")
        if "schema" not in tables:
            raise StoreError(f"{where} has no schema table; left untouched")
        row = ro.execute("SELECT version FROM schema WHERE name = 'shearzone-graph'"
                         ).fetchone()
        if row is None:
            raise StoreError(f"{where} has no shearzone-graph schema record; left untouched")
        version = row[0]
        if not isinstance(version, int) or isinstance(version, bool):
            raise StoreError(f"{where} has schema version {one_line(repr(version), 40)}, not a "
                             "version number (the file is damaged or was edited); left "
                             "untouched")
        if version > schema_version:
            raise StoreError(f"{where} has schema version {version}, newer than this "
                             f"shearzone-graph understands ({schema_version}); upgrade "
                             "shearzone-graph to read it; left untouched")
        if version < oldest:
            raise StoreError(f"{where} has schema version {version}; no migration to "
                             f"{schema_version} is known; left untouched")
        _check_tables(where, ro, tables, table_columns(version))
        found = [r[0] for r in ro.execute("PRAGMA quick_check(5)")]
        if found != ["ok"]:
            findings = [f for f in map(str, found) if not f.startswith("*** in database")]
            raise StoreError(f"{where} is damaged (SQLite's quick_check: "
                             f"{one_line('; '.join(findings))}); left untouched")
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{where} is damaged: not a readable SQLite database "
                         f"({one_line(str(exc))}); left untouched") from None
    finally:
        ro.close()
    return version


class Reading:
    """A context turning SQLite's errors into one :class:`StoreError` naming the store."""

    def __init__(self, path: Path, what: str):
        self.path, self.what = path, what

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if kind is not None and issubclass(kind, sqlite3.DatabaseError):
            raise StoreError(f"store {str(self.path)!r} cannot be {self.what}: {one_line(str(exc))} "
                             "(the file is damaged?); left untouched") from None
        return False


def store_exists(path: str | os.PathLike) -> bool:
    """Whether ``path`` holds something to open as a store (not an empty file).

    Parameters
    ----------
    path : str or Path
        Where the store would be.

    Returns
    -------
    bool
        False for nothing there, and for an empty file (a new store is written into it).

    Raises
    ------
    StoreError
        The path cannot be looked at (a name too long, a folder without permission).
    """
    p = Path(path)
    try:
        st = p.stat()
    except (FileNotFoundError, NotADirectoryError):
        return False
    except OSError as exc:
        raise StoreError(f"store {str(p)!r} cannot be read: {exc.strerror or exc}") \
            from None
    return not (stat.S_ISREG(st.st_mode) and st.st_size == 0)
