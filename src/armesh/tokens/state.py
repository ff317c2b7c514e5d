"""The grammar's state as a model input (opt-in: `model.grammar_state`).

After every token the grammar knows what comes next: the kind of base token (and which
of six fp16 bytes), how many triangle and edge labels the split vertex's star still
asks for, how many vertices the complex has, before an edge label which of E0-E3 the
four rules still allow for that star edge, and where the split vertex is. A plain model
must infer all of it from its whole history; issue 10 measured that it does not (its own
samples carry label runs it rates far less likely than real ones, 5.1 against 1.6 nats
per edge label, and their stars grow with every split). These small integers, embedded
and added to the token embedding, hand it that state. They are a function of the prefix
alone, so teacher forcing (`base_states`, vectorized over a whole sequence, with one
replay of the splits for the edge rules and the positions) and sampling
(`grammar_state`, from the live `Grammar`) give the same numbers.

A state is (phase code, triangle labels left, edge labels left, vertices, allowed edge
labels, x bin, y bin, z bin), each clipped to its table size in `STATE_SIZES`:
- the label counts are 0 while the split vertex is not known yet;
- the allowed edge labels (bit i: E_i allowed) are 0 unless an edge label comes next;
- the bins place the split vertex's current position (before its split) in
  POSITION_BINS per coordinate, 0 while there is no split vertex.

The fields came in three steps, each measured (issue 10): four; then the allowed edge
labels, because which labels are allowed depends on the triangle labels just sampled
and on the star's topology; then the position, because a vertex's position is a sum of
fp16 offsets along its split history, which the model would otherwise have to track.
A model reads the first `GPTConfig.state_fields` of them.
"""

from __future__ import annotations

import numpy as np

from armesh.geometry.psc import E0, E3, F0, FORBIDDEN_EDGE_LABELS, V0, Replay, Split
from armesh.tokens.grammar import (CATEGORY, DONE, EDGE, MID, OFFSET, ROOT, START, TRI,
                                   VLABEL, VSID_HI, VSID_LO, Grammar,
                                   star_edge_triangles)
from armesh.tokens.layout import (BOS, BYTE0, CATEGORY0, ELABEL0, EOS, FLABEL0, FP16_0, MID0,
                                  N_SPLIT_SYMBOLS, VLABEL0, fp16_from_bytes)

__all__ = ["STATE_SIZES", "N_STATE", "AT_BOUNDARY", "base_states", "grammar_state",
           "id_states"]

# phase codes: the grammar's phases, with the six fp16 bytes of the root and of an
# offset told apart (the model must know which coordinate byte it writes)
_CODE = {START: 0, CATEGORY: 1, ROOT: 2, VSID_HI: 8, VSID_LO: 9, OFFSET: 10, VLABEL: 16,
         TRI: 17, EDGE: 18, MID: 19, DONE: 20}
POSITION_BINS = 64  # per coordinate, over [-POSITION_RANGE, POSITION_RANGE]
POSITION_RANGE = 0.55  # the unit cube plus augmentation; coordinates beyond fall in the end bins
# phase codes, triangle labels left, edge labels left, vertices, allowed edge labels, then
# the split vertex's x, y and z bins (0: no split vertex yet)
STATE_SIZES = (21, 64, 64, 512, 16) + (POSITION_BINS + 1,) * 3
N_STATE = len(STATE_SIZES)
AT_BOUNDARY = _CODE[VSID_HI]  # the phase code after the root or a split: vsid or EOS next
_LIMITS = np.array(STATE_SIZES) - 1
_ALL_EDGE_LABELS = 0b1111
_V0_FORBIDS = 1 << (E3 - E0)
# per triangle label F0..F2: the bits of the edge labels it forbids on its star edges
_TRIANGLE_FORBIDS = [sum(1 << (lab - E0) for lab in FORBIDDEN_EDGE_LABELS[F0 + f])
                     for f in range(3)]


def allowed_edge_labels(vertex_label: int, triangle_labels, edge_triangles) -> int:
    """Bit i set where E_i may label a star edge: V0 forbids E3, and each star triangle
    through the edge forbids what its label forbids (`edge_triangles`: their indices
    into `triangle_labels`, the F0..F2 labels of the split)."""
    allowed = _ALL_EDGE_LABELS & ~_V0_FORBIDS if vertex_label == V0 else _ALL_EDGE_LABELS
    for f in edge_triangles:
        allowed &= ~_TRIANGLE_FORBIDS[triangle_labels[f] - F0]
    return allowed


def position_bins(position) -> list:
    """Bins 1..POSITION_BINS of an (x, y, z) position, clipped at the range's ends."""
    scale = POSITION_BINS / (2 * POSITION_RANGE)
    return [min(max(int((c + POSITION_RANGE) * scale), 0), POSITION_BINS - 1) + 1
            for c in position]


