"""Helpers shared by the experiment scripts: the shared meshes, libpsc, sampling, Chamfer."""

from __future__ import annotations

import ctypes
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MESH_DIR = ROOT.parent / "shared" / "meshes"
MESHES = ["suzanne", "woody", "beetle", "cow", "spot", "teapot", "fandisk", "stanford-bunny"]


def load_mesh(name):
    from armesh.geometry.io import load

    return load(MESH_DIR / f"{name}.obj")[0]


def import_libpsc():
    ctypes.CDLL("libgomp.so.1", mode=ctypes.RTLD_GLOBAL)
    import libpsc

    return libpsc


def libpsc_input(sc, penalties=(0.0, 1.0, 1.0), jitter=1e-5, seed=42):
    """libpsc's own recipe on our cleaned complex: 1e-5 jitter (seed 42), boundary and
    graded sharp edges as weighted edges."""
    from armesh.geometry.gslim import edge_penalty_weights

    v = sc.vertices + np.random.RandomState(seed).randn(*sc.vertices.shape) * jitter
    w = edge_penalty_weights(sc) * penalties[1]
    keep = w > 0
    return (v, sc.edges[keep], sc.triangles, [penalties[0]] * sc.n_vertices,
            w[keep].tolist(), [penalties[2]] * sc.n_triangles, 1.0)


def sample_surface(vertices, edges, triangles, n=20000, seed=0):
    """Points by area from the triangles; by length from edges when there are none;
    the vertices themselves when there is neither."""
    rng = np.random.default_rng(seed)
    if len(triangles):
        a, b, c = (vertices[triangles[:, k]] for k in range(3))
        area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        if area.sum() > 0:
            idx = rng.choice(len(triangles), n, p=area / area.sum())
            r1, r2 = rng.random(n), rng.random(n)
            flip = r1 + r2 > 1
            r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
            return a[idx] + r1[:, None] * (b[idx] - a[idx]) + r2[:, None] * (c[idx] - a[idx])
    if len(edges):
        p, q = vertices[edges[:, 0]], vertices[edges[:, 1]]
        length = np.linalg.norm(q - p, axis=1)
        if length.sum() > 0:
            idx = rng.choice(len(edges), n, p=length / length.sum())
            t = rng.random(n)[:, None]
            return p[idx] + t * (q[idx] - p[idx])
    return vertices[rng.choice(len(vertices), n)]


def chamfer_hausdorff(x, y):
    """PointFlow-style Chamfer (mean squared NN distance, both ways, summed) and Hausdorff."""
    from scipy.spatial import cKDTree

    dxy, _ = cKDTree(y).query(x)
    dyx, _ = cKDTree(x).query(y)
    return float((dxy ** 2).mean() + (dyx ** 2).mean()), float(max(dxy.max(), dyx.max()))


def machine() -> str:
    import os

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {sys.version.split()[0]}, numpy {np.__version__}")
