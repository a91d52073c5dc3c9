"""Upgrading a result store of an older schema (:mod:`shearzone_graph.store`), in one transaction.

Schema 1 -> 2 adds the engine's release (``engine_distribution``, ``engine_version``) and
``base_key``, the run's key without the release. Keys of schema 1 never held a release, so
each old row's base key is its key. Rows of the package's own engines get the package's
distribution and the row's package version; a plugin's release was not recorded and stays
unknown (NULL): a sweep treats such a row as made by another release.
"""

from __future__ import annotations

import sqlite3

from ._version import __version__
from .engines.identity import PACKAGE_DISTRIBUTION

__all__ = ["migrate", "STEPS"]

_OWN = ("scipy", "networkx", "dag", "dag-numba", "incremental")

#: ``{from_version: statements}``: each brings a store one schema version up.
STEPS = {
    1: ("ALTER TABLE runs ADD COLUMN engine_distribution TEXT",
        "ALTER TABLE runs ADD COLUMN engine_version TEXT",
        "ALTER TABLE runs ADD COLUMN base_key TEXT",
        "UPDATE runs SET base_key = key",
        f"UPDATE runs SET engine_distribution = '{PACKAGE_DISTRIBUTION}', engine_version = "
        f"version WHERE engine IN ({', '.join(repr(n) for n in _OWN)})"),
}


def migrate(conn: sqlite3.Connection, path, target: int) -> None:
    """Apply :data:`STEPS` from the file's schema version up to ``target``, all or nothing.

    Parameters
    ----------
    conn : sqlite3.Connection
        A writable connection (autocommit mode).
    path : str or Path
        The store, for messages.
    target : int
        The schema version to reach.

    Raises
    ------
    StoreError
        The upgrade could not be written; the store is left as it was.
    """
    from .store import StoreError

    try:
        conn.execute("BEGIN IMMEDIATE")
    except sqlite3.OperationalError as exc:
        raise StoreError(f"store {str(path)!r}: cannot upgrade its schema ({exc}); another "
                         "program may hold it locked") from None
    try:
        v = conn.execute("SELECT version FROM schema WHERE name = 'shearzone-graph'"
                         ).fetchone()[0]
        while v < target:    # another process may have upgraded it meanwhile: v == target
            for stmt in STEPS[v]:
                conn.execute(stmt)
            v += 1
        conn.execute("UPDATE schema SET version = ?, written_by = ? WHERE name = "
                     "'shearzone-graph'", (target, f"shearzone-graph {__version__}"))
        conn.execute("COMMIT")
    except BaseException as exc:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        if isinstance(exc, sqlite3.OperationalError):
            raise StoreError(f"store {str(path)!r}: schema upgrade failed ({exc}); the store "
                             "is unchanged") from None
        raise
