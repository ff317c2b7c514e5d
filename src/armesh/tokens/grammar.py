"""The grammar phi: which base token may come next, given the partially decoded complex.

`Grammar` walks the layout of `armesh.tokens.layout` one base token at a time and carries the
complex decoded so far (a `Replay`), so every constraint is exact:

- vsid < current vertex count (both bytes), at most 65,536 vertices;
- fp16 bytes never encode inf or NaN (high bytes with all exponent bits set are out);
- exactly as many triangle labels and edge labels as the star of vsid has, in order;
- the paper's four rules: V0 forbids E3; an F0 triangle forbids E1 on its two edges
  through the split vertex, F1 forbids E0, F2 forbids E0 and E1 (E2 is always allowed,
  so a valid choice always exists);
- EOS only at a split boundary, PAD only after EOS;
- optionally, vertices below `pinned` are only split without the midpoint flag, so they
  keep their positions (refining a user's coarse mesh leaves its vertices in place);
- optionally, a coordinate bound b: a root or offset byte is allowed only if its
  coordinate can still land in [-b, b], and the midpoint flag only if the split vertex,
  moved by -offset, stays inside too. Samplers turn it on (one wild fp16 exponent would
  otherwise put a vertex at 1e4 and squeeze the rest of the shape to a dot); decoding
  files leaves it off, so meshes encoded with `--no-normalize` still decode.

Every sequence it accepts decodes to a valid simplicial complex, and every prefix that
ends at a split boundary is a valid level of detail. `snapshot()` / `rollback()` are
cheap (a saved tuple per token, an undo record per split) for backtracking decoders.

Over BPE tokens (each standing for a run of base tokens), `VocabularyTrie` gives the
mask of valid vocabulary entries by walking a trie of their expansions with pruning,
and `Grammar.first_valid` checks a sampler's candidates in order, as the paper's DFS.
`KindMask` is the cheap, vectorized half of that mask: it rules out every entry whose
run of token kinds (vsid byte, fp16 byte, label kinds, flag) cannot follow the current
state, cached per state pattern, so a sampler's candidates are nearly always valid.
"""

from __future__ import annotations

import numpy as np

from armesh.geometry.psc import FORBIDDEN_EDGE_LABELS, Replay, Split, V0, V1, E0, E3, F0
from armesh.tokens.layout import (BOS, BYTE0, CATEGORY0, ELABEL0, EOS, FLABEL0, FP16_0,
                                  FP16_HIGH_VALID, MAX_VERTICES, MID0, PAD, TokenError, VLABEL0,
                                  fp16_from_bytes)

__all__ = ["Grammar", "VocabularyTrie", "PHASE_NAMES", "FORBIDDEN_EDGE_LABELS",
           "star_edge_triangles"]

(START, CATEGORY, ROOT, VSID_HI, VSID_LO, OFFSET, VLABEL, TRI, EDGE, MID,
 DONE) = range(11)
PHASE_NAMES = ["BOS", "category", "root offset byte", "vsid high byte", "vsid low byte",
               "offset byte", "vertex label", "triangle label", "edge label",
               "midpoint flag", "end"]

_HIGH_BYTES = [FP16_0 + b for b in range(256) if FP16_HIGH_VALID[b]]
# every fp16 value as float64, by [high byte, low byte] (rows of inf/NaN high bytes hold
# inf/NaN, which no bound admits)
FP16_VALUES = np.arange(65536, dtype=np.uint16).view(np.float16).astype(np.float64)
FP16_VALUES = FP16_VALUES.reshape(256, 256)
_ALL_BYTES = list(range(FP16_0, FP16_0 + 256))


def star_edge_triangles(star_others) -> list:
    """Per star edge, the indices of the star triangles that contain it, from
    `Replay.star_others` (each star triangle holds two star edges: those to its far
    pair)."""
    _, _, edge_others, tri_others = star_others
    index = {a: j for j, a in enumerate(edge_others)}
    edge_triangles = [[] for _ in edge_others]
    for f, (a, b) in enumerate(tri_others):
        edge_triangles[index[a]].append(f)
        edge_triangles[index[b]].append(f)
    return edge_triangles


