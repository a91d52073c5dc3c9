"""The public face: numpydoc docstrings, type hints, module boundaries and lint.

The checks run on every name in ``shearzone_graph.__all__`` and
``shearzone_graph.testing.__all__`` and on their public methods; the numpydoc
checks are those of ``[tool.numpydoc_validation]`` in pyproject.toml.
"""

from __future__ import annotations

import ast
import inspect
import re
import shutil
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path

import pytest

import shearzone_graph
import shearzone_graph.testing

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "shearzone_graph"


def _public_objects():
    """``(qualified name, object)`` of every public name and public method."""
    out = []
    for mod in (shearzone_graph, shearzone_graph.testing):
        for name in mod.__all__:
            if name == "__version__":
                continue
            obj = getattr(mod, name)
            out.append((f"{obj.__module__}.{obj.__qualname__}", obj))
            if inspect.isclass(obj):
                for attr, v in vars(obj).items():
                    if attr.startswith("_"):
                        continue
                    if inspect.isfunction(v) or isinstance(v, (property, classmethod,
                                                                  staticmethod)):
                        out.append((f"{obj.__module__}.{obj.__qualname__}.{attr}", v))
    return out


PUBLIC = _public_objects()


def _numpydoc_checks() -> tuple[set, set]:
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["numpydoc_validation"]
    checks = cfg["checks"]
    assert checks[0] == "all", "the check list is 'all' followed by the exclusions"
    return set(), set(checks[1:])


def _api_page() -> dict:
    """docs/api.md read back: ``{section title: [(name, linked source file), ...]}``."""
    sections, title = {}, None
    for line in (ROOT / "docs" / "api.md").read_text().splitlines():
        if line.startswith("## "):
            title = line[3:].strip()
            sections[title] = []
        m = re.match(r"\| \[`([^`]+)`\]\(\.\./shearzone_graph/([^)]+)\) \|", line)
        if m:
            assert title is not None, line
            sections[title].append(m.groups())
    return sections


def _source_file(obj) -> str:
    return obj.__module__.removeprefix("shearzone_graph.").replace(".", "/") + ".py"


def test_public_surface_is_the_documented_one():
    """docs/api.md lists each public name once, in its topic, linked to the module that
    defines it; and nothing else."""
    assert len(PUBLIC) > 60            # names and methods: the checks below are not vacuous
    page = _api_page()
    want = {topic: sorted(names) for topic, names in shearzone_graph._TOPICS.items()}
    want["Conformance kit (`shearzone_graph.testing`)"] = sorted(shearzone_graph.testing.__all__)
    got = {title: sorted(name for name, _ in rows) for title, rows in page.items()}
    assert got == want, "docs/api.md and the package's __all__ disagree (python docs/make_api.py)"
    public = [n for n in shearzone_graph.__all__ if n != "__version__"]
    assert len(public) == len(set(public)) == sum(map(len, shearzone_graph._TOPICS.values()))
    for title, rows in page.items():
        pkg = shearzone_graph.testing if title.startswith("Conformance") else shearzone_graph
        for name, source in rows:
            assert source == _source_file(getattr(pkg, name)), (name, source)


def test_readme_layout_names_every_module():
    """The README's layout table names each public module and subpackage, and only those."""
    text = (ROOT / "README.md").read_text().split("## Layout", 1)[1].split("\n## ", 1)[0]
    named = set()
    for line in text.splitlines():
        if line.startswith("| `"):
            named |= set(re.findall(r"`([a-z_]+(?:\.py|/))`", line.split(" | ")[0]))
    modules = {p.name if p.is_file() else p.name + "/" for p in PACKAGE.iterdir()
               if not p.name.startswith("_") and (p.suffix == ".py" or (p / "__init__.py").is_file())}
    outside = {n for n in named if (ROOT / n).is_dir()}     # benchmarks/, validation/, tests/unit/
    assert named - outside == modules, (sorted(modules - named), sorted(named - outside - modules))


