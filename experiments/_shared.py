"""Helpers shared by the experiment scripts: the test meshes (data/meshes), Chamfer and
Hausdorff distances, a machine description, one timed training step."""

from __future__ import annotations

import contextlib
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


def train_step(forward, optimizer, idx, doc, state=None, precision=None) -> None:
    """One packed-row step: next-token cross-entropy of `forward` (a GPT, or a compiled
    one) over (B, T) ids in documents `doc`, backward, `optimizer.step()`; the forward and
    the loss inside `precision` (an autocast context) when given."""
    import torch.nn.functional as F

    with precision or contextlib.nullcontext():
        logits = forward(idx[:, :-1], doc_ids=doc[:, :-1],
                         state=None if state is None else state[:, :-1])
        loss = F.cross_entropy(logits.float().flatten(0, 1), idx[:, 1:].flatten())
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
