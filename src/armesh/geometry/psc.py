"""Progressive simplicial complexes: vertex-split records, replay, levels of detail, files.

A PSC is a root position and a list of vertex splits. Split i creates vertex i + 1 from
vertex `vsid`; every prefix of the list is a valid, coarser complex. Each split holds

- `vsid`: the vertex to split (an id below the current vertex count);
- `midpoint`: True when the split vertex sat at the midpoint of the pair, so it moves by
  -offset while the new vertex lands at +offset; False when it keeps its position;
- `offset`: the new vertex's position minus the split vertex's current position;
- `topo`: one label per simplex of the star of `vsid`, ordered vertex, then its edges by
  ascending id, then its triangles by ascending id:
  V0=0 (new vertex only), V1=1 (and an edge s-t);
  for an edge s-a: E0=2 (stays), E1=3 (moves to t-a), E2=4 (plus t-a), E3=5 (plus t-a
  and triangle s-t-a); for a triangle s-a-b: F0=6 (stays), F1=7 (moves to t-a-b),
  F2=8 (plus t-a-b).

Ids: edges and triangles are numbered in creation order. E1 and F1 keep the simplex's id
(the simplex is moved in place); new simplices are appended, first the edge s-t, then per
star edge in order its t-a edge and s-t-a triangle, then per star triangle its t-a-b copy.
This is the numbering of libpsc (the paper authors' code), so orders agree with theirs.
"""

from __future__ import annotations

import gc
import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from armesh.errors import InputError
from armesh.geometry import core
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import atomic_write

__all__ = ["V0", "V1", "E0", "E1", "E2", "E3", "F0", "F1", "F2", "Split", "SplitArrays",
           "SplitList", "PSC",
           "PSCError", "Replay", "check_labels", "FORMAT_NAME", "FORMAT_VERSION",
           "FORBIDDEN_EDGE_LABELS", "PSC_SUFFIXES", "psc_format", "is_psc_path", "psc_stem",
           "LIBPSC_CODES", "LIBPSC_LABELS"]

V0, V1, E0, E1, E2, E3, F0, F1, F2 = range(9)
FORMAT_NAME = "armesh-psc"
FORMAT_VERSION = 1

# edge labels a triangle's label rules out for its two edges through the split vertex
FORBIDDEN_EDGE_LABELS = {F0: (E1,), F1: (E0,), F2: (E0, E1)}


# A replay costs about as much per split as mapping 25 rows of the full complex
# (bunny, compiled core: 0.8 us per split against 30 ns per row): below that, PSC.lod
# replays even when the full complex is known.
ROWS_PER_SPLIT = 25
PSC_SUFFIXES = (".psc.jsonl", ".psc")  # ours (a header and JSON lines), libpsc's text


def psc_format(path) -> str | None:
    """"jsonl" for `.psc.jsonl`, "libpsc" for `.psc`, None for any other name."""
    name = Path(path).name
    if name.endswith(".psc.jsonl"):
        return "jsonl"
    return "libpsc" if name.endswith(".psc") else None


def is_psc_path(path) -> bool:
    return psc_format(path) is not None


def psc_stem(path) -> str:
    """The file name without its PSC suffix (`sample_003.psc.jsonl` -> `sample_003`)."""
    name = Path(path).name
    for suffix in PSC_SUFFIXES:
        if name.endswith(suffix):
            return name[:-len(suffix)]
    return name


class PSCError(InputError):
    """A split record that does not fit the complex it is applied to."""


@dataclass(frozen=True)
class Split:
    vsid: int
    midpoint: bool
    offset: tuple  # (dx, dy, dz)
    topo: tuple  # labels 0-8: vertex, edges, triangles

    def as_dict(self) -> dict:
        return {"vsid": self.vsid, "midpoint": self.midpoint,
                "offset": list(self.offset), "topo": list(self.topo)}


