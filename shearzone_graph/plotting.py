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


def _zone_marks(ax, result, colour) -> list:
    """Draw the fitted zones on ``ax``; return legend entries ``(handle, label)``.

    A zone is drawn where its fit is a number on the lattice: the position as
    a marker on the surface (R_c) or on the axis (h_top), the width as a bar,
    clamped to the lattice. A fit withheld as impossible (its ``reason``
    says why), or one whose status gives no number although bands went that
    way, is a "no fit" legend entry. The marks are left out of the layout, so whatever a fit says
    the panels keep their size.
    """
    from matplotlib.lines import Line2D

    sc = result.scene
    H, r_max = sc.fill_height, sc.r_max
    entries = []
    zones = (("surface", result.surface, "R_c", "W", "v", "no_open_bands"),
             ("axis", result.axis, "h_top", "W_c", ">", "no_closed_bands"))
    for where, fit, name, wname, marker, absent in zones:
        lo, hi = (0, r_max) if where == "surface" else (0, H)
        p, w = fit.position, fit.width
        if _finite(p) and lo <= p <= hi:
            label = f"{name} = {p:.1f}" + (f", {wname} = {w:.1f}" if _finite(w) else "")
            xy = ([p], [H]) if where == "surface" else ([0], [p])
            arts = ax.plot(*xy, marker=marker, ms=9, color=colour, ls="none", clip_on=False,
                           zorder=5)
            if _finite(w):      # the bar is clamped to the lattice
                a, b = max(lo, p - w), min(hi, p + w)
                seg = ([a, b], [H, H]) if where == "surface" else ([0, 0], [a, b])
                arts += ax.plot(*seg, color=colour, lw=4, solid_capstyle="butt",
                                clip_on=False, zorder=5)
            for art in arts:
                art.set_in_layout(False)
            entries.append((arts[0], label))
        elif fit.status != absent:
            why = getattr(fit, "reason", "") or (
                f"fitted {name} = {p:.2f} lies outside the lattice" if _finite(p) else "")
            entries.append((Line2D([], [], marker="x", ls="none", color="0.4"),
                            f"{name}: no fit ({fit.status}" + (f"; {why})" if why else ")")))
    art, = ax.plot([sc.split_radius], [0], marker="^", ms=9, color="k", ls="none",
                   clip_on=False, zorder=5)
    art.set_in_layout(False)
    entries.append((art, f"split point R_s = {sc.split_radius}"))
    return entries


def run_figure(result, replica=None):
    """A two-panel figure of ``result``: omega(r, h) with its 1/2 contour, and log10 P(r, h).

    Both panels mark the fitted zone (position +- width on the surface and on
    the axis) and the split point; a fit that is not a number on the lattice
    is listed as "no fit" with its reason. The axes span the lattice exactly.

    Parameters
    ----------
    result : SimulationResult
    replica : (int, int), optional
        ``(i, n)``: ``result`` is replica ``i`` of ``n`` independent replicas, which the
        title says (the figure shows that replica's bands alone).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    sc = result.scene
    n_r, n_h = sc.shape
    extent = (-0.5, n_r - 0.5, -0.5, n_h - 0.5)
    aspect = n_h / n_r
    # Two panels side by side, each about 4.6 in wide; tall lattices are capped in height
    # (the panels then narrow), so the figure stays on a screen.
    fig = Figure(figsize=(11, min(9.0, max(3.6, 4.6 * aspect + 1.9))), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    which = "" if replica is None else f"replica {replica[0]} of {replica[1]}: "
    title = (f"{sc.describe()}; {which}{result.bands} bands, burn-in {result.burn_in}, "
             f"engine {result.engine}")
    fig.suptitle(title, fontsize=9)

    ax = axes[0]
    entries = []
    if result.omega is not None:
        im = ax.imshow(result.omega.T, origin="lower", extent=extent, cmap="viridis",
                       vmin=0, vmax=1, interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, label="omega / Omega", shrink=0.8)
        if result.omega.min() < 0.5 < result.omega.max():
            ax.contour(np.arange(n_r), np.arange(n_h), result.omega.T, levels=[0.5],
                       colors="w", linewidths=1)
        entries = _zone_marks(ax, result, "tab:red")
    ax.set_title("angular velocity (white: omega = 1/2)", fontsize=9)

    ax = axes[1]
    if result.occurrence is not None:
        occ = np.asarray(result.occurrence, dtype=float)
        with np.errstate(divide="ignore"):
            logp = np.where(occ > 0, np.log10(occ), np.nan)
        im = ax.imshow(logp.T, origin="lower", extent=extent, cmap="magma",
                       interpolation="nearest", aspect="equal")
        fig.colorbar(im, ax=ax, label="log10 P(r, h)", shrink=0.8)
        _zone_marks(ax, result, "tab:cyan")
    ax.set_title("band occurrence (fraction of bands through a site)", fontsize=9)
    for a in axes:
        a.set_xlabel("r")
        a.set_ylabel("h")
        a.set_xlim(extent[0], extent[1])
        a.set_ylim(extent[2], extent[3])
    if entries:
        handles, labels = zip(*entries)
        fig.legend(handles, labels, loc="outside lower center",
                   ncols=len(handles) if sum(map(len, labels)) < 110 else 1, fontsize=8,
                   frameon=False)
    return fig


def save_run_figure(result, path, dpi: int = 120) -> None:
    """Write :func:`run_figure` of ``result`` to ``path`` (PNG)."""
    fig = run_figure(result)
    fig.savefig(path, dpi=dpi, format="png")
