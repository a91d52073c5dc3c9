# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Teaching walk-through: from one graph to a shear zone
#
# This walk-through is a Jupyter notebook, kept as the plain Python file
# [`docs/teaching/walkthrough.py`](walkthrough.py) (jupytext's percent format: each cell starts
# with a `# %%` line). Every picture and every number on it comes from its cells, and every
# sentence that states a number or a comparison is written from the computed values: change the
# parameters below and the text follows. To open it, from the repository's root:
#
# ```bash
# make notebook                                                # JupyterLab on this notebook
# .venv/bin/jupytext --sync docs/teaching/walkthrough.py       # or, without a front end: the .ipynb,
# .venv/bin/jupyter execute --inplace docs/teaching/walkthrough.ipynb   # run, outputs saved in it
# ```
#
# `make notebook` installs the `notebook` extra (JupyterLab) into `.venv` when it is missing,
# writes `docs/teaching/walkthrough.ipynb` from this file with jupytext and opens it; the
# `.ipynb` is paired with the `.py` (jupytext's JupyterLab extension), so what you save in
# JupyterLab is saved in both. Pictures
# go to `out/walkthrough/` (not tracked), unless the environment sets
# `SHEARZONE_REFRESH_FIGURES=1`, which writes the committed ones in `docs/teaching/`. The page
# docs/teaching.md is this notebook, run and written out by
# [`make_walkthrough.py`](make_walkthrough.py); the pictures are drawn by
# [`walkthrough_figures.py`](walkthrough_figures.py), plain matplotlib beside the notebook; the
# cells use only the package's public API. The model itself is in [model.md](../model.md).
#
# The second cell holds the parameters (tagged `parameters`, as papermill expects): the tests run
# this notebook with other values of each, and so can you.

# %%
import numpy as np
from IPython.display import Markdown, display

from shearzone_graph import RadialCutGraph, Scene, Simulation, minimal_band, simulate, strength_field
from shearzone_graph.dynamics import refresh_sites
from shearzone_graph.rules import strength_rule
from shearzone_graph.testing import band_difference
from walkthrough_figures import (draw_band, draw_ensemble, draw_graph, draw_refresh, draw_zones,
                                 figure_folder)


# %% tags=["parameters"]
SEED = 2007        # the root seed of every random draw
R_s = 6            # split radius: the rotating bottom disk's radius, in lattice units
H = 4              # fill height
disorder = 0.5     # alpha: each strength is uniform in [alpha u_max, u_max]
BANDS = 1000       # bands of the ensemble (section 6)
PAPER_BANDS = 3000  # bands of the paper's scene (section 8)
OUT = None         # folder for the pictures; None: out/walkthrough/ (see above)

# %%
def say(text):
    """Show a sentence written from computed values as Markdown."""
    display(Markdown(text))


def a_or_an(word):
    return ("an " if word[:1] in "aeiou" else "a ") + word


def pm(value, err, digits=2):
    if not np.isfinite(value):
        return "n/a"
    return f"{value:.{digits}f} +- {err:.{digits}f}" if np.isfinite(err) else f"{value:.{digits}f}"


out = figure_folder(OUT)
# The margin is explicit so that the walk-through does not change when the default does.
scene = Scene(split_radius=R_s, fill_height=H, disorder=disorder, margin=3)
print(scene)

