"""GSlim: generalized quadric simplification of a simplicial complex down to one vertex.

Follows the paper and libpsc (the authors' code):

- every simplex has a fundamental quadric Q(x) = x'Ax + 2b'x + c with A = I - sum e_i e_i'
  over its orthonormal tangent basis, b = -A p, c = p'Ap (p its barycentre): squared
  distance to a point, a line or a plane. Points are weighted by the vertex penalty,
  edges by length x penalty, triangles by area x penalty; a vertex sums the quadrics of
  its simplices divided by (dimension + 1);
- the edge penalty applies to boundary and non-manifold edges (not exactly two
  triangles, isolated edges included) and, graded by sharpness, to edges whose dihedral
  angle exceeds 45 degrees;
- candidate pairs are all edges plus the Delaunay edges between different components,
  and a contracted pair's candidates move to the survivor, so the candidate graph stays
  connected and the run always ends at one vertex;
- a pair's cost is Q_a + Q_b at the midpoint, then b, then a (strictly lower wins); the
  survivor is the endpoint at the chosen position (a for the midpoint);
- a collapse that turns a triangle's normal by more than arccos(0.2) is postponed: its
  cost becomes infinite until one of its vertices changes;
- after a collapse the survivor's quadric is the sum of both, and only its pairs are
  re-costed (a pair's cost depends on its two vertices only).

Where libpsc breaks equal costs by memory address, we order the heap by (cost key, tie
key, pair ids), so the output is byte-identical for the same input. Costs equal up to
round-off (flat regions, where every cost is zero) tie, and by default so do costs
within one bin of 2^(1/8) (9%); among ties the default tie key ("small-star") prefers
pairs whose endpoint stars are small, then shorter pairs. This keeps stars, and so
token counts, small at no measurable loss of accuracy. "short-edge" uses the length
only; "none" the pair ids only. `GSlimSettings.reference()` (exact costs, pair ids) is
the setting in which our sequence equals libpsc's wherever its costs are well separated.

Two implementations give the same output bit for bit: the compiled core (C++,
geometry/csrc, the default) and the Python reference in this file (`ReferenceGSlim`),
which runs where the core is not built (see geometry/core.py). To keep the bits equal,
every floating-point expression here is written out term by term in the order the C++
evaluates it (no NumPy reductions, whose summation order is NumPy's own).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import asdict, dataclass

import numpy as np

from armesh.geometry import core
from armesh.geometry.complex import SimplicialComplex, triangle_edges
from armesh.geometry.psc import (PSC, Replay, Split, SplitArrays, SplitList, V0, V1, E0, E1,
                                 E2, E3, F0, F1, F2)

__all__ = ["GSlimSettings", "check_penalties", "Collapse", "GSlim", "ReferenceGSlim",
           "NativeGSlim", "encode", "encode_with_ids", "simplify_to", "vertex_quadrics",
           "edge_penalty_weights", "candidate_pairs"]

INF = float("inf")
TIE_BREAKS = ("small-star", "short-edge", "none")


def check_penalties(penalties) -> None:
    """A ValueError unless `penalties` is the VEF weights: three finite numbers >= 0."""
    if len(penalties) != 3 or any(not math.isfinite(p) or p < 0 for p in penalties):
        raise ValueError(f"penalties must be three finite numbers >= 0, got {tuple(penalties)}")


@dataclass(frozen=True)
class GSlimSettings:
    penalties: tuple = (0.0, 1.0, 1.0)  # (vertex, edge, face)
    sharp_angle_deg: float = 45.0  # dihedral angle above which an edge is sharp
    flip_min_cos: float = 0.2  # postpone collapses turning a normal beyond arccos(this)
    topology_penalty: float = 1.0  # cost factor for pairs in different components
    tie_break: str = "small-star"  # or "short-edge", or "none" (pair ids only)
    tie_tolerance: float = 1e-12  # relative to diagonal^4: costs below count as equal (zero)
    cost_bins_per_octave: int = 8  # costs in one 2^(1/8) bin tie (0: exact comparison)
    joggle: bool = True  # Qhull's QJ: robust on flat, collinear, duplicate, cospherical input

    def __post_init__(self):
        check_penalties(self.penalties)
        if self.tie_break not in TIE_BREAKS:
            raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {self.tie_break!r}")
        if self.topology_penalty < 0:
            raise ValueError("topology_penalty must be >= 0")
        if self.cost_bins_per_octave < 0:
            raise ValueError("cost_bins_per_octave must be >= 0")

    @classmethod
    def reference(cls, **overrides) -> "GSlimSettings":
        """libpsc's setting: exact cost order, ties by pair ids only."""
        return cls(**{"tie_break": "none", "cost_bins_per_octave": 0, **overrides})

    def as_dict(self) -> dict:
        d = asdict(self)
        d["penalties"] = list(self.penalties)
        return d