def grammar_state(grammar: Grammar) -> tuple:
    """The state of a live grammar (what the next token is predicted from)."""
    phase = grammar.phase
    code = _CODE[phase] + (grammar.k if phase in (ROOT, OFFSET) else 0)
    tri_left = edge_left = edge_mask = 0
    bins = [0, 0, 0]
    if grammar.star is not None:
        tri_left = len(grammar.star[1]) - grammar.n_triangle_labels
        edge_left = len(grammar.star[0]) - grammar.n_edge_labels
        bins = position_bins(grammar.replay.positions[grammar.vsid])
    if phase == EDGE:
        edge_mask = allowed_edge_labels(grammar.vlabel, grammar.triangle_labels,
                                        grammar.star[3][grammar.k])
    # plain ints: the sampler calls this per row and token
    return tuple(min(v, size - 1) for v, size in
                 zip((code, tri_left, edge_left, grammar.n_vertices, edge_mask, *bins),
                     STATE_SIZES))


def base_states(base_tokens) -> np.ndarray:
    """(n, N_STATE) int64: the state after each base token of a sequence BOS [category]
    root splits [EOS], as `grammar_state` gives it. The star sizes are read from the
    split's own label runs, so a prefix must end at a split boundary; the allowed edge
    labels and the position bins come from one replay of the splits."""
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
    edge_next = code == _CODE[EDGE]
    edge_index = edge_seen - edge_seen[starts][split]  # the star edge an edge label is for
    edge_mask, bins = _replayed_fields(t, split, hi, is_fp16, is_tri, is_edge, is_mid,
                                       star_known, edge_next, edge_index)
    state = np.column_stack([code, np.where(star_known, tri_left, 0),
                             np.where(star_known, edge_left, 0), vertices, edge_mask, bins])
    return np.minimum(state, _LIMITS)


def _replayed_fields(t, split, hi, is_fp16, is_tri, is_edge, is_mid, star_known,
                     edge_next, edge_index) -> tuple[np.ndarray, np.ndarray]:
    """(allowed edge labels, (n, 3) position bins of the split vertex), from a replay of
    the splits: the edge rules need the star's topology, the position the offsets."""
    masks = np.zeros(len(t), dtype=np.int64)
    bins = np.zeros((len(t), 3), dtype=np.int64)
    asking = np.flatnonzero(star_known)
    if not len(asking):
        return masks, bins
    n_splits = int(split[asking[-1]])  # the splits up to the last one that asks
    first = np.flatnonzero(hi)[:n_splits]
    vsids = (((t[first] - BYTE0) << 8) | (t[first + 1] - BYTE0)).tolist()
    is_vlabel = (t >= VLABEL0) & (t < FLABEL0)
    vertex_labels = [labels[0] for labels in
                     _by_split(t[is_vlabel] - VLABEL0 + V0, split[is_vlabel], n_splits)]
    tri_labels = _by_split(t[is_tri] - FLABEL0 + F0, split[is_tri], n_splits)
    edge_labels = _by_split(t[is_edge] - ELABEL0 + E0, split[is_edge], n_splits)
    midpoints = _by_split(t[is_mid] - MID0, split[is_mid], n_splits)
    fp16 = t[is_fp16] - FP16_0
    root = fp16_from_bytes(fp16[:6]).tolist()
    n_offsets = min(n_splits, (len(fp16) - 6) // 6)
    offsets = fp16_from_bytes(fp16[6:6 + 6 * n_offsets].reshape(-1, 6)).tolist()
    edge_asks = _by_split(np.flatnonzero(edge_next), split[edge_next], n_splits)
    asks = _by_split(asking, split[asking], n_splits)
    replay = Replay(root)
    for s in range(n_splits):
        star = replay.star_others(vsids[s])
        bins[asks[s]] = position_bins(replay.positions[vsids[s]])
        if edge_asks[s]:
            edge_triangles = star_edge_triangles(star)
            for p in edge_asks[s]:
                masks[p] = allowed_edge_labels(vertex_labels[s], tri_labels[s],
                                               edge_triangles[edge_index[p]])
        if s + 1 < n_splits:
            topo = (vertex_labels[s], *edge_labels[s], *tri_labels[s])
            replay.apply(Split(vsids[s], bool(midpoints[s][0]), tuple(offsets[s]), topo),
                         check=False, star=star)
    return masks, bins


def _by_split(values, split_of, n_splits) -> list:
    """values grouped by their (1-based) split, as lists, for splits 1..n_splits."""
    keep = split_of <= n_splits
    counts = np.bincount(split_of[keep], minlength=n_splits + 1)[1:]
    return [chunk.tolist() for chunk in np.split(values[keep], np.cumsum(counts)[:-1])]


def id_states(tokenizer, model_ids) -> np.ndarray:
    """(len(model_ids), N_STATE): the state after each model id of a PSC model's
    sequence (or a prefix that ends at a split boundary); `tokenizer` is its
    `BPETokenizer`."""
    return base_states(tokenizer.decode(model_ids))[tokenizer.id_ends(model_ids)]
