"""Teaching walk-through: one small lattice, from the graph to the shear zone.

    python docs/teaching/make_walkthrough.py                 # PNGs in docs/teaching/, page docs/teaching.md
    python docs/teaching/make_walkthrough.py --out /tmp/wt   # PNGs and teaching.md in /tmp/wt

Every picture and every number on the page comes from this script, on a lattice
small enough to see each site (R_s = 6, H = 4, free paths, alpha = 0.5, seed
2007). It runs in a few seconds (matplotlib Agg, no display needed):

1. the radial-cut graph with its arc weights (a networkx drawing of
   ``RadialCutGraph.to_networkx()``), targets and the super-sink;
2. the first band (``minimal_band`` with the networkx engine, checked against
   the scipy reference) and the omega field it produces;
3. the refresh: ``refresh_sites`` picks the band and its nearest neighbours,
   their strengths are redrawn, and only the arcs touching them are rewritten;
4. the next band on the refreshed field;
5. the ensemble: omega after 1, 10, 100 and 1000 bands of ``Simulation``,
   whose first two bands are the two drawn above (same seed, same draws).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import colors  # noqa: E402

import shearzone_graph as szg  # noqa: E402
from shearzone_graph import (RadialCutGraph, Scene, Simulation, minimal_band,  # noqa: E402
                             strength_field)
from shearzone_graph.dynamics import refresh_sites  # noqa: E402
from shearzone_graph.fits import erf_profile  # noqa: E402
from shearzone_graph.observables import band_omega2  # noqa: E402
from shearzone_graph.rules import strength_rule  # noqa: E402

SEED = 2007
# free, midpoint, stencil 8, refresh nn; the margin is explicit so that the
# page does not change when the default margin does
SCENE = Scene(split_radius=6, fill_height=4, disorder=0.5, margin=3)
CHECKPOINTS = (1, 10, 100, 1000)
# Fixed PNG metadata so that reruns differ only where the pixels do.
PNG_META = {"Software": None}


def _cells(ax, scene, values, cmap, norm, label):
    """A field ``[r, h]`` drawn with r to the right and h up, one square per site."""
    n_r, n_h = scene.shape
    im = ax.imshow(np.ma.masked_invalid(values).T, origin="lower", cmap=cmap, norm=norm,
                   extent=(-0.5, n_r - 0.5, -0.5, n_h - 0.5), interpolation="nearest")
    ax.set_xlabel("r")
    ax.set_ylabel("h")
    ax.set_xticks(range(n_r))
    ax.set_yticks(range(n_h))
    ax.set_aspect("equal")
    plt.colorbar(im, ax=ax, shrink=0.8, label=label)
    return im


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
def draw_graph(graph: RadialCutGraph, path: Path) -> dict:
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
    fig.savefig(path, dpi=110, metadata=PNG_META)
    plt.close(fig)
    return {"two_way": len(two_way), "one_way": len(one_way), "sink_arcs": len(sink_arcs)}


# --- 2.-4. band, refresh, next band ------------------------------------------------
def draw_band(scene, u, band, path: Path, title: str, previous=None):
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
    fig.savefig(path, dpi=110, metadata=PNG_META)
    plt.close(fig)


def draw_refresh(scene, u_before, u_after, band, nodes, path: Path):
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
    fig.savefig(path, dpi=110, metadata=PNG_META)
    plt.close(fig)


# --- 5. the ensemble ---------------------------------------------------------------
def draw_ensemble(scene, snapshots, path: Path):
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
                 f"(Simulation, seed {SEED}); dotted: R_s", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, metadata=PNG_META)
    plt.close(fig)


# --- the page ------------------------------------------------------------------------
def _sites(band) -> str:
    return " ".join(f"({r},{h})" for r, h in np.asarray(band.sites).tolist())


def write_page(md: Path, out: Path, facts: dict) -> None:
    rel = Path(os.path.relpath(out, md.parent))
    img = lambda name: (rel / name).as_posix()  # noqa: E731
    f = facts
    sc = SCENE
    def pm(v, e):
        if not np.isfinite(v):
            return "n/a"
        return f"{v:.2f} +- {e:.2f}" if np.isfinite(e) else f"{v:.2f}"

    rows = "\n".join(
        f"| {n} | {res.burn_in} | {res.m:.3f} | {pm(res.surface.position, res.surface.position_err)} "
        f"| {pm(res.surface.width, res.surface.width_err)} | `{res.surface.status}` |"
        for n, res in f["snapshots"])
    last = f["snapshots"][-1][1]
    text = f"""# Teaching walk-through: from one graph to a shear zone

