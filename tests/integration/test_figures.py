"""The run figure keeps its layout whatever the fit says (checked on the rendered image).

For an open, a closed, an at-boundary and a directed scene, and for fits
pushed off the lattice: the PNG has the expected size, every text box lies
inside the figure (no clipped labels), the colourbars overlap no panel, the
axes span the lattice exactly, and the panels keep their size.
"""

import dataclasses
import io

import pytest

from shearzone_graph import Scene, simulate
from shearzone_graph.fits import ZoneFit
from shearzone_graph.plotting import run_figure

DPI = 120
CASES = {
    "open": Scene(20, 10, disorder=0.5),
    "closed": Scene(8, 20, disorder=0.5),
    "at_boundary": Scene(20, 14, disorder=0.0, paths="directed"),
    "directed": Scene(20, 10, disorder=0.5, paths="directed"),
}


@pytest.fixture(scope="module")
def results():
    return {name: simulate(sc, bands=150, rng=1, progress=False) for name, sc in CASES.items()}


REASON = "fitted h_top = 147.92 lies outside the lattice (0 <= h <= 60); no fit"


def off_lattice(res):
    """The same result with both fits off the lattice: the axis fit withheld with its reason
    (as the analysis reports it), the surface fit a bare number far outside (as an older
    store may hold it)."""
    nan = float("nan")
    return dataclasses.replace(res, surface=ZoneFit(-15.18, 3.0, 0.5, 0.5, "at_boundary"),
                               axis=ZoneFit(nan, nan, nan, nan, "at_boundary", REASON))


def render(res):
    import matplotlib.image as mpimg

    fig = run_figure(res)
    fig.set_dpi(DPI)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=DPI, format="png")   # the PNG the CLI writes, drawn at this dpi
    buf.seek(0)
    shape = mpimg.imread(buf, format="png").shape
    return fig, fig.canvas.get_renderer(), shape


def layout(fig, renderer):
    """Pixel boxes of the panels (the two image axes) and of the colourbars."""
    panels = [a for a in fig.axes if a.get_label() != "<colorbar>"]
    bars = [a for a in fig.axes if a.get_label() == "<colorbar>"]
    return ([a.get_window_extent(renderer) for a in panels],
            [a.get_window_extent(renderer) for a in bars], panels)


def check_layout(res):
    fig, renderer, shape = render(res)
    W, H = fig.bbox.width, fig.bbox.height
    assert shape[1] == W and abs(shape[0] - H) <= 1
    assert W == 11 * DPI and 3.6 * DPI <= H <= 9 * DPI
    # no text box leaves the figure (a label cut at an edge): the titles, every axis's
    # drawn tick labels and label (colourbars included), the legend
    panels, bars, axes = layout(fig, renderer)
    texts = [("suptitle", fig.get_suptitle() and fig._suptitle.get_window_extent(renderer))]
    for ax in fig.axes:
        texts.append((ax.get_title(), ax.title.get_window_extent(renderer)))
        for axis in (ax.xaxis, ax.yaxis):
            texts.append((f"{ax.get_label()} {axis.axis_name}", axis.get_tightbbox(renderer)))
    for t in fig.legends[0].get_texts():
        texts.append((t.get_text(), t.get_window_extent(renderer)))
    for what, bb in texts:
        if bb:
            assert bb.x0 >= -1 and bb.y0 >= -1 and bb.x1 <= W + 1 and bb.y1 <= H + 1, \
                (what, bb.bounds, (W, H))
    assert len(panels) == 2 and len(bars) == 2
    boxes = panels + bars
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not a.overlaps(b), (a.bounds, b.bounds)
    # the labels of each panel stay clear of the other panel and of both colourbars
    for ax, others in ((axes[0], boxes[1:]), (axes[1], [boxes[0], *bars])):
        for axis in (ax.xaxis, ax.yaxis):
            bb = axis.get_tightbbox(renderer)
            assert not any(bb.overlaps(o) for o in others), (axis.axis_name, bb.bounds)
    n_r, n_h = res.scene.shape
    for ax in axes:
        assert ax.get_xlim() == (-0.5, n_r - 0.5) and ax.get_ylim() == (-0.5, n_h - 0.5)
    # panels, not thumbnails: each fills a fair part of its half of the figure
    for p in panels:
        assert p.width >= 0.3 * W / 2 or p.height >= 0.5 * H, p.bounds
    return fig, renderer, panels


_CHECKED = {}


def checked(results, name):
    """``check_layout`` of a case's own result, drawn once for both tests below."""
    if name not in _CHECKED:
        _CHECKED[name] = check_layout(results[name])
    return _CHECKED[name]


@pytest.mark.parametrize("name", sorted(CASES))
def test_layout(results, name):
    checked(results, name)


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_fit_off_the_lattice_is_no_fit_and_moves_nothing(results, name):
    res = results[name]
    _, _, panels = checked(results, name)
    fig, _, moved = check_layout(off_lattice(res))
    for a, b in zip(panels, moved):   # a longer legend may take a few lines, no more
        assert b.width == pytest.approx(a.width, rel=0.1) and \
            b.height == pytest.approx(a.height, rel=0.1), (a.bounds, b.bounds)
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "R_c: no fit (at_boundary; fitted R_c = -15.18 lies outside the lattice)" in texts
    assert f"h_top: no fit (at_boundary; {REASON})" in texts


def test_the_at_boundary_scene_is_at_the_boundary(results):
    assert "at_boundary" in (results["at_boundary"].surface.status,
                             results["at_boundary"].axis.status)


def test_each_case_is_the_zone_it_is_named_after(results):
    """The layout checks above cover what they claim: an open zone, a closed one, a directed
    scene, and one whose fit lies at the boundary."""
    o, c, d = results["open"], results["closed"], results["directed"]
    assert o.surface.status == "ok" and o.summary()["m"] > 0.9
    assert c.summary()["m"] < 0.1 and c.surface.status == "no_open_bands"
    assert c.axis.status in ("ok", "at_boundary") and c.axis.position == c.axis.position
    assert d.scene.paths == "directed" and o.scene.paths == "free"


def test_the_title_is_the_run_and_names_its_replica(results):
    """The title is built from the result it draws; a replica's figure says which replica."""
    res = results["open"]
    title = run_figure(res)._suptitle.get_text()
    assert f"{res.bands} bands, burn-in {res.burn_in}, engine {res.engine}" in title
    assert "replica" not in title
    title = run_figure(res, replica=(0, 4))._suptitle.get_text()
    assert f"replica 0 of 4: {res.bands} bands" in title
