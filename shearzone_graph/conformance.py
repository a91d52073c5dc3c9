"""A conformance corpus for engines written outside Python, and its runner.

``shearzone conformance export DIR`` writes cases: each is a folder holding

* ``scene.json``: the scene (``Scene.to_dict()``), with ``format`` and ``version``;
* ``strength.npy`` and ``strength.txt``: the field ``u[r, h]``; the text form
  is a first line ``n_r n_h`` and then one line per ``r`` with ``n_h`` values
  written with 17 significant digits (exact round trip);
* ``expected.json``: the oracle's answer: ``cost`` (decimal, 17 digits) and
  ``cost_hex`` (``float.hex``), ``sites`` (the canonical band, source first),
  ``tied_ends``, ``kind`` and ``end``.

``corpus.json`` lists the cases with the format number and the package version, and
(``files``) the SHA-256 of every case file, which ``check`` verifies.

``shearzone conformance check DIR --engine NAME`` runs an installed engine on every case
in one worker process (:mod:`._conformance_worker`); ``--command "CMD"`` runs ``CMD CASE_DIR`` for each
case (the case folder is appended as the last argument) and reads the band
from the program's standard output: a line ``cost VALUE`` and then one line
``r h`` per site, source first. A case passes when the program exits 0, its
output is UTF-8, the sites are the expected sites exactly and the cost agrees
within a relative ``1e-12`` (bit equality is reported too). Every file of the
corpus is checked before the first case runs (``_conformance_corpus``: a
damaged corpus raises :class:`CorpusError`), and each run is bounded in time
and output, its process group killed when it is over (``_conformance_engine``).
docs/conformance.md describes the protocol and the rule the bands follow.
"""

from __future__ import annotations

import json
import logging
import math
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._conformance_corpus import (CASE_FILES, FORMAT, Case, CorpusError, read_corpus,
                                 sha256_file)
from ._conformance_engine import read_band_output, run_engine
from ._conformance_worker import UNSUPPORTED
from ._version import __version__
from .engines import minimal_band
from .scene import Scene
from .strength import strength_field

__all__ = ["FORMAT", "export_corpus", "check_corpus", "corpus_cases", "CaseResult",
           "CorpusError", "read_band_output"]

log = logging.getLogger("shearzone_graph.conformance")
_VARIANTS = [dict(paths=p, cost_rule=c, stencil=s) for p in ("free", "directed")
             for c in ("midpoint", "arrival") for s in (8, 16)]


def _vname(v: dict) -> str:
    return f"{v['paths']}-{v['cost_rule']}-{v['stencil']}"


def corpus_cases(quick: bool = False, rng=2007):
    """``(name, scene, strength)`` of every case of the corpus.

    Every variant, with: random fields at alpha 0, 0.5 and 1 from tiny sizes up
    (R_s = 600 in the full corpus), the sizes engines run at (the default scene's
    R_s = 60, H = 30 and R_s = 150, alpha 0.5, in the quick corpus too), H = 1, an
    all-zero field, equal strengths, a zero row, fields scaled by 2**900 and
    2**-900, and subnormal strengths.
    """
    rng = np.random.default_rng(rng)
    sizes = [(3, 2), (12, 8), (30, 15)] + ([] if quick else [(90, 45), (300, 150)])
    for v in _VARIANTS:
        vn = _vname(v)
        for R_s, H in sizes:
            for alpha in (0.0, 0.5, 1.0):
                s = Scene(split_radius=R_s, fill_height=H, disorder=alpha, **v)
                yield f"{vn}-R{R_s}-H{H}-a{alpha:g}", s, strength_field(s, rng)
        for R_s, H in ((60, 30), (150, 75)):
            s = Scene(split_radius=R_s, fill_height=H, disorder=0.5, **v)
            yield f"{vn}-R{R_s}-H{H}-a0.5", s, strength_field(s, rng)
        s = Scene(split_radius=8, fill_height=1, disorder=0.5, **v)
        yield f"{vn}-H1", s, strength_field(s, rng)
        s = Scene(split_radius=6, fill_height=4, disorder=0.5, **v)
        u = strength_field(s, rng)
        yield f"{vn}-zeros", s, np.zeros(s.shape)
        yield f"{vn}-equal", s, np.where(s.target_mask(), 0.0, 1.0)
        z = u.copy()
        z[:, 1] = 0.0
        yield f"{vn}-zero-row", s, z
        yield f"{vn}-scale-up", s, u * 2.0 ** 900
        yield f"{vn}-scale-down", s, u * 2.0 ** -900
        yield f"{vn}-subnormal", s, u * 2.0 ** -1070
        ints = np.round(2 * u / max(u.max(), 1.0))
        yield f"{vn}-integer-ties", s, ints
    if not quick:
        for paths in ("free", "directed"):
            s = Scene(split_radius=600, fill_height=300, disorder=0.5, paths=paths)
            yield f"{paths}-midpoint-8-R600-H300-a0.5", s, strength_field(s, rng)


