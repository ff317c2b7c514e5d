"""Simplicial complexes of dimension <= 2: points, edges and triangles as NumPy arrays.

A complex is stored in canonical form: every edge row and triangle row is sorted
ascending, rows are unique and lexicographically ordered, and the closure holds (the
three edges of every triangle are in `edges`). Isolated points are vertices that no edge
uses; isolated edges are edges that no triangle uses. Any number of triangles may share
an edge (non-manifold), and any number of components is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armesh.geometry import core

__all__ = ["SimplicialComplex", "canonical_rows", "fan_triangles", "index_rows", "triangle_edges",
           "vertex_rows"]


def _sort_within(rows: np.ndarray) -> np.ndarray:
    """Each row sorted: min/max networks for widths 2 and 3 (np.sort along a short axis
    is a sort call per row, many times slower)."""
    if rows.shape[1] == 2:
        a, b = rows[:, 0], rows[:, 1]
        return np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    if rows.shape[1] == 3:
        a, b, c = rows[:, 0], rows[:, 1], rows[:, 2]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        first, mid = np.minimum(lo, c), np.maximum(lo, c)
        return np.stack([first, np.minimum(mid, hi), np.maximum(mid, hi)], axis=1)
    return np.sort(rows, axis=1)


def canonical_rows(rows: np.ndarray, width: int) -> np.ndarray:
    """Sort each row, drop rows with a repeated vertex, and unique the rest."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, width)
    if len(rows) == 0:
        return np.zeros((0, width), dtype=np.int64)
    rows = _sort_within(rows)
    distinct = np.all(rows[:, 1:] != rows[:, :-1], axis=1)
    rows = rows[distinct]
    if len(rows) == 0:
        return np.zeros((0, width), dtype=np.int64)
    # one int64 key per row, ordered as the rows are lexicographically: sorting a column
    # is many times faster than np.unique(axis=0) (a sort of structured rows)
    lo, span = int(rows.min()), int(rows.max()) - int(rows.min()) + 1
    if span ** width >= 2 ** 62:
        return np.unique(rows, axis=0)
    key = np.zeros(len(rows), dtype=np.int64)
    for k in range(width):
        key = key * span + (rows[:, k] - lo)
    key.sort()  # and drop repeats (np.unique here is a hash table, slower than a sort)
    key = key[np.concatenate([[True], key[1:] != key[:-1]])]
    out = np.empty((len(key), width), dtype=np.int64)
    for k in reversed(range(width)):
        key, digit = np.divmod(key, span)
        out[:, k] = digit + lo
    return out


