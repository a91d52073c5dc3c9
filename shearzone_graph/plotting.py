"""The run figure: the angular-velocity field and the log occurrence map of one run.

Drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, so it
works without a display and leaves pyplot's global backend alone.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["run_figure", "save_run_figure"]


def _finite(x) -> bool:
    return x is not None and isinstance(x, (int, float, np.floating)) and math.isfinite(x)


def _mark_zone(ax, result, colour):
    """The fitted zone: R_c +- W on the surface, h_top +- W_c on the axis, the split point."""
    sc = result.scene
    H = sc.fill_height
    s, a = result.surface, result.axis
    if _finite(s.position):
        ax.plot([s.position], [H], marker="v", ms=9, color=colour, clip_on=False, zorder=5,
                label=f"R_c = {s.position:.1f}" + (f", W = {s.width:.1f}"
                                                  if _finite(s.width) else ""))
        if _finite(s.width):
            ax.plot([s.position - s.width, s.position + s.width], [H, H], color=colour, lw=4,
                    solid_capstyle="butt", clip_on=False, zorder=5)
    if _finite(a.position):
        ax.plot([0], [a.position], marker=">", ms=9, color=colour, clip_on=False, zorder=5,
                label=f"h_top = {a.position:.1f}" + (f", W_c = {a.width:.1f}"
                                                    if _finite(a.width) else ""))
        if _finite(a.width):
            ax.plot([0, 0], [a.position - a.width, a.position + a.width], color=colour, lw=4,
                    solid_capstyle="butt", clip_on=False, zorder=5)
    ax.plot([sc.split_radius], [0], marker="^", ms=9, color="k", clip_on=False, zorder=5,
            label=f"split point R_s = {sc.split_radius}")


def run_figure(result):
    """A two-panel figure of ``result``: omega(r, h) with its 1/2 contour, and log10 P(r, h).

    Both panels mark the fitted zone (position +- width on the surface and on
    the axis) and the split point. Returns a ``matplotlib.figure.Figure``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sc = result.scene
    n_r, n_h = sc.shape
    extent = (-0.5, n_r - 0.5, -0.5, n_h - 0.5)
    aspect = n_h / n_r
    fig = Figure(figsize=(11, max(3.2, 11 / 2 * aspect + 1.4)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    title = (f"R_s = {sc.split_radius}, H = {sc.fill_height}, alpha = {sc.disorder:g} "
             f"({sc.paths}, stencil {sc.stencil}, {sc.cost_rule}, refresh {sc.refresh}); "
             f"{result.bands} bands, burn-in {result.burn_in}, engine {result.engine}")
    fig.suptitle(title, fontsize=9)

    ax = axes[0]
    if result.omega is not None:
        im = ax.imshow(result.omega.T, origin="lower", extent=extent, cmap="viridis",
                       vmin=0, vmax=1, interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, label="omega / Omega", shrink=0.8)
        if result.omega.min() < 0.5 < result.omega.max():
            ax.contour(np.arange(n_r), np.arange(n_h), result.omega.T, levels=[0.5],
                       colors="w", linewidths=1)
        _mark_zone(ax, result, "tab:red")
    ax.set_title("angular velocity (white: omega = 1/2)", fontsize=9)
    ax.set_xlabel("r")
    ax.set_ylabel("h")

    ax = axes[1]
    if result.occurrence is not None:
        occ = np.asarray(result.occurrence, dtype=float)
        with np.errstate(divide="ignore"):
            logp = np.where(occ > 0, np.log10(occ), np.nan)
        im = ax.imshow(logp.T, origin="lower", extent=extent, cmap="magma",
                       interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, label="log10 P(r, h)", shrink=0.8)
        _mark_zone(ax, result, "tab:cyan")
    ax.set_title("band occurrence (fraction of bands through a site)", fontsize=9)
    ax.set_xlabel("r")
    ax.set_ylabel("h")
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=len(handles), fontsize=8,
                   frameon=False)
    for a in axes:
        a.set_xlim(extent[0], extent[1])
        a.set_ylim(extent[2], extent[3])
    return fig


def save_run_figure(result, path, dpi: int = 120) -> None:
    """Write :func:`run_figure` of ``result`` to ``path`` (PNG)."""
    fig = run_figure(result)
    fig.savefig(path, dpi=dpi, format="png")