def _text(u: np.ndarray) -> str:
    lines = [f"{u.shape[0]} {u.shape[1]}"]
    lines += [" ".join(f"{x:.17g}" for x in row) for row in u]
    return "\n".join(lines) + "\n"


def _progress_bar(total: int, progress):
    """A tqdm bar over ``total`` cases on stderr (``progress`` None: only on a terminal)."""
    if progress is None:
        progress = sys.stderr.isatty()
    if not progress:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="cases", unit="case", leave=False)


def export_corpus(folder, quick: bool = False, progress=None) -> int:
    """Write the corpus into ``folder`` (created); returns the number of cases."""
    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    index, files = [], {}
    cases = list(corpus_cases(quick=quick))
    bar = _progress_bar(len(cases), progress)
    for name, scene, u in cases:
        band = minimal_band(scene, u, "scipy")
        d = root / name
        d.mkdir(exist_ok=True)
        meta = {"format": FORMAT, "version": __version__}
        (d / "scene.json").write_text(json.dumps({**meta, "scene": scene.to_dict()}, indent=1))
        np.save(d / "strength.npy", u)
        (d / "strength.txt").write_text(_text(u))
        expected = {**meta, "cost": f"{band.cost:.17g}", "cost_hex": float(band.cost).hex(),
                    "sites": band.sites.tolist(), "tied_ends": [list(t) for t in band.tied_ends],
                    "kind": band.kind, "end": list(band.end)}
        (d / "expected.json").write_text(json.dumps(expected))
        index.append(name)
        files.update({f"{name}/{f}": sha256_file(d / f) for f in CASE_FILES})
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    (root / "corpus.json").write_text(json.dumps(
        {"format": FORMAT, "version": __version__, "cases": index, "files": files}, indent=1))
    return len(index)


@dataclass
class CaseResult:
    """One case of :func:`check_corpus`: ``ok``, and ``message`` saying what differed."""

    name: str
    ok: bool
    message: str = ""
    exact_cost: bool = False
    #: an installed engine declares it does not serve the case's variant (``--engine``)
    skipped: bool = False


def _first_difference(want: list, got: list) -> str:
    for i, (a, b) in enumerate(zip(want, got)):
        if a != b:
            return f"site {i}: expected {tuple(a)}, got {tuple(b)}"
    return f"expected {len(want)} sites, got {len(got)}"


def _output_bound(scene: Scene) -> int:
    """Bytes of output a band of ``scene`` can need: a site at most once, 64 bytes a line."""
    return 4096 + 64 * scene.n_sites


def check_corpus(folder, command: str | None = None, timeout: float = 600.0,
                 rtol: float = 1e-12, progress=None, report=None,
                 engine: str | None = None) -> list:
    """Run ``command CASE_DIR`` on every case of the corpus in ``folder``; a list of CaseResult.

    With ``engine`` (a registered name) instead of ``command``: that engine answers
    every case in one worker process (:mod:`._conformance_worker`), with the same
    per-case timeout, output bound and isolation.

    Every file of the corpus is read and checked first: a damaged corpus raises
    :class:`CorpusError` (naming the file and the case) before any engine runs.
    A corpus written by another version of the package is run, with a warning
    (logged).

    ``progress``: a bar over the cases on stderr (None: only on a terminal).
    ``report``: called with each :class:`CaseResult` as soon as its case is done.
    """
    corpus = read_corpus(folder)
    others = sorted(corpus.versions() - {__version__})
    if others:
        log.warning("%s: written by version %s of the package, this is %s; the expected "
                    "bands are that version's (export the corpus again to compare with this "
                    "one's)", Path(folder) / "corpus.json", ", ".join(others), __version__)
    if (command is None) == (engine is None):
        raise ValueError("give a command or an engine (one of them)")
    worker = None
    if engine is not None:
        from ._conformance_worker import EngineWorker

        worker = EngineWorker(engine)
        runner = worker.run
    else:
        argv = shlex.split(command)
        if not argv:
            raise ValueError("command is empty")

        def runner(folder, timeout, bound):
            return run_engine(argv, folder, timeout, bound)
    out = []
    bar = _progress_bar(len(corpus.cases), progress)
    try:
        for case in corpus.cases:
            result = _check_case(case, runner, timeout, rtol)
            out.append(result)
            if report is not None:
                if bar is None:
                    report(result)
                else:
                    with bar.external_write_mode():
                        report(result)
            if bar is not None:
                bar.update()
    finally:
        if bar is not None:
            bar.close()
        if worker is not None:
            worker.close()
    return out


