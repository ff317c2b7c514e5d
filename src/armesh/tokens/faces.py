"""What the face-order tokenizations (`face_order`, `bpt`) share: quantization to a grid of
`levels` cells per axis, the quantized triangle mesh they serialize, the decoded result
(with its dropped degenerate faces counted), and a base class with the header (BOS,
optional category), EOS, the JSON form and prefix cutting.

Quantization follows BPT and meshgpt-pytorch (`armesh.geometry.grid`): the unit cube
[-0.5, 0.5] is cut into `levels` cells per axis, a coordinate maps to
floor((v + 0.5) * levels) clipped to the grid, and decodes to its cell centre. Vertices
that land in one cell merge (so faces may become degenerate or duplicate: both are
dropped, and counted). These tokenizations hold triangles only: isolated edges and points
of a complex are not represented.

Every tokenizer here numbers its own symbols 0..n_symbols-1 and puts BOS, EOS, PAD and
the category tokens after them, so a model's vocabulary is n_symbols + 3 + categories.
A grammar object (`grammar()`) follows a sequence token by token and says which ids may
come next (`allowed()`), so a constrained sampler never makes an undecodable sequence.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.grid import cell_centres, grid_cells
from armesh.tokens.layout import TokenError

__all__ = ["prefix_count", "LEVELS", "quantize", "dequantize", "QuantizedMesh", "quantized_mesh",
           "sort_faces", "DecodedFaces", "faces_from_coordinates", "FaceTokenizer",
           "FaceGrammar"]

LEVELS = 128  # 7 bits per coordinate, BPT's released default


def prefix_count(n_ids: int, fraction: float) -> int:
    """Ids in the first `fraction` of a sequence of `n_ids` (rounded up), the table's
    prefix rule for every tokenizer."""
    if not 0 < fraction <= 1:
        raise ValueError(f"prefix fraction {fraction} outside (0, 1]")
    return min(n_ids, math.ceil(fraction * n_ids - 1e-9))


def quantize(vertices, levels: int = LEVELS) -> np.ndarray:
    """(N, 3) coordinates in the unit cube -> (N, 3) int64 cells in [0, levels)."""
    return grid_cells(vertices, levels)


def dequantize(cells, levels: int = LEVELS) -> np.ndarray:
    """Cells -> their centres in the unit cube (float64)."""
    return cell_centres(cells, levels)


@dataclass
class QuantizedMesh:
    cells: np.ndarray  # (N, 3) int64 distinct grid cells, in the tokenizer's vertex order
    faces: np.ndarray  # (F, 3) int64 rows into cells, winding of the input kept
    dropped_degenerate: int  # input triangles that collapsed when vertices merged
    dropped_duplicate: int  # input triangles equal (as vertex sets) to an earlier one


def quantized_mesh(sc: SimplicialComplex, levels: int = LEVELS, vertex_key=None) -> QuantizedMesh:
    """The triangles of `sc` on the grid: equal cells merged, degenerate and duplicate
    triangles dropped, unreferenced vertices dropped, vertices sorted by `vertex_key`
    (cells (N, 3) -> one sort key per vertex; np.lexsort keys, last primary) and then
    re-indexed. Faces keep their input winding; they are not yet sorted."""
    cells = quantize(sc.vertices, levels)
    tris = np.asarray(sc.triangles, dtype=np.int64).reshape(-1, 3)
    unique, inverse = np.unique(cells, axis=0, return_inverse=True)
    faces = inverse.reshape(-1)[tris] if len(tris) else np.zeros((0, 3), np.int64)
    keep = ((faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
            & (faces[:, 0] != faces[:, 2]))
    n_degenerate = int((~keep).sum())
    faces = faces[keep]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    n_duplicate = len(faces) - len(first)
    faces = faces[np.sort(first)]
    used = np.unique(faces)
    cells = unique[used]
    order = np.lexsort(vertex_key(cells)) if vertex_key is not None and len(cells) else \
        np.arange(len(cells))
    rank = np.empty(len(unique), dtype=np.int64)
    rank[used[order]] = np.arange(len(order))
    return QuantizedMesh(cells[order], rank[faces].reshape(-1, 3), n_degenerate, n_duplicate)


def sort_faces(faces: np.ndarray) -> np.ndarray:
    """PolyGen's face order: each face rotated so its smallest index comes first (the
    winding is kept), faces sorted by their indices in ascending order (lowest, then
    next lowest, ...)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(faces):
        return faces
    shift = np.argmin(faces, axis=1)
    rotated = np.stack([faces[np.arange(len(faces)), (shift + k) % 3] for k in range(3)], axis=1)
    ascending = np.sort(rotated, axis=1)
    return rotated[np.lexsort(ascending.T[::-1])]


