"""The result store: finished runs in one SQLite file (standard library only).

Each run is a row of ``runs`` (the scene's fields, the inputs, the headline
numbers, the resolved configuration and the full result record as JSON) and
its arrays (omega, occurrence, per-band series) as ``.npy`` blobs in
``arrays``, written together in **one transaction**: a process killed at any
moment leaves either the whole run or nothing, and SQLite's journal keeps the
file consistent.

A run's key is the SHA-256 of the canonical JSON of (scene, bands, seed,
engine, package version, and for an engine of another distribution that
distribution and its version): a sweep asks :meth:`ResultStore.has` and skips
what is stored. A new package version recomputes, by design. Each row records
the engine's distribution and version (``engine_distribution``,
``engine_version``) and its ``base_key``, the key without the engine's release:
a row of the same run made by another release of a plugin engine is found by it
(:meth:`ResultStore.base_keys`), and a sweep reruns it (or reuses it when asked)
and says which.

The file identifies itself with ``PRAGMA application_id`` and a ``schema``
table holding the schema version. An existing file is inspected through a
read-only connection when it is opened (:mod:`shearzone_graph._store_check`):
one written by another program, by a newer version of this schema, one whose
version record is not a number, one missing a table or a column, or one SQLite's
``PRAGMA quick_check`` finds damaged is refused with a :class:`StoreError` and
never written to. A query that meets damage later raises a :class:`StoreError`
too. A new store that cannot be created (a full disk) is removed again.

``height_ratio`` in the table is the run's own ``H / R_s``: two grid ratios that
round to the same ``H`` are one run, stored once, and the ratio the grid asked
for stays in the run's configuration (``config_json``, under ``values``).
"""

from __future__ import annotations

import io
import json
import math
import sqlite3
import stat
import time
from hashlib import sha256
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ._version import __version__
from ._store_check import StoreError, one_line, Reading, inspect_store, store_exists
from .analysis import SUMMARY_FIELDS
from .persist import canonical_json, json_value
from .scene import SCENE_FIELD_NAMES, SCENE_FIELDS

if TYPE_CHECKING:  # pragma: no cover
    import os

    import pandas as pd

    from .analysis import SimulationResult

__all__ = ["ResultStore", "StoreError", "combine_rows", "REPLICA_GROUP", "run_key",
           "SCHEMA_VERSION", "APPLICATION_ID", "SCALAR_COLUMNS"]

SCHEMA_VERSION = 2   # 2: engine_distribution, engine_version, base_key (migrated from 1)
APPLICATION_ID = 0x535A4731  # "SZG1"

def _scene_columns() -> tuple:
    """The scene's fields (from its field table), ``height_ratio`` beside ``fill_height``,
    and the derived ``r_max``."""
    cols = []
    for f in SCENE_FIELDS:
        cols.append((f.name, f.column))
        if f.name == "fill_height":
            cols.append(("height_ratio", "REAL"))
    return tuple(cols) + (("r_max", "INTEGER"),)


SCENE_COLUMNS = _scene_columns()
INPUT_COLUMNS = (("bands_requested", "INTEGER"), ("engine", "TEXT"), ("seed", "INTEGER"),
                 ("spawn_key", "TEXT"), ("replica", "INTEGER"), ("version", "TEXT"),
                 ("engine_distribution", "TEXT"), ("engine_version", "TEXT"))
# The result's summary fields (declared once, in analysis.RESULT_FIELDS), then the run's own.
RESULT_COLUMNS = tuple((n, c) for n, c in SUMMARY_FIELDS if c is not None) + (
    ("wall_seconds", "REAL"), ("created", "TEXT"))
SCALAR_COLUMNS = tuple(c for c, _ in SCENE_COLUMNS + INPUT_COLUMNS + RESULT_COLUMNS)
# Columns that measure the machine, not the physics (they differ between reruns).
TIMING_COLUMNS = ("bands_per_second", "wall_seconds", "created")
ARRAY_FIELDS = ("omega", "occurrence", "costs", "ends_r", "ends_h", "kinds_open", "mean_xi")