# %% [markdown]
# ## 1. The physics, and where u_max comes from
#
# A split-bottom cell is a cylinder filled with grains to a height H. Its bottom is cut in two:
# a disk of radius R_s in the middle turns at an angular velocity Omega, the outer ring and the
# wall stand still. The grains do not shear everywhere: they slide along a **shear band**, a
# surface of revolution that starts at the split (r = R_s on the bottom) and ends either on the
# free surface (an **open** zone, in shallow layers) or on the axis (a **closed**, cupola-shaped
# zone, in deep layers). By the cylinder's symmetry one radial cut (r, h) tells everything, and on
# that cut a band is a path from the split point (R_s, 0) to the surface h = H or the axis r = 0.
#
# Which surface slides? The one that needs the least torque to shear. Take a small piece of the
# band at radius r and height h, of length dl in the cut. Turned about the axis it is a ring of
# area 2 pi r dl. The grains above it press on it with the hydrostatic pressure rho g (H - h);
# a friction coefficient mu turns that into a shear stress mu rho g (H - h), so the ring resists
# with a force mu rho g (H - h) 2 pi r dl, whose torque about the axis has the lever arm r:
#
#     dT = 2 pi mu rho g  r^2 (H - h) dl.
#
# Up to the constant 2 pi mu rho g, that is u_max(r, h) dl with **u_max = r^2 (H - h)**: pressure
# (H - h) times circumference (r) times lever arm (r) (the paper, Sec. II; Unger et al. 2004).
# The torque of a band is the sum S = sum of u dl along it, and the power it dissipates is S
# Omega: the band that needs the least torque is the one of minimum dissipation. Real grains are
# not uniform: the model draws each site's strength u uniformly in [alpha u_max, u_max], and
# alpha is the `disorder` parameter (alpha = 1: no randomness, alpha = 0: the most).
#
# Two consequences are visible at once. u_max is 0 on the surface (no weight above) and on the axis
# (no lever arm): bands end there for free. And u_max grows like r^2: far out, sliding is
# expensive, so a deep layer's band may prefer to turn inward, under a cupola, to the axis.

# %%
u_max = scene.u_max()
say(f"On this scene (R_s = {R_s}, H = {H}) u_max runs from 0 on the surface and the axis to "
    f"{u_max.max():.0f} at (r, h) = {tuple(int(i) for i in np.unravel_index(u_max.argmax(), u_max.shape))}; "
    f"at the split point (R_s, 0) it is R_s^2 H = {u_max[scene.source]:.0f}, and a site halfway "
    f"in, (R_s/2, 0), costs a quarter of that: {u_max[R_s // 2, 0]:.0f}"
    + (" (R_s is odd, so R_s // 2 is not exactly half)." if R_s % 2 else "."))

# %% [markdown]
# ## 2. The radial cut is a graph

# %%
# The same draws Simulation makes: one Generator from SeedSequence(SEED), the whole field
# first, then one uniform per refreshed site.
rng = np.random.default_rng(np.random.SeedSequence(SEED))
graph = RadialCutGraph(scene, strength_field(scene, rng))

n_r, n_h = scene.shape
print(f"{n_r} x {n_h} sites (r = 0..{scene.r_max}, h = 0..{scene.fill_height}): the free lattice "
      f"stops margin = {scene.effective_margin} columns beyond R_s = {scene.split_radius}")
print(f"{graph.n_arcs} arcs (graph.n_arcs); the scipy CSR matrix holds csr.nnz = {graph.csr.nnz}")

# The same arcs as a networkx graph: nodes (r, h) and "sink", each arc with its weight.
G = graph.to_networkx()
to_sink = [(a, b) for a, b in G.edges if b == "sink"]
two_way = [(a, b) for a, b in G.edges if b != "sink" and G.has_edge(b, a) and a < b]
one_way = [(a, b) for a, b in G.edges if b != "sink" and not G.has_edge(b, a)]
print(f"{len(two_way)} pairs of arcs between two live sites, {len(one_way)} one-way arcs into a "
      f"target, {len(to_sink)} zero-weight arcs to the super-sink")

draw_graph(graph, path=out / "01_graph.png", alt="the graph with its weights")

# %% [markdown]
# The cut (r, h) is a lattice of `scene.shape` sites; bands that reach its outer column are flagged
# `touched_wall`. Each site carries a strength u(r, h) = r^2 (H - h) (alpha + (1 - alpha) xi),
# printed on the node. `RadialCutGraph` turns the scene into arcs, and the scipy CSR matrix holds
# exactly all of them, zero weights included:
#
# * pairs of arcs between two live sites (drawn once: under the midpoint rule
#   w = (u_i + u_j)/2 * dl is the same both ways), coloured by weight; labels give the weights of
#   the nearest-neighbour arcs (dl = 1), the diagonals (dl = sqrt 2) are colour only;
# * one-way arcs (arrows) from a live site into a target. The targets (gold squares: the free
#   surface h = H, r >= 1 and the axis r = 0) are **absorbing**: no arc leaves a target except one
#   zero-weight arc to the **super-sink** (dashed). So the shortest path from the source (red, the
#   split point (R_s, 0)) to the sink is the band, and it ends at the first target it touches.
#
# u vanishes on the surface and on the axis (u_max = 0 there): the arcs into them are cheap, and
# that is the physics, not a degenerate case.
#
# ## 3. The band