def vertex_rows(vertices) -> np.ndarray:
    """`vertices` as an (N, 3) float64 array (anything empty: no rows); ValueError for
    another shape, which a reshape would have read as other vertices."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    if vertices.size == 0:
        return np.zeros((0, 3))
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be an (N, 3) array, got shape {vertices.shape}")
    return vertices


def fan_triangles(corners: np.ndarray) -> np.ndarray:
    """The triangles of (F, k) polygons, k >= 3, fanned from each one's first corner, in
    polygon order (as the OBJ, OFF and PLY readers triangulate)."""
    k = corners.shape[1]
    fans = [corners[:, [0, j + 1, j + 2]] for j in range(k - 2)]
    return np.stack(fans, axis=1).reshape(-1, 3)


def index_rows(rows, width: int, name: str) -> np.ndarray:
    """`rows` as an (M, width) int64 array of vertex indices (None: no rows); ValueError
    naming `name` for another shape, or for indices that are not whole numbers."""
    if rows is None:
        return np.zeros((0, width), dtype=np.int64)
    rows = np.asarray(rows)
    if rows.size == 0:
        return np.zeros((0, width), dtype=np.int64)
    if rows.ndim != 2 or rows.shape[1] != width:
        raise ValueError(f"{name} must be an (M, {width}) array of vertex indices, got "
                         f"shape {rows.shape}")
    if rows.dtype.kind == "f" and not (np.isfinite(rows).all() and (rows == np.round(rows)).all()):
        raise ValueError(f"{name} hold vertex indices that are not whole numbers")
    if rows.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold integer vertex indices, got dtype {rows.dtype}")
    return rows.astype(np.int64)


def triangle_edges(triangles: np.ndarray) -> np.ndarray:
    """The (3T, 2) edges of sorted triangles, in triangle order: (a,b), (a,c), (b,c)."""
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    return np.stack([t[:, [0, 1]], t[:, [0, 2]], t[:, [1, 2]]], axis=1).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class SimplicialComplex:
    vertices: np.ndarray  # (N, 3) float64
    edges: np.ndarray  # (E, 2) int64, canonical, closure of triangles included
    triangles: np.ndarray  # (T, 3) int64, canonical

    @classmethod
    def from_simplices(cls, vertices, edges=None, triangles=None) -> "SimplicialComplex":
        """Build the canonical complex; triangle edges are added, degenerate simplices dropped.

        `vertices` (N, 3); `edges` (E, 2) and `triangles` (T, 3) vertex indices, or None.
        Raises ValueError for another shape or a fractional index (a (3, 2) array is not
        read as two vertices, nor index 2.5 as 2) and for an index out of range."""
        vertices = vertex_rows(vertices)
        tris = canonical_rows(index_rows(triangles, 3, "triangles"), 3)
        given = index_rows(edges, 2, "edges")
        all_edges = canonical_rows(np.concatenate([given, triangle_edges(tris)]), 2)
        for name, rows in (("triangle", tris), ("edge", all_edges)):
            if len(rows) and (rows.min() < 0 or rows.max() >= len(vertices)):
                raise ValueError(
                    f"{name} index out of range: complex has {len(vertices)} vertices, "
                    f"indices span {rows.min()}..{rows.max()}"
                )
        return cls(vertices, all_edges, tris)

    # ----------------------------------------------------------------- sizes
    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_edges(self) -> int:
        return len(self.edges)

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    # ------------------------------------------------------------ incidences
    def edge_triangle_counts(self) -> np.ndarray:
        """Number of triangles incident to each edge, aligned with `edges`."""
        if self.n_triangles == 0:
            return np.zeros(self.n_edges, dtype=np.int64)
        n = max(self.n_vertices, 1)
        keys = self.edges[:, 0] * n + self.edges[:, 1]
        tri_e = triangle_edges(self.triangles)
        tri_keys = tri_e[:, 0] * n + tri_e[:, 1]
        positions = np.searchsorted(keys, tri_keys)
        return np.bincount(positions, minlength=self.n_edges)

    def boundary_edges(self) -> np.ndarray:
        """Edges of exactly one triangle."""
        return self.edges[self.edge_triangle_counts() == 1]

    def nonmanifold_edges(self) -> np.ndarray:
        """Edges of three or more triangles."""
        return self.edges[self.edge_triangle_counts() > 2]

    def isolated_edges(self) -> np.ndarray:
        """Edges of no triangle."""
        return self.edges[self.edge_triangle_counts() == 0]

    def isolated_points(self) -> np.ndarray:
        """Indices of vertices in no edge."""
        used = np.zeros(self.n_vertices, dtype=bool)
        used[self.edges.ravel()] = True
        return np.flatnonzero(~used)

    def component_labels(self) -> np.ndarray:
        """Connected-component label per vertex (edges connect, points stand alone)."""
        n = self.n_vertices
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        native = core.native()
        if native is not None:  # the same labels, without importing scipy (about 0.3 s)
            return native.component_labels(
                n, np.ascontiguousarray(self.edges, dtype=np.int64).reshape(-1, 2))
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        e = self.edges
        graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        _, labels = connected_components(graph, directed=False)
        return labels.astype(np.int64)

    def n_components(self) -> int:
        labels = self.component_labels()
        return int(labels.max() + 1) if len(labels) else 0

    # ------------------------------------------------------------ comparison
    def simplex_sets(self) -> tuple[set, set]:
        """Edges and triangles as sets of tuples, for order-free comparison."""
        return set(map(tuple, self.edges.tolist())), set(map(tuple, self.triangles.tolist()))

    def relabeled(self, new_index: np.ndarray) -> "SimplicialComplex":
        """The same complex with vertex i renamed new_index[i] (a permutation)."""
        new_index = np.asarray(new_index, dtype=np.int64)
        vertices = np.empty_like(self.vertices)
        vertices[new_index] = self.vertices
        return SimplicialComplex.from_simplices(
            vertices, new_index[self.edges], new_index[self.triangles]
        )

    def summary(self) -> dict:
        counts = self.edge_triangle_counts()  # once, not once per kind of edge
        return {
            "vertices": self.n_vertices,
            "edges": self.n_edges,
            "triangles": self.n_triangles,
            "components": self.n_components(),
            "boundary_edges": int((counts == 1).sum()),
            "nonmanifold_edges": int((counts > 2).sum()),
            "isolated_points": len(self.isolated_points()),
            "isolated_edges": int((counts == 0).sum()),
        }
