"""Helpers shared by the experiment scripts: the test meshes (data/meshes), Chamfer and
Hausdorff distances, a machine description."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MESH_DIR = ROOT / "data" / "meshes"
MESHES = ["suzanne", "woody", "beetle", "cow", "spot", "teapot", "fandisk", "stanford-bunny"]


def load_mesh(name):
    from armesh.geometry.io import load

    return load(MESH_DIR / f"{name}.obj")[0]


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
