"""Parts of low-poly shapes and their union into one complex.

A part is (vertices (n, 3), triangles (m, 3)): boxes, n-gon prisms, beams between two
points, solids of revolution. Winding is not kept consistent: the complex is
unoriented, and the renderer lights faces from both sides. Conventions: y is up; a
`ring` is a polygon (k, 2) in the plane of two axes.
"""

from __future__ import annotations

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import clean

__all__ = ["X_AXIS", "Y_AXIS", "Z_AXIS", "loft", "ngon", "rect", "box", "column", "beam",
           "lathe", "cylinder", "rotate_x", "union_of_parts"]

X_AXIS, Y_AXIS, Z_AXIS = np.eye(3)


def loft(centers, rings, e1, e2, caps=(True, True)):
    """Stack polygon rings (k, 2) placed at `centers` in the plane spanned by e1, e2,
    join consecutive rings by quads and optionally close the ends with fans."""
    n = len(rings[0])
    verts = [np.asarray(c, float) + r[:, :1] * e1 + r[:, 1:] * e2 for c, r in zip(centers, rings)]
    tris = []
    for level in range(len(rings) - 1):
        a, b = level * n, (level + 1) * n
        for j in range(n):
            k = (j + 1) % n
            tris += [(a + j, a + k, b + k), (a + j, b + k, b + j)]
    last = (len(rings) - 1) * n
    for start, closed in zip((0, last), caps):
        if closed:
            tris += [(start, start + j, start + j + 1) for j in range(1, n - 1)]
    return np.concatenate(verts), np.array(tris, dtype=np.int64)


def ngon(sides, rx, rz=None, phase=0.0):
    """Polygon of `sides` corners on an ellipse of half-axes rx, rz."""
    angles = phase + 2 * np.pi * np.arange(sides) / sides
    return np.stack([rx * np.cos(angles), (rx if rz is None else rz) * np.sin(angles)], 1)


def rect(hx, hz):
    """Rectangle of half-sides hx, hz, corners counter-clockwise from (-hx, -hz)."""
    return np.array([[-hx, -hz], [hx, -hz], [hx, hz], [-hx, hz]], float)


def _perpendicular_frame(axis):
    """Two unit vectors perpendicular to `axis`; for a vertical axis they are x and z,
    so boxes built along y stay axis-aligned."""
    u = axis / np.linalg.norm(axis)
    ref = X_AXIS if abs(u[0]) < 0.9 else Z_AXIS
    e1 = ref - ref.dot(u) * u
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(e1, u)


def box(lo, hi):
    """An axis-aligned box from corner `lo` to corner `hi`: a column of a rectangle,
    8 vertices (bottom ring, then top ring) and 12 triangles."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    half = (hi - lo) / 2
    mid = (lo + hi) / 2
    return column((mid[0], lo[1], mid[2]), (mid[0], hi[1], mid[2]), rect(half[0], half[2]))


def column(bottom, top, ring_bottom, ring_top=None, caps=(True, True)):
    """A vertical-section prism from `bottom` to `top` (both centres). The sections stay
    horizontal even when the column leans, so a splayed leg still sits flat on the
    floor and flush under a seat."""
    ring_top = ring_bottom if ring_top is None else ring_top
    return loft([bottom, top], [ring_bottom, ring_top], X_AXIS, Z_AXIS, caps)


def beam(a, b, width, height):
    """A rectangular bar from point a to point b (stretchers, rails, arms, star legs);
    `height` is measured along the world-up side of the bar where that is defined."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    u = axis / np.linalg.norm(axis)
    side = np.cross(Y_AXIS, u)
    if np.linalg.norm(side) < 1e-6:  # vertical bar
        e1, e2 = X_AXIS, Z_AXIS
    else:
        e1 = side / np.linalg.norm(side)
        e2 = np.cross(u, e1)
    return loft([a, b], [rect(width / 2, height / 2)] * 2, e1, e2)


def lathe(a, b, profile, sides, caps=(True, True), phase=0.0):
    """A solid (or open, without caps) of revolution about the segment a-b; `profile`
    lists (fraction along a-b, radius) from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    e1, e2 = _perpendicular_frame(b - a)
    centers = [a + s * (b - a) for s, _ in profile]
    rings = [ngon(sides, r, phase=phase) for _, r in profile]
    return loft(centers, rings, e1, e2, caps)


def cylinder(a, b, radius, sides, phase=0.0):
    return lathe(a, b, [(0.0, radius), (1.0, radius)], sides, phase=phase)


def rotate_x(parts, angle, pivot):
    """Tilt parts about the x axis through `pivot`; positive angles lean +y toward -z
    (a chair back reclining away from the front)."""
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
    pivot = np.asarray(pivot, float)
    return [((v - pivot) @ rot.T + pivot, t) for v, t in parts]


def union_of_parts(parts, decimals: int | None = None) -> SimplicialComplex:
    """Concatenate (vertices, triangles) parts into one complex; parts may intersect.

    Coincident corners are merged as on loading a file, so parts that touch at a corner
    share that vertex (a non-manifold junction, as in ShapeNet furniture). With
    `decimals`, coordinates are first rounded as a saved OBJ with that many decimals
    holds them, so corners that coincide only up to round-off (a leg top on a seat
    corner) merge too."""
    vertices = np.concatenate([v for v, _ in parts])
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    triangles = np.concatenate([t + o for (_, t), o in zip(parts, offsets)])
    if decimals is not None:
        vertices = np.round(vertices, decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    return clean(vertices, np.zeros((0, 2), dtype=np.int64), triangles)
