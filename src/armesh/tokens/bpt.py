"""BPT: blocked and patchified tokenization, at its released defaults (written from the
description of Weng et al. and the facts in the project's research note, not from their
code).

Vertices are quantized to 128 levels per axis; each cell q splits into a block digit
q // 16 (0-7) and an offset digit q % 16 (0-15), the three axes combined: block id
64 bx + 8 by + bz (0-511), offset id 512 + 256 ox + 16 oy + oz (512-4607). A vertex is
its block id and its offset id; a vertex in the same block as the one before it emits
its offset only (block compression).

Vertex order: BPT's block-first sort, y up: a coarse block of 32 levels per axis
(y major, then x, then z), then y, x, z. Faces: rotated to their smallest index, sorted
by ascending indices (PolyGen). Faces are then gathered into patches: take the first
unvisited face; its vertex with the most unvisited faces is the patch centre; the
centre's unvisited faces, each reduced to the pair of its other vertices, are walked as a
fan from an open end (the smallest vertex seen once; else the first pair), and the chain
is reversed when its first face winds against the input. A patch is the centre, then
the chain; it describes the faces (centre, c_j, c_j+1). Faces the walk missed (split
fans, non-manifold rings) wait for a later patch.

A patch after the first starts with a special block id (block + 4608, 4608-5119) for the
centre, and the vertex after the centre always repeats a block id. BOS 5121, EOS 5120
(BPT's own), PAD 5122, categories 5123 and up (BPT feeds a learned start vector instead
of a BOS id).
"""

from __future__ import annotations

import numpy as np

from armesh.tokens.faces import (LEVELS, FaceGrammar, FaceTokenizer, QuantizedMesh,
                                 quantized_mesh, sort_faces)

__all__ = ["BPTTokenizer", "BLOCK_SIZE", "OFFSET_SIZE", "OFFSET0", "SPECIAL0", "N_BPT_SYMBOLS",
           "patches"]

BLOCK_SIZE = 8  # block digits per axis
OFFSET_SIZE = 16  # offset digits per axis (8 x 16 = 128 levels)
N_BLOCKS = BLOCK_SIZE ** 3  # 512
OFFSET0 = N_BLOCKS  # 512
SPECIAL0 = OFFSET0 + OFFSET_SIZE ** 3  # 4608
N_BPT_SYMBOLS = SPECIAL0 + N_BLOCKS  # 5120, BPT's EOS id
SORT_BLOCK = 32  # levels per coarse sort block (unrelated to the token blocks)


def block_first_key(cells: np.ndarray) -> tuple:
    """np.lexsort keys (last primary): coarse block (y, x, z major to minor), y, x, z."""
    coarse = cells // SORT_BLOCK
    n = LEVELS // SORT_BLOCK
    block = (coarse[:, 1] * n + coarse[:, 0]) * n + coarse[:, 2]
    return cells[:, 2], cells[:, 0], cells[:, 1], block