<!-- generated by docs/teaching/make_walkthrough.py; do not edit by hand -->

Everything on this page, pictures and numbers, is produced by
[`docs/teaching/make_walkthrough.py`](teaching/make_walkthrough.py)
(`python docs/teaching/make_walkthrough.py`, a few seconds; `tests/integration/test_docs.py` runs it on every
test run). The lattice is small enough to see every site:
`Scene(split_radius={sc.split_radius}, fill_height={sc.fill_height}, disorder={sc.disorder}, margin={sc.margin})`, i.e.
free paths, 8-stencil, midpoint cost rule, refresh `nn`, seed {SEED}. The model itself is in
[model.md](model.md).

## 1. The radial cut is a graph

![the graph with its weights]({img("01_graph.png")})

The cut (r, h) is a {sc.shape[0]} x {sc.shape[1]} lattice (r = 0..{sc.r_max}: the free lattice
stops `margin` = {sc.effective_margin} columns beyond R_s = {sc.split_radius}; bands that reach it are
flagged `touched_wall`). Each site carries a strength
u(r, h) = r^2 (H - h) (alpha + (1 - alpha) xi), printed on the node. `RadialCutGraph` turns the scene into
{f['n_arcs']} arcs (`graph.n_arcs`; the scipy CSR matrix holds exactly `csr.nnz = {f['nnz']}` of
them, zero weights included):

* {f['two_way']} pairs of arcs between two live sites (drawn once: under the midpoint rule
  w = (u_i + u_j)/2 * dl is the same both ways), coloured by weight; labels give the weights of the
  nearest-neighbour arcs (dl = 1), the diagonals (dl = sqrt 2) are colour only;
* {f['one_way']} one-way arcs (arrows) from a live site into a target. The targets (gold squares:
  the free surface h = H, r >= 1 and the axis r = 0) are **absorbing**: no arc leaves a target except
  one zero-weight arc to the **super-sink** (dashed, {f['sink_arcs']} of them). So the shortest path
  from the source (red, the split point ({sc.split_radius}, 0)) to the sink is the band, and it ends
  at the first target it touches.

u vanishes on the surface and on the axis (u_max = 0 there): the arcs into them are cheap, and
that is the physics, not a degenerate case.

## 2. The band

![the first band and its omega field]({img("02_band.png")})

`minimal_band(scene, u, engine="networkx")` finds the minimal-cost path: S = {f['b1'].cost:.4f},
an **{f['b1'].kind}** band ending at {f['b1'].end}, through {len(f['b1'])} sites:
{_sites(f['b1'])}. The scipy reference engine gives S = {f['b1_scipy']:.4f} (engines are compared
by cost, never by node lists, because ties are legitimate). The right panel is what this one band
does to the flow: the 4-connected region holding the rotating bottom (r < R_s, h = 0) turns with the
disk (omega = 1), the band counts 1/2, the rest stands still.

## 3. The refresh

![the refreshed strengths]({img("03_refresh.png")})

