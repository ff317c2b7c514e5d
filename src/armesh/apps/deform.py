"""Deforming a fine mesh so it follows its moved skeleton (armesh.apps.skeleton).

Why: a skeleton vertex stands for every fine vertex that collapsed into it, so an edit
of the coarse handles says how whole regions of the fine mesh should move. This module
turns that into new fine positions, from arrays only (no files; armesh.apps.edit does those),
in three steps.

1. Skeleton rotations. For every skeleton vertex a, R_a is the Kabsch (Procrustes) fit of
   its rest to its moved neighbourhood, as vectors from a: its 1-ring first; where that is
   degenerate (sigma_2 <= 1e-4 sigma_1 of the covariance, e.g. fewer than 3 non-collinear
   points) the neighbourhood grows ring by ring through its component, then to the 4, 8,
   16, ... nearest skeleton vertices, finally the whole skeleton. If even that is
   degenerate (K = 1, K = 2, a collinear skeleton) R_a is the smallest rotation turning
   the rest line into the moved line (the identity when nothing moved or K = 1); a turn
   about that line cannot be observed, so there rigid motions are reproduced up to it.
2. Targets, carried down the hierarchy. Every fine vertex x_i is projected to its closest
   point on the rest skeleton near its ancestor a (the triangles, loose edges and
   isolated points touching a's 1-ring: the part of the skeleton it collapsed into,
   never a part that is merely close in space). The barycentric coordinates b_k of
   that point on its skeleton simplex are hat-function weights (a partition of unity,
   1 at a skeleton vertex), and the target is the blend of those vertices' rigid motions

       y_i = sum_k b_k [R_k (x_i - s_k) + s'_k]      (s, s': rest and moved skeleton).

   A vertex without ancestor (-1: unreferenced vertices of the file) uses the nearest
   rest skeleton vertex. (The plain rule y_i = R_a (x_i - s_a) + s'_a, all weight on the
   ancestor, tears the mesh where ancestor regions meet and lets a region that is small
   in the fine mesh barely follow its handle; the blend fixes both.)
3. Smooth solve (armesh.apps.arap): ARAP over the fine complex's edges with a data term
   pulling every vertex toward its target over the length L, starting from the rotation
   nearest sum_k b_k R_k per vertex, with `iterations` (4) local/global rounds. L =
   `smoothing` (0.35) x the mean rest skeleton edge length (mean nearest-neighbour
   distance for a skeleton without edges, the fine bounding-box diagonal for K = 1).
   Vertices in no edge take their target. Larger `smoothing` gives smoother, stiffer
   edits that follow the handles less.

Exact properties (up to round-off): an identity edit returns the input (every R = I and
target = x: the right-hand side is zero); a rigid motion of the whole skeleton (K >= 3, not
collinear) moves the fine mesh by that motion (every R is its rotation, every target its
image, and y' = y has zero energy); a local edit moves the mesh near the handle most.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from armesh.apps.arap import arap_displacements, kabsch
from armesh.apps.deform_defaults import ITERATIONS, SMOOTHING
from armesh.geometry.complex import SimplicialComplex

__all__ = ["ITERATIONS", "SMOOTHING", "blended_rotations", "deform", "displacements",
           "skeleton_rotations", "skeleton_weights", "target_displacements"]



# ------------------------------------------------------------------ rotations
def _covariance(rest, moved, center, members) -> np.ndarray:
    p = rest[members] - rest[center]
    q = moved[members] - moved[center]
    return p.T @ q


def _line_rotation(h: np.ndarray) -> np.ndarray:
    """Smallest rotation turning the main rest direction of a rank <= 1 h into the
    moved one (identity when h is zero)."""
    u, s, vt = np.linalg.svd(h)
    if s[0] <= 0:
        return np.eye(3)
    a, b = u[:, 0], vt[0]
    c, axis = float(a @ b), np.cross(a, b)
    if c < -1 + 1e-12:  # opposite: half turn about any axis normal to a
        w = np.linalg.svd(a[None])[2][1]
        return 2 * np.outer(w, w) - np.eye(3)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _grown_rotation(center, rest, moved, adjacency) -> np.ndarray:
    """Rotation of one skeleton vertex whose 1-ring is degenerate: rings, then nearest
    vertices, then the whole skeleton, then the line fallback."""
    inside = np.zeros(len(rest), dtype=bool)
    inside[center] = True
    while True:
        grown = inside | (adjacency @ inside.astype(np.float64) > 0)
        if grown.sum() == inside.sum():
            break
        inside = grown
        rot, ok = kabsch(_covariance(rest, moved, center, inside)[None])
        if ok[0]:
            return rot[0]
    order = np.argsort(np.linalg.norm(rest - rest[center], axis=1), kind="stable")
    count = 4
    while True:
        h = _covariance(rest, moved, center, order[:count])
        rot, ok = kabsch(h[None])
        if ok[0]:
            return rot[0]
        if count >= len(rest):
            return _line_rotation(h)
        count *= 2


def skeleton_rotations(rest, moved, edges) -> np.ndarray:
    """(K, 3, 3) rotation per skeleton vertex: Kabsch of its 1-ring vectors, grown where
    degenerate (see the module docstring)."""
    rest, moved = np.asarray(rest, np.float64), np.asarray(moved, np.float64)
    k = len(rest)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    a = np.concatenate([edges[:, 0], edges[:, 1]])
    b = np.concatenate([edges[:, 1], edges[:, 0]])
    p, q = rest[b] - rest[a], moved[b] - moved[a]
    h = np.zeros((k, 9))
    for r in range(3):
        for c in range(3):
            h[:, 3 * r + c] = np.bincount(a, p[:, r] * q[:, c], minlength=k)
    rot, ok = kabsch(h.reshape(k, 3, 3))
    if not ok.all():
        adjacency = sparse.csr_matrix((np.ones(len(a)), (a, b)), shape=(k, k))
        for v in np.flatnonzero(~ok):
            rot[v] = _grown_rotation(v, rest, moved, adjacency)
    return rot


# ------------------------------------------------------------------ skinning
def _fill_ancestors(vertices, ancestor, rest) -> np.ndarray:
    """Ancestors with every -1 replaced by the nearest rest skeleton vertex."""
    ancestor = np.asarray(ancestor, dtype=np.int64).copy()
    missing = ancestor < 0
    if missing.any():
        from scipy.spatial import cKDTree  # here: importing it costs every command

        ancestor[missing] = cKDTree(rest).query(vertices[missing])[1]
    return ancestor


def _patch_candidates(skeleton: SimplicialComplex, rings: int = 2):
    """Per skeleton vertex a, the cells touching its (rings - 1)-ring: triangles
    (a, b, c), loose edges (a, b, b) and isolated points (a, a, a) as corner triples.
    Returns CSR-style (start (K + 1,), corners (S, 3)), cells grouped by vertex."""
    k = skeleton.n_vertices
    loose = skeleton.isolated_edges()
    points = np.repeat(skeleton.isolated_points()[:, None], 3, axis=1)
    cells = np.concatenate([skeleton.triangles, loose[:, [0, 1, 1]], points])
    owner = np.repeat(np.arange(len(cells)), 3)
    incidence = sparse.csr_matrix((np.ones(len(owner)), (cells.ravel(), owner)),
                                  shape=(k, len(cells)))
    e = skeleton.edges
    step = sparse.csr_matrix((np.ones(2 * len(e)), (e.ravel(), e[:, ::-1].ravel())),
                             shape=(k, k)) + sparse.identity(k, format="csr")
    for _ in range(rings - 1):
        incidence = step @ incidence
    incidence = incidence.tocsr()
    incidence.sort_indices()
    return incidence.indptr, cells[incidence.indices]


def _closest_on_triangles(p, a, b, c):
    """Squared distance from p to triangles abc (degenerate ones allowed) and the
    barycentric weights (M, 3) of the closest point."""
    ab, ac, ap = b - a, c - a, p - a
    d00, d01, d11 = (ab * ab).sum(1), (ab * ac).sum(1), (ac * ac).sum(1)
    d20, d21 = (ap * ab).sum(1), (ap * ac).sum(1)
    denom = d00 * d11 - d01 * d01
    proper = denom > 1e-12 * d00 * d11  # not degenerate
    safe = np.where(proper, denom, 1.0)
    v, w = (d11 * d20 - d01 * d21) / safe, (d00 * d21 - d01 * d20) / safe
    bary = np.stack([1 - v - w, v, w], axis=1)
    inside = proper & (bary >= 0).all(axis=1)
    q = a + v[:, None] * ab + w[:, None] * ac
    best = np.where(inside, ((p - q) ** 2).sum(1), np.inf)
    corners = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        x, y = corners[i], corners[j]
        xy = y - x
        length2 = (xy * xy).sum(1)
        s = np.clip(((p - x) * xy).sum(1) / np.where(length2 > 0, length2, 1.0), 0, 1)
        dist = ((p - x - s[:, None] * xy) ** 2).sum(1)
        better = dist < best
        best = np.where(better, dist, best)
        edge_bary = np.zeros_like(bary)
        edge_bary[:, i], edge_bary[:, j] = 1 - s, s
        bary = np.where(better[:, None], edge_bary, bary)
    return best, bary


def _closest_in_patch(vertices, ancestor, start, cells, skeleton_vertices):
    count = np.diff(start)[ancestor]
    owner = np.repeat(np.arange(len(vertices)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    pick = cells[start[ancestor][owner] + np.arange(len(owner)) - first]
    s = skeleton_vertices
    dist, bary = _closest_on_triangles(vertices[owner], s[pick[:, 0]], s[pick[:, 1]],
                                       s[pick[:, 2]])
    best = np.lexsort((dist, owner))[np.cumsum(count) - count]
    return pick[best], bary[best]


def skeleton_weights(vertices, ancestor, skeleton: SimplicialComplex, chunk: int = 8192):
    """Skinning weights: the closest point of each fine vertex on the rest skeleton
    near its ancestor (the cells touching the ancestor's 1-ring), as (corners (N, 3)
    skeleton ids, weights (N, 3) summing to 1): hat functions of the skeleton,
    restricted to the part of it the vertex collapsed into."""
    start, cells = _patch_candidates(skeleton)
    corners = np.zeros((len(vertices), 3), dtype=np.int64)
    weights = np.zeros((len(vertices), 3))
    for lo in range(0, len(vertices), chunk):
        part = slice(lo, lo + chunk)
        corners[part], weights[part] = _closest_in_patch(vertices[part], ancestor[part],
                                                         start, cells, skeleton.vertices)
    return corners, weights


def target_displacements(vertices, corners, weights, rest, moved, rotations) -> np.ndarray:
    """y_i - x_i = sum_k b_k [(R_k - I)(x_i - s_k) + (s'_k - s_k)] over the corners k
    of each vertex: the blend of the skeleton vertices' rigid motions applied to x_i."""
    out = np.zeros_like(vertices)
    for c in range(corners.shape[1]):
        a = corners[:, c]
        rel = vertices - rest[a]
        motion = np.einsum("nij,nj->ni", rotations[a], rel) - rel + (moved[a] - rest[a])
        out += weights[:, c, None] * motion
    return out


def blended_rotations(corners, weights, rotations) -> np.ndarray:
    """Per fine vertex, the rotation nearest to sum_k b_k R_k (polar decomposition)."""
    mix = np.einsum("nk,nkij->nij", weights, rotations[corners])
    return kabsch(np.swapaxes(mix, 1, 2))[0]


# ------------------------------------------------------------------ smooth solve
def _blend_length(rest, skeleton_edges, vertices) -> float:
    """Mean rest skeleton edge length (or nearest-neighbour distance, or diagonal)."""
    if len(skeleton_edges):
        e = skeleton_edges
        length = float(np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1).mean())
    elif len(rest) > 1:
        from scipy.spatial import cKDTree

        length = float(cKDTree(rest).query(rest, k=2)[0][:, 1].mean())
    else:
        length = 0.0
    if length <= 0:
        length = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    return length if length > 0 else 1.0


def _check_deform_inputs(vertices, rest, moved, ancestor):
    if rest.shape != moved.shape or rest.ndim != 2 or rest.shape[1] != 3 or not len(rest):
        raise ValueError(f"rest and moved skeletons must both be (K, 3), got {rest.shape} "
                         f"and {moved.shape}")
    if ancestor.shape != (len(vertices),):
        raise ValueError(f"need one ancestor per fine vertex ({len(vertices)}), got "
                         f"{ancestor.shape}")
    if len(ancestor) and (ancestor.min() < -1 or ancestor.max() >= len(rest)):
        raise ValueError(f"ancestors must lie in [-1, {len(rest)})")
    for name, arr in (("fine vertices", vertices), ("rest skeleton", rest),
                      ("moved skeleton", moved)):
        if not np.isfinite(arr).all():
            raise ValueError(f"{name}: NaN or infinite coordinates")


def displacements(vertices, edges, triangles, skeleton_rest, skeleton_moved,
                  skeleton_edges, skeleton_triangles, ancestor, *, smoothing: float = SMOOTHING,
                  iterations: int = ITERATIONS) -> np.ndarray:
    """(N, 3) displacements of the fine vertices; `deform` adds them to the input."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    rest = np.asarray(skeleton_rest, dtype=np.float64)
    moved = np.asarray(skeleton_moved, dtype=np.float64)
    ancestor = np.asarray(ancestor, dtype=np.int64)
    _check_deform_inputs(vertices, rest, moved, ancestor)
    if smoothing <= 0 or iterations < 0:
        raise ValueError("smoothing must be > 0 and iterations >= 0")
    skeleton = SimplicialComplex.from_simplices(rest, skeleton_edges, skeleton_triangles)
    fine = SimplicialComplex.from_simplices(vertices, edges, triangles)
    rotations = skeleton_rotations(rest, moved, skeleton.edges)
    corners, weights = skeleton_weights(vertices, _fill_ancestors(vertices, ancestor, rest),
                                        skeleton)
    target = target_displacements(vertices, corners, weights, rest, moved, rotations)
    if fine.n_edges == 0:
        return target
    length = smoothing * _blend_length(rest, skeleton.edges, vertices)
    prior = blended_rotations(corners, weights, rotations)
    u = arap_displacements(fine, target, prior, length, iterations)
    isolated = fine.isolated_points()
    u[isolated] = target[isolated]
    return u


def deform(vertices, edges, triangles, skeleton_rest, skeleton_moved, skeleton_edges,
           skeleton_triangles, ancestor, *, smoothing: float = SMOOTHING,
           iterations: int = ITERATIONS) -> np.ndarray:
    """New fine vertex positions following the moved skeleton; connectivity unchanged.

    vertices (N, 3), edges (E, 2), triangles (T, 3): the fine complex (0-based);
    skeleton_rest / skeleton_moved (K, 3) with skeleton_edges / skeleton_triangles (for
    the neighbourhoods); ancestor (N,) skeleton id per fine vertex, -1 = follow the
    nearest skeleton vertex. smoothing: blend length L in mean skeleton edge lengths;
    iterations: local/global ARAP rounds after the first solve."""
    vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return vertices + displacements(vertices, edges, triangles, skeleton_rest,
                                    skeleton_moved, skeleton_edges, skeleton_triangles,
                                    ancestor, smoothing=smoothing, iterations=iterations)
