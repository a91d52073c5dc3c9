"""The pictures of the teaching walk-through (``walkthrough.py``): plain matplotlib, not the model.

Each ``draw_*`` function draws one figure from objects the notebook computed with the public
API, saves it as a PNG and returns it for display, so that the notebook shows what it saved.
The figures are drawn in matplotlib's default style whatever the front end (Jupyter's inline
backend, a script's Agg, a user's matplotlibrc), and saved without a software tag, so a rerun
writes the same bytes wherever the pixels are the same.
"""

from __future__ import annotations

import functools
import math
import os
from pathlib import Path

import numpy as np
import matplotlib.pyplot as plt
from matplotlib import colors

from shearzone_graph import RadialCutGraph
from shearzone_graph.fits import erf_profile
from shearzone_graph.observables import band_omega2

__all__ = ["draw_graph", "draw_band", "draw_refresh", "draw_ensemble", "draw_zones",
           "figure_folder", "REFRESH_ENV"]

HERE = Path(__file__).resolve().parent
#: Set to 1 to make a run of the notebook rewrite the committed pictures in docs/teaching/.
REFRESH_ENV = "SHEARZONE_REFRESH_FIGURES"


def figure_folder(out=None) -> Path:
    """Where the notebook saves its pictures: ``out`` when given; else docs/teaching/ when
    the environment sets :data:`REFRESH_ENV` to 1; else ``out/walkthrough/`` of the checkout
    (ignored by git), so that experimenting never overwrites a tracked file."""
    if out is not None:
        folder = Path(out)
    elif os.environ.get(REFRESH_ENV) == "1":
        folder = HERE
    else:
        folder = HERE.parents[1] / "out" / "walkthrough"
    folder.mkdir(parents=True, exist_ok=True)
    return folder

# Fixed PNG metadata so that reruns differ only where the pixels do.
PNG_META = {"Software": None}


def _figure(dpi: int):
    """Decorator: draw in matplotlib's default style, save at ``dpi`` to ``path``, return it.

    The drawing function returns its figure; the wrapped function takes ``path`` (where
    the PNG goes) and ``alt`` (its text alternative, used by the page) and returns an
    ``IPython.display.Image`` of the saved file, whose metadata name the file.
    """
    def wrap(draw):
        @functools.wraps(draw)
        def drawn(*args, path, alt, **kwargs):
            from IPython.display import Image

            path = Path(path)
            with plt.style.context("default"):
                fig = draw(*args, **kwargs)
                fig.savefig(path, dpi=dpi, metadata=PNG_META)
            plt.close(fig)
            return Image(filename=str(path), metadata={"filename": path.name, "alt": alt})
        return drawn
    return wrap


def _cells(ax, scene, values, cmap, norm, label):
    """A field ``[r, h]`` drawn with r to the right and h up, one square per site."""
    n_r, n_h = scene.shape
    im = ax.imshow(np.ma.masked_invalid(values).T, origin="lower", cmap=cmap, norm=norm,
                   extent=(-0.5, n_r - 0.5, -0.5, n_h - 0.5), interpolation="nearest")
    ax.set_xlabel("r")
    ax.set_ylabel("h")
    ax.set_xticks(_ticks(n_r))
    ax.set_yticks(_ticks(n_h))
    ax.set_aspect("equal")
    plt.colorbar(im, ax=ax, shrink=0.8, label=label)
    return im


def _ticks(n: int, most: int = 11) -> range:
    """Integer ticks 0, step, 2 step ... below ``n``, at most ``most`` of them, with step
    1, 2, 5, 10, 20 ...: every site on a small lattice, labels that do not overlap on a
    larger one."""
    steps = (m * 10 ** k for k in range(12) for m in (1, 2, 5))
    step = next(s for s in steps if math.ceil(n / s) <= most)
    return range(0, n, step)


