"""What ``shearzone run`` prints and writes: the summary lines, result.json, the CSV tables.

The ``--json`` document's numbers are :data:`shearzone_graph.analysis.NUMBER_KEYS`,
beside the scene, in lattice units.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

__all__ = ["RUN_FILES", "run_outputs", "write_run_outputs", "numbers", "format_summary",
           "format_replicas", "csv_text", "num", "pm", "atomic_write", "json_text"]


def atomic_write(path: Path, data) -> None:
    """Write ``data`` (str or bytes) to ``path`` atomically (:mod:`shearzone_graph.persist`)."""
    from ..persist import atomic_write as write

    write(path, data)


def json_text(doc) -> str:
    """``doc`` as the indented, strict JSON of the files the commands write."""
    from ..persist import json_value

    return json.dumps(json_value(doc), indent=1, allow_nan=False) + "\n"


def csv_text(header, rows) -> str:
    """A CSV table (``header``, then ``rows``) as text, with ``\\n`` line ends."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def num(v) -> str:
    """A number for a CSV cell: ``repr`` of the float, empty for None or nan."""
    return "" if v is None or v != v else repr(float(v))


def pm(value, err, digits=2) -> str:
    """``value +- err`` to ``digits`` decimals (``-`` for no value, no ``+-`` for no error)."""
    if value is None or not math.isfinite(value):
        return "-"
    if err is None or not math.isfinite(err):
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} +- {err:.{digits}f}"


def numbers(res, cfg) -> dict:
    """The ``--json`` document: the headline numbers beside the scene (lattice units)."""
    from ..analysis import NUMBER_KEYS

    s = res.summary()
    d = {"scene": res.scene.to_dict()}
    d.update({k: s[k] for k in NUMBER_KEYS})
    d.update({"surface_status": s["surface_status"], "axis_status": s["axis_status"],
              "error_too_short": bool(s["error_too_short"]),
              "bands": res.bands, "burn_in": res.burn_in, "stationary": res.stationary,
              "engine": res.engine, "engine_identities": res.engine_identities,
              "seed": res.seed, "version": res.version})
    return d


def zone(name_pos, name_w, fit) -> str:
    """One zone's numbers; a fit withheld as impossible says why."""
    reason = getattr(fit, "reason", "")
    return (f"{name_pos} = {pm(fit.position, fit.position_err)}   "
            f"{name_w} = {pm(fit.width, fit.width_err)}   [{fit.status}"
            + (f": {reason}]" if reason else "]"))


def format_summary(res, wall: float) -> str:
    """The lines ``shearzone run`` prints: scene, surface zone, axis zone, order, run."""
    sc = res.scene
    s = res.summary()
    lines = [
        f"scene    {sc.describe()}",
        f"surface  {zone('R_c', 'W', res.surface)}",
        f"axis     {zone('h_top', 'W_c', res.axis)}",
        f"order    m = {pm(s['m'], s['m_err'], 3)} (fraction of open bands)",
        f"run      {res.bands} bands, burn-in {res.burn_in} "
        f"({'stationary' if res.stationary else 'NOT stationary'}), "
        + (f"errors NOT bounded (too short: about {res.bands_needed} bands would do), "
           if getattr(res, "error_too_short", False) else "") +
        f"{s['bands_per_second']:.0f} bands/s, {wall:.1f} s; engine {res.engine}, "
        f"seed {res.seed['entropy']}",
    ]
    return "\n".join(lines)


#: The files ``shearzone run`` writes into ``--out`` (and into each ``replica_i``).
RUN_FILES = ("result.json", "surface_profile.csv", "axis_profile.csv", "field.csv", "bands.csv",
             "figure.png")


def run_outputs(out: Path, replicas: int) -> dict:
    """``{description: path}`` of every file ``shearzone run --out OUT`` writes."""
    outs = {f"the run's {name} (--out)": out / name for name in RUN_FILES}
    if replicas > 1:
        for i in range(replicas):
            outs.update({f"replica {i}'s {name} (--out)": out / f"replica_{i}" / name
                         for name in RUN_FILES})
    return outs


