"""Run the shell examples of docs/cli.md and README.md and paste what they print.

Every ```text block whose first line starts with ``$ `` is an example: each
``$ COMMAND`` line is run (in a scratch folder, blocks in page order, sharing
that folder, so a sweep's store is there for the export that follows), and
the lines below it, up to the next ``$``, are what it printed (stdout and
stderr, as a terminal shows them; progress bars are off, since the output is
not a terminal).

Commands: ``shearzone ARGS`` (run in this process through
``shearzone_graph.cli.main``), ``python ARGS`` (a subprocess of this
interpreter) and ``cat FILE``. The input files the examples name are made
first: the ```toml blocks of docs/cli.md whose first line is
``# NAME.toml: ...``, and the fixtures in :data:`FIXTURES`.

    python docs/make_cli.py            # rewrite the outputs in the pages
    python docs/make_cli.py --check    # exit 1 if a page's output differs

Timings (``3.4 s``, ``880 bands/s``) differ from machine to machine and are not
compared. A number printed in full (10 significant digits or more) is compared to the
precision that docs/reproducibility.md promises across CPUs
(``shearzone_graph.reproducibility.printout_difference``); every other character is compared
exactly. tests/integration/test_cli.py runs the same check, one test per block.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import re
import shlex
import sqlite3
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("docs/cli.md", "README.md")

#: Files the examples expect beside them: name -> text (None: made by :func:`_make_fixtures`).
FIXTURES = {"a_file": "a file, not a folder\n", "broken.toml": "[scene\n",
            "other.sqlite": None}

_BLOCK = re.compile(r"^(?P<indent> *)```text\n(?P<body>.*?)^(?P=indent)```[ \t]*$", re.M | re.S)
_TOML = re.compile(r"^```toml\n# (?P<name>[\w.-]+\.toml):.*?\n(?P<body>.*?)^```", re.M | re.S)
#: What differs between machines: wall times and rates.
_TIMING = re.compile(r"\b\d+(?:\.\d+)? (?=(?:bands/s|s)\b)")


@dataclass
class Example:
    """One ``$`` command of a page, with the output pasted below it."""

    page: str
    line: int          # line number of the command in the page
    command: str
    output: str


@dataclass
class Block:
    """A ```text block of examples: its span in the page and its commands."""

    page: str
    start: int         # character offsets of the body
    end: int
    indent: str
    examples: list

    @property
    def name(self) -> str:
        return f"{self.page}:{self.examples[0].line}"


def blocks(page: str, text: str | None = None) -> list[Block]:
    """The example blocks of ``page`` (a path relative to the repository)."""
    text = (ROOT / page).read_text() if text is None else text
    out = []
    for m in _BLOCK.finditer(text):
        indent = m.group("indent")
        lines = [ln[len(indent):] for ln in m.group("body").splitlines()]
        if not lines or not lines[0].startswith("$ "):
            continue
        first = text.count("\n", 0, m.start("body")) + 1
        examples = []
        for i, ln in enumerate(lines):
            if ln.startswith("$ "):
                examples.append(Example(page, first + i, ln[2:], ""))
            else:
                examples[-1].output += ln + "\n"
        out.append(Block(page, m.start("body"), m.end("body"), indent, examples))
    return out


def all_blocks() -> list[Block]:
    return [b for page in PAGES for b in blocks(page)]


def _make_fixtures(where: Path) -> None:
    for name, content in FIXTURES.items():
        if content is not None:
            (where / name).write_text(content)
    con = sqlite3.connect(where / "other.sqlite")   # another program's database
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    for m in _TOML.finditer((ROOT / "docs" / "cli.md").read_text()):
        (where / m.group("name")).write_text(f"# {m.group('name')}\n{m.group('body')}")


def _shearzone(args: list[str]) -> str:
    from shearzone_graph.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        main(args)
    import logging

    logging.getLogger().handlers.clear()   # main() logs to the buffer that is now gone
    return buf.getvalue()


def run_command(command: str, where: Path) -> str:
    """What ``command`` prints when typed in the folder ``where``."""
    argv = shlex.split(command)
    old = Path.cwd()
    os.chdir(where)
    try:
        if argv[0] == "shearzone":
            return _shearzone(argv[1:])
        if argv[0] == "python":
            env = {**os.environ, "PYTHONPATH": str(ROOT)}
            proc = subprocess.run([sys.executable, *argv[1:]], capture_output=True, text=True,
                                  env=env, timeout=300)
            return proc.stdout + proc.stderr
        if argv[0] == "cat" and len(argv) == 2:
            return Path(argv[1]).read_text()
        raise ValueError(f"cannot run {command!r}: only shearzone, python and cat")
    finally:
        os.chdir(old)


class Session:
    """A scratch folder in which the blocks run in page order, each at most once."""

    def __init__(self, where: Path):
        self.where = Path(where)
        _make_fixtures(self.where)
        self.order = all_blocks()
        self.done: dict[str, list[str]] = {}
        self.memo: dict[str, str] = {}

    def run(self, command: str) -> str:
        # the same `shearzone run` (README and cli.md show the default run) runs once
        argv = shlex.split(command)
        once = argv[:2] == ["shearzone", "run"] and "--checkpoint" not in argv
        if once and command in self.memo:
            return self.memo[command]
        out = run_command(command, self.where)
        if once:
            self.memo[command] = out
        return out

    def outputs(self, name: str) -> list[str]:
        """What the commands of block ``name`` print (the blocks before it run first)."""
        for b in self.order:
            if b.name not in self.done:
                self.done[b.name] = [self.run(e.command) for e in b.examples]
            if b.name == name:
                return self.done[name]
        raise KeyError(name)


def masked(text: str) -> str:
    """``text`` with its timings replaced by ``#``."""
    return _TIMING.sub("# ", text)


def difference(got: str, pasted: str) -> str | None:
    """``None`` if the output ``got`` is what is ``pasted``, timings aside and full-precision
    numbers to the cross-CPU contract; else the first difference."""
    from shearzone_graph.reproducibility import printout_difference

    return printout_difference(masked(got), masked(pasted))


def _rewrite(page: str, got: dict) -> str:
    """The page with the outputs ``got``; an output that agrees with the pasted one (timings
    aside, full-precision numbers to the contract) is kept as pasted (a rerun on a busy
    machine or another CPU does not churn the page)."""
    text = (ROOT / page).read_text()
    for b in reversed(blocks(page, text)):
        body = "".join(f"$ {e.command}\n" + (e.output if difference(out, e.output) is None else out)
                       for e, out in zip(b.examples, got[b.name]))
        body = "".join(b.indent + ln + "\n" if ln else "\n" for ln in body.splitlines())
        text = text[:b.start] + body + text[b.end:]
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="compare instead of rewriting; exit 1 on a difference")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        s = Session(Path(tmp))
        got = {b.name: s.outputs(b.name) for b in s.order}
    bad = 0
    for page in PAGES:
        for b in blocks(page):
            for e, out in zip(b.examples, got[b.name]):
                if difference(out, e.output) is not None:
                    bad += 1
                    print(f"{page}:{e.line}: $ {e.command}\n  pasted:\n{e.output}  now:\n{out}")
        if not a.check:
            (ROOT / page).write_text(_rewrite(page, got))
    if a.check:
        return 1 if bad else 0
    print(f"updated {bad} outputs in {', '.join(PAGES)}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