# --------------------------------------------------------------- quadrics
# Vector arithmetic on (k, 3) arrays, written out so the order of every sum is fixed
# (left to right, as the compiled core sums): np.sum / np.linalg.norm / einsum would sum
# in an order of NumPy's choosing.
def _dot(u, v):
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def _cross(u, v):
    return np.stack([u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1], u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2],
                     u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]], axis=1)


def _norm(u):
    return np.sqrt(_dot(u, u))


def _sharp_cos(sharp_angle_deg: float) -> float:
    return math.cos(math.radians(sharp_angle_deg))


def edge_penalty_weights(sc: SimplicialComplex, sharp_angle_deg: float = 45.0) -> np.ndarray:
    """Per-edge factor of the edge penalty: 1 for edges without exactly two triangles,
    (cos(theta0) - cos) / (cos(theta0) + 1) for sharp edges, 0 otherwise."""
    counts = sc.edge_triangle_counts()
    weights = (counts != 2).astype(np.float64)
    two = np.flatnonzero(counts == 2)
    if len(two) == 0:
        return weights
    # the two triangles of each manifold edge (the lower index first), oriented
    # consistently across it
    n = max(sc.n_vertices, 1)
    tri_e = triangle_edges(sc.triangles)
    tri_keys = tri_e[:, 0] * n + tri_e[:, 1]
    order = np.argsort(tri_keys, kind="stable")
    keys = sc.edges[two, 0] * n + sc.edges[two, 1]
    first = np.searchsorted(tri_keys[order], keys)
    t1, t2 = order[first] // 3, order[first + 1] // 3
    a, b = sc.edges[two, 0], sc.edges[two, 1]
    c = sc.triangles[t1].sum(axis=1) - a - b
    d = sc.triangles[t2].sum(axis=1) - a - b
    p = sc.vertices
    n1 = _cross(p[b] - p[a], p[c] - p[a])
    n2 = _cross(p[a] - p[b], p[d] - p[b])
    norms = _norm(n1) * _norm(n2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(norms > 0, _dot(n1, n2) / norms, 1.0)
    cos0 = _sharp_cos(sharp_angle_deg)
    sharp = cos < cos0
    weights[two[sharp]] = np.clip((cos0 - cos[sharp]) / (cos0 + 1.0), 0.0, 1.0)
    return weights


def _fundamental(a, centers, scale):
    """(k, 10) rows a00 a01 a02 a11 a12 a22 b0 b1 b2 c of the quadric with A = a * scale
    (a: (k, 6) upper triangles), b = -A p, c = p'Ap = -b'p about the centers p."""
    a00, a01, a02, a11, a12, a22 = (a * scale[:, None]).T
    x, y, z = centers.T
    b0 = -(a00 * x + a01 * y + a02 * z)
    b1 = -(a01 * x + a11 * y + a12 * z)
    b2 = -(a02 * x + a12 * y + a22 * z)
    c = -(b0 * x + b1 * y + b2 * z)
    return np.column_stack([a00, a01, a02, a11, a12, a22, b0, b1, b2, c])


def vertex_quadrics(sc: SimplicialComplex, settings: GSlimSettings) -> np.ndarray:
    """(N, 10) accumulated quadric per vertex."""
    wv, we, wf = settings.penalties
    p = sc.vertices
    q = np.zeros((sc.n_vertices, 10))
    if wv > 0:
        eye = np.broadcast_to([1.0, 0.0, 0.0, 1.0, 0.0, 1.0], (len(p), 6))
        q += _fundamental(eye, p, np.full(len(p), wv))
    if we > 0 and sc.n_edges:
        weights = edge_penalty_weights(sc, settings.sharp_angle_deg) * we
        keep = weights > 0
        e = sc.edges[keep]
        vec = p[e[:, 1]] - p[e[:, 0]]
        length = _norm(vec)
        d = vec / np.where(length > 0, length, 1.0)[:, None]
        dx, dy, dz = d.T
        a = np.stack([1.0 - dx * dx, 0.0 - dx * dy, 0.0 - dx * dz, 1.0 - dy * dy,
                      0.0 - dy * dz, 1.0 - dz * dz], axis=1)
        qe = _fundamental(a, (p[e[:, 0]] + p[e[:, 1]]) / 2, length * weights[keep]) / 2
        np.add.at(q, e[:, 0], qe)  # in index order, as the core adds them
        np.add.at(q, e[:, 1], qe)
    if wf > 0 and sc.n_triangles:
        t = sc.triangles
        normal = _cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
        double_area = _norm(normal)
        nx, ny, nz = (normal / np.where(double_area > 0, double_area, 1.0)[:, None]).T
        a = np.stack([nx * nx, nx * ny, nx * nz, ny * ny, ny * nz, nz * nz], axis=1)
        centers = (p[t[:, 0]] + p[t[:, 1]] + p[t[:, 2]]) / 3
        qf = _fundamental(a, centers, double_area / 2 * wf) / 3
        for k in range(3):
            np.add.at(q, t[:, k], qf)
    return q


# ------------------------------------------------------------- candidates
def candidate_pairs(sc: SimplicialComplex, joggle: bool = True) -> np.ndarray:
    """Sorted unique (a, b), a < b: every edge plus Delaunay edges across components."""
    pairs = [sc.edges]
    labels = sc.component_labels()
    if sc.n_vertices > 1 and labels.max() > 0:
        pairs.append(_cross_component_pairs(sc.vertices, labels, joggle))
    out = np.concatenate(pairs).astype(np.int64)
    return np.unique(np.sort(out, axis=1), axis=0) if len(out) else out.reshape(0, 2)


def _cross_component_pairs(points, labels, joggle):
    from scipy.spatial import Delaunay, QhullError

    n = len(points)
    if n < 5:  # Qhull needs 5 points in 3-D; all pairs are few anyway
        a, b = np.triu_indices(n, 1)
    else:
        options = "Qbb Qc Qz Q12" + (" QJ" if joggle else "")
        try:
            tri = Delaunay(points, qhull_options=options)
        except QhullError:
            tri = Delaunay(points, qhull_options="Qbb Qc Qz Q12 QJ")
        tets = tri.simplices
        a = tets[:, [0, 0, 0, 1, 1, 2]].ravel()
        b = tets[:, [1, 2, 3, 2, 3, 3]].ravel()
        if tri.coplanar.size:  # points Qhull left out (duplicates): tie them to their neighbour
            a = np.concatenate([a, tri.coplanar[:, 0]])
            b = np.concatenate([b, tri.coplanar[:, 2]])
        real = (a < n) & (b < n)  # Qz adds a point at infinity with index n
        a, b = a[real], b[real]
    cross = labels[a] != labels[b]
    return np.stack([a[cross], b[cross]], axis=1)


# ------------------------------------------------------------------ state
@dataclass
class Collapse:
    """One contraction: t merged into s at `position`; labels describe the reverse split."""

    s: int
    t: int
    midpoint: bool
    position: tuple  # survivor position after the collapse
    offset: tuple  # t's position before minus `position`
    vertex_label: int
    edge_labels: dict  # far vertex -> E0..E3, for every edge of s after the collapse
    triangle_labels: dict  # (far, far) sorted -> F0..F2, for every triangle of s after
    cost: float


def _check_input(sc: SimplicialComplex) -> None:
    if sc.n_vertices == 0:
        raise ValueError("cannot simplify an empty complex")
    if not np.isfinite(sc.vertices).all():
        raise ValueError("cannot simplify a complex with NaN or infinite coordinates")


def _tie_tolerance(sc: SimplicialComplex, settings: GSlimSettings) -> float:
    """Costs at or below this tie at zero: the setting relative to diagonal^4."""
    diag = float(np.linalg.norm(np.ptp(sc.vertices, axis=0))) if sc.n_vertices > 1 else 1.0
    return settings.tie_tolerance * max(diag, 1e-300) ** 4


def _component_roots(sc: SimplicialComplex) -> np.ndarray:
    """Union-find parents to start from: every vertex points at its component's lowest id."""
    labels = sc.component_labels()
    lowest = np.full(labels.max() + 1, sc.n_vertices, dtype=np.int64)
    np.minimum.at(lowest, labels, np.arange(sc.n_vertices))
    return lowest[labels]


def _reconnect_pairs(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Index pairs joining the components `labels` of `points` (Delaunay edges), or every
    pair when they form one component already."""
    pairs = _cross_component_pairs(points, labels, True)
    if len(pairs) == 0:
        a, b = np.triu_indices(len(points), 1)
        pairs = np.stack([a, b], axis=1)
    return pairs


class ReferenceGSlim:
    """The Python reference: the mutable state of one simplification run; `run(stop_at)`
    collapses pairs. The compiled core (NativeGSlim) computes the same, faster."""

    def __init__(self, sc: SimplicialComplex, settings: GSlimSettings = GSlimSettings()):
        self.settings = settings
        _check_input(sc)
        n = sc.n_vertices
        self.n_input = n
        self.pos = [tuple(p) for p in sc.vertices.tolist()]
        self.quad = vertex_quadrics(sc, settings).tolist()
        self.nbr = [set() for _ in range(n)]
        for a, b in sc.edges.tolist():
            self.nbr[a].add(b)
            self.nbr[b].add(a)
        self.tris = [set() for _ in range(n)]
        for tri in map(tuple, sc.triangles.tolist()):
            for v in tri:
                self.tris[v].add(tri)
        self.alive = [True] * n
        self.n_alive = n
        self.version = [0] * n
        self.component = _component_roots(sc).tolist()  # union-find parents
        self.cand = [dict() for _ in range(n)]  # v -> {x: (child0, child1)}
        self.tie_tol = _tie_tolerance(sc, settings)
        self.tie_break = settings.tie_break
        self.cost_bins = settings.cost_bins_per_octave
        self.heap = []
        for a, b in candidate_pairs(sc, settings.joggle).tolist():
            pair = (a, b)
            self.cand[a][b] = self.cand[b][a] = pair
            self.heap.append(self._entry(pair))
        heapq.heapify(self.heap)
        self.collapses: list[Collapse] = []

    # ---------------------------------------------------------- cost
    def _root(self, v):
        comp = self.component
        while comp[v] != v:
            comp[v] = comp[comp[v]]
            v = comp[v]
        return v

    def _entry(self, pair, cost_override=None):
        a, b = pair
        qa, qb = self.quad[a], self.quad[b]
        q = [x + y for x, y in zip(qa, qb)]
        a00, a01, a02, a11, a12, a22, b0, b1, b2, c = q
        pa, pb = self.pos[a], self.pos[b]

        def value(x, y, z):
            v = (x * (a00 * x + 2.0 * (a01 * y + a02 * z + b0))
                 + y * (a11 * y + 2.0 * (a12 * z + b1)) + z * (a22 * z + 2.0 * b2) + c)
            return v if v > 0.0 else 0.0

        mid = ((pa[0] + pb[0]) * 0.5, (pa[1] + pb[1]) * 0.5, (pa[2] + pb[2]) * 0.5)
        best, where = value(*mid), 2
        cb = value(*pb)
        if cb < best:
            best, where = cb, 1
        ca = value(*pa)
        if ca < best:
            best, where = ca, 0
        if self.settings.topology_penalty != 1.0 and self._root(a) != self._root(b):
            best *= self.settings.topology_penalty
        if cost_override is not None:
            best = cost_override
        if best <= self.tie_tol:
            key = -INF
        elif self.cost_bins and best != INF:
            key = math.floor(math.log2(best) * self.cost_bins)
        else:
            key = best
        if self.tie_break == "none":
            tie = 0.0
        else:
            dx, dy, dz = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
            tie = dx * dx + dy * dy + dz * dz
            if self.tie_break == "small-star":  # star sizes at push time, then length
                tie = (len(self.nbr[a]) + len(self.nbr[b]) + len(self.tris[a])
                       + len(self.tris[b]), tie)
        return (key, tie, a, b, where, best, self.version[a], self.version[b])

    def _valid(self, entry) -> bool:
        a, b = entry[2], entry[3]
        return (self.alive[a] and self.alive[b] and entry[6] == self.version[a]
                and entry[7] == self.version[b] and self.cand[a].get(b) == (a, b))

    # ------------------------------------------------------ flip test
    def _flips(self, s, t, p) -> bool:
        """Would moving s and t to p turn a triangle with only one of them too far?"""
        limit = self.settings.flip_min_cos
        pos = self.pos
        for v, other in ((s, t), (t, s)):
            for tri in self.tris[v]:
                if other in tri:
                    continue
                i, j, k = tri
                a, b, c = pos[i], pos[j], pos[k]
                n0 = _normal(a, b, c)
                a2 = p if i == v else a
                b2 = p if j == v else b
                c2 = p if k == v else c
                n1 = _normal(a2, b2, c2)
                dot = n0[0] * n1[0] + n0[1] * n1[1] + n0[2] * n1[2]
                norms = math.sqrt((n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2])
                                  * (n1[0] * n1[0] + n1[1] * n1[1] + n1[2] * n1[2]))
                if norms > 0.0 and dot < limit * norms:
                    return True
        return False

    # ------------------------------------------------------ collapse
    def run(self, stop_at: int = 1, progress=None) -> None:
        """Collapse until `stop_at` vertices remain."""
        heap, heappop, heappush = self.heap, heapq.heappop, heapq.heappush
        while self.n_alive > stop_at:
            if not heap:
                self._reconnect()
                continue
            entry = heappop(heap)
            if not self._valid(entry):
                continue
            a, b, where, cost = entry[2], entry[3], entry[4], entry[5]
            s, t = (b, a) if where == 1 else (a, b)
            pa, pb = self.pos[a], self.pos[b]
            if where == 2:
                p = ((pa[0] + pb[0]) * 0.5, (pa[1] + pb[1]) * 0.5, (pa[2] + pb[2]) * 0.5)
            else:
                p = self.pos[s]
            if cost != INF and self._flips(s, t, p):
                heappush(heap, self._entry((a, b), cost_override=INF))
                continue
            self._collapse(s, t, where == 2, p, cost)
            if progress is not None:
                progress.update(1)

    def _collapse(self, s, t, midpoint, p, cost):
        nbr, tris = self.nbr, self.tris
        ns, nt = nbr[s], nbr[t]
        # labels of the reverse split, from the complex before the collapse
        vertex_label = V1 if t in ns else V0
        edge_labels = {}
        for x in ns:
            if x != t:
                edge_labels[x] = E0 if x not in nt else (E3 if _sorted3(s, t, x) in tris[s] else E2)
        for x in nt:
            if x != s and x not in ns:
                edge_labels[x] = E1
        ts, tt = tris[s], tris[t]
        triangle_labels = {}
        for tri in ts:
            if t not in tri:
                far = _far(tri, s)
                triangle_labels[far] = F2 if _sorted3(t, *far) in tt else F0
        for tri in tt:
            if s not in tri:
                far = _far(tri, t)
                if far not in triangle_labels:
                    triangle_labels[far] = F1
        pt = self.pos[t]
        offset = (pt[0] - p[0], pt[1] - p[1], pt[2] - p[2])
        self.collapses.append(Collapse(s, t, midpoint, p, offset, vertex_label, edge_labels,
                                       triangle_labels, cost))
        # topology: t's simplices move to s; degenerate ones drop, duplicates merge
        for x in nt:
            nbr[x].discard(t)
            if x != s:
                nbr[x].add(s)
                ns.add(x)
        ns.discard(t)
        nt.clear()
        for tri in tt:
            for v in tri:
                if v != t:
                    tris[v].discard(tri)
            if s in tri:
                continue
            new = _replace3(tri, t, s)
            if new not in ts:
                for v in new:
                    tris[v].add(new)
        tt.clear()
        # geometry and bookkeeping
        self.pos[s] = p
        self.quad[s] = [x + y for x, y in zip(self.quad[s], self.quad[t])]
        self.alive[t] = False
        self.n_alive -= 1
        self.version[s] += 1
        self.component[self._root(t)] = self._root(s)
        # candidates: t's pairs move to s in the same slot; s's own pair wins a clash
        cs = self.cand[s]
        for x, pair in self.cand[t].items():
            del self.cand[x][t]
            if x == s or x in cs:
                continue
            moved = (s, x) if pair[0] == t else (x, s)
            cs[x] = self.cand[x][s] = moved
        self.cand[t] = {}
        cs.pop(t, None)
        heappush, heap = heapq.heappush, self.heap
        for pair in cs.values():
            heappush(heap, self._entry(pair))

    def _reconnect(self):
        """No candidates left but several vertices: join components with fresh Delaunay edges."""
        alive = [v for v in range(self.n_input) if self.alive[v]]
        points = np.array([self.pos[v] for v in alive])
        labels = np.array([self._root(v) for v in alive])
        for i, j in _reconnect_pairs(points, labels).tolist():
            a, b = sorted((alive[i], alive[j]))
            if b not in self.cand[a]:
                self.cand[a][b] = self.cand[b][a] = (a, b)
                heapq.heappush(self.heap, self._entry((a, b)))

    # ------------------------------------------------------ results
    def current_complex(self) -> tuple[SimplicialComplex, np.ndarray]:
        """The complex now, its vertices renumbered in input order; and their input ids."""
        ids = np.flatnonzero(self.alive)
        new_index = np.full(self.n_input, -1, dtype=np.int64)
        new_index[ids] = np.arange(len(ids))
        edges = [(a, b) for a in ids.tolist() for b in self.nbr[a] if a < b]
        tris = {tri for a in ids.tolist() for tri in self.tris[a]}
        vertices = np.array([self.pos[v] for v in ids.tolist()], dtype=np.float64)
        sc = SimplicialComplex.from_simplices(
            vertices, new_index[np.array(edges, dtype=np.int64).reshape(-1, 2)],
            new_index[np.array(sorted(tris), dtype=np.int64).reshape(-1, 3)])
        return sc, ids

    def psc_vertex_ids(self) -> np.ndarray:
        """PSC id of every input vertex: the root is 0, the k-th removed is n - 1 - k."""
        if self.n_alive != 1:
            raise ValueError("the run has not reached one vertex")
        ids = np.empty(self.n_input, dtype=np.int64)
        for k, col in enumerate(self.collapses):
            ids[col.t] = self.n_input - 1 - k
        ids[self.alive.index(True)] = 0
        return ids

    def to_psc(self) -> PSC:
        """Reverse the collapses into vertex splits, with labels in libpsc's star order."""
        psc_id = self.psc_vertex_ids()
        input_id = np.argsort(psc_id).tolist()
        root = self.pos[input_id[0]]
        state = Replay(root)
        splits = []
        for col in reversed(self.collapses):
            s = int(psc_id[col.s])
            star = state.star_others(s)
            _, _, edge_others, tri_others = star
            topo = [col.vertex_label]
            topo += [col.edge_labels[input_id[a]] for a in edge_others]
            topo += [col.triangle_labels[_sorted2(input_id[a], input_id[b])]
                     for a, b in tri_others]
            split = Split(s, col.midpoint, col.offset, tuple(topo))
            state.apply(split, check=False, star=star)
            splits.append(split)
        return PSC(tuple(root), splits, {"gslim": self.settings.as_dict()})


def _normal(a, b, c):
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    vx, vy, vz = c[0] - a[0], c[1] - a[1], c[2] - a[2]
    return (uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)


def _sorted2(a, b):
    return (a, b) if a < b else (b, a)


def _sorted3(a, b, c):
    if a > b:
        a, b = b, a
    if b > c:
        b, c = c, b
        if a > b:
            a, b = b, a
    return (a, b, c)


def _far(tri, v):
    """The two vertices of a sorted triangle other than v, sorted."""
    i, j, k = tri
    return (j, k) if i == v else ((i, k) if j == v else (i, j))


def _replace3(tri, old, new):
    i, j, k = tri
    return _sorted3(new if i == old else i, new if j == old else j, new if k == old else k)


# ---------------------------------------------------------- compiled core
class NativeGSlim:
    """The same run in the compiled core (geometry/csrc/gslim.cpp): the same interface as
    ReferenceGSlim and the same output bit for bit. Only the Delaunay pairs between
    components (scipy's Qhull) are made here."""

    CHUNK = 50_000  # collapses per call: progress updates, and Ctrl-C between calls

    def __init__(self, sc: SimplicialComplex, settings: GSlimSettings = GSlimSettings()):
        _check_input(sc)
        self.settings = settings
        self.n_input = sc.n_vertices
        self._input = sc
        self._run = core.native().GSlimRun(
            np.ascontiguousarray(sc.vertices, dtype=np.float64),
            np.ascontiguousarray(sc.edges, dtype=np.int64).reshape(-1, 2),
            np.ascontiguousarray(sc.triangles, dtype=np.int64).reshape(-1, 3),
            tuple(float(x) for x in settings.penalties), _sharp_cos(settings.sharp_angle_deg),
            settings.flip_min_cos, settings.topology_penalty,
            TIE_BREAKS.index(settings.tie_break), _tie_tolerance(sc, settings),
            settings.cost_bins_per_octave)
        if sc.n_vertices > 1:
            labels = self._run.roots(np.arange(sc.n_vertices, dtype=np.int64))
            if (labels != labels[0]).any():
                cross = _cross_component_pairs(sc.vertices, labels, settings.joggle)
                self._run.add_pairs(np.ascontiguousarray(cross, dtype=np.int64))

    @property
    def n_alive(self) -> int:
        return self._run.n_alive

    def run(self, stop_at: int = 1, progress=None) -> None:
        """Collapse until `stop_at` vertices remain."""
        while self._run.n_alive > stop_at:
            before = self._run.n_alive
            finished = self._run.run(stop_at, self.CHUNK)
            if progress is not None:
                progress.update(before - self._run.n_alive)
            if not finished:
                self._reconnect()

    def _reconnect(self):
        alive = self._run.alive_ids()
        points = self._run.positions()[alive]
        pairs = alive[_reconnect_pairs(points, self._run.roots(alive))]
        self._run.add_pairs(np.ascontiguousarray(pairs, dtype=np.int64))

    def current_complex(self) -> tuple[SimplicialComplex, np.ndarray]:
        """The complex now, its vertices renumbered in input order; and their input ids."""
        ids = self._run.alive_ids()
        new_index = np.full(self.n_input, -1, dtype=np.int64)
        new_index[ids] = np.arange(len(ids))
        edges, triangles = self._run.current_simplices()
        sc = SimplicialComplex.from_simplices(self._run.positions()[ids], new_index[edges],
                                              new_index[triangles])
        return sc, ids

    def psc_vertex_ids(self) -> np.ndarray:
        """PSC id of every input vertex: the root is 0, the k-th removed is n - 1 - k."""
        if self.n_alive != 1:
            raise ValueError("the run has not reached one vertex")
        return self._run.psc_vertex_ids()

    def to_psc(self) -> PSC:
        """Reverse the collapses into vertex splits, with labels in libpsc's star order."""
        if self.n_alive != 1:
            raise ValueError("the run has not reached one vertex")
        root, vsid, midpoint, offset, topo, topo_offsets = self._run.to_splits()
        arrays = SplitArrays(vsid, midpoint.astype(bool), offset, topo, topo_offsets)
        # the splits rebuild the input exactly, so its simplices renumbered are the full
        # complex (tests/test_lod.py checks that on every mesh)
        psc_id = self.psc_vertex_ids()
        arrays.remember_full_complex(psc_id[self._input.edges], psc_id[self._input.triangles])
        splits = SplitList(arrays)
        return PSC(tuple(float(x) for x in root), splits, {"gslim": self.settings.as_dict()})

    @property
    def collapses(self) -> list[Collapse]:
        """The contractions so far, as ReferenceGSlim records them (for tests: slow)."""
        r = self._run.collapse_records()
        out = []
        for k in range(len(r["s"])):
            e0, e1 = r["edge_offsets"][k], r["edge_offsets"][k + 1]
            f0, f1 = r["triangle_offsets"][k], r["triangle_offsets"][k + 1]
            edge_labels = dict(zip(r["edge_far"][e0:e1].tolist(), r["edge_labels"][e0:e1].tolist()))
            triangle_labels = dict(zip(map(tuple, r["triangle_far"][f0:f1].tolist()),
                                       r["triangle_labels"][f0:f1].tolist()))
            out.append(Collapse(int(r["s"][k]), int(r["t"][k]), bool(r["midpoint"][k]),
                                tuple(r["position"][k].tolist()), tuple(r["offset"][k].tolist()),
                                int(r["vertex_label"][k]), edge_labels, triangle_labels,
                                float(r["cost"][k])))
        return out


def GSlim(sc: SimplicialComplex, settings: GSlimSettings = GSlimSettings()):
    """A run in the selected implementation (geometry/core.py): NativeGSlim where the
    compiled core is built, else ReferenceGSlim."""
    cls = NativeGSlim if core.native() is not None else ReferenceGSlim
    return cls(sc, settings)


# ------------------------------------------------------------- front ends
def _run(sc: SimplicialComplex, settings: GSlimSettings, stop_at: int, progress: bool):
    run = GSlim(sc, settings)
    bar = None
    if progress and sc.n_vertices - stop_at >= 2000:
        from tqdm import tqdm

        bar = tqdm(total=sc.n_vertices - stop_at, desc="GSlim", unit="collapse",
                   mininterval=0.5, leave=False)
    try:
        run.run(stop_at, bar)
    finally:
        if bar is not None:
            bar.close()
    return run


def encode(sc: SimplicialComplex, settings: GSlimSettings = GSlimSettings(),
           progress: bool = False) -> PSC:
    """Simplify to one vertex and return the PSC that rebuilds `sc`."""
    return _run(sc, settings, 1, progress).to_psc()


def encode_with_ids(sc: SimplicialComplex, settings: GSlimSettings = GSlimSettings(),
                    progress: bool = False) -> tuple[PSC, np.ndarray]:
    """`encode`, and the PSC id of every vertex of `sc` (GSlim.psc_vertex_ids)."""
    run = _run(sc, settings, 1, progress)
    return run.to_psc(), run.psc_vertex_ids()


def simplify_to(sc: SimplicialComplex, n_vertices: int,
                settings: GSlimSettings = GSlimSettings(), progress: bool = False):
    """GSlim's complex when `n_vertices` remain (vertices kept in input order)."""
    if not 1 <= n_vertices <= sc.n_vertices:
        raise ValueError(f"n_vertices must lie in [1, {sc.n_vertices}], got {n_vertices}")
    return _run(sc, settings, n_vertices, progress).current_complex()[0]
