"""Loading, cleaning, normalizing and saving simplicial complexes.

Formats: OBJ (`v`, `f`, `l`, `p`; polygons fan-triangulated from their first corner;
`#` comments anywhere in a line and `\\` line continuations),
OFF with its [ST][C][N] variants, STL and ASCII PLY (own readers, in `off`, `stl` and
`ply`: a file cut short is an error, not fewer triangles), binary PLY and GLB/GLTF
(through trimesh, which checks their lengths). Saving:
OBJ keeps isolated edges (`l`) and isolated points (`p`); PLY stores triangles only.

Cleanup on load, in this order:
1. coordinates must be finite and indices in range (else `MeshError`);
2. duplicate vertices are merged: exactly equal coordinates by default, or closer
   than `merge_tolerance` (single linkage) when it is > 0;
3. degenerate simplices (a repeated vertex after merging) and duplicates are dropped;
4. vertices no element references are dropped when the file has any element; a file
   with vertices only is a point cloud and keeps every vertex as a point;
5. normalization (on by default): bounding-box centre to the origin, longest side 1,
   so the complex lies in the cube [-0.5, 0.5]^3.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armesh.errors import InputError
from armesh.geometry import core, off, ply, stl
from armesh.geometry.complex import SimplicialComplex, canonical_rows, index_rows, vertex_rows

__all__ = ["MeshError", "LoadReport", "load", "read_arrays", "check_arrays", "clean",
           "clean_with_map", "unit_cube_frame", "normalize_unit_cube", "save", "atomic_write",
           "MESH_SUFFIXES"]

MESH_SUFFIXES = (".obj", ".off", ".ply", ".stl", ".glb", ".gltf")


class MeshError(InputError):
    """A mesh file that cannot be read or that holds invalid data."""


@dataclass
class LoadReport:
    path: str
    input_vertices: int = 0
    merged_vertices: int = 0
    unreferenced_vertices: int = 0
    degenerate_triangles: int = 0
    duplicate_triangles: int = 0
    center: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    scale: float = 1.0  # normalized = (original - center) * scale

    def as_dict(self) -> dict:
        return dict(self.__dict__)


# ----------------------------------------------------------------- writing
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_CREATE_MODE = 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_write(path, mode: str = "w"):
    """Write to a temporary file beside `path`, then rename: no partial output ever."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a folder; give the name of the file to write")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # not the temporary file's name, which the user never gave
        raise InputError(f"{path}: cannot write there ({exc.strerror})") from None
    try:
        with os.fdopen(fd, mode) as handle:
            yield handle
        os.chmod(tmp, _CREATE_MODE)  # mkstemp makes 0600; outputs get the usual umask
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def save(path, sc: SimplicialComplex) -> None:
    """Save as OBJ (points, edges, triangles) or PLY (triangles only), by suffix."""
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        with atomic_write(path, "w") as f:
            _write_obj(f, sc)
    elif suffix == ".ply":
        with atomic_write(path, "wb") as f:
            _write_ply(f, sc)
    else:
        raise MeshError(f"{path}: cannot save '{suffix}' files (use .obj or .ply)")


def _write_obj(f, sc: SimplicialComplex) -> None:
    f.write(f"# armesh: {sc.n_vertices} vertices, {sc.n_edges} edges, "
            f"{sc.n_triangles} triangles\n")
    if sc.n_vertices:
        np.savetxt(f, sc.vertices, fmt="v %.17g %.17g %.17g")
    if sc.n_triangles:
        np.savetxt(f, sc.triangles + 1, fmt="f %d %d %d")
    isolated_edges = sc.isolated_edges()
    if len(isolated_edges):
        np.savetxt(f, isolated_edges + 1, fmt="l %d %d")
    points = sc.isolated_points()
    if len(points):
        np.savetxt(f, points[:, None] + 1, fmt="p %d")