After each band the strengths of the band's sites and their nearest neighbours are redrawn
(refresh rule `nn`, the paper's): `refresh_sites(scene, band.sites)` gives the {f['n_refresh']}
sites, each gets a fresh u = u_max (alpha + (1 - alpha) xi), and `graph.update(nodes, u)` rewrites
only the {f['n_pos']} CSR positions of the arcs touching them ({f['n_pos_unique']} distinct arcs of
{f['n_arcs']}), in place. On the surface and the axis u_max = 0, so those sites stay at 0.

## 4. The next band

![the next band]({img("04_next_band.png")})

On the refreshed field the next band has S = {f['b2'].cost:.4f}, is **{f['b2'].kind}** and ends at
{f['b2'].end}: {_sites(f['b2'])}. The dashed line is the previous band. {f['b12_note']}

## 5. The ensemble builds the zone

![omega after 1, 10, 100, 1000 bands]({img("05_ensemble.png")})

`Simulation(scene, seed={SEED})` repeats steps 2-4. Its first two bands are exactly the two above
(the script asserts it: same seed, same sequence of draws). omega(r, h) is the mean of the one-band
fields over the bands kept after the burn-in; the surface profile omega(r, H) is fitted by
(1 - erf((r - R_c)/W))/2:

| bands | burn-in dropped | m = omega(0, H) | R_c | W | fit status |
|---|---|---|---|---|---|
{rows}

One band is a step one site wide (status `narrower_than_lattice`: no width can be fitted). With
few bands the profile is a staircase of single bands. With {CHECKPOINTS[-1]} bands the burn-in
({last.burn_in} bands: MSER-5 on the series of band costs and of the mean strength, rounded up to
whole blocks) is dropped, the zone is smooth, and the errors come from a jackknife over blocks of
bands (tau_int of the band cost = {last.tau_int['cost']:.2f} bands, of the mean random part xi =
{last.tau_int['mean_xi']:.2f} bands). The status `{last.surface.status}` is honest: on this tiny
lattice {100 * (1 - last.m):.0f}% of the bands are closed (m = {last.m:.3f} < 1), so the surface
profile does not reach 1 at the axis: the zone is pressed against a boundary, and the fit is made
but flagged rather than passed off as clean.
"""
    md.write_text(text)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(HERE), help="folder for the PNGs (default docs/teaching)")
    p.add_argument("--md", default=None,
                   help="path of the page (default docs/teaching.md when --out is the default, "
                        "else OUT/teaching.md)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = Path(args.md) if args.md else (
        ROOT / "docs" / "teaching.md" if out.resolve() == HERE else out / "teaching.md")

    scene = SCENE
    # The same draws Simulation makes: one Generator from SeedSequence(SEED), the
    # whole field first, then one uniform per refreshed site.
    rng = np.random.default_rng(np.random.SeedSequence(SEED))
    u0 = strength_field(scene, rng)
    graph = RadialCutGraph(scene, u0)
    facts = {"n_arcs": graph.n_arcs, "nnz": graph.csr.nnz}
    facts |= draw_graph(graph, out / "01_graph.png")

    b1 = minimal_band(scene, graph.strength, engine="networkx")
    b1_ref = minimal_band(scene, graph.strength, engine="scipy")
    assert abs(b1.cost - b1_ref.cost) <= 1e-12 * b1_ref.cost, (b1.cost, b1_ref.cost)
    facts |= {"b1": b1, "b1_scipy": b1_ref.cost}
    draw_band(scene, graph.strength, b1, out / "02_band.png", "Step 2: the minimal band")

    u_before = graph.strength.copy()
    nodes = refresh_sites(scene, b1.sites)
    xi = rng.random(nodes.size)
    new_u = strength_rule.from_xi(scene.u_max().reshape(-1)[nodes], scene.disorder, xi)
    pos = graph.update(nodes, new_u)
    facts |= {"n_refresh": nodes.size, "n_pos": pos.size, "n_pos_unique": np.unique(pos).size}
    draw_refresh(scene, u_before, graph.strength, b1, nodes, out / "03_refresh.png")

    b2 = minimal_band(scene, graph.strength, engine="networkx")
    shared = len({tuple(s) for s in b1.sites.tolist()} & {tuple(s) for s in b2.sites.tolist()})
    facts["b2"] = b2
    facts["b12_note"] = (f"The two bands share {shared} of their sites: a refresh moves the band "
                         "only locally, which is why successive bands are correlated and error "
                         "bars need the autocorrelation time.")
    draw_band(scene, graph.strength, b2, out / "04_next_band.png",
              "Step 4: the next band on the refreshed field", previous=b1)

    sim = Simulation(scene, engine="scipy", seed=SEED)
    s1, s2 = sim.step(), sim.step()
    for mine, theirs in ((b1, s1), (b2, s2)):
        assert np.array_equal(mine.sites, theirs.sites), "Simulation drew a different band"
        assert abs(mine.cost - theirs.cost) <= 1e-12 * theirs.cost
    sim = Simulation(scene, engine="scipy", seed=SEED)
    snapshots = []
    for n in CHECKPOINTS:
        sim.run(n - sim.n, progress=False)
        snapshots.append((n, sim.result()))
    facts["snapshots"] = snapshots
    draw_ensemble(scene, snapshots, out / "05_ensemble.png")

    write_page(md, out, facts)
    print(f"wrote 5 PNGs to {out} and {md} in {time.perf_counter() - t0:.1f} s "
          f"(shearzone-graph {szg.__version__})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
