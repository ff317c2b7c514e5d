"""Reading STL files, binary or ASCII, as a triangle soup (three vertices per triangle;
`io.clean` merges the shared corners afterwards).

trimesh's STL loader returns an empty mesh for a file cut short, so the user read
"no vertices" for a file holding thousands of triangles. This reader says what is wrong:
a binary file shorter than its triangle count needs, or an ASCII facet cut off. An ASCII
file cut between two facets cannot be told from a whole one that omits its closing
"endsolid", which some writers do; such a file reads, as other STL readers read it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["read"]

HEADER_BYTES = 84  # 80 bytes of header, then the triangle count (uint32)
FACET_WORDS = 21
FACET_KEYWORDS = ((0, b"facet"), (1, b"normal"), (5, b"outer"), (6, b"loop"), (7, b"vertex"),
                  (11, b"vertex"), (15, b"vertex"), (19, b"endloop"), (20, b"endfacet"))
CORNER_OFFSETS = (8, 9, 10, 12, 13, 14, 16, 17, 18)
RECORD = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def read(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (3T, 3) float64, triangles (T, 3) int64) of an STL file's bytes."""
    declared = _declared_triangles(data)
    if _is_ascii(data, declared):
        corners = _ascii_corners(data)
    else:
        corners = _binary_corners(data, declared)
    triangles = np.arange(len(corners) * 3, dtype=np.int64).reshape(-1, 3)
    with np.errstate(invalid="ignore"):  # a signalling NaN: `io.check_arrays` names it
        return corners.reshape(-1, 3).astype(np.float64), triangles


def _declared_triangles(data: bytes) -> int | None:
    if len(data) < HEADER_BYTES:
        return None
    return int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])


def _is_ascii(data: bytes, declared: int | None) -> bool:
    """Some binary files' headers start with "solid" too; their size fits the triangle
    count, and their first bytes hold a NUL (the count's high byte, for < 2^24)."""
    if data.lstrip()[:5].lower() != b"solid":
        return False
    binary_size = declared is not None and len(data) == HEADER_BYTES + RECORD.itemsize * declared
    return not binary_size and b"\0" not in data[:1024]


def _binary_corners(data: bytes, declared: int | None) -> np.ndarray:
    if declared is None:
        raise ValueError(f"{len(data)} bytes: too short for a binary STL (which has an "
                         f"{HEADER_BYTES}-byte header) and not an ASCII one ('solid ...')")
    need = HEADER_BYTES + RECORD.itemsize * declared
    if len(data) < need:
        raise ValueError(f"truncated binary STL: its header declares {declared} triangles "
                         f"({need} bytes), the file has {len(data)} bytes")
    records = np.frombuffer(data, dtype=RECORD, count=declared, offset=HEADER_BYTES)
    return records["corners"]


def _ascii_corners(data: bytes) -> np.ndarray:
    words = data.lower().split()  # keywords in any case; numbers are unchanged by it
    regular = _regular_facets(words)
    return regular if regular is not None else _any_facets(words)


def _regular_facets(words: list) -> np.ndarray | None:
    """The common layout at list-slice speed: one solid of facets of 21 words each
    ("facet normal x y z outer loop", three "vertex x y z", "endloop endfacet"), then
    "endsolid". None for any other file, which `_any_facets` reads or words the error of."""
    try:
        first = words.index(b"facet")
    except ValueError:
        return None
    n = (len(words) - first) // FACET_WORDS
    end = first + FACET_WORDS * n
    if not n or words[end:end + 1] != [b"endsolid"] or b"endsolid" in words[:first]:
        return None
    for offset, keyword in FACET_KEYWORDS:
        if set(words[first + offset:end:FACET_WORDS]) != {keyword}:
            return None
    columns = [words[first + offset:end:FACET_WORDS] for offset in CORNER_OFFSETS]
    return _numbers(columns).T.reshape(-1, 3, 3)


def _any_facets(words: list) -> np.ndarray:
    words = np.array(words)
    starts = np.flatnonzero(words == b"facet")
    ends = np.flatnonzero(words == b"endfacet")
    at = np.flatnonzero(words == b"vertex")
    if len(ends) < len(starts) or (len(starts) and ends[-1] < starts[-1]):
        raise ValueError(f"truncated ASCII STL: facet {len(ends) + 1} of "
                         f"{len(starts)} is cut off")
    per_facet = np.diff(np.searchsorted(at, np.append(starts, len(words))))
    if len(starts) != len(ends) or (per_facet != 3).any():
        bad = int(np.flatnonzero(per_facet != 3)[0]) + 1 if (per_facet != 3).any() else 0
        raise ValueError(f"malformed ASCII STL: facet {bad} does not have 3 vertices"
                         if bad else "malformed ASCII STL: 'facet' and 'endfacet' do not pair")
    if (at + 3 >= len(words)).any():
        raise ValueError("truncated ASCII STL: a vertex has fewer than 3 coordinates")
    return _numbers(words[at[:, None] + np.arange(1, 4)]).reshape(-1, 3, 3)


def _numbers(words) -> np.ndarray:
    try:
        return np.array(words, dtype=np.float64)
    except ValueError:
        raise ValueError("malformed ASCII STL: a vertex coordinate is not a number") from None
