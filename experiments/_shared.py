"""Helpers shared by the experiment scripts: the test meshes (data/meshes), Chamfer and
Hausdorff distances, a machine description, one timed training step, and `run_script`, which
reports a bad input in one line as the `armesh` command does."""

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


def input_errors() -> tuple:
    """What names a bad input: the library's errors (`armesh.errors.InputError`: a
    missing checkpoint, a corrupt cache, a broken mesh or token stream, ...), the OS's (a
    missing or unreadable file), and a failed `armesh` step that a script runs (which has
    printed its own one line). Imported only when a script fails, so a script's start
    pays nothing for it."""
    from subprocess import CalledProcessError

    from armesh.errors import InputError

    return (OSError, CalledProcessError, InputError)


def problem(exc) -> str:
    """The one line for a bad input; for a failed step, its status and command line."""
    import shlex
    from subprocess import CalledProcessError

    if isinstance(exc, CalledProcessError):
        command = exc.cmd if isinstance(exc.cmd, str) else shlex.join(map(str, exc.cmd))
        return f"a step failed with exit status {exc.returncode}: {command}"
    return str(exc)


def run_script(main) -> None:
    """Run a script's `main()` and exit with what it returns. A bad input stops the
    script with one line naming it and exit status 2, without a traceback; any other
    error (a bug) keeps its traceback."""
    try:
        status = main()
    except Exception as exc:  # re-raised unless it names a bad input
        if not isinstance(exc, input_errors()):
            raise
        from armesh.cli.common import EXIT_BAD_INPUT

        print(f"{Path(sys.argv[0]).name}: error: {problem(exc)}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)
    sys.exit(status)