class Grammar:
    """Incremental state over base tokens; see the module docstring."""

    def __init__(self, n_categories: int = 0, max_vertices: int = MAX_VERTICES,
                 bound: float | None = None):
        if bound is not None and not bound > 0:
            raise ValueError(f"the coordinate bound must be > 0, got {bound}")
        self.n_categories = n_categories
        self.bound = bound  # |coordinate| <= bound for every decoded vertex, or None
        self.vocab_size = CATEGORY0 + n_categories
        self.max_vertices = max_vertices
        self.pinned = 0  # vertices below this id keep their position (no midpoint split)
        self.replay: Replay | None = None
        self.root = None
        self.splits: list[Split] = []  # the splits decoded so far
        self._history: list = []  # state before each pushed token
        self._undo: list = []  # one record per applied split
        self._bytes: list = []  # offset (or root) bytes of the current segment
        self._tri_labels: list = []
        self._edge_labels: list = []
        self.phase, self.k, self.vsid, self.vlabel, self.star = START, 0, 0, V0, None
        self.n_tokens = 0

    # ------------------------------------------------------------ state
    def _state(self):
        # the label lists are append-only within a split and replaced by new ones after
        # it, so (list, length) pairs restore them exactly
        return (self.phase, self.k, self.vsid, self.vlabel, self.star,
                self._bytes, len(self._bytes), self._tri_labels, len(self._tri_labels),
                self._edge_labels, len(self._edge_labels), len(self._undo))


    def snapshot(self) -> int:
        """A handle to the current state (the number of tokens pushed)."""
        return self.n_tokens

    def rollback(self, handle: int) -> None:
        """Return to the state after `handle` tokens."""
        if not 0 <= handle <= self.n_tokens:
            raise ValueError(f"cannot roll back to {handle} (at {self.n_tokens} tokens)")
        if handle == self.n_tokens:
            return
        state = self._history[handle]
        del self._history[handle:]
        (self.phase, self.k, self.vsid, self.vlabel, self.star, self._bytes, n_bytes,
         self._tri_labels, n_tri, self._edge_labels, n_edge, n_undo) = state
        while len(self._undo) > n_undo:
            self.replay.undo_last(self._undo.pop())
            self.splits.pop()
        if self.phase in (START, CATEGORY, ROOT):  # the root vertex is not decoded yet
            self.replay, self.root = None, None
        del self._bytes[n_bytes:], self._tri_labels[n_tri:], self._edge_labels[n_edge:]
        self.n_tokens = handle

    @property
    def at_boundary(self) -> bool:
        """True where a prefix ends a level of detail (after the root or a split)."""
        return self.phase == VSID_HI

    @property
    def done(self) -> bool:
        return self.phase == DONE

    @property
    def n_vertices(self) -> int:
        return self.replay.n_vertices if self.replay is not None else 0

    # ---------------------------------------------------------- allowed
    def allowed(self) -> list:
        """The valid next base tokens, ascending."""
        phase = self.phase
        if phase == START:
            return [BOS]
        if phase == CATEGORY:
            return list(range(CATEGORY0, CATEGORY0 + self.n_categories))
        if phase in (ROOT, OFFSET):
            if self.bound is not None:
                return (FP16_0 + np.flatnonzero(self._bytes_in_bound())).tolist()
            return _HIGH_BYTES if self.k < 3 else _ALL_BYTES
        if phase == VSID_HI:
            n = self.replay.n_vertices
            hi = [] if n >= self.max_vertices else list(range(BYTE0, BYTE0 + ((n - 1) >> 8) + 1))
            return hi + [EOS]
        if phase == VSID_LO:
            last = self.replay.n_vertices - 1
            top = (last & 0xFF) if self.vsid == (last >> 8) else 0xFF
            return list(range(BYTE0, BYTE0 + top + 1))
        if phase == VLABEL:
            return [VLABEL0 + V0, VLABEL0 + V1]
        if phase == TRI:
            return [FLABEL0, FLABEL0 + 1, FLABEL0 + 2]
        if phase == EDGE:
            forbidden = self.forbidden_edge_labels(self.k)
            return [ELABEL0 + lab - E0 for lab in range(E0, E3 + 1) if lab not in forbidden]
        if phase == MID:
            return [MID0, MID0 + 1] if self._midpoint_ok() is None else [MID0]
        return [PAD]

    def allowed_mask(self) -> np.ndarray:
        mask = np.zeros(self.vocab_size, dtype=bool)
        mask[self.allowed()] = True
        return mask

    @property
    def n_triangle_labels(self) -> int:
        """Triangle labels of the current split decoded so far."""
        return len(self._tri_labels)

    @property
    def triangle_labels(self) -> list:
        """The triangle labels (F0..F2) of the current split decoded so far."""
        return self._tri_labels

    @property
    def n_edge_labels(self) -> int:
        """Edge labels of the current split decoded so far."""
        return len(self._edge_labels)

    def _bytes_in_bound(self, byte: int | None = None):
        """Whether fp16 byte `byte` (all 256 when None) can keep the current coordinate
        within the bound: a high byte if some low byte then lands inside, a low byte if
        the value it completes does. The sum is the one `Replay` computes."""
        base = 0.0 if self.phase == ROOT else self.replay.positions[self.vsid][self.k % 3]
        values = (FP16_VALUES if self.k < 3 else FP16_VALUES[self._bytes[self.k - 3]])
        if byte is not None:
            values = values[byte]
        with np.errstate(invalid="ignore"):
            inside = np.abs(base + values) <= self.bound
        return inside.any(axis=-1) if self.k < 3 else inside

    def _midpoint_ok(self) -> str | None:
        """Why the midpoint flag may not come now, or None."""
        if self.vsid < self.pinned:
            return f"vertex {self.vsid} is pinned: it may only split without the midpoint flag"
        if self.bound is not None:
            ps, d = self.replay.positions[self.vsid], fp16_from_bytes(self._bytes).tolist()
            if any(abs(ps[i] - d[i]) > self.bound for i in range(3)):
                return (f"a midpoint split would move vertex {self.vsid} outside the bound "
                        f"[-{self.bound:g}, {self.bound:g}]")
        return None

    def forbidden_edge_labels(self, j: int) -> set:
        forbidden = {E3} if self.vlabel == V0 else set()
        for f in self.star[3][j]:  # star triangles containing star edge j
            forbidden.update(FORBIDDEN_EDGE_LABELS[self._tri_labels[f]])
        return forbidden

    def accepts(self, token: int) -> bool:
        """Whether `token` may come next (cheaper than `allowed` for one token)."""
        return self._why_not(token) is None

    def _why_not(self, token: int):
        phase = self.phase
        if not 0 <= token < self.vocab_size:
            return f"unknown token id {token}"
        if phase in (ROOT, OFFSET):
            b = token - FP16_0
            if not 0 <= b < 256:
                return f"expected an fp16 byte (ids {FP16_0}-{FP16_0 + 255})"
            if self.k < 3 and not FP16_HIGH_VALID[b]:
                return f"fp16 high byte {b:#04x} encodes inf or NaN"
            if self.bound is not None and not self._bytes_in_bound(b):
                return (f"fp16 byte {b:#04x} puts coordinate {'xyz'[self.k % 3]} outside "
                        f"the bound [-{self.bound:g}, {self.bound:g}]")
            return None
        if phase == VSID_HI:
            if token == EOS:
                return None
            n = self.replay.n_vertices
            if n >= self.max_vertices:
                return f"the complex has {n} vertices, the most the layout holds: only EOS"
            if not 0 <= token - BYTE0 <= (n - 1) >> 8:
                return f"vsid high byte {token} too large for {n} vertices (or EOS expected)"
            return None
        if phase == VSID_LO:
            vsid = (self.vsid << 8) | (token - BYTE0)
            if not 0 <= token - BYTE0 <= 0xFF or vsid >= self.replay.n_vertices:
                return (f"vsid {vsid} out of range: the complex has "
                        f"{self.replay.n_vertices} vertices")
            return None
        if phase == EDGE:
            lab = token - ELABEL0 + E0
            if not E0 <= lab <= E3:
                return (f"expected an edge label (ids {ELABEL0}-{ELABEL0 + 3}) for star edge "
                        f"{self.k} of {len(self.star[0])}")
            if lab == E3 and self.vlabel == V0:
                return "rule 1: E3 after V0"
            for f in self.star[3][self.k]:
                if lab in FORBIDDEN_EDGE_LABELS[self._tri_labels[f]]:
                    return (f"rule {self._tri_labels[f] - F0 + 2}: star triangle {f} is "
                            f"F{self._tri_labels[f] - F0}, edge label E{lab - E0} not allowed")
            return None
        if token in self.allowed():
            return None
        if phase == MID and token == MID0 + 1:
            return self._midpoint_ok()
        expected = PHASE_NAMES[phase]
        if phase == TRI:
            expected += f" {self.k + 1} of {len(self.star[1])}"
        if token == EOS:
            return f"EOS inside a split (expected {expected})"
        return f"expected {expected}"

    # ------------------------------------------------------------- push
    def push(self, token: int) -> None:
        """Advance by one base token; raises TokenError naming the position and rule."""
        problem = self._why_not(token)
        if problem is not None:
            raise TokenError(f"token {self.n_tokens} (id {token}): {problem}")
        self._advance(token)

    def _advance(self, token: int) -> None:
        """Apply an already checked token."""
        self._history.append(self._state())
        self.n_tokens += 1
        phase = self.phase
        if phase == START:
            self.phase = CATEGORY if self.n_categories else ROOT
        elif phase == CATEGORY:
            self.phase = ROOT
        elif phase in (ROOT, OFFSET):
            self._bytes.append(token - FP16_0)
            self.k += 1
            if self.k == 6:
                if phase == ROOT:
                    self.root = tuple(fp16_from_bytes(self._bytes).tolist())
                    self.replay = Replay(self.root)
                    self._bytes = []
                    self.phase, self.k = VSID_HI, 0
                else:
                    self.phase = VLABEL
        elif phase == VSID_HI:
            if token == EOS:
                self.phase = DONE
            else:
                self.vsid, self.phase = token - BYTE0, VSID_LO
        elif phase == VSID_LO:
            self.vsid = (self.vsid << 8) | (token - BYTE0)
            self.star = self._star(self.vsid)
            self.phase, self.k = OFFSET, 0
        elif phase == VLABEL:
            self.vlabel = token - VLABEL0 + V0
            self._next_labels(TRI)
        elif phase == TRI:
            self._tri_labels.append(token - FLABEL0 + F0)
            self.k += 1
            self._next_labels(TRI)
        elif phase == EDGE:
            self._edge_labels.append(token - ELABEL0 + E0)
            self.k += 1
            self._next_labels(EDGE)
        elif phase == MID:
            self._apply_split(token == MID0 + 1)

    def _next_labels(self, phase):
        """Move to the next label slot: remaining triangles, then edges, then the flag."""
        n_tri, n_edge = len(self.star[1]), len(self.star[0])
        if phase == TRI and len(self._tri_labels) < n_tri:
            self.phase, self.k = TRI, len(self._tri_labels)
        elif len(self._edge_labels) < n_edge:
            self.phase, self.k = EDGE, len(self._edge_labels)
        else:
            self.phase = MID

    def _star(self, vsid):
        """Star of vsid plus, per star edge, the star triangles that contain it."""
        star = self.replay.star_others(vsid)
        return (star[0], star[1], star, star_edge_triangles(star))

    def _apply_split(self, midpoint: bool):
        offset = tuple(fp16_from_bytes(self._bytes))
        topo = (self.vlabel, *self._edge_labels, *self._tri_labels)
        split = Split(self.vsid, midpoint, offset, topo)
        self.replay.apply(split, check=False, star=self.star[2], undo=self._undo)
        self.splits.append(split)
        self._bytes, self._tri_labels, self._edge_labels = [], [], []
        self.phase, self.k, self.star = VSID_HI, 0, None

    # ------------------------------------------------------------- BPE level
    def push_run(self, run) -> bool:
        """Push a run of base tokens if the grammar accepts all of them; else no change."""
        handle = self.n_tokens
        for token in run:
            if self._why_not(token) is not None:
                self.rollback(handle)
                return False
            self._advance(token)  # checked just above: no second check
        return True

    def first_valid(self, candidates, expansions):
        """Push the first candidate (a BPE id) whose expansion the grammar accepts."""
        for cand in candidates:
            if self.push_run(expansions[cand]):
                return cand
        return None


