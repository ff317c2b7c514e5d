"""`KindMask`: the cheap, vectorized superset of the grammar's mask over a BPE vocabulary.

It rules out every entry whose run of token kinds (vsid byte, fp16 byte, label kinds,
flag) cannot follow the current state, cached per state pattern, so a sampler's
candidates are nearly always valid; `Grammar` still checks each accepted token.
"""

from __future__ import annotations

import numpy as np

from armesh.geometry.psc import V0, V1, E0, E3
from armesh.tokens.grammar import EDGE, MID, OFFSET, ROOT, TRI, VLABEL, VSID_HI, VSID_LO, Grammar
from armesh.tokens.layout import BYTE0, ELABEL0, FLABEL0, FP16_0, FP16_HIGH_VALID, MID0, VLABEL0

__all__ = ["KindMask", "NO_LIMIT", "EXACT_EDGES"]


# token kinds of vocabulary entries (one code per base token of the expansion)
(K_END, K_BYTE, K_FP16, K_FP16_LOW_ONLY, K_V0, K_V1, K_F, K_E0, K_E1, K_E2, K_E3, K_MID,
 K_NEVER) = range(13)
# what a state expects at a position: a code above, or one of these; X_E_SET + bits
# allows the edge labels E_i whose bit i is set
X_ANY, X_FP16_HIGH, X_FP16_LOW, X_V, X_E_SET = range(13, 18)
X_E, X_E_NO3 = X_E_SET + 0b1111, X_E_SET + 0b0111
_N_EXPECT = X_E_SET + 16
_COMPAT = np.zeros((_N_EXPECT, K_NEVER + 1), dtype=bool)  # [expected, entry kind] -> fits
_COMPAT[:, K_END] = True  # the entry has ended before this position
_COMPAT[X_ANY, K_BYTE:K_NEVER] = True
_COMPAT[K_BYTE, K_BYTE] = _COMPAT[K_MID, K_MID] = _COMPAT[K_F, K_F] = True
_COMPAT[X_FP16_HIGH, K_FP16] = True
_COMPAT[X_FP16_LOW, [K_FP16, K_FP16_LOW_ONLY]] = True
_COMPAT[X_V, [K_V0, K_V1]] = True
for _bits in range(16):
    for _i in range(4):
        _COMPAT[X_E_SET + _bits, K_E0 + _i] = bool(_bits >> _i & 1)
EXACT_EDGES = 3  # edge slots whose rule-exact options a pattern spells out
NO_LIMIT = 1 << 30  # a vsid threshold no entry reaches
_OFFSET_EXPECT = [X_FP16_HIGH] * 3 + [X_FP16_LOW] * 3


def _kind(token: int) -> int:
    if BYTE0 <= token < FP16_0:
        return K_BYTE
    if FP16_0 <= token < FP16_0 + 256:
        return K_FP16 if FP16_HIGH_VALID[token - FP16_0] else K_FP16_LOW_ONLY
    if token == VLABEL0 + V0:
        return K_V0
    if token == VLABEL0 + V1:
        return K_V1
    if FLABEL0 <= token < ELABEL0:
        return K_F
    if ELABEL0 <= token < MID0:
        return K_E0 + token - ELABEL0
    if token in (MID0, MID0 + 1):
        return K_MID
    return K_NEVER


def _edge_options(forbidden) -> int:
    return X_E_SET + sum(1 << (lab - E0) for lab in range(E0, E3 + 1) if lab not in forbidden)