def _band_line(ax, band, **kw):
    s = np.asarray(band.sites)
    kw = {"color": "crimson", "lw": 3, "marker": "o", "ms": 6, "zorder": 5} | kw
    ax.plot(s[:, 0], s[:, 1], **kw)


def _disorder(scene, u):
    """``u / u_max`` in [alpha, 1]: the random part; NaN on the targets where u_max = 0."""
    um = scene.u_max()
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(um > 0, u / np.where(um > 0, um, 1.0), np.nan)


def _annotate(ax, scene, u, fmt="{:.0f}", size=7):
    for r in range(scene.shape[0]):
        for h in range(scene.shape[1]):
            ax.text(r, h, fmt.format(u[r, h]), ha="center", va="center", fontsize=size,
                    color="black", zorder=6)


# --- 1. the graph ------------------------------------------------------------------
@_figure(dpi=110)
def draw_graph(graph: RadialCutGraph):
    """The radial cut as a graph (``graph.to_networkx()``): weights, targets, super-sink."""
    import networkx as nx

    scene = graph.scene
    G = graph.to_networkx()
    n_r, n_h = scene.shape
    pos = {n: n for n in G.nodes if n != "sink"}
    pos["sink"] = (-1.6, n_h + 0.4)
    targets = {n for n in pos if n != "sink" and scene.target_mask()[n]}
    live = [n for n in pos if n != "sink" and n not in targets]

    # Two-way arcs (both ends live) carry the same weight both ways under the
    # midpoint rule, so draw each pair once; arcs into a target are one-way.
    two_way, one_way, sink_arcs = [], [], []
    for a, b, w in G.edges(data="weight"):
        if b == "sink":
            sink_arcs.append((a, b))
        elif G.has_edge(b, a):
            if a < b:
                two_way.append((a, b, w))
        else:
            one_way.append((a, b, w))
    all_w = np.array([w for *_, w in two_way + one_way])
    norm = colors.PowerNorm(0.5, vmin=0.0, vmax=float(all_w.max()))
    cmap = plt.get_cmap("viridis")

    fig, ax = plt.subplots(figsize=(13, 7.2))
    nx.draw_networkx_edges(G, pos, edgelist=[(a, b) for a, b, _ in two_way], ax=ax, arrows=False,
                           edge_color=[cmap(norm(w)) for *_, w in two_way], width=1.6)
    nx.draw_networkx_edges(G, pos, edgelist=[(a, b) for a, b, _ in one_way], ax=ax, arrows=True,
                           arrowstyle="-|>", arrowsize=9, node_size=260,
                           edge_color=[cmap(norm(w)) for *_, w in one_way], width=1.2)
    nx.draw_networkx_edges(G, pos, edgelist=sink_arcs, ax=ax, arrows=True, arrowstyle="-|>",
                           arrowsize=7, node_size=260, edge_color="0.75", style="dashed",
                           width=0.6, connectionstyle="arc3,rad=0.08")
    # weights of the nearest-neighbour arcs (diagonal labels would overlap each other)
    labels = {(a, b): f"{w:.0f}" for a, b, w in two_way + one_way
              if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1}
    nx.draw_networkx_edge_labels(G, pos, edge_labels=labels, ax=ax, font_size=6,
                                 rotate=False, bbox={"boxstyle": "round,pad=0.1", "fc": "white",
                                                     "ec": "none", "alpha": 0.8})
    u = graph.strength
    nx.draw_networkx_nodes(G, pos, nodelist=live, ax=ax, node_size=260, node_color="white",
                           edgecolors="black")
    nx.draw_networkx_nodes(G, pos, nodelist=sorted(targets), ax=ax, node_size=260,
                           node_color="gold", edgecolors="black", node_shape="s")
    nx.draw_networkx_nodes(G, pos, nodelist=["sink"], ax=ax, node_size=700, node_color="black")
    nx.draw_networkx_nodes(G, pos, nodelist=[scene.source], ax=ax, node_size=320,
                           node_color="crimson", edgecolors="black")
    nx.draw_networkx_labels(G, pos, labels={n: f"{u[n]:.0f}" for n in pos if n != "sink"},
                            ax=ax, font_size=6)
    nx.draw_networkx_labels(G, pos, labels={"sink": "sink"}, ax=ax, font_size=7,
                            font_color="white")
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, shrink=0.7, label="arc weight  (u_i + u_j)/2 * dl")
    ax.set_title(f"The radial cut as a graph: {scene.shape[0]} x {scene.shape[1]} sites, "
                 f"{graph.n_arcs} arcs (R_s = {scene.split_radius}, H = {scene.fill_height}, "
                 f"alpha = {scene.disorder}).\nNode labels: strength u(r, h). Red: source "
                 f"{scene.source}. Gold squares: absorbing targets (surface, axis). "
                 "Dashed: zero-weight arcs to the super-sink.", fontsize=9)
    ax.set_xlabel("r")
    ax.set_ylabel("h")
    ax.tick_params(left=True, bottom=True, labelleft=True, labelbottom=True)
    ax.set_aspect("equal")
    ax.set_xlim(-2.3, n_r - 0.4)
    ax.set_ylim(-0.6, n_h + 1.0)
    fig.tight_layout()
    return fig