_SCHEMA = f"""
CREATE TABLE schema (name TEXT PRIMARY KEY, version INTEGER NOT NULL, written_by TEXT NOT NULL);
CREATE TABLE runs (
    key TEXT PRIMARY KEY,
    base_key TEXT,
    {', '.join(f'{c} {t}' for c, t in SCENE_COLUMNS + INPUT_COLUMNS + RESULT_COLUMNS)},
    scene_json TEXT NOT NULL,
    config_json TEXT NOT NULL,
    result_json TEXT NOT NULL
);
CREATE TABLE arrays (
    key TEXT NOT NULL REFERENCES runs(key) ON DELETE CASCADE,
    name TEXT NOT NULL,
    npy BLOB NOT NULL,
    PRIMARY KEY (key, name)
);
"""


def run_key(scene, bands: int, seed: dict, engine: str, version: str | None = None,
            options: dict | None = None, release: dict | None = None) -> str:
    """Hex SHA-256 of the canonical JSON of a run's inputs.

    ``seed`` is the ``{"entropy", "spawn_key"}`` record of the run's
    ``SeedSequence``; ``scene`` a :class:`~shearzone_graph.Scene` or its dict.
    ``options`` are the run's options that differ from the defaults
    (:meth:`~shearzone_graph.options.RunOptions.key_fields`: ``ties``, ``observe``,
    ``max_blocks``); they enter the key only when there are any, so a run with default
    options keeps the key it always had. ``release`` is ``{"distribution", "version"}``
    of an engine from another distribution (a plugin): its version enters the key, so
    another release of it is another run (the package's own engines follow ``version``).

    Examples
    --------
    >>> from shearzone_graph import Scene
    >>> k = run_key(Scene(10, 5), 100, {"entropy": 1, "spawn_key": [3, 0]}, "scipy", "0.1.0")
    >>> len(k), k == run_key(Scene(10, 5), 100, {"entropy": 1, "spawn_key": [3, 0]}, "scipy",
    ...                      "0.1.0")
    (64, True)
    >>> k == run_key(Scene(10, 5), 100, {"entropy": 1, "spawn_key": [3, 0]}, "scipy", "0.1.0",
    ...              options={"ties": "outer"})
    False
    """
    if version is None:
        version = __version__
    sd = scene if isinstance(scene, dict) else scene.to_dict()
    doc = {"scene": sd, "bands": int(bands),
           "seed": {"entropy": seed["entropy"], "spawn_key": list(seed["spawn_key"])},
           "engine": str(engine), "version": str(version)}
    if options:
        doc["options"] = dict(options)
    if release:
        doc["engine_release"] = {"distribution": release.get("distribution"),
                                 "version": release.get("version")}
    return sha256(canonical_json(doc).encode()).hexdigest()


def _npy(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.asarray(a), allow_pickle=False)
    return buf.getvalue()


def _from_npy(b: bytes) -> np.ndarray:
    return np.load(io.BytesIO(b), allow_pickle=False)


def _seed_column(entropy):
    # SQLite integers stop at 2**63 - 1; fresh 128-bit entropy is kept as text.
    if isinstance(entropy, int) and 0 <= entropy < 2**63:
        return entropy
    return canonical_json(entropy)


def _sql_value(v):
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return v


#: The columns each table of this schema version has (what an opened store is checked for).
_TABLE_COLUMNS = {
    "schema": ("name", "version", "written_by"),
    "runs": ("key", *SCALAR_COLUMNS, "base_key", "scene_json", "config_json", "result_json"),
    "arrays": ("key", "name", "npy"),
}
#: The columns schema 2 added (:mod:`shearzone_graph._store_schema` migrates a schema 1 store).
_ADDED_IN_2 = ("engine_distribution", "engine_version", "base_key")


def _table_columns(version: int) -> dict:
    """The columns a store of schema ``version`` has (what an opened store is checked for)."""
    if version >= 2:
        return _TABLE_COLUMNS
    return {t: tuple(c for c in cols if c not in _ADDED_IN_2) for t, cols in _TABLE_COLUMNS.items()}