@pytest.mark.parametrize("qualname", [q for q, _ in PUBLIC])
def test_numpydoc(qualname):
    try:
        from numpydoc.validate import validate
    except ImportError:   # a test dependency: its absence is a failure, not a skip
        pytest.fail("numpydoc is not installed (it is in the test extra: pip install -e '.[test]')")
    _, excluded = _numpydoc_checks()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        errors = [(code, msg) for code, msg in validate(qualname)["errors"]
                  if code not in excluded]
    assert not errors, f"{qualname}: {errors}"


def _function(obj):
    if isinstance(obj, property):
        return obj.fget
    if isinstance(obj, (classmethod, staticmethod)):
        return obj.__func__
    return obj


@pytest.mark.parametrize("qualname,obj", PUBLIC, ids=[q for q, _ in PUBLIC])
def test_type_hints(qualname, obj):
    f = _function(obj)
    if inspect.isclass(f):
        f = f.__init__
        if f is object.__init__:
            return
    try:
        sig = inspect.signature(f)
    except (TypeError, ValueError):
        return
    missing = [p for p, v in sig.parameters.items() if p not in ("self", "cls")
               and v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)
               and v.annotation is inspect.Parameter.empty]
    if f.__name__ != "__init__" and sig.return_annotation is inspect.Signature.empty:
        missing.append("return")
    assert not missing, f"{qualname}: no annotation for {missing}"


def test_package_is_typed():
    assert (PACKAGE / "py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "py.typed" in data["tool"]["setuptools"]["package-data"]["shearzone_graph"]


# --- module boundaries -----------------------------------------------------------------
def _modules():
    return sorted(p for p in PACKAGE.rglob("*.py"))


def _dotted(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def _resolve(module: str, node: ast.ImportFrom, is_pkg: bool) -> str:
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    base = base if is_pkg else base[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def test_no_module_uses_another_modules_private_names_or_imports_upwards():
    """``from .x import _y`` and ``x._y`` across modules, and imports of the package root."""
    bad = []
    for path in _modules():
        mod = _dotted(path)
        if mod.startswith("shearzone_graph.engine_suite"):
            # the shipped engine suite is a client of the public API, as an engine author's
            # tests are: it imports from the package root and patches the registry in tests
            continue
        tree = ast.parse(path.read_text())
        is_pkg = path.name == "__init__.py"
        imported_modules = {}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                target = _resolve(mod, node, is_pkg)
                if target == "shearzone_graph" and mod != "shearzone_graph":
                    for a in node.names:
                        if not (PACKAGE / a.name).exists() and \
                                not (PACKAGE / f"{a.name}.py").exists():
                            bad.append(f"{mod}: imports {a.name} from the package root")
                for a in node.names:
                    if a.name.startswith("_") and not a.name.startswith("__"):
                        sub = Path(*target.split(".")[1:], a.name)
                        if not ((PACKAGE / sub).exists() or (PACKAGE / f"{sub}.py").exists()):
                            bad.append(f"{mod}: imports private {a.name} from {target}")
                    else:
                        imported_modules[a.asname or a.name] = f"{target}.{a.name}"
            elif isinstance(node, ast.Import):
                for a in node.names:
                    imported_modules[a.asname or a.name.split(".")[0]] = a.name
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                target = imported_modules.get(node.value.id, "")
                if target.startswith("shearzone_graph") and target != mod:
                    bad.append(f"{mod}: uses {node.value.id}.{node.attr} of {target}")
    assert not bad, "\n".join(bad)
# --- lint ----------------------------------------------------------------------------
def test_ruff_is_clean():
    ruff = shutil.which("ruff") or str(Path(sys.executable).with_name("ruff"))
    if not Path(ruff).exists():
        pytest.fail("ruff is not installed (it is in the test extra: pip install -e '.[test]')")
    proc = subprocess.run([ruff, "check", "--no-cache", "--quiet", str(ROOT)], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
