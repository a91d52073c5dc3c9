# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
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
# with a `# %%` line). Every picture and every number on it comes from its cells. To open it as
# a notebook, from the repository's root:
#
# ```bash
# pip install -e '.[test]'                                # the package, jupytext and the kernel
# jupytext --to notebook docs/teaching/walkthrough.py     # writes docs/teaching/walkthrough.ipynb
# jupyter lab docs/teaching/walkthrough.ipynb             # or any notebook front end
# ```
#
# (JupyterLab is not a dependency of the package: `pip install jupyterlab`, or open the `.ipynb`
# in VS Code.) The page docs/teaching.md is this notebook, run and written out by
# [`make_walkthrough.py`](make_walkthrough.py): `python docs/teaching/make_walkthrough.py`, a few
# seconds; `tests/integration/test_docs.py` runs it on every test run and checks that the
# committed page is what it writes. The pictures are drawn by
# [`walkthrough_figures.py`](walkthrough_figures.py), plain matplotlib beside the notebook; the
# cells use only the package's public API. The model itself is in [model.md](../model.md).
#
# The lattice is small enough to see every site. The scene is printed below: free paths, the
# 8-stencil, the midpoint cost rule and the refresh `nn` are the defaults; the seed is 2007.

# %%
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display

from shearzone_graph import RadialCutGraph, Scene, Simulation, minimal_band, strength_field
from shearzone_graph.dynamics import refresh_sites
from shearzone_graph.rules import strength_rule
from shearzone_graph.testing import band_difference, check_band
from walkthrough_figures import draw_band, draw_ensemble, draw_graph, draw_refresh

# %% tags=["parameters"]
OUT = Path(".")   # where the pictures are saved: the notebook's own folder

# %%
SEED = 2007
# The margin is explicit so that the walk-through does not change when the default does.
scene = Scene(split_radius=6, fill_height=4, disorder=0.5, margin=3)
print(scene)

# %% [markdown]
# ## 1. The radial cut is a graph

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

draw_graph(graph, path=OUT / "01_graph.png", alt="the graph with its weights")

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
# ## 2. The band

# %%
def describe(band):
    sites = " ".join(f"({r},{h})" for r, h in band.sites.tolist())
    print(f"S = {band.cost:.4f}: an {band.kind} band ending at {band.end} "
          f"(tied ends {band.tied_ends}), through {len(band)} sites: {sites}")


b1 = minimal_band(scene, graph.strength, engine="networkx")
describe(b1)

# Every engine returns this same band. check_band raises unless b1 is a valid band of the
# field and, given the reference engine's band, the same sites, tied ends and cost bit for bit.
reference = minimal_band(scene, graph.strength, engine="scipy")
check_band(scene, graph.strength, b1, reference=reference)
print(f"scipy engine: S = {reference.cost:.4f}, band_difference = {band_difference(reference, b1)}")

draw_band(scene, graph.strength, b1, "Step 2: the minimal band",
          path=OUT / "02_band.png", alt="the first band and its omega field")

# %% [markdown]
# `minimal_band(scene, u, engine="networkx")` finds the minimal-cost path: its cost S, whether it
# is open (it ends on the surface) or closed (on the axis), where it ends and its sites are
# printed above. The scipy reference engine returns the same band: equal-cost paths are part of
# the model, and the model defines **one band per strength field** by a tie rule
# ([model.md](../model.md#one-band-per-field-the-rule-among-equal-cost-bands)). Every engine
# returns that band, its sites, its tied ends and its cost bit for bit, and engines are compared on
# the whole band (`shearzone_graph.testing.check_band`, `band_difference`: `None` when they
# agree). The right panel is what this one band does to the flow: the 4-connected region holding
# the rotating bottom (r < R_s, h = 0) turns with the disk (omega = 1), the band counts 1/2, the
# rest stands still.
#
# ## 3. The refresh

# %%
u_before = graph.strength.copy()
nodes = refresh_sites(scene, b1.sites)       # node numbers: the band and its nearest neighbours
xi = rng.random(nodes.size)
new_u = strength_rule.from_xi(scene.u_max().reshape(-1)[nodes], scene.disorder, xi)
positions = graph.update(nodes, new_u)       # rewrites the arcs touching them, in place
print(f"{nodes.size} sites redrawn; graph.update rewrote {positions.size} CSR positions "
      f"({np.unique(positions).size} distinct arcs of {graph.n_arcs})")