# --- 2.-4. band, refresh, next band ------------------------------------------------
@_figure(dpi=110)
def draw_band(scene, u, band, title: str, previous=None):
    """The strengths with the band (and the previous one), and the band's own omega field."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    ax = axes[0]
    _cells(ax, scene, _disorder(scene, u), "YlOrBr",
           colors.Normalize(scene.disorder, 1.0), "u / u_max")
    _annotate(ax, scene, u)
    if previous is not None:
        _band_line(ax, previous, color="0.3", lw=2, ls="--", ms=4, label="previous band")
    _band_line(ax, band, label=f"band: S = {band.cost:.1f}")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title("strength u(r, h) (numbers; colour = its random part u/u_max)", fontsize=9)
    ax = axes[1]
    _cells(ax, scene, band_omega2(scene, band.sites) / 2.0, "Blues",
           colors.Normalize(0, 1), "omega / Omega")
    _band_line(ax, band, lw=1.5, ms=4)
    ax.set_title("this band alone: inner 1, band 1/2, outer 0", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


@_figure(dpi=110)
def draw_refresh(scene, u_before, u_after, band, nodes):
    """The strengths before and after a refresh, and their ratio on the redrawn sites."""
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.0))
    r, h = scene.site(nodes)
    for ax, u, t in ((axes[0], u_before, "before"), (axes[1], u_after, "after")):
        _cells(ax, scene, _disorder(scene, u), "YlOrBr",
               colors.Normalize(scene.disorder, 1.0), "u / u_max")
        _annotate(ax, scene, u)
        ax.scatter(r, h, s=330, facecolors="none", edgecolors="tab:blue", linewidths=1.6,
                   zorder=7)
        ax.set_title(f"u {t} the refresh (blue rings: redrawn sites)", fontsize=9)
    _band_line(axes[0], band, lw=1.5, ms=3)
    ratio = np.full(scene.shape, np.nan)
    changed = np.zeros(scene.shape, dtype=bool)
    changed[r, h] = True
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio[changed] = u_after[changed] / u_before[changed]
    _cells(axes[2], scene, ratio, "coolwarm", colors.LogNorm(0.5, 2.0),
           "u_after / u_before")
    axes[2].set_title("change (only band + nearest neighbours; targets stay 0)", fontsize=9)
    fig.suptitle(f"Refresh rule '{scene.refresh}': {len(nodes)} sites redrawn uniformly in "
                 "[alpha u_max, u_max]", fontsize=10)
    fig.tight_layout()
    return fig


# --- 5. the ensemble ---------------------------------------------------------------
@_figure(dpi=100)
def draw_ensemble(scene, snapshots, seed: int):
    """omega and its surface profile with the erf fit, after each number of bands."""
    fig, axes = plt.subplots(2, len(snapshots), figsize=(4.2 * len(snapshots), 7.2),
                             gridspec_kw={"height_ratios": [1.0, 0.9]})
    r = np.arange(scene.shape[0])
    for k, (n, res) in enumerate(snapshots):
        ax = axes[0, k]
        _cells(ax, scene, res.omega, "Blues", colors.Normalize(0, 1), "omega / Omega")
        ax.axvline(scene.split_radius, color="crimson", lw=0.8, ls=":")
        ax.set_title(f"after {n} band{'s' if n > 1 else ''} (burn-in dropped: {res.burn_in})",
                     fontsize=9)
        ax = axes[1, k]
        ax.plot(r, res.omega[:, -1], "o", color="tab:blue", label="omega(r, H)")
        f = res.surface
        if np.isfinite(f.position) and np.isfinite(f.width):
            x = np.linspace(0, r[-1], 200)
            ax.plot(x, erf_profile(x, f.position, f.width), "k-", lw=1,
                    label=f"erf fit: R_c = {f.position:.2f}, W = {f.width:.2f}")
        ax.set_title(f"surface profile; fit status '{f.status}'", fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel("r")
        ax.axvline(scene.split_radius, color="crimson", lw=0.8, ls=":")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle("The apparent shear zone is the ensemble mean of instantaneous bands "
                 f"(Simulation, seed {seed}); dotted: R_s", fontsize=10)
    fig.tight_layout()
    return fig


# --- 7. an open and a closed zone ----------------------------------------------------
def _profile(ax, x, values, fit, label, what):
    ax.plot(x, values, "o", color="tab:blue", label=label)
    if np.isfinite(fit.position) and np.isfinite(fit.width):
        xs = np.linspace(0, x[-1], 200)
        ax.plot(xs, erf_profile(xs, fit.position, fit.width), "k-", lw=1,
                label=f"erf fit: {what[0]} = {fit.position:.2f}, {what[1]} = {fit.width:.2f}")
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("omega / Omega")
    ax.set_title(f"fit status '{fit.status}'", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")


@_figure(dpi=100)
def draw_zones(shallow, deep):
    """omega of a shallow and a deep layer; the surface profile of the first, the axis
    profile of the second, each with its erf fit. ``shallow`` and ``deep`` are
    ``(scene, result)`` pairs."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.6), gridspec_kw={"height_ratios": [1.2, 0.8]})
    for k, (scene, res) in enumerate((shallow, deep)):
        ax = axes[0, k]
        _cells(ax, scene, res.omega, "Blues", colors.Normalize(0, 1), "omega / Omega")
        ax.axvline(scene.split_radius, color="crimson", lw=0.8, ls=":")
        ax.set_title(f"H = {scene.fill_height} (H/R_s = {scene.fill_height / scene.split_radius:.2f}): "
                     f"m = {res.m:.3f}", fontsize=9)
    scene, res = shallow
    r = np.arange(scene.shape[0])
    _profile(axes[1, 0], r, res.omega[:, -1], res.surface, "omega(r, H)", ("R_c", "W"))
    axes[1, 0].set_xlabel("r (on the surface h = H)")
    axes[1, 0].axvline(scene.split_radius, color="crimson", lw=0.8, ls=":")
    scene, res = deep
    h = np.arange(scene.shape[1])
    _profile(axes[1, 1], h, res.omega[0, :], res.axis, "omega(0, h)", ("h_top", "W_c"))
    axes[1, 1].set_xlabel("h (on the axis r = 0)")
    fig.suptitle(f"A shallow and a deep layer (R_s = {scene.split_radius}, alpha = {scene.disorder}); "
                 "dotted: R_s", fontsize=10)
    fig.tight_layout()
    return fig
