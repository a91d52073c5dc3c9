"""Build docs/validation.md from the JSON, CSV and PNG that the entries wrote.

    python -m validation.report [--src DIR] [--docs docs] [--preamble FILE]

``--src`` holds each entry's ``NAME.json``, ``NAME.csv`` and ``NAME.png`` (by
default the committed ``docs/figures/validation``; from another folder they are
copied there first, so the JSON stays beside its CSV). Writes one table row per
claim (claim, paper, ours with its statistical error, total error, verdict, the
command that reproduces it), the runs behind each entry, and each figure beside
the paper's caption with its parameters as a table.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
from pathlib import Path

from .common import K_SIGMA, REGISTRY
from . import entries  # noqa: F401
from .schema import read_json, read_record, read_table

DOCS_DATA = Path(__file__).resolve().parents[1] / "docs" / "figures" / "validation"


def fmt(v, e=None):
    """A number as the table prints it (4 significant digits; error with 2)."""
    if v is None:
        return "n/a"
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return str(v)
    s = f"{v:.4g}"
    if e is not None and isinstance(e, (int, float)):
        s += f" ± {e:.2g}"
    return s


def command(rec: dict) -> str:
    """How the entry's committed numbers are reproduced."""
    name, form = rec["entry"], rec["form"]
    if rec.get("regraded_from"):
        return (f"`python -m validation run {name} --form {form}`, then "
                f"`python -m validation.regrade {name} --form {form}`")
    return f"`python -m validation run {name} --form {form}`"


def claim_rows(rec: dict) -> list[str]:
    """The table rows of one entry's claims (a detail row under each claim that has one)."""
    rows = []
    cmd = command(rec)
    for c in rec["claims"]:
        tot = fmt(c.get("total_err")) if c.get("total_err") is not None else ""
        fit = c.get("fit") or {}
        # a rejected fit's error is scaled by sqrt(chi2/dof) (validation/common.py): say so
        scaled = f" (scaled ×{fit['scale']:.2f})" if fit.get("rejected") else ""
        rows.append(f"| {c['claim']} | {fmt(c['paper'])} | {fmt(c['ours'], c['ours_err'])}"
                    f"{scaled} | {tot} | **{c['verdict']}** | {cmd} |")
        if c.get("detail"):
            rows.append(f"| ↳ {c['detail']} | | | | | |")
    return rows


def _cell(v) -> str:
    if isinstance(v, float):
        return fmt(v)
    if isinstance(v, (list, tuple)):
        return ", ".join(_cell(x) for x in v)
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_cell(x)}" for k, x in v.items())
    return "" if v is None else str(v)


def parameter_tables(params: dict) -> str:
    """Parameters as markdown: scalars in one key/value table, lists of records as tables."""
    simple, tables = [], []
    for k, v in params.items():
        if isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            cols = list(dict.fromkeys(c for x in v for c in x))
            tables.append(f"*{k}*\n\n| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n"
                          + "\n".join("| " + " | ".join(_cell(x.get(c)) for c in cols) + " |"
                                      for x in v) + "\n")
        else:
            simple.append(f"| {k} | {_cell(v)} |")
    out = "| parameter | value |\n|---|---|\n" + "\n".join(simple) + "\n"
    return out + ("\n" + "\n".join(tables) if tables else "")


def wall_cell(csv: Path) -> str:
    """The largest fraction of a point's bands that touched the outer wall (free paths)."""
    if not csv.exists():
        return "-"
    t = read_table(csv)
    if "wall_fraction" not in t:
        return "not recorded"
    w = t["wall_fraction"].dropna()
    if w.empty:
        return "not recorded"
    n, total = len(w), len(t)
    return f"{w.max():.3f}" + ("" if n == total else f" ({n} of {total} points recorded)")


def records(src: Path) -> dict:
    """Every entry's record as the page shows it: its run record (points, bands, compute,
    version) from ``src/NAME.json``, its ``parameters`` and ``claims`` regraded from
    ``src/NAME.csv`` (``validation.regrade``), so the page follows the CSVs alone."""
    from .regrade import regrade

    out = {}
    for name in REGISTRY:
        js = Path(src) / f"{name}.json"
        if js.exists():
            old = read_record(js)
            rec = regrade(name, old["form"], src=Path(src), out=None)
            rec.pop("regraded_from", None)   # how the committed numbers were made: the JSON's
            if old.get("regraded_from"):
                rec["regraded_from"] = old["regraded_from"]
            out[name] = json.loads(json.dumps(rec, default=float))   # as the JSON holds it
    return out