def write_run_outputs(out: Path, res, cfg, wall: float, figure: bool,
                      replica=None) -> list[Path]:
    """result.json, the CSV tables and figure.png, each written atomically (``replica``:
    ``(i, n)`` for replica ``i`` of ``n``, named in the figure's title)."""
    import numpy as np

    written = []
    doc = {"config": cfg.to_dict(), "wall_seconds": wall}
    doc.update(res.to_dict())
    p = out / "result.json"
    atomic_write(p, json_text(doc))
    written.append(p)
    if res.omega is not None:
        occ = res.occurrence if res.occurrence is not None else np.full(res.omega.shape, np.nan)
        n_r, n_h = res.omega.shape
        rows = [(r, num(res.omega[r, -1]), num(occ[r, -1])) for r in range(n_r)]
        p = out / "surface_profile.csv"
        atomic_write(p, csv_text(("r", "omega", "occurrence"), rows))
        written.append(p)
        rows = [(h, num(res.omega[0, h]), num(occ[0, h])) for h in range(n_h)]
        p = out / "axis_profile.csv"
        atomic_write(p, csv_text(("h", "omega", "occurrence"), rows))
        written.append(p)
        rows = [(r, h, num(res.omega[r, h]), num(occ[r, h]))
                for r in range(n_r) for h in range(n_h)]
        p = out / "field.csv"
        atomic_write(p, csv_text(("r", "h", "omega", "occurrence"), rows))
        written.append(p)
    if res.costs is not None and res.ends_r is not None:
        rows = [(i, num(res.costs[i]), int(res.ends_r[i]), int(res.ends_h[i]),
                 int(res.ends_r[i] > 0), num(res.mean_xi[i]), int(i >= res.burn_in))
                for i in range(len(res.costs))]
        p = out / "bands.csv"
        atomic_write(p, csv_text(("band", "cost", "end_r", "end_h", "open", "mean_xi",
                                    "retained"), rows))
        written.append(p)
    if figure:
        from ..plotting import run_figure

        buf = io.BytesIO()
        run_figure(res, replica=replica).savefig(buf, dpi=120, format="png")
        p = out / "figure.png"
        atomic_write(p, buf.getvalue())
        written.append(p)
    return written


def format_replicas(scene, comb: dict, results, wall: float) -> str:
    """The lines ``shearzone run --replicas N`` prints (errors: the replicas' spread)."""
    n = len(results)

    def fits(attr):
        got = [getattr(r, attr) for r in results]
        ok = sum(f.status == "ok" for f in got)
        bad = next((f for f in got if f.status != "ok"), None)
        why = "" if bad is None else f"; replica {got.index(bad)}: {bad.status}"
        return f"[{ok} of {n} replicas fit ok{why}]"

    burn = sorted(int(r.burn_in) for r in results)
    unst = sum(not r.stationary for r in results)
    return "\n".join([
        f"scene    {scene.describe()}",
        f"surface  R_c = {pm(comb['R_c'], comb['R_c_err'])}   W = {pm(comb['W'], comb['W_err'])}"
        f"   {fits('surface')}",
        f"axis     h_top = {pm(comb['h_top'], comb['h_top_err'])}   W_c = "
        f"{pm(comb['W_c'], comb['W_c_err'])}   {fits('axis')}",
        f"order    m = {pm(comb['m'], comb['m_err'], 3)} (fraction of open bands)",
        f"run      {n} replicas x {results[0].bands} bands, burn-in {burn[0]}-{burn[-1]} "
        f"({'stationary' if not unst else f'{unst} NOT stationary'}), {wall:.1f} s; "
        f"engine {results[0].engine}, seed {results[0].seed['entropy']}",
        f"errors   +- is the spread of {n} independent replicas, std/sqrt({n}) (calibrated: "
        "docs/accuracy.md)",
    ])