# %%
def describe(band):
    sites = " ".join(f"({r},{h})" for r, h in band.sites.tolist())
    print(f"S = {band.cost:.4f}: {a_or_an(band.kind)} band ending at {band.end} "
          f"(tied ends {band.tied_ends}), through {len(band)} sites: {sites}")


b1 = minimal_band(scene, graph.strength, engine="networkx")
describe(b1)

# The scipy reference engine on the same field: band_difference says where two bands part
# (sites, tied ends, cost), or None when they are the same band.
reference = minimal_band(scene, graph.strength, engine="scipy")
engines_differ = band_difference(reference, b1)
print(f"scipy engine: S = {reference.cost:.4f}, band_difference = {engines_differ}")
say("The scipy engine returns the same band, site for site and cost for cost."
    if engines_differ is None else f"The engines disagree here ({engines_differ}): a bug to report.")

draw_band(scene, graph.strength, b1, "Step 3: the minimal band",
          path=out / "02_band.png", alt="the first band and its omega field")

# %% [markdown]
# `minimal_band(scene, u, engine="networkx")` finds the minimal-cost path: its cost S, whether it
# is open (it ends on the surface) or closed (on the axis), where it ends and its sites are
# printed above. Equal-cost paths are part of the model, and the model defines **one band per
# strength field** by a tie rule
# ([model.md](../model.md#one-band-per-field-the-rule-among-equal-cost-bands)). Every engine
# returns that band, its sites, its tied ends and its cost bit for bit, and engines are compared on
# the whole band (`shearzone_graph.testing.check_band`, `band_difference`: `None` when they
# agree).
#
# **What omega means.** One band splits the cut in two. Everything inside it (the 4-connected
# region holding the rotating bottom r < R_s, h = 0) turns rigidly with the disk: its angular
# velocity is omega = Omega. Everything outside stands still, omega = 0; the band's own sites,
# half in each, count 1/2. The right panel is that one-band field, omega/Omega. The grains do
# not keep one band: the next band is elsewhere, and what an experiment sees (on the surface with
# a camera, inside with MRI) is the time average, omega(r, h)/Omega between 0 and 1: the ensemble
# mean of the one-band fields (section 6).
#
# ## 4. The refresh

# %%
u_before = graph.strength.copy()
nodes = refresh_sites(scene, b1.sites)       # node numbers: the band and its nearest neighbours
xi = rng.random(nodes.size)
new_u = strength_rule.from_xi(scene.u_max().reshape(-1)[nodes], scene.disorder, xi)
positions = graph.update(nodes, new_u)       # rewrites the arcs touching them, in place
print(f"{nodes.size} sites redrawn; graph.update rewrote {positions.size} CSR positions "
      f"({np.unique(positions).size} distinct arcs of {graph.n_arcs})")

draw_refresh(scene, u_before, graph.strength, b1, nodes,
             path=out / "03_refresh.png", alt="the refreshed strengths")

# %% [markdown]
# After each band the strengths of the band's sites and their nearest neighbours are redrawn
# (refresh rule `nn`, the paper's): `refresh_sites(scene, band.sites)` gives the sites, each gets a
# fresh u = u_max (alpha + (1 - alpha) xi), and `graph.update(nodes, u)` rewrites only the CSR
# positions of the arcs touching them, in place. On the surface and the axis u_max = 0, so those
# sites stay at 0. The grains that just slid are rearranged; the rest keep their strength.
#
# ## 5. The next band

# %%
b2 = minimal_band(scene, graph.strength, engine="networkx")
describe(b2)
shared = {tuple(s) for s in b1.sites.tolist()} & {tuple(s) for s in b2.sites.tolist()}
share_most = len(shared) > len(b2) / 2
print(f"{len(shared)} of its {len(b2)} sites are sites of the first band")

if share_most:
    say(f"Here the two bands share most of their sites ({len(shared)} of {len(b2)}): the refresh "
        "moved the band only locally.")
else:
    say(f"Here the two bands share only {len(shared)} of {len(b2)} sites: this refresh sent the "
        "band along another route. Whether a band moves a little or a lot varies from step to "
        "step; how long the memory lasts on average is the autocorrelation time of section 6.")