class KindMask:
    """Vocabulary entries whose kinds of base tokens can follow a grammar state.

    A state's pattern is what it expects position by position (`expected`): the rest of
    the current split, the next split's vsid, offset and vertex label, then anything.
    Matching an entry's kinds against it rules out wrong phases, wrong label counts,
    inf/NaN high bytes, E3 after V0, EOS where it may not come, and, once the triangle
    labels are known, the triangle-edge rules; it does not check those rules inside an
    entry that holds triangle labels too (`Grammar.push_run` does). `vsid_limits` gives
    the vsid range as two thresholds on `vsid_min` / `first_byte`. Masks are cached per
    pattern: a few hundred patterns cover a whole sampling run."""

    def __init__(self, expansions, vocab_size: int, eos_id: int):
        width = max(len(run) for run in expansions)
        kinds = np.full((vocab_size, width), K_END, dtype=np.int8)
        kinds[len(expansions):, 0] = K_NEVER  # BOS, EOS, PAD, categories
        for i, run in enumerate(expansions):
            codes = [_kind(t) for t in run]
            if K_V0 in codes and K_E3 in codes[codes.index(K_V0):]:
                codes = [K_NEVER] * len(codes)  # rule 1 broken inside the entry itself
            kinds[i, :len(codes)] = codes
        self.kinds, self.width, self.eos_id = kinds, width, eos_id
        # fits[j][code]: which entries fit expectation `code` at position j; a pattern's
        # mask is the AND of one such column per position
        self._fits = [[_COMPAT[code][kinds[:, j]] for code in range(_N_EXPECT)]
                      for j in range(width)]
        # the vsid an entry starting with vsid bytes implies at least (high byte first),
        # and its first byte alone (a low byte when the high one came before)
        first = np.array([run[0] - BYTE0 if BYTE0 <= run[0] < FP16_0 else 0
                          for run in expansions] + [0] * (vocab_size - len(expansions)))
        second = np.array([run[1] - BYTE0 if len(run) > 1 and BYTE0 <= run[1] < FP16_0 else 0
                           for run in expansions] + [0] * (vocab_size - len(expansions)))
        self.vsid_min, self.first_byte = (first << 8) | second, first
        self._cache: dict = {}

    def expected(self, grammar: Grammar, eos_ok: bool = True) -> tuple:
        """The pattern of `grammar`'s state (hashable), `width` positions long."""
        phase, k = grammar.phase, grammar.k
        boundary = [K_BYTE, K_BYTE, *_OFFSET_EXPECT, X_V]
        if phase == ROOT:
            out = _OFFSET_EXPECT[k:] + boundary
        elif phase == VSID_HI:
            out = boundary
        elif phase == VSID_LO:
            out = boundary[1:]
        elif phase == MID:
            out = [K_MID] + boundary
        else:
            n_tri, n_edge = len(grammar.star[1]), len(grammar.star[0])
            e = X_E_NO3 if phase == TRI and grammar.vlabel == V0 else X_E
            labels = [X_V] if phase in (OFFSET, VLABEL) else []
            labels += [K_F] * (n_tri - grammar.n_triangle_labels)
            first = grammar.n_edge_labels
            if phase == EDGE:  # the triangle labels are known: the next edges' options
                exact = min(n_edge, first + EXACT_EDGES)  # (more only multiply patterns)
                labels += [_edge_options(grammar.forbidden_edge_labels(j))
                           for j in range(first, exact)]
                labels += [e] * (n_edge - exact)
            else:
                labels += [e] * (n_edge - first)
            labels.append(K_MID)
            out = (_OFFSET_EXPECT[k:] if phase == OFFSET else []) + labels + boundary
        out = out[:self.width] + [X_ANY] * (self.width - len(out))
        return (tuple(out), eos_ok and phase == VSID_HI)

    def mask(self, pattern) -> np.ndarray:
        """Boolean mask over the vocabulary for a pattern from `expected` (cached)."""
        cached = self._cache.get(pattern)
        if cached is None:
            expect, eos_ok = pattern
            cached = self._fits[0][expect[0]].copy()
            for j in range(1, self.width):
                if expect[j] != X_ANY:
                    cached &= self._fits[j][expect[j]]
            cached[self.eos_id] = eos_ok
            self._cache[pattern] = cached
        return cached

    def vsid_limits(self, grammar: Grammar) -> tuple[int, int]:
        """Bounds (a, b): an entry fits only if vsid_min < a and first_byte < b.

        The vsid range is the one check that depends on the vertex count, so it is kept
        out of the cached patterns and applied as two comparisons per step."""
        if grammar.phase == VSID_HI:
            n = grammar.replay.n_vertices
            return (0 if n >= grammar.max_vertices else n), NO_LIMIT
        if grammar.phase == VSID_LO:
            return NO_LIMIT, grammar.replay.n_vertices - (grammar.vsid << 8)
        return NO_LIMIT, NO_LIMIT
