"""Numbers of earlier states of the project that the validation page quotes.

``docs/figures/validation/history.json`` holds them, each with where it was committed
(``COMMIT:FILE``; in a JSON or CSV file at a ``path`` read as the page's fields read
records, in a text file as a number inside a quoted ``context``). The page reads them as
``{{history STATE.NAME FORMAT}}`` fields, and ``python -m validation.history --check``
(and a test, where the history is in the clone) compares each with git.
"""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS_DATA = ROOT / "docs" / "figures" / "validation"
FILE = "history.json"


def _path(src: Path) -> Path:
    return Path(src) / FILE


def read(src: Path = DOCS_DATA) -> dict:
    """The checked document ``src/history.json`` (``validation.schema.history_doc``):
    SchemaError, naming the file and the field, where it is not a history."""
    from .schema import history_doc, read_json

    p = _path(src)
    return history_doc(read_json(p), str(p))


def load(src: Path = DOCS_DATA) -> dict:
    """``{state: {name: value}}`` of ``src/history.json`` (empty if there is none)."""
    if not _path(src).exists():
        return {}
    doc = read(src)
    return {s: {k: v["value"] for k, v in st["values"].items()}
            for s, st in doc["states"].items()}


def _git_show(spec: str, root: Path) -> bytes | None:
    """The file ``COMMIT:FILE`` at that commit, or None where git or the commit is missing
    (``spec`` is checked first: neither part reaches git as an option)."""
    from .schema import git_show, parse_source

    return git_show(root, *parse_source(spec))


def _known_ref(spec: str, root: Path, where: str) -> None:
    """A source's commit that is not hex must be a ref git knows (in a git clone)."""
    from .schema import SchemaError, is_hex, parse_source, resolve

    commit = parse_source(spec)[0]
    if not is_hex(commit) and resolve(root, commit) is None and resolve(root, "HEAD"):
        raise SchemaError(f"{where}: source {spec!r}: {commit!r} is neither a hex commit nor "
                          "a ref that git knows here")


def _numbers(text: str) -> list[float]:
    return [float(t) for t in re.findall(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?![\w.])", text)]


def _same(a, b) -> bool:
    return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)


def sources(src: Path = DOCS_DATA) -> list[str]:
    """Every ``COMMIT:FILE`` the history quotes."""
    doc = read(src)
    return sorted({v.get("source", st["source"]) for st in doc["states"].values()
                   for v in st["values"].values()})


def check(src: Path = DOCS_DATA, root: Path = ROOT) -> tuple[list[str], list[str]]:
    """(problems, sources not in this clone): a value that is not what its source holds,
    or a context that is not in it."""
    import pandas as pd

    from .report import _lookup

    doc = read(src)
    problems, missing, cache = [], [], {}
    for sname, st in doc["states"].items():
        for name, v in st["values"].items():
            spec = v.get("source", st["source"])
            if spec not in cache:
                cache[spec] = _git_show(spec, root)
                _known_ref(spec, root, f"{_path(src)}: states.{sname}")
            data = cache[spec]
            where = f"{sname}.{name} ({spec})"
            if data is None:
                missing.append(spec)
                continue
            try:
                text = data.decode("utf-8")
            except UnicodeDecodeError:
                problems.append(f"{where}: the file is not UTF-8 text there")
                continue
            if "path" in v:
                try:
                    if spec.endswith(".csv"):
                        rec = {"csv": pd.read_csv(io.StringIO(text)).to_dict("records")}
                    else:
                        rec = json.loads(text)
                except (ValueError, pd.errors.ParserError) as exc:
                    problems.append(f"{where}: not {'CSV' if spec.endswith('.csv') else 'JSON'}"
                                    f" there: {str(exc).splitlines()[0] if str(exc) else exc}")
                    continue
                try:
                    got = _lookup(rec, v["path"])
                except (KeyError, IndexError, TypeError) as exc:
                    problems.append(f"{where}: {v['path']} not found: {exc}")
                    continue
                if not _same(got, v["value"]):
                    problems.append(f"{where}: {v['path']} is {got!r} there, {v['value']!r} here")
            else:
                ctx = v["context"]
                if ctx not in text:
                    problems.append(f"{where}: context {ctx!r} is not in the file")
                elif not any(_same(n, v["value"]) for n in _numbers(ctx)):
                    problems.append(f"{where}: {v['value']!r} is not a number of {ctx!r}")
    return problems, sorted(set(missing))


def main(argv=None) -> int:
    """``python -m validation.history ARGV``: 0, or 1 where a value differs from git (a
    missing or unreadable history: one line and 2)."""
    from shearzone_graph.cli.kit import InputError, Parser, guarded

    prog = "python -m validation.history"
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("--src", default=str(DOCS_DATA))
    p.add_argument("--check", action="store_true", help="compare every value with git")

    def work() -> int:
        try:
            a = p.parse_args(argv)
        except SystemExit as exc:  # --help, or a usage error (one line, status 2)
            return int(exc.code or 0)
        path = _path(Path(a.src))
        if not path.is_file():
            raise InputError(f"--src {a.src!r}: cannot read {path.name}: "
                             + ("it is not a file" if path.exists() else "no such file"))
        read(Path(a.src))   # one line naming the file and the field, before any git
        if not a.check:
            for state, vals in load(Path(a.src)).items():
                for name, val in vals.items():
                    print(f"{state}.{name} = {val!r}")
            return 0
        problems, missing = check(Path(a.src))
        for m in missing:
            print(f"not in this clone: {m}")
        for q in problems:
            print(q)
        print("history: " + ("ok" if not problems else f"{len(problems)} values differ")
              + (f" ({len(missing)} sources not checked)" if missing else ""))
        return 1 if problems else 0

    return guarded(prog, work)


if __name__ == "__main__":
    raise SystemExit(main())