@dataclass
class DecodedFaces:
    complex: SimplicialComplex  # vertices at cell centres, equal coordinates merged
    n_faces: int  # faces the tokens describe, degenerate ones included
    n_degenerate: int  # faces with a repeated vertex: dropped
    n_duplicate: int  # faces equal to an earlier one: dropped


def faces_from_coordinates(corners, levels: int = LEVELS) -> DecodedFaces:
    """(F, 3, 3) cell coordinates (face, corner, axis) -> a complex: equal coordinates
    are one vertex; degenerate and repeated faces are dropped and counted."""
    corners = np.asarray(corners, dtype=np.int64).reshape(-1, 3, 3)
    if not len(corners):
        empty = SimplicialComplex.from_simplices(np.zeros((0, 3)))
        return DecodedFaces(empty, 0, 0, 0)
    cells, inverse = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    degenerate = ((faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2])
                  | (faces[:, 0] == faces[:, 2]))
    distinct = np.unique(np.sort(faces[~degenerate], axis=1), axis=0)
    sc = SimplicialComplex.from_simplices(dequantize(cells, levels), triangles=distinct)
    used = np.unique(sc.triangles)
    if len(used) < len(cells):  # cells only degenerate faces used
        remap = np.full(len(cells), -1)
        remap[used] = np.arange(len(used))
        sc = SimplicialComplex.from_simplices(sc.vertices[used], triangles=remap[sc.triangles])
    return DecodedFaces(sc, len(faces), int(degenerate.sum()),
                        int((~degenerate).sum()) - len(distinct))


class FaceGrammar:
    """A sequence's state under a face tokenization. `push` checks and applies one body
    id (no header, no EOS) and returns whether it was allowed; `allowed_body()` is the
    (n_symbols,) mask of body ids that may come next; `can_end` says whether EOS may;
    `n_faces` counts the complete faces so far and `at_face` is true right after one."""

    n_faces: int = 0
    at_face: bool = False
    can_end: bool = False

    def allowed_body(self) -> np.ndarray:
        raise NotImplementedError

    def push(self, token: int) -> bool:
        raise NotImplementedError


