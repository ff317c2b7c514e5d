"""Points sampled uniformly on a simplicial complex given as plain arrays.

Triangles by area; a shape with no triangle (or zero total area) is sampled by length on
its edges, and one with neither gives its vertices, drawn with replacement. When there
are triangles, edges and points are ignored: a length and an area cannot be weighed
against each other. The draws come from `numpy.random.default_rng(seed)` alone, so a
(shape, n, seed) always gives the same points.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sample_surface"]


def sample_surface(vertices, edges, triangles, n: int, seed: int = 0) -> np.ndarray:
    """`n` points (n, 3) float64 on the triangles (vertices (N, 3), edges (E, 2) and
    triangles (T, 3) index arrays, either may be empty), else the edges, else the
    vertices; see the module docstring."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if len(v) == 0:
        raise ValueError("cannot sample points from an empty complex (no vertices)")
    if n < 1:
        raise ValueError(f"n must be positive, got {n}")
    rng = np.random.default_rng(seed)
    tris = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    points = _on_triangles(v, tris, n, rng) if len(tris) else None
    if points is None and len(edges):
        points = _on_edges(v, edges, n, rng)
    if points is None:
        points = v[rng.integers(0, len(v), size=n)]
    return points


def _on_triangles(v, tris, n, rng):
    a, b, c = v[tris[:, 0]], v[tris[:, 1]], v[tris[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    total = area.sum()
    if not (total > 0 and np.isfinite(total)):
        return None
    k = rng.choice(len(tris), size=n, p=area / total)
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)  # uniform on the triangle: (1-s) a + s(1-r2) b + s r2 c
    return ((1 - s)[:, None] * a[k] + (s * (1 - r2))[:, None] * b[k]
            + (s * r2)[:, None] * c[k])


def _on_edges(v, edges, n, rng):
    p, q = v[edges[:, 0]], v[edges[:, 1]]
    length = np.linalg.norm(q - p, axis=1)
    total = length.sum()
    if not (total > 0 and np.isfinite(total)):
        return None
    k = rng.choice(len(edges), size=n, p=length / total)
    t = rng.random(n)[:, None]
    return (1 - t) * p[k] + t * q[k]
