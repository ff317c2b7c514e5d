"""The grammar's state as a model input (opt-in: `model.grammar_state`).

After every token the grammar knows what comes next: the kind of base token (and which
of six fp16 bytes), how many triangle and edge labels the split vertex's star still
asks for, and how many vertices the complex has. A plain model must infer the star
from its whole history; issue 10 measured that it does not (its own samples carry
label runs it rates far less likely than real ones, 5.1 against 1.6 nats per edge
label, and their stars grow with every split). These four small integers, embedded and
added to the token embedding, hand it that state. They are a function of the prefix
alone, so teacher forcing (`base_states`, vectorized over a whole sequence) and sampling
(`grammar_state`, from the live `Grammar`) give the same numbers.

A state is (phase code, triangle labels left, edge labels left, vertices), each clipped
to its table size in `STATE_SIZES`; the label counts are 0 while the split vertex is
not known yet.
"""

from __future__ import annotations

import numpy as np

from armesh.tokens.grammar import (CATEGORY, DONE, EDGE, MID, OFFSET, ROOT, START, TRI,
                                   VLABEL, VSID_HI, VSID_LO, Grammar)
from armesh.tokens.layout import (BOS, CATEGORY0, ELABEL0, EOS, FLABEL0, FP16_0, MID0,
                                  N_SPLIT_SYMBOLS, VLABEL0)

__all__ = ["STATE_SIZES", "N_STATE", "AT_BOUNDARY", "base_states", "grammar_state",
           "id_states"]

# phase codes: the grammar's phases, with the six fp16 bytes of the root and of an
# offset told apart (the model must know which coordinate byte it writes)
_CODE = {START: 0, CATEGORY: 1, ROOT: 2, VSID_HI: 8, VSID_LO: 9, OFFSET: 10, VLABEL: 16,
         TRI: 17, EDGE: 18, MID: 19, DONE: 20}
STATE_SIZES = (21, 64, 64, 512)  # phase codes, triangle labels, edge labels, vertices
N_STATE = len(STATE_SIZES)
AT_BOUNDARY = _CODE[VSID_HI]  # the phase code after the root or a split: vsid or EOS next
_LIMITS = np.array(STATE_SIZES) - 1


def grammar_state(grammar: Grammar) -> tuple:
    """The state of a live grammar (what the next token is predicted from)."""
    phase = grammar.phase
    code = _CODE[phase] + (grammar.k if phase in (ROOT, OFFSET) else 0)
    tri_left = edge_left = 0
    if grammar.star is not None:
        tri_left = len(grammar.star[1]) - grammar.n_triangle_labels
        edge_left = len(grammar.star[0]) - grammar.n_edge_labels
    # plain ints: the sampler calls this per row and token
    return tuple(min(v, size - 1) for v, size in
                 zip((code, tri_left, edge_left, grammar.n_vertices), STATE_SIZES))


def base_states(base_tokens) -> np.ndarray:
    """(n, N_STATE) int64: the state after each base token of a sequence BOS [category]
    root splits [EOS], as `grammar_state` gives it. The star sizes are read from the
    split's own label runs (no complex is replayed), so a prefix must end at a split
    boundary."""
    t = np.asarray(base_tokens, dtype=np.int64).reshape(-1)
    n = len(t)
    index = np.arange(n)
    is_vsid = t < FP16_0
    is_fp16 = (t >= FP16_0) & (t < VLABEL0)
    is_tri = (t >= FLABEL0) & (t < ELABEL0)
    is_edge = (t >= ELABEL0) & (t < MID0)
    is_mid = (t >= MID0) & (t < N_SPLIT_SYMBOLS)
    is_label = (t >= VLABEL0) & (t < MID0)
    after_vsid = np.r_[False, is_vsid[:-1]]
    hi, lo = is_vsid & ~after_vsid, is_vsid & after_vsid
    # which of its run's six bytes each fp16 byte is
    run_start = is_fp16 & ~np.r_[False, is_fp16[:-1]]
    byte = index - np.maximum.accumulate(np.where(run_start, index, 0))
    split = np.cumsum(hi)  # 0 for BOS, category and root; s for the s-th split
    starts = np.r_[0, np.flatnonzero(hi)]
    tri_seen = np.cumsum(is_tri)
    edge_seen = np.cumsum(is_edge)
    tri_left = (np.bincount(split[is_tri], minlength=len(starts))[split]
                - (tri_seen - tri_seen[starts][split]))
    edge_left = (np.bincount(split[is_edge], minlength=len(starts))[split]
                 - (edge_seen - edge_seen[starts][split]))
    in_root = is_fp16 & (split == 0)
    label_next = np.where(tri_left > 0, _CODE[TRI],
                          np.where(edge_left > 0, _CODE[EDGE], _CODE[MID]))
    conditional = n > 1 and t[1] >= CATEGORY0
    code = np.select(
        [t == BOS, t >= CATEGORY0, in_root & (byte < 5), in_root, hi, lo,
         is_fp16 & (byte < 5), is_fp16, is_label, is_mid, t == EOS],
        [_CODE[CATEGORY] if conditional else _CODE[ROOT], _CODE[ROOT],
         _CODE[ROOT] + byte + 1, _CODE[VSID_HI], _CODE[VSID_LO], _CODE[OFFSET],
         _CODE[OFFSET] + byte + 1, _CODE[VLABEL], label_next, _CODE[VSID_HI], _CODE[DONE]],
        default=_CODE[DONE])
    star_known = (code >= _CODE[OFFSET]) & (code < _CODE[DONE])
    vertices = (np.cumsum(in_root & (byte == 5)) > 0) + np.cumsum(is_mid)
    state = np.stack([code, np.where(star_known, tri_left, 0),
                      np.where(star_known, edge_left, 0), vertices], axis=1)
    return np.minimum(state, _LIMITS)


def id_states(tokenizer, model_ids) -> np.ndarray:
    """(len(model_ids), N_STATE): the state after each model id of a PSC model's
    sequence (or a prefix that ends at a split boundary); `tokenizer` is its
    `BPETokenizer`."""
    return base_states(tokenizer.decode(model_ids))[tokenizer.id_ends(model_ids)]