class ResultStore:
    """A SQLite file of finished runs.

    Parameters
    ----------
    path : str or Path
        The file; created (with its folder) if it does not exist, unless
        ``create=False``.
    create : bool
        Create the file if it is missing (else a missing file is an error).
    readonly : bool
        Open an existing store for reading only (``export``, ``--dry-run``).
    timeout : float
        Seconds to wait for another process's lock.

    Raises
    ------
    StoreError
        The file is not a shearzone-graph store (another program's SQLite
        file, or not SQLite at all), has a newer schema, or cannot be opened.

    Examples
    --------
    >>> import tempfile, os
    >>> with ResultStore(os.path.join(tempfile.mkdtemp(), "s.sqlite")) as st:
    ...     len(st), st.integrity_check()
    (0, 'ok')
    """

    def __init__(self, path: str | os.PathLike, create: bool = True, readonly: bool = False,
                 timeout: float = 60.0):
        self.path = Path(path)
        self._timeout = timeout
        try:
            mode = self.path.stat().st_mode
        except FileNotFoundError:
            mode = None
        except OSError as exc:
            raise StoreError(f"store {str(self.path)!r} cannot be read: "
                             f"{exc.strerror or exc}") from None
        if mode is not None and not stat.S_ISREG(mode):
            # /dev/null, a fifo, a folder: SQLite cannot keep a database there, and would
            # write its journal beside it (/dev/null-journal)
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file"
            raise StoreError(f"store {str(self.path)!r} is {kind}; give a file name "
                             "(a new one, or a store written before)")
        exists = mode is not None and self.path.stat().st_size > 0
        if not exists and (not create or readonly):
            raise StoreError(f"store {str(self.path)!r} does not exist or is empty")
        self._file_schema = SCHEMA_VERSION
        if exists:
            self._inspect()
        if readonly:
            self.conn = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True,
                                        timeout=timeout, isolation_level=None)
            self._read_columns()
            return
        else:
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise StoreError(f"store {str(self.path)!r}: cannot create its folder: "
                                 f"{exc.strerror or exc}") from None
        try:
            self.conn = sqlite3.connect(self.path, timeout=timeout, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(f"store {str(self.path)!r} cannot be opened: {exc}") from None
        try:
            self.conn.execute("PRAGMA foreign_keys = ON")
            # Rollback journal (the default) rather than WAL: WAL needs shared
            # memory, which network file systems on clusters do not provide.
            self.conn.execute("PRAGMA synchronous = FULL")
            if not exists:
                self._initialise()
            elif self._file_schema < SCHEMA_VERSION:
                self._migrate()
        except (sqlite3.Error, OSError) as exc:
            self.conn.close()
            what = "created" if not exists else "opened"
            if mode is None:   # a file this call made: it goes, with its journal
                for q in (self.path, self.path.with_name(self.path.name + "-journal")):
                    try:
                        q.unlink()
                    except OSError:
                        pass
            raise StoreError(f"store {str(self.path)!r} cannot be {what}: "
                             f"{getattr(exc, 'strerror', None) or exc}"
                             + ("; nothing is left behind" if mode is None else "")) from None
        self._read_columns()

    def _read_columns(self) -> None:
        """The runs table's columns (an older store opened read-only lacks the new ones)."""
        try:
            have = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
        except sqlite3.DatabaseError:  # pragma: no cover - checked by _inspect
            have = set()
        self._missing = {c for c in SCALAR_COLUMNS + ("base_key",) if have and c not in have}

    def _select(self, cols) -> str:
        """``cols`` for a SELECT; a column this file does not have yet reads as NULL."""
        return ", ".join(f"NULL AS {c}" if c in self._missing else c for c in cols)

    def _migrate(self) -> None:
        """Bring a store of an older schema to :data:`SCHEMA_VERSION`, in one transaction."""
        from ._store_schema import migrate

        migrate(self.conn, self.path, SCHEMA_VERSION)
        self._file_schema = SCHEMA_VERSION

    exists = staticmethod(store_exists)

    # --- identification -------------------------------------------------------------
    def _inspect(self) -> None:
        """Check an existing file through a read-only connection; raise if it is not ours
        (:func:`~shearzone_graph._store_check.inspect_store`)."""
        self._file_schema = inspect_store(self.path, self._timeout, APPLICATION_ID,
                                          SCHEMA_VERSION, _table_columns)

    def _reading(self, what: str = "read"):
        """Around a query: SQLite's errors on a file damaged since it was opened, as a
        :class:`StoreError` naming the file."""
        return Reading(self.path, what)

    def _initialise(self) -> None:
        c = self.conn
        c.execute("BEGIN IMMEDIATE")
        try:
            tables = {r[0] for r in c.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
            if not tables:  # another process may have initialised it meanwhile
                for stmt in _SCHEMA.strip().split(";"):
                    if stmt.strip():
                        c.execute(stmt)
                c.execute("INSERT INTO schema VALUES ('shearzone-graph', ?, ?)",
                          (SCHEMA_VERSION, f"shearzone-graph {__version__}"))
                c.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            c.execute("COMMIT")
        except BaseException:
            if c.in_transaction:  # an interrupt may land after COMMIT
                c.execute("ROLLBACK")
            raise

    # --- context manager -----------------------------------------------------------
    def close(self) -> None:
        """Close the database connection."""
        self.conn.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # --- queries -------------------------------------------------------------------
    def __len__(self) -> int:
        with self._reading():
            return self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0]

    def __contains__(self, key: str) -> bool:
        return self.has(key)

    def has(self, key: str) -> bool:
        """Whether a run with this key is stored.

        Parameters
        ----------
        key : str
            The run's key (:func:`run_key`).

        Returns
        -------
        bool
            True if the store holds it.
        """
        with self._reading():
            return self.conn.execute("SELECT 1 FROM runs WHERE key = ?", (key,)).fetchone() \
                is not None

    def keys(self) -> set[str]:
        """The keys of every stored run.

        Returns
        -------
        set of str
            One key per stored run.
        """
        with self._reading():
            return {r[0] for r in self.conn.execute("SELECT key FROM runs")}

    def integrity_check(self) -> str:
        """Run SQLite's ``PRAGMA integrity_check`` on the file.

        Returns
        -------
        str
            ``'ok'`` when intact, else SQLite's findings.
        """
        return "; ".join(r[0] for r in self.conn.execute("PRAGMA integrity_check"))

    # --- writing -------------------------------------------------------------------
    def base_keys(self) -> dict[str, tuple]:
        """``{base_key: (key, engine, engine_distribution, engine_version)}`` of every run.

        The base key is the run's key without its engine's release: a run stored by
        another release of a plugin engine has the base key of the run asked for and
        another key.

        Returns
        -------
        dict
            One entry per stored run.
        """
        cols = ("base_key", "key", "engine", "engine_distribution", "engine_version")
        return {r[0]: tuple(r[1:]) for r in self.conn.execute(
            f"SELECT {self._select(cols)} FROM runs")}

    def put(self, key: str, result: SimulationResult, config: dict,
            wall_seconds: float = float("nan"), values: dict | None = None,
            base_key: str | None = None, replaces: str | None = None) -> bool:
        """Store a finished run in one transaction.

        Parameters
        ----------
        key : str
            The run's identity (a hash of its resolved configuration).
        result : SimulationResult
            The finished run.
        config : dict
            The resolved configuration (stored as JSON).
        wall_seconds : float
            Compute time of the run.
        values : dict, optional
            The grid values; kept for callers, the configuration holds them
            (``height_ratio`` in the table is always the run's own H/R_s).
        base_key : str, optional
            The key without the engine's release (default: ``key``).
        replaces : str, optional
            The key of the same run made by another release of the engine: deleted in
            the same transaction (a sweep's rerun replaces it).

        Returns
        -------
        bool
            False if ``key`` was already there (nothing written).
        """
        sc = result.scene
        summ = result.summary()
        sd = sc.to_dict()
        row = dict(sd)
        # the run's own H/R_s, not a grid's asked ratio: two ratios rounding to one H are one
        # run, and the asked value stays in the configuration (config_json, "values")
        row["height_ratio"] = sc.fill_height / sc.split_radius
        row.update({"bands_requested": config.get("bands", result.bands), "engine": result.engine,
                    "seed": _seed_column(result.seed["entropy"]),
                    "spawn_key": canonical_json(list(result.seed["spawn_key"])),
                    "replica": config.get("replica"), "version": result.version})
        ids = [v for v in (getattr(result, "engine_identities", None) or {}).values()]
        if ids:
            row["engine_distribution"] = "+".join(str(i.get("distribution")) for i in ids)
            row["engine_version"] = "+".join(str(i.get("version")) for i in ids)
        row.update({k: summ[k] for k, c in SUMMARY_FIELDS if c is not None})
        row["wall_seconds"] = wall_seconds
        row["created"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        record = {k: v for k, v in result.to_dict().items() if k not in ARRAY_FIELDS}
        cols = ["key", "base_key", *SCALAR_COLUMNS, "scene_json", "config_json", "result_json"]
        vals = [key, base_key or key, *(_sql_value(row.get(c)) for c in SCALAR_COLUMNS),
                canonical_json(sd),
                canonical_json(json_value(config)), canonical_json(json_value(record))]
        arrays = [(key, name, _npy(getattr(result, name))) for name in ARRAY_FIELDS
                  if getattr(result, name) is not None]
        c = self.conn
        try:
            c.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"store {str(self.path)!r}: cannot start a write ({exc}); another "
                             "program may hold it locked") from None
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"store {str(self.path)!r}: run not written ({exc}; the file is "
                             "damaged?)") from None
        try:
            if c.execute("SELECT 1 FROM runs WHERE key = ?", (key,)).fetchone():
                c.execute("ROLLBACK")
                return False
            if replaces is not None and replaces != key:
                c.execute("DELETE FROM arrays WHERE key = ?", (replaces,))
                c.execute("DELETE FROM runs WHERE key = ?", (replaces,))
            c.execute(f"INSERT INTO runs ({', '.join(cols)}) VALUES "
                      f"({', '.join('?' * len(cols))})", vals)
            c.executemany("INSERT INTO arrays (key, name, npy) VALUES (?, ?, ?)", arrays)
            c.execute("COMMIT")
        except BaseException as exc:
            # SQLite may already have rolled back (SQLITE_FULL does): only roll back
            # an open transaction, so the original error is the one reported.
            if c.in_transaction:
                try:
                    c.execute("ROLLBACK")
                except sqlite3.Error:   # the original error is the one to report
                    pass
            if isinstance(exc, sqlite3.DatabaseError):
                raise StoreError(f"store {str(self.path)!r}: run not written ({exc}); the "
                                 "store holds only complete runs") from None
            raise
        return True

    # --- reading -------------------------------------------------------------------
    def get(self, key: str) -> dict:
        """One stored run.

        Parameters
        ----------
        key : str
            The run's key (:func:`run_key`).

        Returns
        -------
        dict
            Its scalar columns, ``config``, ``result`` (the JSON record) and
            ``arrays`` (name to ndarray).

        Raises
        ------
        KeyError
            If no run has this key.
        """
        with self._reading():
            cur = self.conn.execute(f"SELECT {self._select(SCALAR_COLUMNS)}, config_json, "
                                    "result_json FROM runs WHERE key = ?", (key,))
            row = cur.fetchone()
            if row is None:
                raise KeyError(key)
            blobs = self.conn.execute("SELECT name, npy FROM arrays WHERE key = ? ORDER BY name",
                                      (key,)).fetchall()
        out = dict(zip(SCALAR_COLUMNS, row[:len(SCALAR_COLUMNS)]))
        out["key"] = key
        try:
            out["config"] = json.loads(row[-2])
            out["result"] = json.loads(row[-1])
            out["arrays"] = {n: _from_npy(b) for n, b in blobs}
        except (TypeError, ValueError, OSError, EOFError) as exc:
            raise StoreError(f"store {str(self.path)!r}: run {key[:12]}... cannot be read: "
                             f"{one_line(str(exc))} (the file is damaged or was edited)") from None
        return out

    def replica_table(self) -> pd.DataFrame:
        """One row per scene, run length and engine: the replicas combined (:func:`combine_rows`).

        Returns
        -------
        pandas.DataFrame
            One row per measured scene: replica means, spreads and counts.
        """
        return combine_rows(self.table())

    def table(self) -> pd.DataFrame:
        """The scalar columns of every run as a pandas DataFrame.

        Returns
        -------
        pandas.DataFrame
            One row per run, ordered by the scene's fields and the key.
        """
        import pandas as pd

        order = ", ".join(SCENE_FIELD_NAMES + ("bands_requested", "engine", "replica", "key"))
        with self._reading():
            cur = self.conn.execute(f"SELECT key, {self._select(SCALAR_COLUMNS)} FROM runs "
                                    f"ORDER BY {order}")
            rows = cur.fetchall()
        df = pd.DataFrame(rows, columns=["key", *SCALAR_COLUMNS])
        # Types a CSV reader would infer: missing numbers are NaN (an integer
        # column with gaps becomes float), flags are booleans.
        for col, kind in SCENE_COLUMNS + INPUT_COLUMNS + RESULT_COLUMNS:
            if kind == "REAL" or (kind == "INTEGER" and df[col].isna().any()):
                df[col] = pd.to_numeric(df[col], errors="coerce").astype("float64")
        df["stationary"] = df["stationary"].astype(bool)
        return df


