"""What ``shearzone run`` prints and writes: the summary lines, result.json, the CSV tables.

The ``--json`` document's numbers are :data:`shearzone_graph.analysis.NUMBER_KEYS`,
beside the scene, in lattice units.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
from pathlib import Path

from .kit import json_document_with

__all__ = ["RUN_FILES", "run_outputs", "write_run_outputs", "numbers", "format_summary",
           "format_replicas", "csv_text", "num", "pm", "atomic_write", "json_text", "JSON_OURS",
           "stale_outputs", "remove_stale"]

#: What ``--json`` may write over: a JSON document of ours (the numbers beside the scene).
JSON_OURS = ("a JSON document written by shearzone run (an object with 'scene' and "
             "'version')", json_document_with("scene", "version"))


def atomic_write(path: Path, data, manifest: dict | None = None, root: Path | None = None
                 ) -> None:
    """Write ``data`` (str or bytes) to ``path`` atomically (:mod:`shearzone_graph.persist`);
    with ``manifest``, record its SHA-256 there under its path relative to ``root``."""
    from ..persist import atomic_write as write

    raw = data.encode() if isinstance(data, str) else data
    write(path, raw)
    if manifest is not None:
        manifest[Path(path).relative_to(root).as_posix()] = hashlib.sha256(raw).hexdigest()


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
                      replica=None, manifest: dict | None = None,
                      root: Path | None = None) -> list[Path]:
    """The CSV tables, figure.png and result.json, each written atomically (``replica``:
    ``(i, n)`` for replica ``i`` of ``n``, named in the figure's title).

    result.json comes last and lists the others with their SHA-256 (``files``): what a
    later run into the same folder may remove as its own (:func:`remove_stale`).
    ``manifest``: also record every file written there, relative to ``root``.
    """
    import numpy as np

    written, own = [], {}

    def put(p: Path, data) -> None:
        atomic_write(p, data, own, out)
        written.append(p)

    if res.omega is not None:
        occ = res.occurrence if res.occurrence is not None else np.full(res.omega.shape, np.nan)
        n_r, n_h = res.omega.shape
        rows = [(r, num(res.omega[r, -1]), num(occ[r, -1])) for r in range(n_r)]
        put(out / "surface_profile.csv", csv_text(("r", "omega", "occurrence"), rows))
        rows = [(h, num(res.omega[0, h]), num(occ[0, h])) for h in range(n_h)]
        put(out / "axis_profile.csv", csv_text(("h", "omega", "occurrence"), rows))
        rows = [(r, h, num(res.omega[r, h]), num(occ[r, h]))
                for r in range(n_r) for h in range(n_h)]
        put(out / "field.csv", csv_text(("r", "h", "omega", "occurrence"), rows))
    if res.costs is not None and res.ends_r is not None:
        rows = [(i, num(res.costs[i]), int(res.ends_r[i]), int(res.ends_h[i]),
                 int(res.ends_r[i] > 0), num(res.mean_xi[i]), int(i >= res.burn_in))
                for i in range(len(res.costs))]
        put(out / "bands.csv", csv_text(("band", "cost", "end_r", "end_h", "open", "mean_xi",
                                         "retained"), rows))
    if figure:
        from ..plotting import run_figure

        buf = io.BytesIO()
        run_figure(res, replica=replica).savefig(buf, dpi=120, format="png")
        put(out / "figure.png", buf.getvalue())
    doc = {"config": cfg.to_dict(), "wall_seconds": wall}
    doc.update(res.to_dict())
    doc["files"] = dict(own)
    put(out / "result.json", json_text(doc))
    written.insert(0, written.pop())
    if manifest is not None:
        manifest.update({(out / k).relative_to(root).as_posix(): v for k, v in own.items()})
    return written


#: The names a run's manifest may list: its files, at the top or in ``replica_i``.
_OWN_NAME = re.compile(r"(replica_(0|[1-9][0-9]{0,8})/)?(" +
                       "|".join(map(re.escape, RUN_FILES)) + ")")


def stale_outputs(out: Path) -> dict:
    """The manifest of the run that last wrote ``out`` (read before this one writes):
    ``{relative path: SHA-256}`` from its result.json's ``files``, only entries that name a
    run's own files; ``{}`` if there is none (no result.json of ours, or an older one)."""
    p = out / "result.json"
    try:
        if not p.is_file() or p.is_symlink() or p.stat().st_size > 1 << 30:
            return {}
        doc = json.loads(p.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        return {}
    files = doc.get("files") if isinstance(doc, dict) and "config" in doc else None
    if not isinstance(files, dict):
        return {}
    return {k: v for k, v in files.items() if isinstance(k, str) and isinstance(v, str)
            and _OWN_NAME.fullmatch(k) and k != "result.json"}


def remove_stale(out: Path, before: dict, written: list) -> list[str]:
    """Remove what the previous run into ``out`` wrote and this one did not write again.

    Only files listed in that run's manifest (``before``, :func:`stale_outputs`) that still
    hold the bytes it wrote are removed, then the ``replica_i`` folders this leaves empty;
    a file changed since (or replaced by a link, a folder) is left. Returns those left.
    """
    now = {Path(p).relative_to(out).as_posix() for p in written}
    left = []
    for rel, digest in sorted(before.items()):
        if rel in now:
            continue
        p = out / rel
        try:
            if p.is_symlink() or not p.is_file():
                if p.exists() or p.is_symlink():
                    left.append(rel)
                continue
            if hashlib.sha256(p.read_bytes()).hexdigest() != digest:
                left.append(rel)
                continue
            p.unlink()
        except OSError:
            left.append(rel)
    for sub in sorted({rel.split("/")[0] for rel in before if "/" in rel}):
        d = out / sub
        try:
            if d.is_dir() and not d.is_symlink() and not any(d.iterdir()):
                d.rmdir()
        except OSError:
            pass
    return left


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
