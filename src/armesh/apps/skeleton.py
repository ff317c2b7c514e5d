"""The skeleton of a fine mesh: a coarse PSC state whose vertices are editing handles.

The skeleton is the PSC state with K vertices (points, edges, triangles): GSlim collapses
every fine vertex into one of the K survivors, its *ancestor* (the parent of PSC vertex t
is splits[t - 1].vsid). The ancestors tie each fine vertex to the part of the skeleton it
collapsed into, which is what armesh.apps.deform needs to carry a skeleton edit down to the
fine mesh. This module makes skeletons and keeps them in files; armesh.apps.edit applies them.

Files. `save_skeleton(sk, "S.obj")` writes S.obj (`v`/`l`/`f`/`p` lines through io.save;
vertex k is PSC vertex k) and the sidecar S.armesh.json:

    {"format": "armesh-skeleton", "version": 1, "fine_file": name (information only),
     "fine_sha256": hex digest of the fine file (null when made from arrays),
     "fine_vertices": its `v` count as read, "n_vertices": K,
     "merge_tolerance": as on loading, "gslim": GSlim settings,
     "skeleton_rest": K x 3 rest positions,
     "ancestor": one skeleton id per fine vertex of the file as read, -1 for vertices no
     element references}

`load_skeleton` checks that the OBJ and its sidecar belong together (vertex count, rest
positions); armesh.apps.edit.edit_file checks the sidecar against the fine file (sha256).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.gslim import GSlimSettings, encode_with_ids
from armesh.geometry.io import (MeshError, atomic_write, check_arrays, clean_with_map,
                                normalize_unit_cube, read_arrays, save)
from armesh.geometry.psc import PSC

__all__ = ["SIDECAR_FORMAT", "SIDECAR_VERSION", "Skeleton", "ancestors", "file_sha256",
           "load_skeleton", "make_skeleton", "save_skeleton", "sidecar_path"]

SIDECAR_FORMAT = "armesh-skeleton"
SIDECAR_VERSION = 1
SIDECAR_SUFFIX = ".armesh.json"
POSITION_TOL = 1e-6  # skeleton OBJ vs sidecar, relative to the skeleton's diagonal


# ------------------------------------------------------------------ hierarchy
def ancestors(psc: PSC, n_vertices: int) -> np.ndarray:
    """For every PSC vertex id, its ancestor (< n_vertices) in the state with n_vertices.

    The parent of vertex t >= 1 is splits[t - 1].vsid; ancestors are found by pointer
    jumping (anc = anc[anc] until every entry is below n_vertices)."""
    n = psc.n_vertices
    if not 1 <= n_vertices <= n:
        raise ValueError(f"n_vertices must lie in [1, {n}], got {n_vertices}")
    anc = np.zeros(n, dtype=np.int64)
    anc[1:] = psc.vsids()
    if np.any(anc[1:] >= np.arange(1, n)) or np.any(anc < 0):
        raise ValueError("PSC split i must split a vertex below i + 1")
    anc[:n_vertices] = np.arange(n_vertices)
    while np.any(anc >= n_vertices):
        anc = anc[anc]
    return anc


def file_sha256(path) -> str:
    """Hex sha256 of a file's bytes (read in 1 MiB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# ------------------------------------------------------------------ skeleton
@dataclass(eq=False)
class Skeleton:
    """A coarse PSC state as handles for a fine mesh.

    complex: the state with K vertices in the fine mesh's own coordinates (vertex k is
        PSC vertex k). ancestor: for every vertex of the fine file as read (raw `v`
        order, before merging/cleaning), the skeleton vertex it collapsed into; -1 for
        vertices no element references (they follow the nearest skeleton vertex)."""

    complex: SimplicialComplex
    ancestor: np.ndarray
    fine_sha256: str | None = None
    fine_name: str | None = None
    merge_tolerance: float = 0.0
    settings: dict = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return self.complex.n_vertices

    @property
    def n_fine_vertices(self) -> int:
        return len(self.ancestor)


def make_skeleton(source, n_vertices: int, settings: GSlimSettings | None = None, *,
                  merge_tolerance: float = 0.0, progress: bool = False) -> Skeleton:
    """Skeleton with n_vertices vertices of a mesh file, of raw (vertices, edges,
    triangles) arrays (0-based, as io.read_arrays returns them) or of a complex.

    The mesh is cleaned (io.clean) and normalized to the unit cube as `armesh encode`
    does, encoded with GSlim (`settings`, default GSlimSettings()), and the state with
    n_vertices is mapped back to the input's coordinates."""
    settings = GSlimSettings() if settings is None else settings
    if isinstance(source, (str, Path)):
        path = Path(source)
        raw = check_arrays(*read_arrays(path), where=path)
        sha, name, where = file_sha256(path), path.name, path
    else:
        if isinstance(source, SimplicialComplex):
            source = (source.vertices, source.edges, source.triangles)
        raw = check_arrays(*source, where="<arrays>")
        sha, name, where = None, None, "<arrays>"
    sc, raw_to_clean = clean_with_map(*raw, merge_tolerance=merge_tolerance)
    if not 1 <= n_vertices <= sc.n_vertices:
        raise ValueError(f"{where}: the skeleton needs 1 to {sc.n_vertices} vertices (the "
                         f"mesh's vertex count after cleaning), got {n_vertices}")
    unit, center, scale = normalize_unit_cube(sc.vertices)
    psc, psc_ids = encode_with_ids(SimplicialComplex(unit, sc.edges, sc.triangles), settings,
                                   progress)
    coarse = psc.lod(n_vertices=n_vertices)
    rest = coarse.vertices / scale + center
    ancestor_clean = ancestors(psc, n_vertices)[psc_ids]
    ancestor = np.where(raw_to_clean >= 0, ancestor_clean[np.maximum(raw_to_clean, 0)], -1)
    return Skeleton(SimplicialComplex(rest, coarse.edges, coarse.triangles), ancestor,
                    sha, name, float(merge_tolerance), settings.as_dict())


