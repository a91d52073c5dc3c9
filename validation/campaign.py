"""Run an entry's grid run by run, and keep every finished run in the committed data.

    python -m validation.campaign NAME [--form full] [--store FILE] [--jobs N]
                                  [--src DIR] [--sizes R_S ...] [--max-runs N] [--plan]

For grids that take longer than a sitting (Fig. 5 at R_s = 600 and 1200: hours). The
entry's grid (``build(form)``) is expanded into its runs, one per replica, and compared
with the entry's committed per-run table ``--src/NAME_runs.csv``; each run that is not in
it is run through the sweep store ``--store`` (or read, if stored there). As each run
finishes, its row is added to ``NAME_runs.csv``, and the entry's table ``NAME.csv``
(replicas combined), its record ``NAME.json`` and its figure are rebuilt from the per-run
table by the entry's own ``analyse``. An interrupted campaign loses only the runs in
progress; commit the files as they change and a campaign spread over several sittings
loses nothing.

The runs go cheapest first within each size (the sizes in ascending order, and within a
size the scenes nearest the middle of the transition first, replica 0 before 1), so that
a stopped campaign has whole points to show. ``--plan`` lists the runs still to do, with
the bands each, and runs nothing. ``--sizes`` restricts the campaign to those R_s.
``--m-err E``: once the grid is complete, more replicas (up to ``--max-replicas``) at the
transition points of R_s >= 600 whose m_err exceeds E, as many as their measured spread
says E needs.

Replica ``r`` of a point is seeded with ``SeedSequence(ROOT_SEED, spawn_key=(w, r))``
(``validation.common``), so replica 0 is the point's single run of a one-replica grid: a
single run already in the committed table counts as replica 0 and is not rerun.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from shearzone_graph._signals import interrupt_behind
from shearzone_graph.persist import atomic_write
from shearzone_graph.stats import replica_estimate
from shearzone_graph.store import ResultStore
from shearzone_graph.sweep import LocalExecutor, run_sweep

from . import entries  # noqa: F401  (registers the entries)
from .common import REGISTRY, ROOT_SEED, _record, _specs
from .regrade import DOCS_DATA, write_entry
from .schema import TABLES, read_record, read_table

#: A run's identity in the per-run table.
RUN_KEYS = ("split_radius", "fill_height", "disorder", "replica", "bands")
#: The per-run table's columns (what a point's combination and the analysis read).
RUN_COLS = ("split_radius", "fill_height", "disorder", "x", "replica", "bands", "m", "m_err",
            "tau_open", "burn_in", "bands_used", "n_blocks", "block_len", "error_too_short",
            "stationary", "wall_fraction", "wall_s", "engine", "version", "notes")
#: The schema of a per-run table (``validation.schema``; Fig. 5's is its own entry there).
RUNS_SCHEMA = TABLES["fig5_runs.csv"]
#: Where a point sits relative to the transition, for the order of the runs.
TRANSITION_MIDDLE = 0.745


def runs_path(src: Path, name: str) -> Path:
    return Path(src) / f"{name}_runs.csv"


def _scene_key(split_radius, fill_height, disorder) -> tuple:
    return (int(split_radius), int(fill_height), round(float(disorder), 9))


def _run_key(row) -> tuple:
    return _scene_key(row["split_radius"], row["fill_height"], row["disorder"]) + (
        int(row["replica"]), int(row["bands"]))


def read_runs(src: Path, name: str) -> pd.DataFrame:
    """The per-run table (none yet: no rows), checked by ``validation.schema``."""
    p = runs_path(src, name)
    if not p.exists():
        return pd.DataFrame(columns=list(RUN_COLS))
    return read_table(p, "fig5_runs.csv" if name == "fig5" else RUNS_SCHEMA,
                      keep_default_na=True)


def grid_runs(name: str, form: str) -> list:
    """``(point, spec)`` for every run of the entry's grid (one per replica)."""
    return [(p, s) for p in REGISTRY[name].build(form) for s in _specs(p)]