@dataclass(frozen=True, eq=False)
class SplitArrays:
    """Splits as flat arrays (what the compiled core reads and writes): split i has
    vsid[i], midpoint[i], offset[i] and the labels topo[topo_offsets[i]:topo_offsets[i + 1]]."""

    vsid: np.ndarray  # (k,) int64
    midpoint: np.ndarray  # (k,) bool
    offset: np.ndarray  # (k, 3) float64
    topo: np.ndarray  # (sum of star sizes,) uint8
    topo_offsets: np.ndarray  # (k + 1,) int64, starting at 0
    # The complex after every split as (edges, triangles) rows of PSC ids, once known:
    # PSC.lod then maps it down to any level instead of replaying the splits (a level is
    # the full complex's image: geometry/csrc/lod.hpp says why).
    _full: list = field(default_factory=list, init=False, repr=False)

    def __post_init__(self):
        # the remembered full complex must stay the one these splits build
        for a in (self.vsid, self.midpoint, self.offset, self.topo, self.topo_offsets):
            a.flags.writeable = False

    def __len__(self) -> int:
        return len(self.vsid)

    def remember_full_complex(self, edges: np.ndarray, triangles: np.ndarray) -> None:
        """Keep the complex after every split: rows of PSC ids, in any order (copied)."""
        self._full[:] = [(np.array(edges, dtype=np.int64, order="C").reshape(-1, 2),
                          np.array(triangles, dtype=np.int64, order="C").reshape(-1, 3))]

    def full_complex(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The remembered complex after every split, or None."""
        return self._full[0] if self._full else None

    @classmethod
    def from_splits(cls, splits) -> "SplitArrays | None":
        """The arrays of Split records; None where a record does not fit them (a label
        outside 0..255, an offset that is not 3 numbers): the Python path judges those."""
        if isinstance(splits, SplitList):
            return splits.arrays
        k = len(splits)
        try:
            offset = np.array([s.offset for s in splits], dtype=np.float64).reshape(k, 3)
            vsid = np.fromiter((s.vsid for s in splits), dtype=np.int64, count=k)
        except (ValueError, TypeError, OverflowError):
            return None
        lengths = np.fromiter((len(s.topo) for s in splits), dtype=np.int64, count=k)
        topo = np.fromiter(itertools.chain.from_iterable(s.topo for s in splits), dtype=np.int64,
                           count=int(lengths.sum()))
        if len(topo) and (topo.min() < 0 or topo.max() > 255):
            return None
        offsets = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        midpoint = np.fromiter((bool(s.midpoint) for s in splits), dtype=bool, count=k)
        return cls(vsid, midpoint, offset, topo.astype(np.uint8), offsets)

    def native_args(self, root) -> tuple:
        """The arguments the core's replay functions take, root first."""
        return (tuple(float(x) for x in root), self.vsid, self.midpoint.view(np.uint8),
                self.offset, self.topo, self.topo_offsets)


class SplitList(Sequence):
    """The splits of a SplitArrays as a sequence of Split records, made when read: a
    PSC of a million splits keeps its arrays, not a million objects."""

    def __init__(self, arrays: SplitArrays):
        self.arrays = arrays

    def __len__(self) -> int:
        return len(self.arrays)

    def _make(self, lo: int, hi: int) -> list:
        a = self.arrays
        vsid, midpoint = a.vsid[lo:hi].tolist(), a.midpoint[lo:hi].tolist()
        offset, bounds = a.offset[lo:hi].tolist(), a.topo_offsets[lo:hi + 1].tolist()
        topo = a.topo[bounds[0]:bounds[-1]].tolist() if hi > lo else []
        base = bounds[0] if hi > lo else 0
        return [Split(vsid[i], midpoint[i], tuple(offset[i]),
                      tuple(topo[bounds[i] - base:bounds[i + 1] - base]))
                for i in range(hi - lo)]

    def __getitem__(self, index):
        if isinstance(index, slice):
            lo, hi, step = index.indices(len(self))
            if step != 1:
                return self._make(0, len(self))[index]
            return self._make(lo, max(lo, hi))
        i = range(len(self))[index]  # IndexError and negative indices as a list has them
        return self._make(i, i + 1)[0]

    def __iter__(self):
        for lo in range(0, len(self), 4096):
            yield from self._make(lo, min(lo + 4096, len(self)))

    def __eq__(self, other) -> bool:
        if isinstance(other, SplitList) and other.arrays is self.arrays:
            return True
        if not isinstance(other, (list, tuple, SplitList)) or len(other) != len(self):
            return NotImplemented if not isinstance(other, Sequence) else False
        return all(a == b for a, b in zip(self, other))

    def __repr__(self) -> str:
        return f"SplitList({len(self)} splits)"


def check_labels(topo, star_edge_others, star_triangle_others) -> str | None:
    """Why a topo list does not fit a star (None if it fits): counts, ranges, four rules.

    `star_edge_others[i]` is the far vertex of the i-th star edge, and
    `star_triangle_others[j]` the two far vertices of the j-th star triangle.
    """
    n_e, n_t = len(star_edge_others), len(star_triangle_others)
    if len(topo) != 1 + n_e + n_t:
        return (f"topo has {len(topo)} labels but the star has 1 vertex, {n_e} edges "
                f"and {n_t} triangles")
    v_label, e_labels, t_labels = topo[0], topo[1:1 + n_e], topo[1 + n_e:]
    if v_label not in (V0, V1):
        return f"vertex label {v_label} is not V0 (0) or V1 (1)"
    for i, lab in enumerate(e_labels):
        if not E0 <= lab <= E3:
            return f"edge label {lab} at star edge {i} is not in E0..E3 (2..5)"
        if lab == E3 and v_label == V0:
            return f"rule 1: star edge {i} is E3 but the vertex is V0"
    edge_label_of = dict(zip(star_edge_others, e_labels))
    for j, lab in enumerate(t_labels):
        if not F0 <= lab <= F2:
            return f"triangle label {lab} at star triangle {j} is not in F0..F2 (6..8)"
        for other in star_triangle_others[j]:
            if edge_label_of[other] in FORBIDDEN_EDGE_LABELS[lab]:
                return (f"rule {lab - F0 + 2}: star triangle {j} is F{lab - F0} but its edge "
                        f"to vertex {other} is E{edge_label_of[other] - E0}")
    return None


class Replay:
    """A complex being refined split by split, with libpsc's simplex numbering."""

    def __init__(self, root):
        self.positions = [list(map(float, root))]
        self.edges: list[list[int]] = []  # edge id -> [u, v]
        self.triangles: list[list[int]] = []  # triangle id -> [u, v, w]
        self.vertex_edges: list[set] = [set()]  # vertex -> ids of incident edges
        self.vertex_triangles: list[set] = [set()]

    @property
    def n_vertices(self) -> int:
        return len(self.positions)

    def star(self, v: int) -> tuple[list[int], list[int]]:
        """Ids of the edges and triangles containing v, ascending."""
        return sorted(self.vertex_edges[v]), sorted(self.vertex_triangles[v])

    def star_others(self, v: int):
        """Star ids plus, per edge, its far vertex and, per triangle, its far pair."""
        edge_ids, tri_ids = self.star(v)
        edges, triangles = self.edges, self.triangles
        edge_others = [b if a == v else a for a, b in map(edges.__getitem__, edge_ids)]
        tri_others = [(b, c) if a == v else ((a, c) if b == v else (a, b))
                      for a, b, c in map(triangles.__getitem__, tri_ids)]
        return edge_ids, tri_ids, edge_others, tri_others

    def _add_edge(self, u, v):
        self.vertex_edges[u].add(len(self.edges))
        self.vertex_edges[v].add(len(self.edges))
        self.edges.append([u, v])

    def _add_triangle(self, u, v, w):
        fid = len(self.triangles)
        for x in (u, v, w):
            self.vertex_triangles[x].add(fid)
        self.triangles.append([u, v, w])

    def apply(self, split: Split, check: bool = True, star=None, undo: list | None = None):
        """Split `split.vsid`; `star` may pass its `star_others` when already known.

        With `undo` (a list), the record `undo_last` needs is appended to it."""
        s, t = split.vsid, self.n_vertices
        if not 0 <= s < t:
            raise PSCError(f"vsid {s} out of range (the complex has {t} vertices)")
        edge_ids, tri_ids, edge_others, tri_others = star or self.star_others(s)
        if check:
            problem = check_labels(split.topo, edge_others, tri_others)
            if problem:
                raise PSCError(f"split of vertex {s}: {problem}")
        topo = split.topo
        ps, d = self.positions[s], split.offset
        moved_edges, moved_triangles = [], []
        if undo is not None:
            undo.append((s, ps, len(self.edges), len(self.triangles), moved_edges,
                         moved_triangles))
        self.positions.append([ps[0] + d[0], ps[1] + d[1], ps[2] + d[2]])
        if split.midpoint:
            self.positions[s] = [ps[0] - d[0], ps[1] - d[1], ps[2] - d[2]]
        self.vertex_edges.append(set())
        self.vertex_triangles.append(set())
        if topo[0] == V1:
            self._add_edge(s, t)
        for k, (e, a) in enumerate(zip(edge_ids, edge_others)):
            lab = topo[1 + k]
            if lab == E1:
                moved_edges.append((e, self.edges[e]))
                self.edges[e] = [t, a]
                self.vertex_edges[s].discard(e)
                self.vertex_edges[t].add(e)
            elif lab >= E2:
                self._add_edge(t, a)
                if lab == E3:
                    self._add_triangle(s, t, a)
        base = 1 + len(edge_ids)
        for k, (f, (a, b)) in enumerate(zip(tri_ids, tri_others)):
            lab = topo[base + k]
            if lab == F1:
                moved_triangles.append((f, self.triangles[f]))
                self.triangles[f] = [t, a, b]
                self.vertex_triangles[s].discard(f)
                self.vertex_triangles[t].add(f)
            elif lab == F2:
                self._add_triangle(t, a, b)

    def undo_last(self, record) -> None:
        """Revert the split that appended `record` (splits are undone last first)."""
        s, ps, n_edges, n_triangles, moved_edges, moved_triangles = record
        for e in range(n_edges, len(self.edges)):
            for v in self.edges[e]:
                self.vertex_edges[v].discard(e)
        for f in range(n_triangles, len(self.triangles)):
            for v in self.triangles[f]:
                self.vertex_triangles[v].discard(f)
        del self.edges[n_edges:], self.triangles[n_triangles:]
        for e, old in moved_edges:
            self.edges[e] = old
            self.vertex_edges[s].add(e)
        for f, old in moved_triangles:
            self.triangles[f] = old
            self.vertex_triangles[s].add(f)
        self.positions.pop()
        self.positions[s] = ps
        self.vertex_edges.pop()
        self.vertex_triangles.pop()

    def to_complex(self) -> SimplicialComplex:
        return SimplicialComplex.from_simplices(
            np.array(self.positions, dtype=np.float64),
            np.array(self.edges, dtype=np.int64).reshape(-1, 2),
            np.array(self.triangles, dtype=np.int64).reshape(-1, 3),
        )


@dataclass
class PSC:
    """A root position and vertex splits; `lod` rebuilds any level of detail."""

    root: tuple
    splits: list
    meta: dict = field(default_factory=dict)

    @property
    def n_vertices(self) -> int:
        return len(self.splits) + 1

    def n_splits_for(self, n_vertices: int | None = None, ratio: float | None = None) -> int:
        if (n_vertices is None) == (ratio is None):
            raise ValueError("give exactly one of n_vertices and ratio")
        if ratio is not None:
            if not 0.0 <= ratio <= 1.0:
                raise ValueError(f"ratio must lie in [0, 1], got {ratio}")
            return int(round(ratio * len(self.splits)))
        if not 1 <= n_vertices <= self.n_vertices:
            raise ValueError(f"n_vertices must lie in [1, {self.n_vertices}], got {n_vertices}")
        return n_vertices - 1

    def replay(self, n_splits: int | None = None, check: bool = True) -> Replay:
        state = Replay(self.root)
        for i, split in enumerate(self.splits[:n_splits]):
            try:
                state.apply(split, check=check)
            except PSCError as exc:
                raise PSCError(f"split {i}: {exc}") from None
        return state

    def lod(self, n_vertices: int | None = None, ratio: float | None = None) -> SimplicialComplex:
        """The complex after the splits that give n_vertices (or a ratio of all splits)."""
        if n_vertices is None and ratio is None:
            ratio = 1.0
        n_splits = self.n_splits_for(n_vertices, ratio)
        native, arrays = core.native(), self.split_arrays()
        if native is None or arrays is None:
            return self.replay(n_splits).to_complex()
        # the remembered complex came from a checked replay or from the encode that made
        # these splits, so mapping it needs no label checks
        full = arrays.full_complex()
        try:
            if full is not None and n_splits * ROWS_PER_SPLIT > len(full[0]) + len(full[1]):
                vertices, edges, triangles = native.lod_from_full(
                    *arrays.native_args(self.root), n_splits, *full)
            else:
                vertices, edges, triangles = native.replay(*arrays.native_args(self.root),
                                                           n_splits, True)
        except ValueError as exc:
            raise PSCError(str(exc)) from None
        if n_splits == len(arrays):  # checked, and canonical rows map faster than encode's
            arrays.remember_full_complex(edges, triangles)
        return SimplicialComplex(vertices, edges, triangles)  # canonical from the core

    def split_arrays(self) -> SplitArrays | None:
        """The splits as arrays (kept when the PSC holds a SplitList, made otherwise)."""
        return SplitArrays.from_splits(self.splits)

    def vsids(self) -> np.ndarray:
        """(k,) int64: the vertex every split splits."""
        if isinstance(self.splits, SplitList):
            return self.splits.arrays.vsid
        return np.array([s.vsid for s in self.splits], dtype=np.int64)

    def level_sizes(self) -> tuple[np.ndarray, np.ndarray]:
        """(edges, triangles): their counts at every level, the root first."""
        native, arrays = core.native(), self.split_arrays()
        if native is None or arrays is None:
            sizes = [(len(s.edges), len(s.triangles)) for s in self.iter_lods()]
            return tuple(np.array(c, dtype=np.int64) for c in zip(*sizes))
        try:
            return native.level_sizes(*arrays.native_args(self.root))
        except ValueError as exc:
            raise PSCError(str(exc)) from None

    def iter_lods(self):
        """Yield the Replay state after every split (the root first): every LOD in turn."""
        state = Replay(self.root)
        yield state
        for i, split in enumerate(self.splits):
            try:
                state.apply(split)
            except PSCError as exc:
                raise PSCError(f"split {i}: {exc}") from None
            yield state

    # ------------------------------------------------------------- files
    def save(self, path) -> None:
        """`.psc.jsonl` (header line + one split per line) or libpsc's `.psc` text."""
        kind = psc_format(path)
        if kind == "jsonl":
            with atomic_write(path, "w") as f:
                header = {"format": FORMAT_NAME, "version": FORMAT_VERSION,
                          "root": list(self.root), "n_splits": len(self.splits), **self.meta}
                f.write(json.dumps(header) + "\n")
                if isinstance(self.splits, SplitList):
                    f.write(_jsonl_text(self.root, self.splits.arrays))
                else:
                    for split in self.splits:
                        f.write(json.dumps(split.as_dict(), separators=(",", ":")) + "\n")
        elif kind == "libpsc":
            with atomic_write(path, "w") as f:
                _write_libpsc(f, self)
        else:
            raise PSCError(f"{path}: unknown PSC format (use .psc.jsonl or .psc)")

    @classmethod
    def load(cls, path) -> "PSC":
        path = Path(path)
        if not path.exists():
            raise PSCError(f"{path}: no such file")
        if path.stat().st_size == 0:
            raise PSCError(f"{path}: empty file")
        kind = psc_format(path)
        if kind == "jsonl":
            return _read_jsonl(path)
        if kind == "libpsc":
            return _read_libpsc(path)
        raise PSCError(f"{path}: unknown PSC format (use .psc.jsonl or .psc)")

    def raw_tokens(self, n_splits: int | None = None) -> int:
        """Base tokens of the paper's layout in the first `n_splits` splits (default all):
        10 per split plus one per star edge and triangle."""
        return sum(9 + len(split.topo) for split in self.splits[:n_splits])

    def raw_tokens_per_vertex(self) -> float:
        return self.raw_tokens() / self.n_vertices

    def validate(self) -> None:
        """Replay every split with all checks; raises PSCError naming the first bad one."""
        native, arrays = core.native(), self.split_arrays()
        if native is None or arrays is None:
            self.replay()
            return
        try:
            _, edges, triangles = native.replay(*arrays.native_args(self.root), len(arrays), True)
        except ValueError as exc:
            raise PSCError(str(exc)) from None
        arrays.remember_full_complex(edges, triangles)  # what a full replay leaves: keep it


def _parse_split(record, where: str) -> Split:
    try:
        vsid, midpoint = record["vsid"], record["midpoint"]
        offset, topo = record["offset"], record["topo"]
    except (KeyError, TypeError):
        raise PSCError(f"{where}: a split needs vsid, midpoint, offset and topo") from None
    if not (isinstance(vsid, int) and isinstance(midpoint, bool)
            and isinstance(offset, list) and len(offset) == 3
            and isinstance(topo, list) and all(isinstance(x, int) for x in topo)):
        raise PSCError(f"{where}: malformed split {str(record)[:80]}")
    offset = tuple(float(x) for x in offset)
    if not all(np.isfinite(offset)):
        raise PSCError(f"{where}: offset is not finite")
    return Split(vsid, midpoint, offset, tuple(topo))


def _jsonl_lines(a: SplitArrays):
    """The split lines json.dumps(split.as_dict(), separators=(",", ":")) writes, made
    from the arrays (floats as repr, as json writes them)."""
    vsid, midpoint, offset = a.vsid.tolist(), a.midpoint.tolist(), a.offset.tolist()
    topo, bounds = a.topo.tolist(), a.topo_offsets.tolist()
    for i, (x, y, z) in enumerate(offset):
        labels = ",".join(map(str, topo[bounds[i]:bounds[i + 1]]))
        yield (f'{{"vsid":{vsid[i]},"midpoint":{"true" if midpoint[i] else "false"},'
               f'"offset":[{x!r},{y!r},{z!r}],"topo":[{labels}]}}\n')


def _jsonl_text(root, a: SplitArrays) -> str:
    """The split lines, joined: made by the core (the same bytes) where it is built and
    takes the arrays, else by _jsonl_lines."""
    native = core.native()
    if native is not None:
        try:
            return native.jsonl_lines(*a.native_args(root))
        except ValueError:  # arrays the core refuses (a non-finite offset): the lines below
            pass
    return "".join(_jsonl_lines(a))


def _fits_arrays(record) -> bool:
    """A split record of exactly the types the arrays hold (ints, a bool, 3 floats)."""
    try:
        vsid, midpoint, offset, topo = (record["vsid"], record["midpoint"], record["offset"],
                                        record["topo"])
    except (KeyError, TypeError):
        return False
    return (type(vsid) is int and type(midpoint) is bool and type(offset) is list
            and len(offset) == 3 and all(type(x) in (float, int) for x in offset)
            and type(topo) is list and all(type(x) is int and 0 <= x <= 255 for x in topo))


def _split_list(records) -> SplitList | None:
    """The records as a SplitList, or None where one does not fit (the caller then parses
    record by record, which names the bad line)."""
    if not all(map(_fits_arrays, records)):
        return None
    k = len(records)
    offset = np.array([r["offset"] for r in records], dtype=np.float64).reshape(k, 3)
    if not np.isfinite(offset).all():
        return None
    lengths = np.fromiter((len(r["topo"]) for r in records), dtype=np.int64, count=k)
    offsets = np.zeros(k + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    topo = np.fromiter(itertools.chain.from_iterable(r["topo"] for r in records),
                       dtype=np.uint8, count=int(offsets[-1]))
    return SplitList(SplitArrays(
        np.fromiter((r["vsid"] for r in records), dtype=np.int64, count=k),
        np.fromiter((r["midpoint"] for r in records), dtype=bool, count=k), offset, topo,
        offsets))


def _native_split_list(text: str, header: str) -> SplitList | None:
    """The split lines read by the core (csrc/jsonl_reader.cpp) where they are all in the
    form psc.save writes; None otherwise (the Python parse below reads them)."""
    native = core.native()
    newline = text.find("\n")
    if native is None or newline < 0 or text[:newline] != header:
        return None
    columns = native.read_split_lines(text[newline + 1:].encode("utf-8"))
    if columns is None:
        return None
    vsid, midpoint, offset, topo, topo_offsets = columns
    return SplitList(SplitArrays(vsid, midpoint.astype(bool), offset, topo, topo_offsets))


def _python_split_list(path, lines):
    """The split records of lines[1:] (json.loads), as a SplitList where they fit the
    arrays, else as Split records; PSCError naming the line of a bad one."""
    numbered = [(i, line) for i, line in enumerate(lines[1:], 2) if line.strip()]
    splits = None
    collecting = gc.isenabled()
    gc.disable()  # a million small dicts would start many full collections, all in vain
    try:  # one parse of all records; any trouble: line by line, which names the line
        splits = _split_list(json.loads("[" + ",".join(line for _, line in numbered) + "]"))
    except (json.JSONDecodeError, RecursionError):
        pass
    finally:
        if collecting:
            gc.enable()
    if splits is None:
        splits = []
        for i, line in numbered:
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                raise PSCError(f"{path}:{i}: split record is not JSON (truncated file?)") from None
            splits.append(_parse_split(record, f"{path}:{i}"))
    return splits


def _read_jsonl(path) -> PSC:
    with open(path, encoding="utf-8") as f:
        text = f.read()
    lines = text.splitlines()
    try:
        header = json.loads(lines[0])
    except json.JSONDecodeError:
        raise PSCError(f"{path}:1: header is not JSON") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        raise PSCError(f"{path}:1: not an {FORMAT_NAME} file")
    if header.get("version") != FORMAT_VERSION:
        raise PSCError(f"{path}:1: unsupported format version {header.get('version')}")
    splits = _native_split_list(text, lines[0])
    if splits is None:
        splits = _python_split_list(path, lines)
    expected = header.get("n_splits")
    if expected is not None and expected != len(splits):
        raise PSCError(f"{path}: header promises {expected} splits, file has {len(splits)} "
                       "(truncated file?)")
    root = header.get("root")
    if not (isinstance(root, list) and len(root) == 3 and np.all(np.isfinite(root))):
        raise PSCError(f"{path}:1: root must be 3 finite numbers")
    meta = {k: v for k, v in header.items()
            if k not in ("format", "version", "root", "n_splits")}
    psc = PSC(tuple(float(x) for x in root), splits, meta)
    try:
        psc.validate()
    except PSCError as exc:
        raise PSCError(f"{path}: {exc}") from None
    return psc


# libpsc's text format: 2-character labels, '9x' vertex, '8x' edge, '7x' triangle
LIBPSC_CODES = {V0: "90", V1: "91", E0: "80", E1: "81", E2: "82", E3: "83",
                F0: "70", F1: "71", F2: "72"}
LIBPSC_LABELS = {code: lab for lab, code in LIBPSC_CODES.items()}


def _write_libpsc(f, psc: PSC) -> None:
    f.write('[Attributes]\nmat="black" groups="XXX" rgb=(1 0 0) norgroup=1 attrid=0\n')
    f.write("[EndAttributes]\n")
    x, y, z = psc.root
    f.write(f"Simplex 0 1 {x!r} {y!r} {z!r}\n#\n")
    for i, split in enumerate(psc.splits):
        code = "".join(LIBPSC_CODES[lab] for lab in split.topo)
        dx, dy, dz = split.offset
        f.write(f"{split.vsid + 1} {i + 2}\n{code}\n"
                f"{0 if split.midpoint else 1} {dx!r} {dy!r} {dz!r}\n-1\n-1\n")


def _read_libpsc(path) -> PSC:
    with open(path, encoding="utf-8") as f:
        lines = [ln.strip() for ln in f]
    root, splits, i = None, [], 0
    while i < len(lines) and root is None:
        if lines[i].startswith("Simplex"):
            parts = lines[i].split()
            try:
                root = tuple(float(v) for v in parts[3:6])
            except ValueError:
                raise PSCError(f"{path}:{i + 1}: malformed Simplex line") from None
        i += 1
    if root is None or len(root) != 3:
        raise PSCError(f"{path}: no 'Simplex 0 1 x y z' root line")
    while i < len(lines):
        if not lines[i] or lines[i].startswith("#"):
            i += 1
            continue
        where = f"{path}:{i + 1}"
        try:
            vs, vt = (int(v) for v in lines[i].split())
            code = lines[i + 1]
            bit, *delta = lines[i + 2].split()
            topo = tuple(LIBPSC_LABELS[code[k:k + 2]] for k in range(0, len(code), 2))
            if len(code) % 2 or vt != len(splits) + 2:
                raise ValueError
            splits.append(Split(vs - 1, int(bit) == 0, tuple(float(v) for v in delta), topo))
        except (ValueError, IndexError, KeyError):
            raise PSCError(f"{where}: malformed vertex split record") from None
        i += 3
        ends = 0
        while ends < 2:
            if i >= len(lines):
                raise PSCError(f"{where}: truncated vertex split record")
            ends += lines[i] == "-1"
            i += 1
    psc = PSC(root, splits, {})
    try:
        psc.validate()
    except PSCError as exc:
        raise PSCError(f"{path}: {exc}") from None
    return psc