def block_id(cell) -> int:
    bx, by, bz = (int(c) // OFFSET_SIZE for c in cell)
    return (bx * BLOCK_SIZE + by) * BLOCK_SIZE + bz


def offset_id(cell) -> int:
    ox, oy, oz = (int(c) % OFFSET_SIZE for c in cell)
    return OFFSET0 + (ox * OFFSET_SIZE + oy) * OFFSET_SIZE + oz


def cell_of(block: int, offset: int) -> tuple:
    b, o = block, offset - OFFSET0
    digits_b = (b // (BLOCK_SIZE * BLOCK_SIZE), b // BLOCK_SIZE % BLOCK_SIZE, b % BLOCK_SIZE)
    digits_o = (o // (OFFSET_SIZE * OFFSET_SIZE), o // OFFSET_SIZE % OFFSET_SIZE, o % OFFSET_SIZE)
    return tuple(OFFSET_SIZE * bd + od for bd, od in zip(digits_b, digits_o))


def _same_winding(face, a, b, c) -> bool:
    """Whether (a, b, c) is a rotation of `face` (not of its reverse)."""
    f = list(face)
    i = f.index(a)
    return f[(i + 1) % 3] == b and f[(i + 2) % 3] == c


def patches(faces: np.ndarray, n_vertices: int) -> list[list[int]]:
    """The patches ([centre, c0, c1, ...]) of sorted faces, every face in exactly one."""
    faces = [tuple(int(v) for v in f) for f in np.asarray(faces).reshape(-1, 3)]
    remaining = np.zeros(n_vertices, dtype=np.int64)
    incident: list[list[int]] = [[] for _ in range(n_vertices)]
    for index, face in enumerate(faces):
        for v in face:
            remaining[v] += 1
            incident[v].append(index)
    visited = [False] * len(faces)
    out, cursor = [], 0
    while True:
        while cursor < len(faces) and visited[cursor]:
            cursor += 1
        if cursor == len(faces):
            return out
        first = faces[cursor]
        centre = max(first, key=lambda v: (remaining[v], -first.index(v)))
        fan = sorted((tuple(sorted(v for v in faces[f] if v != centre)), f)
                     for f in incident[centre] if not visited[f])
        chain, used = _walk(fan)
        first_face = faces[used[0]]
        if not _same_winding(first_face, centre, chain[0], chain[1]):
            chain.reverse()
        for f in used:
            visited[f] = True
            for v in faces[f]:
                remaining[v] -= 1
        out.append([centre] + chain)


def _walk(fan):
    """A chain through the pairs of a fan from an open end, and the faces it used."""
    seen: dict = {}
    for (u, v), _ in fan:
        seen[u] = seen.get(u, 0) + 1
        seen[v] = seen.get(v, 0) + 1
    ends = [v for v, k in seen.items() if k == 1]
    current = min(ends) if ends else fan[0][0][0]
    chain, used, taken = [current], [], [False] * len(fan)
    while True:
        for k, ((u, v), face) in enumerate(fan):
            if not taken[k] and current in (u, v):
                taken[k] = True
                used.append(face)
                current = v if current == u else u
                chain.append(current)
                break
        else:
            return chain, used


class _Grammar(FaceGrammar):
    """Body states: 'start' (an ordinary block must open the sequence), 'offset' (after a
    block id), 'block' (after a patch centre: the next vertex repeats a block id), 'any'
    (after an offset: another offset, another block, a new patch or EOS; the last two
    once the patch has a face)."""

    def __init__(self):
        self.state, self.block, self.patch_size, self.n_faces = "start", -1, 0, 0
        self.at_face = False
        self.first_patch = True

    @property
    def can_end(self) -> bool:
        return self.state == "any" and self.patch_size >= 3

    def allowed_body(self) -> np.ndarray:
        mask = np.zeros(N_BPT_SYMBOLS, dtype=bool)
        if self.state in ("start", "block"):
            mask[:N_BLOCKS] = True
        elif self.state == "offset":
            mask[OFFSET0:SPECIAL0] = True
        else:
            mask[:SPECIAL0] = True
            mask[self.block] = False  # a repeated block id carries nothing
            mask[SPECIAL0:] = self.patch_size >= 3
        return mask

    def accepts(self, token: int) -> bool:
        """allowed_body()[token], without building the mask (push runs per sampled id)."""
        if not 0 <= token < N_BPT_SYMBOLS:
            return False
        if self.state in ("start", "block"):
            return token < N_BLOCKS
        if self.state == "offset":
            return OFFSET0 <= token < SPECIAL0
        if token >= SPECIAL0:
            return self.patch_size >= 3
        return token != self.block

    def push(self, token: int) -> bool:
        if not self.accepts(token):
            return False
        self.at_face = False
        if token >= SPECIAL0:
            self.state, self.block, self.patch_size = "offset", token - SPECIAL0, 0
            self.first_patch = False
        elif token < OFFSET0:
            self.state, self.block = "offset", token
        else:
            self.patch_size += 1
            self.state = "block" if self.patch_size == 1 and not self.first_patch else "any"
            if self.patch_size >= 3:
                self.n_faces += 1
                self.at_face = True
        return True


class BPTTokenizer(FaceTokenizer):
    kind = "bpt"
    n_symbols = N_BPT_SYMBOLS

    def __init__(self, n_categories: int = 0, levels: int = LEVELS):
        super().__init__(n_categories, levels)
        self.eos_id, self.bos_id = N_BPT_SYMBOLS, N_BPT_SYMBOLS + 1  # EOS keeps BPT's id

    def mesh(self, sc) -> QuantizedMesh:
        mesh = quantized_mesh(sc, self.levels, vertex_key=block_first_key)
        mesh.faces = sort_faces(mesh.faces)
        return mesh

    def body(self, mesh: QuantizedMesh) -> list[int]:
        out, state = [], None
        for p, patch in enumerate(patches(mesh.faces, len(mesh.cells))):
            for j, vertex in enumerate(patch):
                cell = mesh.cells[vertex]
                block = block_id(cell)
                if j == 0 and p > 0:
                    out.append(SPECIAL0 + block)
                    state = None  # BPT's state holds the shifted id: the next vertex repeats
                elif block != state:
                    out.append(block)
                    state = block
                out.append(offset_id(cell))
        return out

    def grammar(self) -> FaceGrammar:
        return _Grammar()

    def corners(self, body) -> np.ndarray:
        out, patch, block = [], [], None
        for token in body:
            if token >= SPECIAL0:
                patch, block = [], token - SPECIAL0
            elif token < OFFSET0:
                block = token
            else:
                patch.append(cell_of(block, token))
                if len(patch) >= 3:
                    out.append((patch[0], patch[-2], patch[-1]))
        return np.asarray(out, dtype=np.int64).reshape(-1, 3, 3)