def build(src: Path, docs: Path, recs: dict | None = None) -> str:
    recs = records(src) if recs is None else recs
    figs = docs / "figures" / "validation"
    figs.mkdir(parents=True, exist_ok=True)
    rows, sections, runs = [], [], []
    for name, e in REGISTRY.items():
        js = src / f"{name}.json"
        if not js.exists():
            continue
        if src.resolve() != figs.resolve():
            for ext in ("png", "csv", "json"):
                f = src / f"{name}.{ext}"
                if f.exists():
                    shutil.copy(f, figs / f"{name}.{ext}")
        rec = recs[name]
        rows += claim_rows(rec)
        how = "regraded from the committed CSV" if rec.get("regraded_from") else "run"
        runs.append(f"| {name} | {rec['form']} ({how}) | {rec['points']} | {rec.get('runs', rec['points'])} | "
                    f"{rec['bands_total']} | {rec['compute_s']:.0f} | "
                    f"{wall_cell(src / f'{name}.csv')} | {rec['version']} | {rec['root_seed']} |")
        sections.append(f"### {e.title}\n\n*Paper's caption:* {e.caption}\n\n"
                        f"![{name}](figures/validation/{name}.png)\n\n"
                        f"Data: [figures/validation/{name}.csv](figures/validation/{name}.csv), "
                        f"claims: [figures/validation/{name}.json](figures/validation/{name}.json)."
                        f"\n\n{parameter_tables(rec['parameters'])}")
    head = (f"Generated by `python -m validation.report` from the JSON beside each entry's CSV in "
            f"`docs/figures/validation/`. Every claim is graded by one rule: **reproduced** if our "
            f"number lies within {K_SIGMA:g} total errors of the paper's (for a one-sided claim: "
            f"more than {K_SIGMA:g} total errors on the claimed side), **contradicted** where "
            f"the data exclude it at more than {K_SIGMA:g} total errors (the row below gives the "
            "reason: the difference, its significance and what is known of its cause), "
            "**unresolved** where the data do not decide it (an effect within "
            f"{K_SIGMA:g} total errors of its threshold, an obvious alternative within its "
            "window, an unknown systematic, two sizes; the row below says which, and what would "
            "decide it), **not tested** where we have no number. The total error combines the statistical error (±) with the systematic "
            "errors measured for that claim, named in the row below it. A claim decided by a "
            "fit names the fit's chi2/dof and p in that row; where p < 0.05 the fit is rejected, "
            "its statistical error is scaled by sqrt(chi2/dof) (marked **scaled** in the table), "
            "and the claim is reproduced only if it is under both the scaled and the unscaled "
            "error: a rejected fit can take a verdict of reproduced away, never give one. "
            "`tests/integration/test_validation.py` recomputes every row from the committed CSVs.\n\n")
    table = ("| claim | paper | ours (± stat) | total error | verdict | reproduce with |\n"
             "|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")
    runtab = ("\n## Runs\n\n| entry | form | points | runs | bands | compute (s, summed over runs) "
              "| bands touching the outer wall (largest fraction at a point) | version | root seed "
              "|\n|---|---|---|---|---|---|---|---|---|\n" + "\n".join(runs) + "\n\nThe outer "
              "wall is the lattice's edge at R_max = R_s + margin (free paths); a band that "
              "reaches it may have been bent by it. The fraction is per point over the retained "
              "bands; `not recorded` marks tables written before the runs kept it.\n")
    return head + table + runtab + "\n## Figures\n\n" + "\n".join(sections)


_FIELD = re.compile(r"\{\{\s*(\w+)\s+((?:[^\s}\[]|\[[^\]]*\])+)\s*([^\s}]*)\s*\}\}")


def _lookup(rec, path: str):
    """``a.b[text].c`` in a claim record: dict keys, list indices, and ``[...]`` picks the
    one list element that matches: ``[text]`` a claim whose ``claim`` contains ``text``,
    ``[=text]`` one whose ``claim`` equals it, ``[key=value,...]`` a row whose keys have
    those values (numbers compared as numbers). ``csv`` is the entry's CSV as rows."""
    def row_is(c, key, val):
        v = c.get(key)
        try:
            return float(v) == float(val)
        except (TypeError, ValueError):
            return str(v) == val

    cur = rec
    for part in re.findall(r"[^.\[\]]+|\[[^\]]*\]", path):
        if part.startswith("["):
            want = part[1:-1]
            if want.startswith("="):
                hits = [c for c in cur if c.get("claim") == want[1:]]
            elif re.fullmatch(r"\w+=[^=,]+(,\w+=[^=,]+)*", want):
                conds = [c.split("=") for c in want.split(",")]
                hits = [c for c in cur if all(row_is(c, k, v) for k, v in conds)]
            else:
                hits = [c for c in cur if want in str(c.get("claim", ""))]
            if len(hits) != 1:
                raise KeyError(f"{path!r}: {len(hits)} claims match {want!r}")
            cur = hits[0]
        elif isinstance(cur, list):
            cur = cur[int(part)]
        else:
            cur = cur[part]
    return cur