def _check_case(case: Case, runner, timeout: float, rtol: float) -> CaseResult:
    """One case of :func:`check_corpus`: run the engine, compare its band and cost."""
    name = case.name
    run = runner(case.folder, timeout, _output_bound(case.scene))
    failure = run.failure()
    if failure.startswith(UNSUPPORTED):
        return CaseResult(name, True, failure, skipped=True)
    if failure:
        return CaseResult(name, False, failure)
    try:
        text = run.stdout.decode("utf-8")
    except UnicodeDecodeError as exc:
        return CaseResult(name, False, f"output is not UTF-8 (byte {run.stdout[exc.start]:#04x} "
                                       f"at offset {exc.start})")
    try:
        cost, sites = read_band_output(text)
    except ValueError as exc:
        return CaseResult(name, False, f"unreadable output: {exc}")
    if sites != case.sites:
        tie = (" (tied ends " + ", ".join(map(str, map(tuple, case.tied_ends))) + ")"
               if len(case.tied_ends) > 1 else "")
        return CaseResult(name, False, _first_difference(case.sites, sites) + tie)
    want = case.cost
    if not math.isfinite(cost):
        return CaseResult(name, False, f"cost {cost!r} is not finite, expected {want!r}")
    scale = max(abs(want), np.finfo(float).tiny)
    rel = abs(cost - want) / scale
    if rel > rtol:
        return CaseResult(name, False, f"cost {cost!r}, expected {want!r}: relative difference "
                                       f"{rel:.1e}, more than {rtol:g}")
    return CaseResult(name, True, "", exact_cost=cost == want)


# --- the command line (``shearzone conformance``) -----------------------------------------
def add_arguments(parser) -> None:
    """Add the ``export`` and ``check`` subcommands to ``parser`` (an argparse parser)."""
    sub = parser.add_subparsers(dest="conformance_command", metavar="ACTION", required=True)
    e = sub.add_parser("export", help="write the corpus of cases")
    e.add_argument("folder", help="folder to write (created)")
    e.add_argument("--quick", action="store_true",
                   help="no R_s = 90, 300, 600 cases (R_s = 60 and 150 stay)")
    c = sub.add_parser("check", help="run an external engine on every case")
    c.add_argument("folder", help="a folder written by 'conformance export'")
    how = c.add_mutually_exclusive_group(required=True)
    how.add_argument("--command",
                     help="the engine's command; the case folder is appended as its last "
                          "argument")
    how.add_argument("--engine", metavar="NAME",
                     help="an installed engine (a package engine or a plugin), run in one "
                          "worker process for all cases")
    c.add_argument("--timeout", type=float, default=600.0, help="seconds per case (default 600)")


def run(args) -> int:
    """Run the subcommand parsed by :func:`add_arguments`; the exit status."""
    if args.conformance_command == "export":
        n = export_corpus(args.folder, quick=args.quick)
        print(f"wrote {n} cases to {args.folder}")
        return 0
    if not (args.timeout > 0):
        raise ValueError(f"--timeout must be > 0, got {args.timeout!r}")
    verbosity = getattr(args, "verbosity", 0)

    def report(r: CaseResult) -> None:   # each case as it is done; -q: the failures only
        if verbosity >= 0 or not r.ok:
            word = "skip" if r.skipped else "pass" if r.ok else "FAIL"
            print(f"{word}  {r.name}" + (f"  {r.message}" if r.message else ""), flush=True)

    results = check_corpus(args.folder, getattr(args, "command", None), timeout=args.timeout,
                           progress=None if verbosity >= 0 else False, report=report,
                           engine=getattr(args, "engine", None))
    bad = sum(not r.ok for r in results)
    if verbosity >= 0:
        exact = sum(r.exact_cost for r in results)
        skipped = sum(r.skipped for r in results)
        served = len(results) - skipped
        print(f"{served - bad} of {served} cases pass ({exact} with the cost bit for bit)"
              + (f"; {skipped} skipped: variants the engine does not serve" if skipped else ""))
    return 1 if bad else 0
