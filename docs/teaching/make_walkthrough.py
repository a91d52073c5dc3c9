"""Teaching walk-through: run the notebook ``walkthrough.py``, write its pictures and its page.

    python docs/teaching/make_walkthrough.py                 # PNGs in docs/teaching/, page docs/teaching.md
    python docs/teaching/make_walkthrough.py --out /tmp/wt   # PNGs and teaching.md in /tmp/wt
    python docs/teaching/make_walkthrough.py --ipynb nb.ipynb   # also the executed notebook

The walk-through has one source, ``docs/teaching/walkthrough.py``: a Jupyter notebook in
jupytext's percent format (``# %%`` code cells, ``# %% [markdown]`` prose cells). This script
reads it with jupytext, injects ``OUT = --out`` after its ``parameters`` cell (as papermill
does: :func:`inject`; tests/integration/test_walkthrough.py injects other parameters), runs it with nbclient in an
IPython kernel of this interpreter (started from ``sys.executable``, whatever kernels are
installed elsewhere) in the notebook's own folder, with the package's DeprecationWarnings as
errors (the page teaches the public API), and writes the page from the run:

* a markdown cell is prose, its relative links rewritten from the notebook's folder to docs/;
* a code cell is a ```python block, followed by what it printed (a ```text block), the markdown
  it displayed (as is) and the pictures it saved (linked PNGs: ``walkthrough_figures`` displays
  each saved file with its name and text alternative in the output's metadata).

Standard error (a library's first-run notice, say) is not part of the page. A cell that raises
stops the run with the cell and its traceback. It takes a few seconds and needs no display.
"""

from __future__ import annotations

import argparse
import copy
import os
import posixpath
import re
import sys
import time
import uuid
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
DOCS = ROOT / "docs"
SOURCE = HERE / "walkthrough.py"
PAGE = DOCS / "teaching.md"

#: Set before the notebook's first cell, and not part of the page.
PRELUDE = ('import warnings\n'
           'warnings.filterwarnings("error", message="shearzone_graph", category=DeprecationWarning)')
BANNER = ("<!-- generated from docs/teaching/walkthrough.py by docs/teaching/make_walkthrough.py; "
          "do not edit by hand -->")


def read_notebook(source: Path = SOURCE):
    """The notebook of the percent-format ``source`` (nbformat v4, no outputs)."""
    import jupytext

    return jupytext.read(source, fmt="py:percent")


def _kernel_manager_class():
    """A kernel manager whose kernel is ipykernel on this interpreter, not a kernelspec found on
    the machine (a ``python3`` spec may name another Python, or none); on Linux it talks to the
    kernel over Unix sockets in Jupyter's private runtime folder rather than over local TCP
    (where their path is short enough)."""
    from ipykernel.kernelspec import RESOURCES, get_kernel_dict
    from jupyter_client.kernelspec import KernelSpec
    from jupyter_client.manager import AsyncKernelManager
    from jupyter_core.paths import jupyter_runtime_dir

    class ThisInterpreter(AsyncKernelManager):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            # the sockets in the runtime folder, by absolute path (the kernel runs in the
            # notebook's folder), removed at shutdown; a Unix socket's path has at most 107 bytes
            ipc = os.path.join(jupyter_runtime_dir(), f"kernel-{uuid.uuid4().hex[:12]}-ipc")
            if sys.platform.startswith("linux") and len(os.fsencode(ipc)) < 100:
                os.makedirs(os.path.dirname(ipc), mode=0o700, exist_ok=True)
                self.transport = "ipc"
                self.ip = ipc

        @property
        def kernel_spec(self):
            return KernelSpec(resource_dir=RESOURCES, **get_kernel_dict())

    return ThisInterpreter


def inject(nb, **parameters):
    """A copy of ``nb`` with a cell setting ``parameters`` right after its ``parameters`` cell,
    tagged ``injected-parameters``: what papermill does, so the notebook runs with them."""
    import nbformat

    run = copy.deepcopy(nb)
    where = [i for i, c in enumerate(run.cells)
             if "parameters" in c.get("metadata", {}).get("tags", ())]
    if len(where) != 1:
        raise ValueError(f"{SOURCE.name}: expected one cell tagged 'parameters', found {len(where)}")
    known = _parameter_names(run.cells[where[0]].source)
    unknown = sorted(set(parameters) - known)
    if unknown:
        raise ValueError(f"{SOURCE.name}: no parameter {', '.join(unknown)} "
                         f"(the parameters cell sets {', '.join(sorted(known))})")
    cell = nbformat.v4.new_code_cell("# Injected parameters\n" + "".join(
        f"{k} = {v!r}\n" for k, v in parameters.items()))
    cell.metadata["tags"] = ["injected-parameters"]
    run.cells.insert(where[0] + 1, cell)
    return run


