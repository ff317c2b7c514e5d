"""The plain face-order baseline (PolyGen / MeshGPT order, 9 coordinates per triangle).

Vertices are quantized to 128 levels (`armesh.tokens.faces`) and sorted as PolyGen and
MeshGPT sort them: y (up) first, then x, then z, lexicographically. Faces are rotated
so their smallest vertex index comes first (winding kept) and sorted by their ascending
indices. Each triangle emits its three vertices' cells, each as (y, x, z): 9 tokens per
triangle, then EOS. Token ids 0-127 are cells; BOS 128, EOS 129, PAD 130, categories
131 and up. Decoding merges equal coordinates and drops (and counts) degenerate faces.
"""

from __future__ import annotations

import numpy as np

from armesh.tokens.faces import (LEVELS, FaceGrammar, FaceTokenizer, QuantizedMesh,
                                 quantized_mesh, sort_faces)

__all__ = ["FaceOrderTokenizer", "AXIS_ORDER", "TOKENS_PER_FACE"]

AXIS_ORDER = (1, 0, 2)  # y, x, z: the sort's priority, and each vertex's token order
TOKENS_PER_FACE = 9


def yxz_key(cells: np.ndarray) -> tuple:
    """np.lexsort keys (last primary): y, then x, then z."""
    return cells[:, 2], cells[:, 0], cells[:, 1]


class _Grammar(FaceGrammar):
    def __init__(self):
        self.n_tokens = 0

    @property
    def n_faces(self) -> int:
        return self.n_tokens // TOKENS_PER_FACE

    @property
    def at_face(self) -> bool:
        return self.n_tokens > 0 and self.n_tokens % TOKENS_PER_FACE == 0

    @property
    def can_end(self) -> bool:
        return self.at_face

    def allowed_body(self) -> np.ndarray:
        return np.ones(LEVELS, dtype=bool)

    def push(self, token: int) -> bool:
        if not 0 <= token < LEVELS:
            return False
        self.n_tokens += 1
        return True


class FaceOrderTokenizer(FaceTokenizer):
    kind = "face_order"
    n_symbols = LEVELS

    def mesh(self, sc) -> QuantizedMesh:
        mesh = quantized_mesh(sc, self.levels, vertex_key=yxz_key)
        mesh.faces = sort_faces(mesh.faces)
        return mesh

    def body(self, mesh: QuantizedMesh) -> list[int]:
        return mesh.cells[:, AXIS_ORDER][mesh.faces].reshape(-1).tolist()

    def grammar(self) -> FaceGrammar:
        return _Grammar()

    def corners(self, body) -> np.ndarray:
        n = len(body) // TOKENS_PER_FACE * TOKENS_PER_FACE
        cells = np.asarray(body[:n], dtype=np.int64).reshape(-1, 3, 3)
        xyz = np.empty_like(cells)
        xyz[..., list(AXIS_ORDER)] = cells
        return xyz