draw_refresh(scene, u_before, graph.strength, b1, nodes,
             path=OUT / "03_refresh.png", alt="the refreshed strengths")

# %% [markdown]
# After each band the strengths of the band's sites and their nearest neighbours are redrawn
# (refresh rule `nn`, the paper's): `refresh_sites(scene, band.sites)` gives the sites, each gets a
# fresh u = u_max (alpha + (1 - alpha) xi), and `graph.update(nodes, u)` rewrites only the CSR
# positions of the arcs touching them, in place. On the surface and the axis u_max = 0, so those
# sites stay at 0.
#
# ## 4. The next band

# %%
b2 = minimal_band(scene, graph.strength, engine="networkx")
describe(b2)
shared = {tuple(s) for s in b1.sites.tolist()} & {tuple(s) for s in b2.sites.tolist()}
print(f"{len(shared)} of its {len(b2)} sites are sites of the first band")
assert len(shared) > len(b2) / 2   # what the text below says

draw_band(scene, graph.strength, b2, "Step 4: the next band on the refreshed field", previous=b1,
          path=OUT / "04_next_band.png", alt="the next band")

# %% [markdown]
# The dashed line is the previous band. The two bands share most of their sites: a refresh moves
# the band only locally, which is why successive bands are correlated and error bars need the
# autocorrelation time.
#
# ## 5. The ensemble builds the zone
#
# `Simulation(scene, rng=SEED)` repeats steps 2-4. Its first two bands are exactly the two above
# (same seed, same sequence of draws, and every engine returns the same band): the first cell
# below checks it. omega(r, h) is the mean of the one-band fields over the bands kept after the
# burn-in; the surface profile omega(r, H) is fitted by (1 - erf((r - R_c)/W))/2.

# %%
sim = Simulation(scene, rng=SEED)
for mine in (b1, b2):
    theirs = sim.step()
    assert band_difference(mine, theirs) is None, band_difference(mine, theirs)

sim = Simulation(scene, rng=SEED)
snapshots = []
for n in (1, 10, 100, 1000):
    sim.run(n - sim.n, progress=False)
    snapshots.append((n, sim.result()))


def pm(value, err):
    if not np.isfinite(value):
        return "n/a"
    return f"{value:.2f} +- {err:.2f}" if np.isfinite(err) else f"{value:.2f}"


rows = [f"| {n} | {res.burn_in} | {res.m:.3f} | {pm(res.surface.position, res.surface.position_err)} "
        f"| {pm(res.surface.width, res.surface.width_err)} | `{res.surface.status}` |"
        for n, res in snapshots]
display(Markdown("| bands | burn-in dropped | m = omega(0, H) | R_c | W | fit status |\n"
                 "|---|---|---|---|---|---|\n" + "\n".join(rows)))

last = snapshots[-1][1]
print(f"after {last.bands} bands: burn-in {last.burn_in} bands; tau_int of the band cost "
      f"{last.tau_int['cost']:.2f} bands, of the mean random part xi {last.tau_int['mean_xi']:.2f} "
      f"bands; {100 * (1 - last.m):.0f}% of the bands closed")
# what the text below says about this lattice
assert snapshots[0][1].surface.status == "narrower_than_lattice"
assert last.m < 1 and last.surface.status == "at_boundary"

draw_ensemble(scene, snapshots, SEED, path=OUT / "05_ensemble.png",
              alt="omega after 1, 10, 100, 1000 bands")

# %% [markdown]
# One band is a step one site wide (status `narrower_than_lattice`: no width can be fitted). With
# few bands the profile is a staircase of single bands. With 1000 bands the burn-in (MSER-5 on the
# series of band costs and of the mean strength, rounded up to whole blocks) is dropped, the zone
# is smooth, and the errors come from a jackknife over blocks of bands (honest when the blocks are
# much longer than the integrated autocorrelation times tau_int printed above). The status
# `at_boundary` is honest: on this tiny lattice some of the bands are closed (m < 1), so the
# surface profile does not reach 1 at the axis: the zone is pressed against a boundary, and the fit
# is made but flagged rather than passed off as clean.