draw_band(scene, graph.strength, b2, "Step 5: the next band on the refreshed field", previous=b1,
          path=out / "04_next_band.png", alt="the next band")

# %% [markdown]
# The dashed line is the previous band. A refresh redraws the band's own neighbourhood, where
# strengths had been low enough to carry a band, so the next band is correlated with the last:
# successive bands are not independent samples, and error bars need the autocorrelation time.
#
# ## 6. The ensemble builds the zone
#
# `Simulation(scene, rng=SEED)` repeats steps 3-5. Its first two bands are the two above (same
# seed, same sequence of draws, and every engine returns the same band): the first lines below
# compare them. omega(r, h) is the mean of the one-band fields over the bands kept after the
# burn-in; the surface profile omega(r, H) is fitted by (1 - erf((r - R_c)/W))/2, which gives the
# zone's centre R_c and width W.

# %%
sim = Simulation(scene, rng=SEED)
same = [band_difference(mine, sim.step()) for mine in (b1, b2)]
say("Simulation's first two bands are the two bands above."
    if same == [None, None] else f"Simulation's first bands differ from the ones above: {same}.")

sim = Simulation(scene, rng=SEED)
snapshots = []
for n in sorted({1, 10, 100, BANDS}):
    sim.run(n - sim.n, progress=False)
    snapshots.append((n, sim.result()))

rows = [f"| {n} | {res.burn_in} | {res.m:.3f} | {pm(res.surface.position, res.surface.position_err)} "
        f"| {pm(res.surface.width, res.surface.width_err)} | `{res.surface.status}` |"
        for n, res in snapshots]
display(Markdown("| bands | burn-in dropped | m = omega(0, H) | R_c | W | fit status |\n"
                 "|---|---|---|---|---|---|\n" + "\n".join(rows)))

first, last = snapshots[0][1], snapshots[-1][1]
print(f"after {last.bands} bands: burn-in {last.burn_in} bands; tau_int of the band cost "
      f"{last.tau_int['cost']:.2f} bands, of the mean random part xi {last.tau_int['mean_xi']:.2f} "
      f"bands; {100 * (1 - last.m):.0f}% of the bands closed")

STATUS_TEXT = {
    "ok": "the fit's status is `ok`: the profile runs from 1 to 0 inside the lattice",
    "at_boundary": ("the fit is made but flagged `at_boundary`: the profile does not reach 1 at the "
                    "axis or 0 at the wall, so the zone is pressed against a boundary of this small "
                    "lattice and R_c, W are biased"),
    "narrower_than_lattice": ("the profile jumps within one site (`narrower_than_lattice`): no "
                              "width can be fitted"),
    "no_open_bands": "no band was open (`no_open_bands`): there is no zone on the surface",
    "fit_failed": "the fit did not converge (`fit_failed`)",
}
closed_share = 1 - last.m
say(f"One band is a step one site wide; with it, {STATUS_TEXT.get(first.surface.status, first.surface.status)}. "
    f"After {last.bands} bands the burn-in ({last.burn_in} bands: MSER-5 on the series of band costs "
    "and of the mean strength, rounded up to whole blocks) is dropped and "
    f"{STATUS_TEXT.get(last.surface.status, last.surface.status)}. "
    + ("Every band kept was open (m = 1)." if closed_share == 0 else
       f"{100 * closed_share:.0f}% of the bands kept were closed (m = {last.m:.3f}), so the surface "
       "profile cannot reach 1 at the axis."))

draw_ensemble(scene, snapshots, SEED, path=out / "05_ensemble.png",
              alt=f"omega after {', '.join(str(n) for n, _ in snapshots)} bands")

# %% [markdown]
# With few bands the profile is a staircase of single bands; with many it is smooth, and the
# errors come from a jackknife over blocks of bands (honest when the blocks are much longer than
# the integrated autocorrelation times tau_int printed above). A fit status other than `ok` is not
# hidden: the numbers are given, and flagged.
#
# ## 7. An open and a closed zone
#
# The band's end depends on the depth. In a shallow layer it is cheaper to go up to the surface;
# in a deep one the pressure (H - h) near the bottom makes the way up expensive, and the band turns
# to the axis under a cupola. The paper's order parameter m = omega(0, H)/Omega is the fraction of
# open bands; it drops from 1 to 0 around H/R_s ~ 0.735 at large R_s and alpha = 0 (the paper's
# Fig. 5), and at H/R_s = 0.85 on this lattice at alpha = 1 (docs/continuum.md). Below, the same
# disorder and seed at two depths, H = R_s/2 and H = 0.95 R_s, with R_s at least 12 so that the
# cupola spans a few sites. A closed zone is measured on the axis: omega(0, h) is
# fitted by (1 - erf((h - h_top)/W_c))/2, its top h_top and width W_c.