def _order(item) -> tuple:
    p, s = item
    x = p.scene.fill_height / p.scene.split_radius
    return (p.scene.split_radius, s.replica > 0, abs(x - TRANSITION_MIDDLE), s.replica)


def missing_runs(name: str, form: str, runs: pd.DataFrame, sizes=None) -> list:
    """The grid's runs that are not rows of ``runs``, in the campaign's order."""
    have = {_run_key(r) for r in runs.to_dict("records")}
    todo = [(p, s) for p, s in grid_runs(name, form)
            if _scene_key(p.scene.split_radius, p.scene.fill_height, p.scene.disorder)
            + (s.replica, s.bands) not in have
            and (not sizes or p.scene.split_radius in sizes)]
    return sorted(todo, key=_order)


def extra_runs(name: str, form: str, runs: pd.DataFrame, m_err: float, max_replicas: int,
               min_rs: int = 600, sizes=None) -> list:
    """Replicas beyond the grid's where a transition point's m_err exceeds ``m_err``.

    For each point at ``R_s >= min_rs`` whose grid replicas are all in ``runs``, with m
    inside the transition (0.05 < m < 0.95) and ``m_err > m_err``: the replicas that would
    bring its error to ``m_err`` if the spread stays as measured (n (m_err_now / m_err)^2,
    at most ``max_replicas``), as runs of the point's own seeds (replica n, n + 1, ...).
    The target is an error bar, not a value of m, and the replicas are independent, but a
    point whose spread came out small stops early: read such an error with that in mind.
    """
    table = grid_table(name, form, runs)
    out = []
    for p in REGISTRY[name].build(form):
        sc = p.scene
        if sc.split_radius < min_rs or (sizes and sc.split_radius not in sizes):
            continue
        row = table[(table["split_radius"] == sc.split_radius)
                    & (table["fill_height"] == sc.fill_height)]
        if row.empty:
            continue
        r = row.iloc[0]
        n = int(r["replicas"])
        if n < p.replicas or not (0.05 < r["m"] < 0.95) or not (r["m_err"] > m_err):
            continue
        want = min(max_replicas, int(np.ceil(n * (r["m_err"] / m_err) ** 2)))
        if want > n:
            more = type(p)(p.scene, p.bands, p.observe, want)
            out += [(more, s) for s in _specs(more)[n:]]
    # round by round: every point's next replica before any point's one after it
    return sorted(out, key=lambda ps: (ps[1].replica, _order(ps)))


def run_row(got: dict, replica: int) -> dict:
    """The per-run table's row of one stored run."""
    rec, _ = _record(got)
    rec.update(replica=int(replica), x=rec["fill_height"] / rec["split_radius"],
               error_too_short=bool(got["result"].get("error_too_short", False)))
    return {k: rec.get(k) for k in RUN_COLS}


def _nanmean(values) -> float:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(v.mean()) if len(v) else float("nan")