def sidecar_path(skeleton_path) -> Path:
    """S.obj -> S.armesh.json (beside the skeleton)."""
    return Path(skeleton_path).with_suffix(SIDECAR_SUFFIX)


def save_skeleton(skeleton: Skeleton, path) -> None:
    """Write the skeleton OBJ (io.save) and its sidecar JSON (see the module docstring)."""
    path = Path(path)
    if path.suffix.lower() != ".obj":
        raise MeshError(f"{path}: a skeleton is saved as .obj (it has edges and points)")
    record = {
        "format": SIDECAR_FORMAT, "version": SIDECAR_VERSION,
        "fine_file": skeleton.fine_name, "fine_sha256": skeleton.fine_sha256,
        "fine_vertices": skeleton.n_fine_vertices, "n_vertices": skeleton.n_vertices,
        "merge_tolerance": skeleton.merge_tolerance, "gslim": skeleton.settings,
        "skeleton_rest": skeleton.complex.vertices.tolist(),
        "ancestor": skeleton.ancestor.tolist(),
    }
    save(path, skeleton.complex)
    with atomic_write(sidecar_path(path), "w") as f:
        json.dump(record, f, separators=(",", ":"))


def _read_sidecar(side: Path, skeleton_path) -> dict:
    if not side.exists():
        raise MeshError(f"{skeleton_path}: its sidecar {side.name} is missing (armesh "
                        "skeleton writes both; keep them together or rerun it)")
    try:
        record = json.loads(side.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise MeshError(f"{side}: corrupt sidecar (not JSON; truncated?)") from None
    if not isinstance(record, dict) or record.get("format") != SIDECAR_FORMAT:
        raise MeshError(f"{side}: not an {SIDECAR_FORMAT} sidecar")
    if record.get("version") != SIDECAR_VERSION:
        raise MeshError(f"{side}: unsupported sidecar version {record.get('version')}")
    return record


def _parse_sidecar(record: dict, side: Path):
    """(rest (K, 3), ancestor (N,), fine sha256, merge tolerance), shapes and ranges
    checked."""
    try:
        k, n = record["n_vertices"], record["fine_vertices"]
        rest = np.asarray(record["skeleton_rest"], dtype=np.float64)
        ancestor = np.asarray(record["ancestor"])
        sha, tol = record["fine_sha256"], float(record["merge_tolerance"])
    except (KeyError, TypeError, ValueError) as exc:
        raise MeshError(f"{side}: corrupt sidecar (bad or missing field: {exc})") from None
    if not (isinstance(k, int) and isinstance(n, int) and k >= 1):
        raise MeshError(f"{side}: corrupt sidecar (n_vertices / fine_vertices)")
    if rest.shape != (k, 3) or not np.isfinite(rest).all():
        raise MeshError(f"{side}: corrupt sidecar (skeleton_rest must be {k} finite xyz rows)")
    if ancestor.size and ancestor.dtype.kind not in "iu":
        raise MeshError(f"{side}: corrupt sidecar (ancestor ids must be integers)")
    ancestor = ancestor.astype(np.int64)
    if ancestor.shape != (n,) or (n and (ancestor.min() < -1 or ancestor.max() >= k)):
        raise MeshError(f"{side}: corrupt sidecar (ancestor must be {n} ids in [-1, {k}))")
    if sha is not None and not isinstance(sha, str):
        raise MeshError(f"{side}: corrupt sidecar (fine_sha256)")
    return rest, ancestor, sha, tol


def load_skeleton(path) -> Skeleton:
    """Read a skeleton OBJ and its sidecar, checking that they belong together."""
    path = Path(path)
    vertices, edges, triangles = read_arrays(path)
    side = sidecar_path(path)
    record = _read_sidecar(side, path)
    rest, ancestor, sha, tol = _parse_sidecar(record, side)
    if len(vertices) != len(rest):
        raise MeshError(f"{path}: has {len(vertices)} vertices but its sidecar {side.name} "
                        f"describes a skeleton of {len(rest)}")
    check_arrays(vertices, None, None, path)
    extent = float(np.linalg.norm(np.ptp(rest, axis=0))) or 1.0
    if np.abs(vertices - rest).max() > POSITION_TOL * extent:
        raise MeshError(f"{path}: its vertices differ from the rest positions in "
                        f"{side.name} (edited in place? save the moved skeleton as "
                        "another file and pass it with --moved)")
    sc = SimplicialComplex.from_simplices(rest, edges, triangles)
    return Skeleton(sc, ancestor, sha, record.get("fine_file"), tol, record.get("gslim", {}))
