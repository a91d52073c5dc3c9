"""The documentation site (``make docs``, docs/conf.py): its table of contents, its links, its
API reference, and three pages as a browser shows them.

The built site is given by ``SHEARZONE_SITE`` (``make docs-check`` builds it strict and runs
this file on it); without it the tests of the built site are skipped, saying so. The browser
test uses Debian's headless Chromium (``apt-get install -y chromium``, which .ci/run does when
it is missing): where it is missing it is skipped, but under CI (``CI=true``) it fails.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
#: Pages made at build time (docs/conf.py), listed in the toctree like the others.
BUILT_PAGES = {"quickstart", "teaching/notebook"}


def toctree(index: str) -> list[str]:
    """The entries of the ```{toctree} block of docs/index.md."""
    m = re.search(r"```\{toctree\}\n(.*?)```", index, re.S)
    assert m, "docs/index.md has no toctree"
    lines = [line.strip() for line in m.group(1).splitlines()
             if line.strip() and not line.startswith(":")]
    # "Title <name>" entries name their page in angle brackets
    return [re.sub(r"^.*<([^>]+)>$", r"\1", line) for line in lines]


def test_every_page_of_docs_is_in_the_toctree():
    entries = toctree((DOCS / "index.md").read_text())
    pages = {p.stem for p in DOCS.glob("*.md")} - {"index"} - BUILT_PAGES
    assert sorted(pages - set(entries)) == [], "pages of docs/ missing from the site's toctree"
    missing = [e for e in entries if e not in BUILT_PAGES and not (DOCS / f"{e}.md").exists()]
    assert missing == []
    assert BUILT_PAGES <= set(entries)


# --- internal links ----------------------------------------------------------------------
class _Page(HTMLParser):
    """The ids, the links (href, src) and a few elements of one HTML page."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.ids, self.links, self.imgs, self.title, self.h1 = set(), [], [], "", ""
        self.nav_links = []
        self._in, self._nav = None, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("id", "name"):
            if a.get(key):
                self.ids.add(a[key])
        if tag == "nav":
            self._nav += 1
        for key in ("href", "src"):
            if a.get(key) and not (tag == "link" and a.get("rel") in ("preconnect", "dns-prefetch")):
                self.links.append((tag, a[key]))
                if tag == "a" and self._nav:
                    self.nav_links.append(a[key])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag in ("title", "h1"):
            self._in = tag

    def handle_endtag(self, tag):
        if tag == "nav":
            self._nav -= 1
        if tag == self._in:
            self._in = None

    def handle_data(self, data):
        if self._in == "title":
            self.title += data
        elif self._in == "h1":
            self.h1 += data


def parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    return page


def broken_links(site: Path) -> list[str]:
    """Every relative href/src of every HTML page of ``site`` whose file, or whose #anchor in
    that file, does not exist."""
    site = site.resolve()
    pages, problems = {}, []

    def page_of(path: Path):
        if path not in pages:
            pages[path] = parse(path.read_text(errors="replace"))
        return pages[path]

    for html in sorted(site.rglob("*.html")):
        if html.relative_to(site).parts[0] == "_static":
            continue                   # the theme's templates (Jinja macros), not pages
        for tag, link in page_of(html).links:
            parts = urlsplit(link)
            if parts.scheme or link.startswith("//"):
                continue               # an external address: not checked offline
            target = (html.parent / unquote(parts.path)).resolve() if parts.path else html
            where = f"{html.relative_to(site)}: <{tag}> {link}"
            if target.is_dir():
                target = target / "index.html"
            if not target.exists():
                problems.append(f"{where}: no file {target}")
            elif not target.is_relative_to(site):
                problems.append(f"{where}: leaves the site")
            elif parts.fragment and target.suffix == ".html" and \
                    unquote(parts.fragment) not in page_of(target).ids:
                problems.append(f"{where}: no anchor #{parts.fragment} in {target.name}")
    return problems


def test_the_link_checker_finds_what_is_broken(tmp_path):
    (tmp_path / "a.html").write_text(
        '<h1 id="top">A</h1><a href="b.html#there">b</a><a href="b.html#nowhere">x</a>'
        '<a href="gone.html">g</a><img src="img.png"><a href="#top">t</a><a href="#missing">m</a>'
        '<a href="https://example.org/x">external</a>')
    (tmp_path / "b.html").write_text('<p id="there">b</p>')
    (tmp_path / "img.png").write_bytes(b"png")
    got = broken_links(tmp_path)
    assert len(got) == 3, got
    assert any("#nowhere" in g for g in got) and any("gone.html" in g for g in got)
    assert any("#missing" in g for g in got)


@pytest.fixture(scope="module")
def site() -> Path:
    where = os.environ.get("SHEARZONE_SITE")
    if not where:
        pytest.skip("the site is not built here: `make docs-check` builds it and runs these tests "
                    "(SHEARZONE_SITE=out/site)")
    path = Path(where)
    if not path.is_absolute():
        path = ROOT / path
    assert (path / "index.html").exists(), f"SHEARZONE_SITE={where}: no index.html there"
    return path


def test_every_internal_link_and_anchor_exists(site):
    assert broken_links(site) == []


def test_the_reference_documents_every_public_name(site):
    """docs/api.md (generated by docs/make_api.py) and the site's reference built from the
    docstrings name the same objects, and each has its own page with its anchor."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_api", DOCS / "make_api.py")
    make_api = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make_api)
    names = [row[2] for row in make_api.entries()]
    listed = set(re.findall(r"^\| \[`(\w+)`\]", (DOCS / "api.md").read_text(), re.M))
    assert {n.rsplit(".", 1)[1] for n in names} == listed
    reference = parse((site / "reference.html").read_text())
    hrefs = {urlsplit(h).path for _, h in reference.links}
    for qual in names:
        page = site / "generated" / f"{qual}.html"
        assert f"generated/{qual}.html" in hrefs, f"reference.html does not list {qual}"
        assert qual in parse(page.read_text()).ids, f"{page.name} does not document {qual}"


# --- three pages in a browser ------------------------------------------------------------
#: page, its title (h1), the least number of figures it shows, a page its navigation links to
PAGES = [("index.html", "shearzone-graph documentation", 1, "model.html"),
         ("reference.html", "API reference (from the docstrings)", 0, "generated/shearzone_graph.Scene.html"),
         ("teaching/notebook.html", "Teaching walk-through: from one graph to a shear zone", 6,
          "../model.html")]


def _chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    if os.environ.get("CI") == "true":
        pytest.fail("chromium is missing under CI: .ci/run installs it (apt-get install -y chromium)")
    pytest.skip("headless Chromium is not installed: `apt-get install -y chromium` "
                "(CI installs it and runs this test)")


def _browse(chromium: str, url: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars",
         f"--user-data-dir={profile}", "--window-size=1280,2000", "--virtual-time-budget=5000",
         *args, url],
        capture_output=True, text=True, timeout=120)


def blank(png: Path) -> bool:
    """Whether a screenshot is (nearly) one colour."""
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(png)[..., :3]
    differs = np.abs(img - img[0, 0]).sum(axis=-1) > 0.1
    return bool(img.std() < 0.02 or differs.mean() < 0.01)


def test_the_blank_check_tells_a_page_from_nothing(tmp_path):
    import matplotlib.image as mpimg
    import numpy as np

    white = np.ones((50, 80, 3))
    mpimg.imsave(tmp_path / "white.png", white)
    page = white.copy()
    page[10:40:3, 5:70] = 0.1     # lines of "text"
    mpimg.imsave(tmp_path / "page.png", page)
    assert blank(tmp_path / "white.png") and not blank(tmp_path / "page.png")


@pytest.mark.parametrize("page,title,figures,linked", PAGES, ids=[p[0] for p in PAGES])
def test_page_renders_in_chromium(site, tmp_path, page, title, figures, linked):
    chromium = _chromium()
    path = site / page
    url = path.resolve().as_uri()
    dom = _browse(chromium, url, tmp_path / "profile", "--dump-dom")
    assert dom.returncode == 0 and "<html" in dom.stdout, dom.stderr[-2000:]
    shown = parse(dom.stdout)
    # its title: the page's heading and the window's title
    assert " ".join(shown.h1.split()).rstrip("#").strip() == title
    assert title in shown.title and "shearzone-graph" in shown.title
    # its figures: every img the browser has is a file of the site, not empty
    imgs = [src for src in shown.imgs if not urlsplit(src).scheme]
    assert len(imgs) >= figures, f"{page}: {len(imgs)} figures, expected {figures}"
    for src in imgs:
        f = (path.parent / unquote(urlsplit(src).path)).resolve()
        assert f.is_file() and f.stat().st_size > 1000, f"{page}: figure {src} missing or empty"
    # its navigation: the header's links to the other pages, and the search
    nav = {urlsplit(h).path for h in shown.nav_links}
    assert linked in nav, f"{page}: navigation does not link {linked} ({sorted(nav)[:12]} ...)"
    assert len(nav) >= 5
    assert 'type="search"' in dom.stdout or "search.html" in dom.stdout
    # and what it looks like: a screenshot that is not blank
    shot = tmp_path / "page.png"
    run = _browse(chromium, url, tmp_path / "profile", f"--screenshot={shot}")
    assert run.returncode == 0 and shot.exists(), run.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not blank(shot), f"{page}: the screenshot is blank"
    keep = os.environ.get("SHEARZONE_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, Path(keep) / (page.replace("/", "_").replace(".html", ".png")))