class VocabularyTrie:
    """A trie over the base-token expansions of a BPE vocabulary, for exact masks."""

    def __init__(self, expansions):
        self.children: list[dict] = [{}]
        self.ends: list[list] = [[]]
        for vocab_id, run in enumerate(expansions):
            node = 0
            for token in run:
                nxt = self.children[node].get(token)
                if nxt is None:
                    nxt = len(self.children)
                    self.children[node][token] = nxt
                    self.children.append({})
                    self.ends.append([])
                node = nxt
            self.ends[node].append(vocab_id)
        self.n_vocab = len(expansions)

    def mask(self, grammar: Grammar) -> np.ndarray:
        """Entries whose whole expansion the grammar accepts from its current state."""
        valid = np.zeros(self.n_vocab, dtype=bool)
        self._walk(0, grammar, valid)
        return valid

    def _walk(self, node, grammar, valid):
        kids = self.children[node]
        allowed = grammar.allowed()
        if len(kids) < len(allowed):
            options = [t for t in kids if grammar.accepts(t)]
        else:
            options = [t for t in allowed if t in kids]
        handle = grammar.snapshot()
        for token in options:
            child = kids[token]
            grammar.push(token)
            if self.ends[child]:
                valid[self.ends[child]] = True
            if self.children[child]:
                self._walk(child, grammar, valid)
            grammar.rollback(handle)