def sources(src: Path, recs: dict | None = None) -> dict:
    """What the fields read: each entry's regraded record (``csv``: its CSV as rows),
    ``facts`` (validation/page_facts.py), ``rule`` (the grading rule's constants),
    ``calibration`` (docs/figures/accuracy/calibration.csv as ``rows``, and its JSON) and
    ``history`` (earlier states the page quotes, validation/history.py)."""
    from shearzone_graph.fits import P_REJECT
    from . import page_facts

    recs = records(src) if recs is None else recs
    out = {}
    for name, rec in recs.items():
        out[name] = dict(rec)
        if (Path(src) / f"{name}.csv").exists():   # the table as rows: csv[key=value,...].column
            out[name]["csv"] = read_table(Path(src) / f"{name}.csv").to_dict("records")
    out["facts"] = page_facts.facts(recs, Path(src))
    from .entries import CONFIDENCE

    out["rule"] = {"k_sigma": K_SIGMA, "p_reject": P_REJECT, "confidence": CONFIDENCE}
    acc = page_facts.ACCURACY
    out["calibration"] = dict(read_json(acc / "calibration.json"),
                              rows=read_table(acc / "calibration.csv").to_dict("records"))
    from . import history

    out["history"] = history.load(Path(src))   # earlier states the page quotes
    return out


def fill(text: str, src: Path, recs: dict | None = None) -> str:
    """Replace each ``{{SOURCE PATH FORMAT}}`` in ``text`` by that value of ``SOURCE``:
    an entry's record regraded from its CSV (``csv...``: the CSV's rows), ``facts``,
    ``rule``, ``calibration`` or ``history`` (see ``sources``).

    The preamble's numbers are written this way, so the page shows what the
    committed data give (``format`` as in ``format()``, e.g. ``.4f``; empty: as is).
    """
    cache = sources(Path(src), recs)

    def one(m):
        name, path, fmt = m.group(1), m.group(2), m.group(3)
        v = _lookup(cache[name], path)
        if v is None:
            return "n/a"
        return format(v, fmt)
    return _FIELD.sub(one, text)


def page(src: Path, docs: Path, preamble: Path | None) -> str:
    """The whole of docs/validation.md: title, preamble (its fields filled), tables, figures."""
    recs = records(Path(src))
    text = "# Validation against the paper\n\n"
    if preamble is not None and Path(preamble).exists():
        text += fill(Path(preamble).read_text(), Path(src), recs) + "\n"
    return text + build(Path(src), Path(docs), recs)


def _differences(a, b, path="") -> list[str]:
    """Where two JSON values differ (numbers to 1e-9 relative; NaN equals NaN)."""
    import math

    if isinstance(a, dict) and isinstance(b, dict):
        a, b = ({k: v for k, v in x.items() if v not in (None, {})} for x in (a, b))   # null: absent
        return [d for k in dict.fromkeys([*a, *b])
                for d in (_differences(a[k], b[k], f"{path}.{k}") if k in a and k in b
                          else [f"{path}.{k}: only in {'the JSON' if k in b else 'the regrade'}"])]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items regraded, {len(b)} in the JSON"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _differences(x, y, f"{path}[{i}]")]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        same = (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
        return [] if same else [f"{path}: {b!r} in the JSON, {a!r} from the CSV"]
    return [] if a == b else [f"{path}: {b!r} in the JSON, {a!r} from the CSV"]


def stale(src: Path, docs: Path, preamble: Path | None, committed: str) -> list[str]:
    """Why the committed files disagree with what the data give: an entry's JSON whose
    ``parameters`` or ``claims`` are not what its CSV regrades to, or a page (``committed``)
    that is not what ``page`` builds from ``src``. Empty when all agree."""
    problems = []
    recs = records(Path(src))
    for name, rec in recs.items():
        old = read_record(Path(src) / f"{name}.json")
        for key in ("parameters", "claims"):
            problems += [f"{name}.json {key}{d}" for d in _differences(rec[key], old.get(key))]
    if committed != page(Path(src), Path(docs), preamble):
        problems.append("docs/validation.md is not what `python -m validation.report` builds")
    return problems


def main(argv=None) -> int:
    """Run ``python -m validation.report ARGV`` (a damaged table: one line naming it, and 2)."""
    from shearzone_graph.cli.kit import guarded

    return guarded("python -m validation.report", lambda: _main(argv))


def _main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.report")
    p.add_argument("--src", default=str(DOCS_DATA))
    p.add_argument("--docs", default="docs")
    p.add_argument("--preamble", default="validation/preamble.md",
                   help="markdown file inserted after the title")
    a = p.parse_args(argv)
    text = page(Path(a.src), Path(a.docs), Path(a.preamble) if a.preamble else None)
    (Path(a.docs) / "validation.md").write_text(text)
    print(f"wrote {Path(a.docs) / 'validation.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
