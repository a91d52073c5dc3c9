"""A tiny engine for the conformance protocol: heapq Dijkstra and the band rule, in plain Python.

    python reference_engine.py CASE_DIR            # prints 'cost VALUE' and 'r h' lines
    python reference_engine.py --other-side CASE_DIR  # ends on the last tied target (wrong)

Reads scene.json and strength.txt of one case written by ``shearzone conformance export``.
"""
import heapq
import json
import math
import sys
from collections import deque

other_side = "--other-side" in sys.argv
case = sys.argv[-1]
sc = json.load(open(f"{case}/scene.json"))["scene"]
rows = open(f"{case}/strength.txt").read().split("\n")
n_r, n_h = map(int, rows[0].split())
u = [float(x) for row in rows[1:n_r + 1] for x in row.split()]
H, R_s = sc["fill_height"], sc["split_radius"]
moves = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
if sc["stencil"] == 16:
    moves += [(1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)]
if sc["paths"] == "directed":
    moves = [m for m in moves if m[0] <= 0 and m[1] >= 0]
target = lambda v: v // n_h == 0 or v % n_h == H  # noqa: E731 - axis r = 0, surface h = H


def arcs_from(v):
    if target(v):
        return                                  # targets absorb
    r, h = divmod(v, n_h)
    for dr, dh in moves:
        if 0 <= r + dr < n_r and 0 <= h + dh < n_h:
            x, dl = (r + dr) * n_h + h + dh, math.sqrt(dr * dr + dh * dh)
            yield x, ((0.5 * u[v] + 0.5 * u[x]) * dl if sc["cost_rule"] == "midpoint" else u[x] * dl)


n, src = n_r * n_h, R_s * n_h
D = [math.inf] * n
D[src], heap = 0.0, [(0.0, src)]
while heap:                                     # rule 1: costs summed forward, every node
    d, v = heapq.heappop(heap)
    if d <= D[v]:
        for x, w in arcs_from(v):
            if d + w < D[x]:
                D[x] = d + w
                heapq.heappush(heap, (D[x], x))
preds = [[] for _ in range(n)]                  # tight arcs p -> x: D[p] + w == D[x]
for p in range(n):
    for x, w in arcs_from(p):
        if D[p] + w == D[x]:
            preds[x].append(p)
hop, queue = [None] * n, deque([src])           # rule 3: fewest steps along tight arcs
hop[src] = 0
succ = [[] for _ in range(n)]
for x in range(n):
    for p in preds[x]:
        succ[p].append(x)
while queue:
    v = queue.popleft()
    for x in succ[v]:
        if hop[x] is None:
            hop[x], _ = hop[v] + 1, queue.append(x)
C = min(D[t] for t in range(n) if target(t))
ends = [t for t in range(n) if target(t) and D[t] == C]
path = [ends[-1] if other_side else ends[0]]    # rule 2: the smallest node number
while path[-1] != src:
    x = path[-1]
    path.append(min(p for p in preds[x] if hop[p] == hop[x] - 1))
print("cost", C.hex())
for v in reversed(path):
    print(*divmod(v, n_h))