def _parameter_names(source: str) -> set[str]:
    import ast

    return {t.id for node in ast.parse(source).body if isinstance(node, ast.Assign)
            for t in node.targets if isinstance(t, ast.Name)}


def execute(nb, out: Path | None, timeout: int = 600, parameters: dict | None = None):
    """Run a copy of ``nb`` with its pictures written to ``out`` and its parameters cell
    overridden by ``parameters``; return the executed copy.

    The copy has the same cells as ``nb`` and, after its parameters cell, the injected one
    (:func:`inject`; none when there is nothing to inject); the prelude is removed after the
    run. A cell that raises raises ``nbclient.exceptions.CellExecutionError`` naming it.
    """
    import nbformat
    from nbclient import NotebookClient

    parameters = dict(parameters or {})
    if out is not None:
        parameters["OUT"] = str(Path(out).resolve())
    run = inject(nb, **parameters) if parameters else copy.deepcopy(nb)
    run.cells.insert(0, nbformat.v4.new_code_cell(PRELUDE))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
    client = NotebookClient(run, kernel_manager_class=_kernel_manager_class(), timeout=timeout,
                            startup_timeout=120,
                            extra_arguments=["--HistoryManager.enabled=False"],
                            resources={"metadata": {"path": str(HERE)}})
    client.execute(env=env)
    run.cells.pop(0)
    return run


_LINK = re.compile(r"(\]\()([^)\s#]+)((?:#[^)\s]*)?\))")


def _relink(text: str) -> str:
    """Relative links of a markdown cell, written for the notebook's folder, made for docs/."""
    def fix(m):
        target = m.group(2)
        if re.match(r"[a-z][a-z0-9+.-]*:", target) or target.startswith("/"):
            return m.group(0)
        rel = posixpath.normpath(posixpath.join(HERE.relative_to(DOCS).as_posix(), target))
        return m.group(1) + rel + m.group(3)
    return _LINK.sub(fix, text)


def _fence(kind: str, text: str) -> str:
    return f"```{kind}\n{text.rstrip()}\n```"


def _outputs(outputs, png_dir: str) -> list[str]:
    """The page's blocks for one code cell's outputs, in order. What the cell printed is one
    ```text block between its displays, however the kernel cut it into messages (that depends
    on timing); standard error is left out."""
    blocks, text = [], []
    for o in outputs:
        kind = o["output_type"]
        if kind == "error":
            raise RuntimeError(f"cell failed: {o['ename']}: {o['evalue']}")
        if kind == "stream":
            if o["name"] == "stdout":
                text.append(o["text"])
            continue
        if text:
            blocks.append(_fence("text", "".join(text)))
            text = []
        data = o.get("data", {})
        meta = o.get("metadata", {}).get("image/png", {})
        if "image/png" in data and "filename" in meta:
            link = meta["filename"] if png_dir == "." else posixpath.join(png_dir, meta["filename"])
            blocks.append(f"![{meta.get('alt', '')}]({link})")
        elif "text/markdown" in data:
            blocks.append(data["text/markdown"].strip())
        elif "text/plain" in data:
            blocks.append(_fence("text", data["text/plain"]))
    if text:
        blocks.append(_fence("text", "".join(text)))
    return blocks


def render(nb, png_dir: str) -> str:
    """The markdown page of an executed notebook; pictures linked as ``png_dir/NAME``."""
    blocks = []
    for cell in nb.cells:
        if "injected-parameters" in cell.get("metadata", {}).get("tags", ()):
            continue
        if cell.cell_type == "markdown":
            blocks.append(_relink(cell.source.strip()))
        elif cell.cell_type == "code":
            blocks.append(_fence("python", cell.source))
            blocks += _outputs(cell.get("outputs", []), png_dir)
    title, _, rest = blocks[0].partition("\n")
    blocks[0] = f"{title}\n\n{BANNER}\n{rest}"
    return "\n\n".join(blocks) + "\n"


def pictures(nb) -> list[str]:
    """The PNG names the executed notebook saved and showed, in order."""
    return [o["metadata"]["image/png"]["filename"] for c in nb.cells if c.cell_type == "code"
            for o in c.get("outputs", []) if "filename" in o.get("metadata", {}).get("image/png", {})]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(HERE), help="folder for the PNGs (default docs/teaching)")
    p.add_argument("--md", default=None,
                   help="path of the page (default docs/teaching.md when --out is the default, "
                        "else OUT/teaching.md)")
    p.add_argument("--ipynb", default=None,
                   help="also write the executed notebook (with its outputs) to this path")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    out = Path(args.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    md = Path(args.md) if args.md else (PAGE if out == HERE else out / "teaching.md")

    nb = execute(read_notebook(), out)
    md.write_text(render(nb, Path(os.path.relpath(out, md.resolve().parent)).as_posix()))
    if args.ipynb:
        import nbformat

        nbformat.write(nb, args.ipynb)
    print(f"wrote {len(pictures(nb))} PNGs to {out} and {md} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
