"""The paper's token layout: a PSC as a sequence of base tokens, and back.

Sequence: BOS, [category], root, split, split, ..., EOS (then PAD to any length).

| ids       | meaning |
|-----------|---------|
| 0-255     | vsid bytes (uint16: high byte, then low byte) |
| 256-511   | fp16 bytes: 256 + byte (x, y, z high bytes, then x, y, z low bytes) |
| 512-513   | vertex label V0, V1 |
| 514-516   | triangle labels F0, F1, F2 (one per star triangle, ascending id) |
| 517-520   | edge labels E0-E3 (one per star edge, ascending id; after the triangles, so their
|           | constraints are known when they are sampled) |
| 521-522   | midpoint flag: false, true |
| 523       | BOS |
| 524       | EOS |
| 525       | PAD |
| 526-      | category tokens (optional, right after BOS) |

A split is vsid (2), offset (6), vertex label (1), triangle labels, edge labels, midpoint
flag (1): 10 tokens plus one per star simplex. The root (the start point) is encoded
explicitly as 6 fp16 bytes right after BOS (and the category), so decoding needs no side
information; it costs 6 tokens per shape.

Offsets are quantized in closed loop: each offset is computed from the already
quantized positions of the decoded complex, so rounding does not accumulate along a
vertex's ancestry. An endpoint split puts the new vertex exactly (up to one fp16
rounding of its offset); a midpoint split moves two vertices with one offset, and the
offset that balances their errors is the exact one, so it is rounded directly.
"""

from __future__ import annotations

import numpy as np

from armesh.errors import InputError
from armesh.geometry.psc import PSC, PSCError, Replay, Split, V0, E0, F0

__all__ = ["BYTE0", "FP16_0", "VLABEL0", "FLABEL0", "ELABEL0", "MID0", "N_SPLIT_SYMBOLS",
           "BOS", "EOS", "PAD", "CATEGORY0", "MAX_VERTICES", "TokenError", "encode_psc",
           "split_segments", "fp16_bytes", "fp16_from_bytes", "FP16_HIGH_VALID",
           "OFFSET_HIGH_BYTES", "OFFSET_LOW_BYTES"]

BYTE0 = 0
FP16_0 = 256
VLABEL0 = 512
FLABEL0 = 514
ELABEL0 = 517
MID0 = 521
N_SPLIT_SYMBOLS = 523  # ids 0..522 make up splits and the root: the BPE alphabet
BOS, EOS, PAD = 523, 524, 525
CATEGORY0 = 526
MAX_VERTICES = 65536

# where a split's offset lies among its tokens (after the 2 vsid bytes)
OFFSET_HIGH_BYTES = slice(2, 5)  # x, y, z
OFFSET_LOW_BYTES = slice(5, 8)

# a high byte whose 5 exponent bits are all ones encodes inf or NaN
FP16_HIGH_VALID = np.array([(b & 0x7C) != 0x7C for b in range(256)])


class TokenError(InputError):
    """A token sequence that breaks the layout or the grammar, with its position."""


def fp16_bytes(values) -> np.ndarray:
    """(k, 3) floats -> (k, 6) bytes: high bytes of x, y, z, then low bytes."""
    with np.errstate(over="ignore"):
        half = np.asarray(values, dtype=np.float64).astype(np.float16)
    if not np.isfinite(half).all():
        raise TokenError("an offset does not fit fp16 (|value| > 65504): normalize the mesh")
    bits = half.reshape(-1, 3).view(np.uint16)
    return np.concatenate([bits >> 8, bits & 0xFF], axis=1).astype(np.int64)


def fp16_from_bytes(six) -> np.ndarray:
    """(..., 6) bytes -> (..., 3) float64."""
    six = np.asarray(six, dtype=np.uint16)
    bits = (six[..., :3] << 8) | six[..., 3:]
    return bits.astype(np.uint16).view(np.float16).astype(np.float64)


def encode_psc(psc: PSC, category: int | None = None) -> tuple[np.ndarray, list]:
    """Base tokens of a PSC and, per segment (root, then each split), its token slice.

    Returns (tokens, segments) where tokens = BOS [category] root splits EOS and
    segments[i] = (start, stop) indices of segment i in tokens.
    """
    if psc.n_vertices > MAX_VERTICES:
        raise TokenError(f"{psc.n_vertices} vertices: the layout holds at most "
                         f"{MAX_VERTICES} (vsid is uint16)")
    if category is not None and category < 0:  # CATEGORY0 - 1 is PAD, -2 EOS, ...
        raise TokenError(f"category {category}: a category index is >= 0")
    root_bytes = fp16_bytes([psc.root])[0]
    root_q = fp16_from_bytes(root_bytes)
    exact = Replay(psc.root)  # the PSC's own positions
    decoded = Replay(tuple(root_q))  # what a decoder rebuilds from the tokens
    out = [BOS] + ([CATEGORY0 + category] if category is not None else [])
    segments = [(len(out), len(out) + 6)]
    out += (FP16_0 + root_bytes).tolist()
    for i, split in enumerate(psc.splits):
        star = exact.star_others(split.vsid) if 0 <= split.vsid < exact.n_vertices else None
        if star is None:
            raise PSCError(f"split {i}: vsid {split.vsid} out of range")
        s = split.vsid
        target_t = np.add(exact.positions[s], split.offset)
        if split.midpoint:
            offset = np.asarray(split.offset)
        else:
            offset = target_t - decoded.positions[s]
        q_bytes = fp16_bytes([offset])[0]
        q_split = Split(s, split.midpoint, tuple(fp16_from_bytes(q_bytes)), split.topo)
        exact.apply(split, check=False, star=star)
        decoded.apply(q_split, check=False, star=star)
        n_e = len(star[0])
        start = len(out)
        out += [BYTE0 + (s >> 8), BYTE0 + (s & 0xFF)]
        out += (FP16_0 + q_bytes).tolist()
        out.append(VLABEL0 + split.topo[0] - V0)
        out += [FLABEL0 + lab - F0 for lab in split.topo[1 + n_e:]]
        out += [ELABEL0 + lab - E0 for lab in split.topo[1:1 + n_e]]
        out.append(MID0 + int(split.midpoint))
        segments.append((start, len(out)))
    out.append(EOS)
    return np.asarray(out, dtype=np.int32), segments


def split_segments(tokens: np.ndarray, segments: list) -> list[list[int]]:
    """The base tokens of each segment, for BPE (which never merges across segments)."""
    return [tokens[a:b].tolist() for a, b in segments]
