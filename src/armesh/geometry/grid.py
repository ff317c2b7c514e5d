"""A grid of `levels` cells per axis over the unit cube [-0.5, 0.5]^3, and complexes
snapped to it.

The convention is BPT's and meshgpt-pytorch's: a coordinate maps to cell
floor((v + 0.5) * levels), clipped to the grid, and a cell stands for its centre.

Why snap before GSlim: GSlim puts every collapsed vertex on an endpoint or the midpoint
of its edge, so on a grid of 2^k cells every PSC position and offset is a binary
fraction, and at the fine levels, where most splits are, a short one. Its fp16 bytes then
carry few significant bits instead of the input's sub-cell noise, which a model would
otherwise have to predict: on 100 procedural shapes snapped to 256 cells, 71% of the
offsets' low bytes are 0 (33% unsnapped) and their entropy falls from 4.30 to 1.59 nats.
With levels <= 1024 a cell centre, and the difference of two, is exact in fp16; midpoints
of midpoints, deep in a PSC, can need more bits and are rounded as any offset is.
"""

from __future__ import annotations

import numpy as np

from armesh.errors import setting_problem
from armesh.geometry.complex import SimplicialComplex

__all__ = ["grid_cells", "cell_centres", "levels_problem", "check_levels", "snap_to_grid"]


def grid_cells(vertices, levels: int) -> np.ndarray:
    """(N, 3) coordinates in the unit cube -> (N, 3) int64 cells in [0, levels)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return np.clip(np.floor((v + 0.5) * levels), 0, levels - 1).astype(np.int64)


def cell_centres(cells, levels: int) -> np.ndarray:
    """Cells -> their centres in the unit cube (float64)."""
    return (np.asarray(cells, dtype=np.float64) + 0.5) / levels - 0.5


def levels_problem(levels, name: str = "levels") -> str | None:
    """None where `levels` is a whole number of cells >= 2, else "name=value; expected ..."."""
    return setting_problem(name, levels, int, lambda n: n >= 2,
                           "a whole number of grid cells >= 2")


def check_levels(levels, name: str = "levels") -> None:
    """A ValueError naming `name` unless `levels` is a whole number of cells >= 2."""
    problem = levels_problem(levels, name)
    if problem:
        raise ValueError(problem)


def snap_to_grid(sc: SimplicialComplex, levels: int) -> SimplicialComplex:
    """`sc` with every vertex moved to its cell's centre; vertices in one cell merge, and
    the simplices that degenerate or repeat are dropped (`io.clean`'s rules), as the
    face tokenizers drop them. The input's isolated edges and points are kept (an
    isolated edge whose ends merge becomes a point)."""
    from armesh.geometry.io import clean

    check_levels(levels)
    cells = grid_cells(sc.vertices, levels)
    lone_edges = np.asarray(sc.isolated_edges(), dtype=np.int64).reshape(-1, 2)
    merged = (cells[lone_edges[:, 0]] == cells[lone_edges[:, 1]]).all(axis=1)
    points = np.concatenate([sc.isolated_points(), lone_edges[merged, 0]]).astype(np.int64)
    edges = np.concatenate([lone_edges[~merged], np.stack([points, points], axis=1)])
    return clean(cell_centres(cells, levels), edges,
                 np.asarray(sc.triangles, dtype=np.int64).reshape(-1, 3))