class FaceTokenizer:
    """Base of the face-order tokenizers. Subclasses set `kind` and `n_symbols` and
    implement `body(mesh)`, `corners(body)` and `grammar()`."""

    kind = ""
    n_symbols = 0

    def __init__(self, n_categories: int = 0, levels: int = LEVELS):
        if levels != LEVELS:
            raise ValueError(f"{self.kind}: only {LEVELS} levels are supported, got {levels}")
        self.n_categories, self.levels = int(n_categories), levels
        self.bos_id = self.n_symbols
        self.eos_id = self.n_symbols + 1
        self.pad_id = self.n_symbols + 2
        self.vocab_size = self.n_symbols + 3 + self.n_categories

    def category_id(self, category: int) -> int:
        if not 0 <= category < self.n_categories:
            raise ValueError(f"category {category} out of range ({self.n_categories} categories)")
        return self.n_symbols + 3 + category

    # ------------------------------------------------------------- encoding
    def mesh(self, sc: SimplicialComplex) -> QuantizedMesh:
        raise NotImplementedError

    def body(self, mesh: QuantizedMesh) -> list[int]:
        raise NotImplementedError

    def encode(self, sc: SimplicialComplex, category: int | None = None) -> np.ndarray:
        """BOS [category] body EOS, int32."""
        head = [self.bos_id] + ([self.category_id(category)] if category is not None else [])
        return np.asarray(head + self.body(self.mesh(sc)) + [self.eos_id], dtype=np.int32)

    # ------------------------------------------------------------- decoding
    def grammar(self) -> FaceGrammar:
        raise NotImplementedError

    def corners(self, body: list[int]) -> np.ndarray:
        """(F, 3, 3) cell coordinates of the complete faces a valid body describes."""
        raise NotImplementedError

    def header_length(self, ids) -> int:
        """Tokens before the body: BOS and, when there is one, the category."""
        ids = np.asarray(ids).tolist()
        if not ids or ids[0] != self.bos_id:
            raise TokenError(f"{self.kind}: a sequence starts with BOS (id {self.bos_id}), "
                             f"got {ids[:1]}")
        first_category = self.n_symbols + 3
        return 2 if len(ids) > 1 and first_category <= ids[1] < self.vocab_size else 1

    def split(self, ids, complete: bool = True) -> list[int]:
        """The body of a sequence, checked by the grammar (TokenError at the first bad
        id). `complete`: EOS is required; otherwise a prefix is accepted and cut back to
        its last complete face."""
        ids = np.asarray(ids).tolist()
        start = self.header_length(ids)
        grammar, body, last_face, ended = self.grammar(), [], 0, False
        for position in range(start, len(ids)):
            token = ids[position]
            if ended:
                if token != self.pad_id:
                    raise TokenError(f"{self.kind}: token {position} (id {token}): only PAD "
                                     "after EOS")
                continue
            if token == self.eos_id:
                if not grammar.can_end:
                    raise TokenError(f"{self.kind}: token {position}: EOS inside a face")
                ended = True
                continue
            if not 0 <= token < self.n_symbols or not grammar.push(token):
                raise TokenError(f"{self.kind}: token {position} (id {token}) breaks the "
                                 "grammar")
            body.append(token)
            if grammar.at_face:
                last_face = len(body)
        if complete and not ended:
            raise TokenError(f"{self.kind}: the sequence ends without EOS (truncated)")
        return body if ended else body[:last_face]

    def decode(self, ids, complete: bool = True) -> DecodedFaces:
        """Model ids (BOS [category] body EOS [PAD...]) -> the complex they describe."""
        return faces_from_coordinates(self.corners(self.split(ids, complete)), self.levels)

    def prefix_length(self, ids, n_tokens: int) -> int:
        """The length of the longest prefix of `ids` with at most `n_tokens` ids that ends
        at a complete face (the header counts; at least the header)."""
        ids = np.asarray(ids).tolist()
        start = self.header_length(ids)
        grammar, best = self.grammar(), start
        for position in range(start, min(n_tokens, len(ids))):
            token = ids[position]
            if token == self.eos_id or not grammar.push(token):
                break
            if grammar.at_face:
                best = position + 1
        return best

    # ------------------------------------------------------------- persistence
    def to_json(self) -> str:
        return json.dumps({"kind": self.kind, "n_categories": self.n_categories,
                           "levels": self.levels}, sort_keys=True)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()

    def allowed_mask(self, grammar: FaceGrammar, allow_end: bool = True) -> np.ndarray:
        """(vocab_size,) bool: the model ids that may follow a body state."""
        mask = np.zeros(self.vocab_size, dtype=bool)
        mask[:self.n_symbols] = grammar.allowed_body()
        mask[self.eos_id] = allow_end and grammar.can_end
        return mask
