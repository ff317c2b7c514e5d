"""Editing a fine mesh file through a coarse skeleton (the ARMesh paper's editing
application): `armesh edit`.

Why a module of its own: armesh.apps.skeleton makes the handles and armesh.apps.deform moves
arrays; what is left is the file work that keeps an edit honest and the output faithful.
`edit_file` re-reads the fine file and requires its sha256 to match the skeleton's
sidecar, so a skeleton is used only with the exact file it was made from. The
deformation is solved on io.clean's complex (merged duplicates move together); vertices
no element references move as lone points. Output: for an OBJ input and OBJ output,
only the three coordinates of every `v` line are replaced (extra tokens such as colours,
every other line and all line endings stay byte-identical); otherwise the raw arrays are
written with io.save (OBJ or PLY, in io.save's canonical form: duplicate and degenerate
triangles dropped).
"""

from __future__ import annotations

import re
from itertools import islice
from pathlib import Path

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.apps.deform import ITERATIONS, SMOOTHING, displacements
from armesh.geometry.io import (MeshError, atomic_write, check_arrays, clean_with_map,
                                read_arrays, save)
from armesh.apps.skeleton import Skeleton, file_sha256, load_skeleton

__all__ = ["edit_file"]


# ------------------------------------------------------------------ checks
def _check_fine_matches(skeleton: Skeleton, fine_path, n_raw, skeleton_path) -> None:
    if skeleton.fine_sha256 is None:
        raise MeshError(f"{skeleton_path}: the sidecar records no fine file (made from "
                        "arrays); use armesh.apps.deform.deform")
    if file_sha256(fine_path) != skeleton.fine_sha256:
        raise MeshError(f"{fine_path}: not the mesh that {skeleton_path} was made from "
                        f"(sha256 differs from {skeleton.fine_name}'s; rerun armesh skeleton)")
    if n_raw != skeleton.n_fine_vertices:
        raise MeshError(f"{fine_path}: has {n_raw} vertices, the sidecar of {skeleton_path} "
                        f"expects {skeleton.n_fine_vertices}")


def _read_moved(path, n_vertices) -> np.ndarray:
    vertices = read_arrays(path)[0]
    if len(vertices) != n_vertices:
        raise MeshError(f"{path}: the moved skeleton has {len(vertices)} vertices, the "
                        f"skeleton has {n_vertices} (move vertices; do not add or delete any)")
    check_arrays(vertices, None, None, path)
    return vertices


def _raw_displacements(raw, skeleton: Skeleton, moved, where, **options) -> np.ndarray:
    """Displacements of every raw vertex: solved on the cleaned complex (so merged
    duplicates move together), with unreferenced vertices appended as lone points."""
    vertices, edges, triangles = raw
    sc, raw_to_clean = clean_with_map(vertices, edges, triangles,
                                      merge_tolerance=skeleton.merge_tolerance)
    kept = raw_to_clean >= 0
    if np.any(skeleton.ancestor[kept] < 0) or np.any(skeleton.ancestor[~kept] >= 0):
        raise MeshError(f"{where}: the sidecar's ancestors do not fit this mesh")
    ancestor = np.full(sc.n_vertices, -1, dtype=np.int64)
    ancestor[raw_to_clean[kept]] = skeleton.ancestor[kept]
    loose = np.flatnonzero(~kept)
    solve_vertices = np.concatenate([sc.vertices, vertices[loose]])
    ancestor = np.concatenate([ancestor, np.full(len(loose), -1, dtype=np.int64)])
    bones = skeleton.complex
    u = displacements(solve_vertices, sc.edges, sc.triangles, bones.vertices, moved,
                      bones.edges, bones.triangles, ancestor, **options)
    out = np.empty_like(vertices)
    out[kept] = u[raw_to_clean[kept]]
    out[loose] = u[sc.n_vertices:]
    return out


# ------------------------------------------------------------------ OBJ rewrite
_TOKEN = re.compile(rb"[^\s#]+")  # a '#' starts a comment, even inside a token


def _is_v_line(line: bytes) -> bool:
    s = line.lstrip()
    return s[:1] == b"v" and (len(s) == 1 or s[1:2].isspace())


def _replace_coordinates(line: bytes, xyz) -> bytes:
    spans = [m.span() for m in islice(_TOKEN.finditer(line), 4)][1:]
    for (start, end), value in reversed(list(zip(spans, xyz, strict=True))):
        line = line[:start] + repr(float(value)).encode() + line[end:]
    return line


def _obj_line_groups(lines):
    """The physical lines of each OBJ line, and that line joined (a trailing backslash
    continues a line on the next, as the reader in geometry.io reads it)."""
    group = []
    for line in lines:
        group.append(line)
        if not line.rstrip(b"\r\n").endswith(b"\\"):
            yield group, _joined(group)
            group = []
    if group:
        yield group, _joined(group)


def _joined(group) -> bytes:
    body = [line.rstrip(b"\r\n") for line in group]
    body = [b[:-1] if b.endswith(b"\\") else b for b in body]
    return b" ".join(body) + group[-1][len(group[-1].rstrip(b"\r\n")):]


def _rewrite_obj(src, dst, vertices) -> None:
    """Copy an OBJ with only the coordinates of its `v` lines replaced (a `v` line
    continued over several lines is written as one)."""
    lines = Path(src).read_bytes().splitlines(keepends=True)
    out, k = [], 0
    for group, line in _obj_line_groups(lines):
        if not _is_v_line(line):
            out.extend(group)
            continue
        if k >= len(vertices):
            raise MeshError(f"{src}: more 'v' lines than the {len(vertices)} read")
        out.append(_replace_coordinates(line, vertices[k]))
        k += 1
    if k != len(vertices):
        raise MeshError(f"{src}: found {k} 'v' lines but read {len(vertices)} vertices")
    with atomic_write(dst, "wb") as f:
        f.write(b"".join(out))


# ------------------------------------------------------------------ editing
def edit_file(fine_path, skeleton_path, moved_path, out_path, *, smoothing: float = SMOOTHING,
              iterations: int = ITERATIONS) -> np.ndarray:
    """Deform the fine mesh file so it follows the moved skeleton; write out_path.

    Checks: the sidecar belongs to the skeleton OBJ and to the fine file (sha256), the
    moved skeleton has the skeleton's vertex count, all coordinates are finite. OBJ in and
    out: only `v` coordinates change, every other byte stays; otherwise io.save of the
    raw arrays. Returns the new raw vertex positions."""
    fine_path = Path(fine_path)
    raw = check_arrays(*read_arrays(fine_path), where=fine_path)
    skeleton = load_skeleton(skeleton_path)
    _check_fine_matches(skeleton, fine_path, len(raw[0]), skeleton_path)
    moved = _read_moved(moved_path, skeleton.n_vertices)
    new = raw[0] + _raw_displacements(raw, skeleton, moved, skeleton_path,
                                      smoothing=smoothing, iterations=iterations)
    check_arrays(new, None, None, f"{out_path} (result)")
    if fine_path.suffix.lower() == ".obj" and Path(out_path).suffix.lower() == ".obj":
        _rewrite_obj(fine_path, out_path, new)
    else:
        save(out_path, SimplicialComplex.from_simplices(new, raw[1], raw[2]))
    return new