def _write_ply(f, sc: SimplicialComplex) -> None:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment armesh\n"
        f"element vertex {sc.n_vertices}\nproperty double x\nproperty double y\n"
        f"property double z\nelement face {sc.n_triangles}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    f.write(header.encode("ascii"))
    f.write(sc.vertices.astype("<f8").tobytes())
    faces = np.zeros(sc.n_triangles, dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    faces["n"] = 3
    faces["idx"] = sc.triangles
    f.write(faces.tobytes())


# ----------------------------------------------------------------- reading
def read_arrays(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw (vertices, edges, triangles) of a file, 0-based, before any cleanup."""
    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    if path.is_dir():
        raise MeshError(f"{path}: is a folder, not a mesh file")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"{path}: unknown mesh format '{suffix}' "
                        f"(known: {', '.join(MESH_SUFFIXES)})")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: empty file")
    try:
        if suffix == ".obj":
            return _read_obj(path)
        if suffix == ".off":
            vertices, triangles = off.read(path.read_text(encoding="utf-8-sig", errors="replace"))
            return _as_arrays(vertices, [], triangles)
        if suffix == ".stl":
            vertices, triangles = stl.read(path.read_bytes())
            return _as_arrays(vertices, [], triangles)
        if suffix == ".ply":
            return _read_ply(path)
        return _read_with_trimesh(path)
    except MeshError:
        raise
    except (ValueError, IndexError, KeyError, OSError, UnicodeDecodeError) as exc:
        raise MeshError(f"{path}: cannot parse file ({exc})") from None


def _obj_index(token: str, n_vertices: int, path, line_no: int) -> int:
    i = int(token.split("/", 1)[0])
    if i < 0:  # relative index
        i += n_vertices
    else:
        i -= 1
    if not 0 <= i < n_vertices:
        raise MeshError(f"{path}:{line_no}: vertex index {token} out of range "
                        f"(only {n_vertices} vertices defined so far)")
    return i


def _read_obj(path):
    """The compiled reader (geometry/csrc/obj_reader.cpp) where it applies: plain ASCII
    files without errors, the common case; else the reference below, which reads every
    other form and words every error (the two give the same arrays where both read)."""
    native = core.native()
    if native is not None:
        arrays = native.read_obj(Path(path).read_bytes())
        if arrays is not None:
            return arrays
    return _read_obj_reference(path)


def _obj_logical_lines(f):
    """(number of its first physical line, text) of each logical line of an OBJ file.

    The format continues a line that ends in a backslash on the next one; the pieces are
    joined with a space, so that no two numbers run together. A '#' then starts a comment
    anywhere in the joined line (exporters append them to `v` and `f` lines), so a
    continued comment hides the lines it continues into, as in C."""
    first_no, pieces = None, []
    for line_no, line in enumerate(f, 1):
        text = line.rstrip("\n")
        if first_no is None:
            first_no = line_no
        if text.endswith("\\"):
            pieces.append(text[:-1])
            continue
        pieces.append(text)
        yield first_no, " ".join(pieces).split("#", 1)[0]
        first_no, pieces = None, []
    if pieces:  # a backslash on the last line continues into nothing
        yield first_no, " ".join(pieces).split("#", 1)[0]


def _read_obj_reference(path):
    vertices, edges, triangles = [], [], []
    with open(path, "r", encoding="utf-8", errors="replace") as f:
        for line_no, line in _obj_logical_lines(f):
            parts = line.split()
            if not parts:
                continue
            kind = parts[0]
            try:
                if kind == "v":
                    vertices.append((float(parts[1]), float(parts[2]), float(parts[3])))
                elif kind in ("f", "l", "p"):
                    n = len(vertices)
                    idx = [_obj_index(t, n, path, line_no) for t in parts[1:]]
                    if kind == "f":
                        if len(idx) < 3:
                            raise MeshError(f"{path}:{line_no}: face with fewer than 3 corners")
                        triangles.extend((idx[0], idx[k], idx[k + 1])
                                         for k in range(1, len(idx) - 1))
                    elif kind == "l":
                        if len(idx) < 2:
                            raise MeshError(f"{path}:{line_no}: line with fewer than 2 points")
                        edges.extend(zip(idx[:-1], idx[1:]))
                    else:
                        edges.extend((i, i) for i in idx)  # points: marked as loops
            except MeshError:
                raise
            except (ValueError, IndexError):
                raise MeshError(f"{path}:{line_no}: malformed '{kind}' line: "
                                f"{line.strip()[:80]!r}") from None
    return _as_arrays(vertices, edges, triangles)


def _read_ply(path):
    data = path.read_bytes()
    fmt, _, _ = ply.read_header(data)
    if fmt == "ascii":
        vertices, triangles = ply.read_ascii(data)
        return _as_arrays(vertices, [], triangles)
    return _read_with_trimesh(path)


def _read_with_trimesh(path):
    import trimesh

    try:
        with np.errstate(invalid="ignore"):  # a signalling NaN: `check_arrays` names it
            loaded = trimesh.load(str(path), process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on bad files
        raise MeshError(f"{path}: cannot parse file ({type(exc).__name__}: {exc})") from None
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    return _as_arrays(vertices, [], faces)


def _as_arrays(vertices, edges, triangles):
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    t = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
    return v, e, t


def check_arrays(vertices, edges, triangles, where):
    """Raw arrays as float64 (N, 3) / int64 (E, 2), (T, 3) (None: no rows), checked as
    `load` checks a file: at least one vertex, all coordinates finite, indices in range.

    Raises MeshError naming `where` (a path, or e.g. "<arrays>"), also for arrays of
    another shape or fractional indices (not reshaped or truncated into a different mesh)."""
    try:
        v = vertex_rows(vertices)
        e, t = index_rows(edges, 2, "edges"), index_rows(triangles, 3, "triangles")
    except (TypeError, ValueError) as exc:
        raise MeshError(f"{where}: {exc}") from None
    if len(v) == 0:
        raise MeshError(f"{where}: no vertices")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(f"{where}: {int(bad.sum())} vertices have NaN or infinite "
                        f"coordinates (first: vertex {int(np.flatnonzero(bad)[0]) + 1})")
    n = len(v)
    for name, rows in (("edge", e), ("face", t)):
        if len(rows) and (rows.min() < 0 or rows.max() >= n):
            raise MeshError(f"{where}: {name} index out of range (the mesh has {n} vertices)")
    return v, e, t


# ----------------------------------------------------------------- cleanup
def unit_cube_frame(vertices: np.ndarray, min_extent: float = 0.0) -> tuple[np.ndarray, float]:
    """(center, scale) with (vertices - center) * scale in the unit cube: the bounding-box
    centre, and 1 / its longest side (1 when that side is not longer than `min_extent`,
    so a point or a speck is only centred)."""
    if len(vertices) == 0:
        return np.zeros(3), 1.0
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    return (lo + hi) / 2, (1.0 / extent if extent > min_extent else 1.0)


def normalize_unit_cube(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Centre the bounding box at 0 and scale its longest side to 1: (vertices, center,
    scale) as `unit_cube_frame` gives them."""
    center, scale = unit_cube_frame(vertices)
    return ((vertices - center) * scale if len(vertices) else vertices), center, scale


def _merge_map(vertices: np.ndarray, tolerance: float) -> np.ndarray:
    """Index of the representative of each vertex (first occurrence wins)."""
    if tolerance > 0:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
        n = len(vertices)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        _, group = connected_components(graph, directed=False)
    else:
        _, group = np.unique(vertices, axis=0, return_inverse=True)
        group = group.ravel()
    first = np.full(group.max() + 1 if len(group) else 0, len(vertices), dtype=np.int64)
    np.minimum.at(first, group, np.arange(len(vertices)))
    return first[group]


def clean(vertices, edges, triangles, *, merge_tolerance: float = 0.0, report=None):
    """Merge duplicates, drop degenerate/duplicate/unreferenced; returns a complex."""
    return clean_with_map(vertices, edges, triangles, merge_tolerance=merge_tolerance,
                          report=report)[0]


def clean_with_map(vertices, edges, triangles, *, merge_tolerance: float = 0.0, report=None):
    """`clean`'s complex and, for every input vertex, its index in that complex (-1 for
    the vertices clean drops; merged duplicates share their representative's index)."""
    if not merge_tolerance >= 0:  # NaN too
        raise ValueError(f"merge_tolerance must be a distance >= 0, got {merge_tolerance}")
    report = report or LoadReport(path="<arrays>")
    report.input_vertices = len(vertices)
    points = edges[edges[:, 0] == edges[:, 1]][:, 0]
    edges = edges[edges[:, 0] != edges[:, 1]]
    rep = np.arange(len(vertices))
    if len(vertices):
        rep = _merge_map(vertices, merge_tolerance)
        report.merged_vertices = int(len(vertices) - len(np.unique(rep)))
        edges, triangles, points = rep[edges], rep[triangles], rep[points]
    sorted_t = np.sort(triangles, axis=1)
    degenerate = np.any(sorted_t[:, 1:] == sorted_t[:, :-1], axis=1)
    report.degenerate_triangles = int(degenerate.sum())
    tris = canonical_rows(sorted_t[~degenerate], 3)
    report.duplicate_triangles = int((~degenerate).sum() - len(tris))
    edges = edges[edges[:, 0] != edges[:, 1]]

    has_elements = len(edges) + len(tris) + len(points) > 0
    if has_elements:
        used = np.zeros(len(vertices), dtype=bool)
        used[edges.ravel()] = used[tris.ravel()] = used[points] = True
    else:  # a point cloud: every distinct vertex is a point
        used = np.zeros(len(vertices), dtype=bool)
        if len(vertices):
            used[np.unique(rep)] = True
    report.unreferenced_vertices = int(len(vertices) - used.sum() - report.merged_vertices)
    new_index = np.cumsum(used) - 1
    sc = SimplicialComplex.from_simplices(vertices[used], new_index[edges], new_index[tris])
    raw_to_clean = np.where(used[rep], new_index[rep], -1).astype(np.int64)
    return sc, raw_to_clean


def load(path, *, normalize: bool = True, merge_tolerance: float = 0.0):
    """Load, clean and (by default) normalize a mesh file: (complex, LoadReport)."""
    vertices, edges, triangles = check_arrays(*read_arrays(path), where=path)
    report = LoadReport(path=str(path))
    sc = clean(vertices, edges, triangles, merge_tolerance=merge_tolerance, report=report)
    if normalize:
        vertices_n, center, scale = normalize_unit_cube(sc.vertices)
        sc = SimplicialComplex(vertices_n, sc.edges, sc.triangles)
        report.center, report.scale = center.tolist(), scale
    return sc, report