# %%
R_z = max(R_s, 12)
H_open, H_closed = max(1, round(0.5 * R_z)), round(0.95 * R_z)
zones = {}
for name, depth in (("shallow", H_open), ("deep", H_closed)):
    sc = Scene(split_radius=R_z, fill_height=depth, disorder=disorder, margin=3)
    zones[name] = (sc, simulate(sc, bands=BANDS, rng=SEED))

for name, (sc, res) in zones.items():
    print(f"{name:8s} R_s = {R_z}, H = {sc.fill_height:3d} (H/R_s = {sc.fill_height / R_z:.2f}): m = {res.m:.3f}; "
          f"surface R_c = {pm(res.surface.position, res.surface.position_err)}, "
          f"W = {pm(res.surface.width, res.surface.width_err)} [{res.surface.status}]; "
          f"axis h_top = {pm(res.axis.position, res.axis.position_err)}, "
          f"W_c = {pm(res.axis.width, res.axis.width_err)} [{res.axis.status}]")


def zone_kind(res):
    if res.m > 0.5:
        return "open" if res.m == 1 else f"mostly open ({100 * res.m:.0f}% of the bands)"
    return "closed" if res.m == 0 else f"mostly closed ({100 * (1 - res.m):.0f}% of the bands)"


shallow, deep = zones["shallow"][1], zones["deep"][1]
say(f"At H/R_s = {H_open / R_z:.2f} the zone is {zone_kind(shallow)}; at H/R_s = {H_closed / R_z:.2f} "
    f"it is {zone_kind(deep)}. "
    + ("The deeper layer has the fewer open bands, as the paper's Fig. 5 says. " if deep.m < shallow.m
       else "Here the deeper layer does not have fewer open bands: at this size and disorder the "
            "lattice's noise hides the trend; try a larger R_s. ")
    + (f"The closed zone's top is at h_top = {pm(deep.axis.position, deep.axis.position_err)} "
       f"(h_top/H = {deep.axis.position / H_closed:.2f}), width W_c = {pm(deep.axis.width, deep.axis.width_err)}"
       + (": fitted cleanly." if deep.axis.status == "ok" else
          f", flagged `{deep.axis.status}`: on a lattice this small the cupola is low, its width "
          f"{deep.axis.width / deep.axis.position:.1f} times its height, and the axis profile "
          "does not run all the way from 1 to 0 inside the layer."
          if deep.axis.status == "at_boundary" and np.isfinite(deep.axis.width) else
          f", flagged `{deep.axis.status}`.")
       if np.isfinite(deep.axis.position) else
       f"The axis profile gives no h_top here (`{deep.axis.status}`)."))

draw_zones(zones["shallow"], zones["deep"], path=out / "06_zones.png",
           alt="an open and a closed zone with their profiles")

# %% [markdown]
# Top row: omega(r, h)/Omega of each; bottom row: the profile that measures it, on the surface for
# the open zone (where it crosses 1/2 is R_c) and on the axis for the closed one (where it crosses
# 1/2 is h_top).
#
# ## 8. The real model at one of the paper's scenes
#
# Everything above ran on lattices small enough to print. The same package runs the paper's
# scenes: `simulate(scene, bands, rng=seed)` is the whole loop of sections 3-6 with burn-in,
# errors and fits. The smallest system of the paper's Fig. 5 is R_s = 15 at alpha = 0; below it
# runs at H/R_s = 0.6, and prints the command that runs the same in a shell (a single run,
# `--replicas 1`, which draws the same bands from the same seed and so prints the same R_c).

# %%
paper = Scene(split_radius=15, fill_height=9, disorder=0.0)
res = simulate(paper, bands=PAPER_BANDS, rng=SEED)
command = (f"shearzone run --split-radius {paper.split_radius} --fill-height {paper.fill_height} "
           f"--disorder {paper.disorder:g} --bands {PAPER_BANDS} --replicas 1 --seed {SEED} "
           "--out out/paper15")
