"""Reading ASCII PLY files, checked against their header.

trimesh reads binary PLY with a length check, but its ASCII reader silently returns what
is there: a file cut short loads as fewer vertices or faces than its header declares, and
nothing says so. This reader takes every element the header declares (vertices, faces
and any other element, which is walked over and dropped), or raises ValueError saying
what is missing. Faces are fan-triangulated from their first corner, as in the OBJ and
OFF readers. Values are read as the text gives them, in float64, whatever type the
header declares (as the OBJ reader reads its text; trimesh rounds a `float` to float32).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armesh.geometry.complex import fan_triangles

__all__ = ["PlyElement", "read_header", "read_ascii"]

SCALAR_TYPES = {"char", "uchar", "short", "ushort", "int", "uint", "float", "double",
                "int8", "uint8", "int16", "uint16", "int32", "uint32", "float32", "float64"}
FACE_LISTS = ("vertex_indices", "vertex_index")
PLURALS = {"vertex": "vertices", "face": "faces"}


@dataclass
class PlyElement:
    name: str
    count: int
    properties: list  # (name, is_list)


def read_header(data: bytes) -> tuple[str, list[PlyElement], int]:
    """(format, elements, offset of the body) of a PLY file's bytes."""
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise ValueError("not a PLY file (no 'ply' ... 'end_header' header)")
    body = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    fmt, elements = None, []
    for line in data[:end].decode("ascii", errors="replace").splitlines()[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append(PlyElement(words[1], int(words[2]), []))
        elif words[0] == "property" and elements and len(words) == 3 \
                and words[1] in SCALAR_TYPES:
            elements[-1].properties.append((words[2], False))
        elif words[0] == "property" and elements and len(words) == 5 and words[1] == "list":
            elements[-1].properties.append((words[4], True))
        else:
            raise ValueError(f"malformed header line {line.strip()[:80]!r}")
    if fmt is None:
        raise ValueError("the header has no 'format' line")
    return fmt, elements, body


def read_ascii(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (N, 3) float64, triangles (T, 3) int64) of an ASCII PLY file's bytes."""
    _, elements, body = read_header(data)
    tokens = data[body:].split()
    pos, vertices, triangles = 0, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    for element in elements:
        if element.name == "vertex":
            vertices, pos = _vertices(tokens, pos, element)
        elif element.name == "face":
            triangles, pos = _faces(tokens, pos, element)
        else:
            pos = _skip(tokens, pos, element)
    if pos < len(tokens):
        raise ValueError(f"{len(tokens) - pos} values after the last element the header "
                         "declares: its counts are wrong")
    return vertices, triangles


def _vertices(tokens, pos: int, element: PlyElement):
    names = [name for name, _ in element.properties]
    if any(is_list for _, is_list in element.properties):
        raise ValueError("a vertex element with a list property is not supported")
    missing = [axis for axis in "xyz" if axis not in names]
    if missing:
        raise ValueError(f"the vertex element has no {'/'.join(missing)} property")
    width = len(names)
    values = tokens[pos:pos + element.count * width]
    if len(values) < element.count * width:
        raise _truncated(element, len(values) // width)
    try:
        table = np.array(values, dtype=np.float64).reshape(element.count, width)
    except ValueError:
        raise ValueError("a vertex value is not a number") from None
    return table[:, [names.index(axis) for axis in "xyz"]], pos + element.count * width


def _faces(tokens, pos: int, element: PlyElement):
    lists = [name for name, is_list in element.properties if is_list]
    if not lists:
        raise ValueError("the face element has no list property")
    corners_of = next((name for name in FACE_LISTS if name in lists), lists[0])
    if element.properties == [(corners_of, True)]:
        uniform = _uniform_faces(tokens, pos, element.count)
        if uniform is not None:
            return uniform
    triangles = []
    for face in range(element.count):
        for name, is_list in element.properties:
            values, pos = _property(tokens, pos, is_list, element, face)
            if name == corners_of:
                if len(values) < 3:
                    raise ValueError(f"face {face + 1} has fewer than 3 corners")
                idx = [_index(v, face) for v in values]
                triangles.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
    return np.array(triangles, dtype=np.int64).reshape(-1, 3), pos


def _uniform_faces(tokens, pos: int, count: int):
    """The common case at array speed: every face a list of the same length k >= 3.
    None where that is not so (the loop above then reads, and words any error)."""
    try:
        k = int(tokens[pos]) if count else 3
        table = np.array(tokens[pos:pos + count * (k + 1)], dtype=np.int64)
    except (ValueError, IndexError):
        return None
    if k < 3 or len(table) < count * (k + 1):
        return None
    table = table.reshape(count, k + 1)
    if not (table[:, 0] == k).all():
        return None
    return fan_triangles(table[:, 1:]), pos + count * (k + 1)


def _skip(tokens, pos: int, element: PlyElement) -> int:
    for item in range(element.count):
        for _, is_list in element.properties:
            _, pos = _property(tokens, pos, is_list, element, item)
    return pos


def _property(tokens, pos: int, is_list: bool, element: PlyElement, item: int):
    """The values of one property of one element, and the position after them."""
    if pos >= len(tokens):
        raise _truncated(element, item)
    if not is_list:
        return tokens[pos:pos + 1], pos + 1
    try:
        length = int(tokens[pos])
    except ValueError:
        raise ValueError(f"{element.name} {item + 1}: list length "
                         f"{tokens[pos][:20]!r} is not an integer") from None
    if length < 0 or pos + 1 + length > len(tokens):
        raise _truncated(element, item)
    return tokens[pos + 1:pos + 1 + length], pos + 1 + length


def _index(token: bytes, face: int) -> int:
    try:
        return int(token)
    except ValueError:
        raise ValueError(f"face {face + 1}: index {token[:20]!r} is not an integer") from None


def _truncated(element: PlyElement, item: int) -> ValueError:
    plural = PLURALS.get(element.name, f"'{element.name}' elements")
    return ValueError(f"truncated: the header declares {element.count} {plural}, the "
                      f"file ends inside {element.name} {item + 1}")