#: What identifies the replicas of one measurement: the scene, the run length, the engine.
REPLICA_GROUP = tuple(c for c, _ in SCENE_COLUMNS) + ("bands_requested", "engine")


def combine_rows(table: pd.DataFrame) -> pd.DataFrame:
    """Combine the runs of a :meth:`ResultStore.table` over their replicas.

    Each headline number ``X`` becomes the mean over the scene's replicas, ``X_err``
    their spread (:func:`~shearzone_graph.stats.replica_estimate`, the calibrated
    error bar of docs/accuracy.md; ``nan`` with fewer than two finite values) and
    ``X_n`` the replicas with a finite value, as :func:`~shearzone_graph.analysis.combine_replicas`
    gives for results in memory. ``replicas`` counts the runs, ``bands`` (and
    ``wall_fraction`` where the table has it) are their means, ``stationary`` is true
    only if every run was,
    and the fit statuses list the distinct statuses.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per run, as :meth:`ResultStore.table` returns.

    Returns
    -------
    pandas.DataFrame
        One row per distinct ``REPLICA_GROUP``, in the table's order.
    """
    import pandas as pd

    from .analysis import HEADLINE
    from .stats import replica_estimate

    rows = []
    keys = list(REPLICA_GROUP)
    for key, g in table.groupby(keys, sort=False, dropna=False):
        row = dict(zip(keys, key))
        row["replicas"] = len(g)
        for k in HEADLINE:
            row[k], row[f"{k}_err"], row[f"{k}_n"] = replica_estimate(g[k].to_numpy(float))
        for k in ("bands", "wall_fraction"):       # wall_fraction: where the table has it
            if k in g:
                row[k] = float(pd.to_numeric(g[k], errors="coerce").mean())
        row["stationary"] = bool(g["stationary"].all())
        for k in ("surface_status", "axis_status"):
            row[k] = ",".join(sorted({str(v) for v in g[k].dropna()}))
        rows.append(row)
    extra = [c for c in ("bands", "wall_fraction") if c in table]
    return pd.DataFrame(rows, columns=keys + ["replicas"] + [
        c for k in HEADLINE for c in (k, f"{k}_err", f"{k}_n")] + extra + [
        "stationary", "surface_status", "axis_status"])