print(f"$ {command}")
print(f"R_c = {pm(res.surface.position, res.surface.position_err)}  W = "
      f"{pm(res.surface.width, res.surface.width_err)}  [{res.surface.status}]  m = {res.m:.3f} "
      f"+- {res.m_err:.3f}; burn-in {res.burn_in} of {res.bands} bands")
say(f"At R_s = 15, H/R_s = 0.6, alpha = 0 the zone sits at R_c/R_s = {res.surface.position / 15:.2f}; "
    f"the paper's empirical law 1 - R_c/R_s = (H/R_s)^2.5 gives R_c/R_s = {1 - 0.6 ** 2.5:.2f} for "
    "large R_s and alpha ~ 0.5, and more disorder (smaller alpha) moves the zone inward. "
    f"{100 * res.m:.0f}% of the bands were open.")

# %% [markdown]
# From here the paper's figures are commands: `shearzone run --split-radius 90 --fill-height 45
# --disorder 0.43 --bands 5000` is a point of Fig. 2, `shearzone sweep` runs a grid of them
# (docs/cli.md), and `shearzone validate list` names every figure and claim that
# [validation.md](../validation.md) reproduces.
#
# ## 9. Exercises
#
# Each has an answer in the cell below it; try it before you read it. The tests of the package
# run these answers at several parameters and check them.
#
# **Exercise 1.** Compute the cost S of the first band by hand: sum, over its steps, the midpoint
# weight (u_i + u_j)/2 * dl with the strengths the band was found on (`u_before`), dl = 1 for a
# straight step and sqrt 2 for a diagonal one. Compare with `b1.cost`.

# %%
# Answer 1
steps = np.diff(b1.sites, axis=0)
dl = np.hypot(steps[:, 0], steps[:, 1])
u_path = u_before[b1.sites[:, 0], b1.sites[:, 1]]
answer_1 = float(np.sum((u_path[:-1] / 2 + u_path[1:] / 2) * dl))
print(f"by hand S = {answer_1:.6f}, b1.cost = {b1.cost:.6f}, "
      f"relative difference {abs(answer_1 - b1.cost) / b1.cost:.1e}")

# %% [markdown]
# **Exercise 2.** At alpha = 1 there is no randomness. Does the first band then depend on the
# seed? Find the first band at alpha = 1 for the seeds SEED and SEED + 1 and compare them.

# %%
# Answer 2
pure = Scene(split_radius=R_s, fill_height=H, disorder=1.0, margin=3)
first_bands = [minimal_band(pure, strength_field(pure, np.random.default_rng(s)))
               for s in (SEED, SEED + 1)]
answer_2 = band_difference(*first_bands) is None
say(f"At alpha = 1 the two seeds give {'the same' if answer_2 else 'different'} first band"
    + (": u = u_max exactly, the seed draws numbers that alpha = 1 multiplies by 0."
       if answer_2 else "."))

# %% [markdown]
# **Exercise 3.** Where is the open/closed transition at this R_s, disorder and seed? Find the
# smallest height H at which more than half of 400 bands are closed (m < 1/2).

# %%
# Answer 3
answer_3, m_at = None, {}
for depth in range(1, 3 * R_s + 1):
    sc = Scene(split_radius=R_s, fill_height=depth, disorder=disorder, margin=3)
    m_at[depth] = simulate(sc, bands=400, rng=SEED).m
    if m_at[depth] < 0.5:
        answer_3 = depth
        break
if answer_3 is None:
    say(f"Up to H = {3 * R_s} more than half of the bands stay open.")
else:
    say(f"m drops below 1/2 first at H = {answer_3} (H/R_s = {answer_3 / R_s:.2f}, m = "
        f"{m_at[answer_3]:.3f}"
        + (f"; at H = {answer_3 - 1}, m = {m_at[answer_3 - 1]:.3f}" if answer_3 > 1 else "")
        + "). The paper's large systems switch at H/R_s ~ 0.735; small ones are blurred by "
          "their finite size, and 400 bands measure m only roughly: near the transition the "
          "zone flips between open and closed for many bands at a time.")