def combine_runs(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per scene: replica means and spreads (a single run keeps its own error).

    With two or more replicas ``m`` is their mean and ``m_err`` their spread
    (``replica_estimate``), ``m_within_err`` the runs' own errors combined, and
    ``too_short_runs`` counts the replicas that flagged their own error as too short (the
    spread does not depend on it). With one, ``m_err`` is the run's block error, and
    ``error_too_short`` says whether the run could bound it.
    """
    rows = []
    for key, g in runs.groupby(["split_radius", "fill_height", "disorder"], sort=True):
        n = len(g)
        row = dict(split_radius=int(key[0]), fill_height=int(key[1]), disorder=float(key[2]),
                   x=key[1] / key[0], replicas=n)
        if n == 1:
            row.update(m=float(g["m"].iloc[0]), m_err=float(g["m_err"].iloc[0]),
                       m_within_err=float(g["m_err"].iloc[0]))
        else:
            m, e, _ = replica_estimate(g["m"])
            row.update(m=m, m_err=e, m_within_err=float(
                np.sqrt(np.nansum(g["m_err"].to_numpy(float) ** 2)) / n))
        too = g["error_too_short"].map(lambda v: str(v).lower() == "true")
        row.update(error_too_short=bool(too.iloc[0]) if n == 1 else False,
                   too_short_runs=int(too.sum()),
                   m_spread=float(g["m"].std(ddof=1)) if n > 1 else float("nan"),
                   tau_open=_nanmean(g["tau_open"]),
                   bands=int(g["bands"].sum()), burn_in=int(g["burn_in"].sum()),
                   bands_per_run=int(g["bands"].iloc[0]),
                   wall_fraction=_nanmean(g["wall_fraction"]),
                   wall_s=float(np.nansum(g["wall_s"].to_numpy(float))))
        rows.append(row)
    return pd.DataFrame(rows)


def grid_table(name: str, form: str, runs: pd.DataFrame) -> pd.DataFrame:
    """The runs of the grid's points, combined (runs outside the grid are left out)."""
    scenes = {_scene_key(p.scene.split_radius, p.scene.fill_height, p.scene.disorder)
              for p in REGISTRY[name].build(form)}
    keep = [_scene_key(*k) in scenes for k in
            zip(runs["split_radius"], runs["fill_height"], runs["disorder"])]
    return combine_runs(runs[keep]) if any(keep) else combine_runs(runs.iloc[:0])


def write_runs(src: Path, name: str, runs: pd.DataFrame) -> None:
    p = runs_path(src, name)
    runs = runs.sort_values(["split_radius", "fill_height", "replica"], kind="stable")
    atomic_write(p, runs.to_csv(index=False))   # a temporary name of its own, then renamed


def rebuild(name: str, form: str, src: Path, runs: pd.DataFrame) -> dict:
    """The entry's table, record and figure from its per-run table (written to ``src``)."""
    e = REGISTRY[name]
    table = grid_table(name, form, runs)
    claims, csv_df, params = e.analyse(form, table, None, Path(src))
    rec_path = Path(src) / f"{name}.json"
    rec = read_record(rec_path) if rec_path.exists() else {
        "entry": name, "title": e.title, "caption": e.caption, "form": form,
        "root_seed": ROOT_SEED}
    n_grid = len(grid_runs(name, form))
    rec.update({"points": int(len(table)), "runs": int(table["replicas"].sum()),
                "runs_planned": n_grid,
                "bands_total": int(table["bands"].sum()),
                "compute_s": float(np.nansum(runs["wall_s"].to_numpy(float))),
                "runs_table": runs_path(src, name).name,
                "parameters": params, "claims": [c.to_dict() for c in claims],
                "regraded_from": f"{name}.csv"})
    rec.pop("extended_with", None)
    write_entry(Path(src), name, csv_df, rec)
    return rec


def campaign(name: str, form: str, store: ResultStore, src: Path = DOCS_DATA, jobs: int = 1,
             sizes=None, max_runs: int | None = None, log=print, m_err: float | None = None,
             max_replicas: int = 16) -> pd.DataFrame:
    """Run the grid's missing runs; each finished run goes into ``src/NAME_runs.csv``.

    With ``m_err``, once the grid is complete, also the replicas :func:`extra_runs` asks
    for (one round, planned from the spreads measured when the call starts).
    """
    src = Path(src)
    runs = read_runs(src, name)
    todo = missing_runs(name, form, runs, sizes)
    if m_err is not None and not todo:
        todo = extra_runs(name, form, runs, m_err, max_replicas, sizes=sizes)
    if max_runs is not None:
        todo = todo[:max_runs]
    log(f"{name}: {len(todo)} runs to do ({sum(s.bands for _, s in todo)} bands), "
        f"{len(runs)} in {runs_path(src, name).name}")
    by_key = {s.key: s for _, s in todo}
    state = {"runs": runs, "done": 0}

    def stored(spec) -> None:
        row = run_row(store.get(spec.key), spec.replica)
        state["runs"] = pd.concat([state["runs"], pd.DataFrame([row])], ignore_index=True)
        write_runs(src, name, state["runs"])     # the run is kept before anything else
        try:
            rebuild(name, form, src, state["runs"])
        except Exception as exc:  # noqa: BLE001 - the analysis of a partial grid may fail
            interrupt = interrupt_behind(exc)
            if interrupt is not None:   # Ctrl-C inside a compiled call: still Ctrl-C
                raise interrupt from None
            log(f"  (the entry was not rebuilt after this run: {type(exc).__name__}: {exc})")
        state["done"] += 1
        log(f"  [{state['done']}/{len(todo)}] R_s={row['split_radius']} H={row['fill_height']} "
            f"replica {row['replica']}: m = {row['m']:.4f} +- {row['m_err']:.4f}, "
            f"burn-in {row['burn_in']}, {row['wall_s']:.0f} s")

    # runs already in the store (an earlier campaign stopped before writing them) are read
    held = store.keys()
    for spec in [s for _, s in todo if s.key in held]:
        stored(spec)
    rest = [s for _, s in todo if s.key not in held]
    if rest:
        rep = run_sweep(rest, store, LocalExecutor(jobs), progress=False,
                        source=f"validation.campaign {name}", on_stored=stored)
        if rep.failed:
            raise RuntimeError(f"{len(rep.failed)} runs failed: {rep.failed[0]}")
    assert all(k in store.keys() for k in by_key)
    return state["runs"]


def main(argv=None) -> int:
    """Run ``python -m validation.campaign ARGV``; returns the exit status (bad values, an
    unknown entry or an unwritable store: one line and 2; an interrupt: one line and 130)."""
    from shearzone_graph.cli.kit import InputError, Parser, guarded, int_at_least

    prog = "python -m validation.campaign"
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("name")
    p.add_argument("--form", choices=["quick", "full"], default="full")
    p.add_argument("--store", default="out/validation/campaign.sqlite")
    p.add_argument("--jobs", type=int_at_least(1), default=1)
    p.add_argument("--src", default=str(DOCS_DATA))
    p.add_argument("--sizes", type=int_at_least(1), nargs="*", default=None, metavar="R_S")
    p.add_argument("--max-runs", type=int_at_least(1), default=None)
    p.add_argument("--plan", action="store_true", help="list the runs to do; run nothing")
    p.add_argument("--m-err", type=float, default=None, metavar="E",
                   help="once the grid is done: more replicas at transition points of "
                        "R_s >= 600 until m_err <= E (planned from the measured spread)")
    p.add_argument("--max-replicas", type=int_at_least(1), default=16, metavar="N")

    def work() -> int:
        try:
            a = p.parse_args(argv)
        except SystemExit as exc:  # --help, or a usage error (one line, status 2)
            return int(exc.code or 0)
        if a.name not in REGISTRY:
            raise InputError(f"unknown entry {a.name!r}; see 'python -m validation list'")
        if a.m_err is not None and not (a.m_err > 0):
            raise InputError(f"--m-err must be a positive number, got {a.m_err!r}")
        if a.plan:
            runs = read_runs(Path(a.src), a.name)
            todo = missing_runs(a.name, a.form, runs, a.sizes)
            if a.m_err is not None and not todo:
                todo = extra_runs(a.name, a.form, runs, a.m_err, a.max_replicas, sizes=a.sizes)
            for pt, s in todo:
                print(f"R_s={pt.scene.split_radius:5d} H={pt.scene.fill_height:5d} "
                      f"replica {s.replica} bands {s.bands}")
            print(f"{len(todo)} runs, {sum(s.bands for _, s in todo)} bands")
            return 0
        store = Path(a.store)
        try:
            store.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"--store {a.store!r}: cannot create its folder: "
                             f"{exc.strerror}") from None
        with ResultStore(store) as st:
            campaign(a.name, a.form, st, Path(a.src), a.jobs, a.sizes, a.max_runs,
                     log=lambda s: print(s, flush=True), m_err=a.m_err,
                     max_replicas=a.max_replicas)
        return 0

    return guarded(prog, work)


if __name__ == "__main__":
    sys.exit(main())
