"""Reading OFF files (Geomview's object file format) and the variants that carry vertex
normals, colors or texture coordinates ([ST][C][N]OFF).

The header keyword is optional (the format's own description says many files lack it),
and ModelNet's files with the counts glued to it ("OFF490 518 0") read as well. Vertices
are a stream of values (several to a line, or one vertex a line); of each vertex only
x, y, z are kept. Faces are one to a line, as the format requires (a face's color runs
to the end of its line), fan-triangulated from their first corner like OBJ polygons.
A file cut short, or with more data than its counts declare, is an error that says so.
"""

from __future__ import annotations

import re

import numpy as np

from armesh.geometry.complex import fan_triangles

__all__ = ["read"]

KEYWORD = re.compile(r"^(ST)?(C)?(N)?(4)?(n)?OFF(.*)$")
MAX_COLOR_VALUES = 4  # a face's colorspec: none, a colormap index, or RGB[A]


def read(text: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) float64, triangles (T, 3) int64) of an OFF file's text."""
    if "#" in text:
        text = "\n".join(line.split("#", 1)[0] for line in text.splitlines())
    lines = [(number, words) for number, line in enumerate(text.splitlines(), 1)
             if (words := line.split())]
    if not lines:
        raise ValueError("no data")
    width, colored, lines = _keyword(lines)
    (number, counts), lines = lines[0], lines[1:]
    if len(counts) < 2 or not all(c.isdigit() for c in counts[:3]):
        raise ValueError(f"line {number}: expected the counts 'NVERTICES NFACES NEDGES', "
                         f"got {' '.join(counts)[:80]!r}")
    n_vertices, n_faces = int(counts[0]), int(counts[1])
    if len(counts) > 3:  # a stream: the vertices start on the counts' line
        lines = [(number, counts[3:])] + lines
    vertices, lines = _vertices(lines, n_vertices, width, colored)
    triangles, lines = _faces(lines, n_faces)
    if lines:
        extra = f"{len(lines)} line{'s' if len(lines) > 1 else ''}"
        raise ValueError(f"line {lines[0][0]}: {extra} after the last face the header "
                         "declares: its counts are wrong")
    return vertices, triangles


def _keyword(lines):
    """(values per vertex, whether vertices carry colors, the lines from the counts on)."""
    number, words = lines[0]
    match = KEYWORD.match(words[0])
    if match is None:
        if words[0].isdigit():  # no keyword: the counts come first
            return 3, False, lines
        raise ValueError(f"line {number}: not an OFF header: {words[0][:40]!r}")
    st, color, normal, homogeneous, n_dim, glued = match.groups()
    if homogeneous or n_dim:
        raise ValueError(f"line {number}: {words[0]} files (4-D or N-D vertices) are not "
                         "supported; only 3-D OFF")
    rest = ([glued] if glued else []) + words[1:]
    lines = ([(number, rest)] if rest else []) + lines[1:]
    if not lines:
        raise ValueError("truncated: the file ends after its header keyword")
    return 3 + 3 * bool(normal) + 2 * bool(st), bool(color), lines


def _vertices(lines, count: int, width: int, colored: bool):
    """The first `count` vertices. Colored vertices are one to a line (their colors have
    3 or 4 values); the others a stream of `width` values each."""
    if colored:
        block = lines[:count]
        if len(block) < count:
            raise _truncated(count, "vertices", len(block))
        short = next((n for n, words in block if len(words) < width + 3), None)
        if short is not None:
            raise ValueError(f"line {short}: a colored vertex needs {width + 3} or more values")
        return _numbers([words[:3] for _, words in block], "vertex"), lines[count:]
    values, used = [], 0
    while len(values) < count * width and used < len(lines):
        values.extend(lines[used][1])
        used += 1
    if len(values) < count * width:
        raise _truncated(count, "vertices", len(values) // width)
    if len(values) > count * width:
        raise ValueError(f"line {lines[used - 1][0]}: the vertices end inside the line; "
                         f"each vertex has {width} values here")
    table = _numbers(values, "vertex").reshape(count, width)
    return table[:, :3], lines[used:]


def _faces(lines, count: int):
    block = lines[:count]
    if len(block) < count:
        raise _truncated(count, "faces", len(block))
    uniform = _uniform_faces([words for _, words in block])
    if uniform is not None:
        return uniform, lines[count:]
    triangles = []
    for number, words in block:
        corners = _corners(number, words)
        triangles.extend((corners[0], corners[j], corners[j + 1])
                         for j in range(1, len(corners) - 1))
    return np.array(triangles, dtype=np.int64).reshape(-1, 3), lines[count:]


def _uniform_faces(faces: list) -> np.ndarray | None:
    """The common case at array speed: every face k >= 3 corners and no color. None
    where that is not so (the loop in `_faces` then reads, and words any error)."""
    if not faces:
        return np.zeros((0, 3), dtype=np.int64)
    k = len(faces[0]) - 1
    if k < 3 or any(len(words) != k + 1 for words in faces):
        return None
    try:
        table = np.array(faces, dtype=np.int64)
    except ValueError:
        return None
    if not (table[:, 0] == k).all():
        return None
    return fan_triangles(table[:, 1:])


def _corners(number: int, words: list) -> list[int]:
    try:
        k = int(words[0])
        corners = [int(w) for w in words[1:1 + k]]
    except ValueError:
        raise ValueError(f"line {number}: a face's corner count and indices must be "
                         f"integers: {' '.join(words)[:80]!r}") from None
    if k < 3:
        raise ValueError(f"line {number}: a face with {k} corners (at least 3)")
    if len(corners) < k:
        raise ValueError(f"line {number}: a face of {k} corners lists {len(corners)}")
    if len(words) - 1 - k > MAX_COLOR_VALUES:
        raise ValueError(f"line {number}: {len(words) - 1 - k} values after a face's "
                         f"{k} corners (a color has at most {MAX_COLOR_VALUES})")
    return corners


def _numbers(values, what: str) -> np.ndarray:
    try:
        return np.array(values, dtype=np.float64)
    except ValueError:
        raise ValueError(f"a {what} value is not a number") from None


def _truncated(count: int, what: str, complete: int) -> ValueError:
    return ValueError(f"truncated: the header declares {count} {what}, the file holds "
                      f"{complete}")
