"""ARAP with a data term: the smooth solve of armesh.apps.deform, and the Kabsch fit it uses.

Why: the blended targets of armesh.apps.deform follow the skeleton but kink where skinning
weights change; this solve keeps the fine mesh locally rigid (as-rigid-as-possible)
while pulling it toward the targets, so short features keep their rotated rest shape
and long ones follow the handles. Over the fine complex's edges it minimizes

    E(y') = sum_i sum_{j in N(i)} w_ij |(y'_i - y'_j) - R_i (x_i - x_j)|^2
            + sum_i (m_i / L^2) |y'_i - y_i|^2

Weights: cotangent weights for triangle edges, (cot a + cot b) / 2 with every corner's
cotangent clamped to [0, 1000] (so w >= 0 and the matrix is SPD); loose edges (in no
triangle) get h / length, h the mean edge length. m_i is the vertex's barycentric
area plus h x half its loose edges' lengths: the energy approximates
int |grad u - (R - I)|^2 + |u - g|^2 / L^2 independently of the mesh resolution, and L
is the length over which kinks of the targets are smoothed (shorter features follow
the rotated rest shape, longer ones the targets). R_i starts as the given prior
rotation; each of `iterations` local/global rounds refits R_i by Kabsch on the fine
1-ring, pulled slightly toward that prior (weight 1% of the ring's
sum w |x_i - x_j|^2, which decides R_i where a ring is degenerate, e.g. on a wire),
and re-solves. The unknowns are displacements u = y' - x; the matrix 2 L_w + M / L^2
is factorized once (scipy splu, no pivoting: SPD).
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from armesh.geometry.complex import SimplicialComplex

__all__ = ["RANK_TOL", "arap_displacements", "kabsch"]

RANK_TOL = 1e-4  # a neighbourhood is degenerate when sigma_2 <= RANK_TOL * sigma_1
COT_MAX = 1e3  # clamp of each corner's cotangent
ROTATION_PRIOR = 1e-2  # pull of the local rotations toward the prior ones


# ------------------------------------------------------------------ Kabsch
def kabsch(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations R (k, 3, 3) maximizing tr(R h) (R p ~ q for h = sum p q^T), and
    whether each is determined (sigma_2 > RANK_TOL * sigma_1)."""
    u, s, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(u) * np.linalg.det(vt))
    vt[:, 2, :] *= np.where(sign == 0, 1.0, sign)[:, None]
    rot = np.swapaxes(vt, 1, 2) @ np.swapaxes(u, 1, 2)
    return rot, s[:, 1] > RANK_TOL * s[:, 0]



# ------------------------------------------------------------------ weights
def _cotangent_weights(x, triangles, n):
    """Symmetric (n, n) cotangent weights (corners clamped to [0, COT_MAX]) and the
    barycentric vertex areas."""
    t = triangles
    if len(t) == 0:
        return sparse.csr_matrix((n, n)), np.zeros(n)
    p0, p1, p2 = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    double_area = np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1)
    safe = np.where(double_area > 0, double_area, 1.0)
    rows, cols, vals = [], [], []
    for corner, a, b in ((p0, 1, 2), (p1, 2, 0), (p2, 0, 1)):  # corner opposite edge ab
        ea, eb = x[t[:, a]] - corner, x[t[:, b]] - corner
        cot = np.where(double_area > 0, np.einsum("ij,ij->i", ea, eb) / safe, 0.0)
        rows.append(t[:, a])
        cols.append(t[:, b])
        vals.append(np.clip(cot, 0.0, COT_MAX) / 2)
    w = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n))
    area = np.bincount(t.ravel(), np.repeat(double_area / 6, 3), minlength=n)
    return w + w.T, area


def _wire_weights(x, loose_edges, n, h):
    """Weights h / length for loose edges and h * (half their lengths) per vertex."""
    e = loose_edges
    length = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    with np.errstate(divide="ignore"):
        wt = np.where(length > 0, h / length, 0.0)
    w = sparse.csr_matrix((wt, (e[:, 0], e[:, 1])), shape=(n, n))
    mass = np.bincount(e.ravel(), np.repeat(h * length / 2, 2), minlength=n)
    return w + w.T, mass


def _fine_weights(fine: SimplicialComplex):
    """Edge weights (symmetric sparse) and vertex masses of the fine complex."""
    x, n = fine.vertices, fine.n_vertices
    h = float(np.linalg.norm(x[fine.edges[:, 0]] - x[fine.edges[:, 1]], axis=1).mean())
    w_tri, mass = _cotangent_weights(x, fine.triangles, n)
    w_wire, mass_wire = _wire_weights(x, fine.isolated_edges(), n, h)
    mass = mass + mass_wire
    positive = mass[mass > 0]
    floor = 1e-6 * positive.mean() if len(positive) else 1.0
    return (w_tri + w_wire).tocoo(), np.maximum(mass, floor)


def _directed(weights):
    """Directed edges (i, j, w) of a symmetric sparse weight matrix, w > 0 only."""
    keep = weights.data > 0
    return weights.row[keep], weights.col[keep], weights.data[keep]


def _factorize(weights, lam):
    """LU of 2 L_w + diag(lam), reused for every solve."""
    w = weights.tocsr()
    laplacian = sparse.diags(np.asarray(w.sum(axis=1)).ravel()) - w
    matrix = (2 * laplacian + sparse.diags(lam)).tocsc()
    from scipy.sparse.linalg import splu  # here: `armesh` imports this module for every command

    # SPD: no pivoting needed, and pivoting would spoil the fill-reducing ordering
    return splu(matrix, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                options={"SymmetricMode": True})


def _rhs(x, edges, rotations, lam, target):
    """sum_j w_ij (R_i + R_j - 2 I)(x_i - x_j) + lam_i g_i (displacement form)."""
    i, j, w = edges
    d = x[i] - x[j]
    turned = np.einsum("kab,kb->ka", rotations[i] + rotations[j], d) - 2 * d
    b = lam[:, None] * target
    for c in range(3):
        b[:, c] += np.bincount(i, w * turned[:, c], minlength=len(x))
    return b


def _local_rotations(x, u, edges, prior, prior_weight):
    """Kabsch per vertex of its weighted 1-ring, pulled toward `prior` rotations."""
    i, j, w = edges
    d, dn = x[i] - x[j], (x[i] + u[i]) - (x[j] + u[j])
    n = len(x)
    h = np.swapaxes(prior, 1, 2) * prior_weight[:, None, None]
    for r in range(3):
        for c in range(3):
            h[:, r, c] += np.bincount(i, w * d[:, r] * dn[:, c], minlength=n)
    return kabsch(h)[0]


def arap_displacements(fine: SimplicialComplex, target, prior, length: float,
                       iterations: int) -> np.ndarray:
    """(N, 3) displacements minimizing the energy of the module docstring: target (N, 3)
    displacements y - x, prior (N, 3, 3) rotations, L = length (fine has edges)."""
    x = fine.vertices
    weights, mass = _fine_weights(fine)
    lam = mass / length ** 2
    edges = _directed(weights)
    lu = _factorize(weights, lam)
    i, j, w = edges
    ring = np.bincount(i, w * np.einsum("ij,ij->i", x[i] - x[j], x[i] - x[j]),
                       minlength=len(x))
    prior_weight = ROTATION_PRIOR * ring + 1e-300
    u = lu.solve(_rhs(x, edges, prior, lam, target))
    for _ in range(iterations):
        rotations = _local_rotations(x, u, edges, prior, prior_weight)
        u = lu.solve(_rhs(x, edges, rotations, lam, target))
    return u
