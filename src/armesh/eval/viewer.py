"""A self-contained HTML level-of-detail viewer for progressive simplicial complexes.

    from armesh.eval.viewer import timeline, write_viewer
    write_viewer(psc, "viewer.html", title="bunny")   # one file, no network needed

Why a timeline: a slider over 35k levels cannot replay the splits for every position it
is dragged to, and storing every level is O(levels x size). Instead one replay pass
records each simplex *occurrence* (a vertex tuple that exists for a range of levels)
with its birth and death level, plus each vertex position change with its level. The
page then shows level L by keeping the occurrences with birth <= L < death and the
latest position of every vertex: O(what exists at L) per slider move, O(total events)
to build. Level L is the state with L + 1 vertices (L splits applied); a death of
`n_vertices` means "alive to the end".

Only new vertices get new simplices: a split creates vertex t and every simplex it
adds or moves contains t. So a vertex tuple lives during one contiguous range of
levels, which makes "tuple" and "occurrence" the same thing and keeps the sweeps
below simple.

What the page draws besides triangles is precomputed here with the same interval
logic: *wires* are the ranges during which an edge bounds no alive triangle, *points*
the ranges during which a vertex is in no alive edge (the root alone at level 0 is a
point). Both come from one sorted sweep per kind (`_uncovered`), O(E log E).

The HTML embeds the arrays as base64 of little-endian Float32/Int32 typed arrays in a
JSON block, and inlines `viewer.js` (WebGL, or a Canvas 2D painter's fallback).
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from armesh.geometry.io import atomic_write
from armesh.geometry import core
from armesh.geometry.psc import PSC, PSCError, Replay

__all__ = ["at_level", "timeline", "viewer_html", "write_index", "write_viewer"]

_SCRIPT = Path(__file__).with_name("viewer.js")


# ------------------------------------------------------------------ timeline
class _Occurrences:
    """Simplices of one kind: current occurrence per simplex id, births and deaths."""

    def __init__(self):
        self.vertices, self.birth, self.death = [], [], []
        self.current: list[int] = []  # simplex id -> index of its live occurrence

    def born(self, simplex_id, vertices, level):
        if simplex_id == len(self.current):
            self.current.append(len(self.birth))
        else:
            self.current[simplex_id] = len(self.birth)
        self.vertices.append(vertices)
        self.birth.append(level)
        self.death.append(-1)

    def died(self, simplex_id, level):
        self.death[self.current[simplex_id]] = level

    def arrays(self, width, n_levels):
        death = np.array(self.death, dtype=np.int64)
        death[death < 0] = n_levels
        return (np.array(self.vertices, dtype=np.int64).reshape(-1, width),
                np.array(self.birth, dtype=np.int64), death)


def _record(state: Replay, record, level, edges, triangles, moves) -> None:
    """Log what the split that left `record` changed, as births, deaths and moves."""
    s, old_position, n_edges, n_triangles, moved_edges, moved_triangles = record
    for occurrences, moved, first, current in ((edges, moved_edges, n_edges, state.edges),
                                               (triangles, moved_triangles, n_triangles,
                                                state.triangles)):
        for simplex_id, _ in moved:
            occurrences.died(simplex_id, level)
            occurrences.born(simplex_id, current[simplex_id], level)
        for simplex_id in range(first, len(current)):
            occurrences.born(simplex_id, current[simplex_id], level)
    moves.append((level, level, state.positions[level]))
    if state.positions[s] != old_position:
        moves.append((level, s, state.positions[s]))


def _uncovered(keys, birth, death, cover_keys, cover_birth, cover_death):
    """Level ranges [b, d) during which item i (alive over [birth, death)) is in no
    alive cover; a cover with key k covers the item with key k and lies within its life.

    One sorted sweep over per-level count changes, so O(events log events)."""
    order = np.argsort(keys, kind="stable")
    # searched in sorted order (the same answers, far fewer cache misses)
    by_value = np.argsort(cover_keys)
    found = np.empty(len(cover_keys), dtype=np.int64)
    found[by_value] = np.searchsorted(keys[order], cover_keys[by_value])
    where = order[found]
    item = np.concatenate([np.arange(len(keys)), np.arange(len(keys)), where, where])
    level = np.concatenate([birth, death, cover_birth, cover_death])
    delta = np.concatenate([np.zeros(2 * len(keys), np.int64),
                            np.ones(len(where), np.int64), -np.ones(len(where), np.int64)])
    item, level, delta = _sorted_events(item, level, delta)
    first = np.ones(len(item), dtype=bool)  # first event of each (item, level) group
    first[1:] = (item[1:] != item[:-1]) | (level[1:] != level[:-1])
    starts = np.flatnonzero(first)
    item, level = item[starts], level[starts]
    count = np.cumsum(np.add.reduceat(delta, starts)) if len(starts) else delta[:0]
    free = np.flatnonzero((count[:-1] == 0) & (item[:-1] == item[1:]))
    return item[free], level[free], level[free + 1]


def _sorted_events(item, level, delta):
    """The events ordered by (item, level). Within an (item, level) group only the sum
    of the deltas counts, so one plain sort of a packed int64 (item, level, delta) does
    it: several times faster than np.lexsort's two stable passes and gathers."""
    level_bits = int(level.max()).bit_length() if len(level) else 0
    if (not len(item) or level.min() < 0 or item.min() < 0
            or 2 + level_bits + int(item.max()).bit_length() > 62):
        sort = np.lexsort((level, item))
        return item[sort], level[sort], delta[sort]
    # bit fields (shifts and masks unpack them faster than divisions): item, level, delta
    packed = np.sort((item << (level_bits + 2)) | (level << 2) | (delta + 1))
    return (packed >> (level_bits + 2), (packed >> 2) & ((1 << level_bits) - 1),
            (packed & 3) - 1)


def _by_birth(*arrays):
    """Reorder every array by the second one (the births), stably."""
    order = np.argsort(arrays[1], kind="stable")
    return tuple(a[order] for a in arrays)


def timeline(psc: PSC) -> dict:
    """Every simplex occurrence with its birth/death level, and every position change.

    Keys (numpy arrays; occurrences are sorted by birth; deaths equal to `n_vertices`
    mean alive to the end):
      triangles (T, 3), triangle_birth, triangle_death; edges (E, 2), edge_birth,
      edge_death: all occurrences, in the Replay's vertex order;
      wires (W, 2), wire_birth, wire_death: edges while they bound no alive triangle;
      points (P,), point_birth, point_death: vertices while they are in no alive edge;
      position_level, position_vertex, positions (M, 3) float64: vertex v sits at
      positions[i] from position_level[i] on, sorted by level;
      n_triangles, n_edges (n_vertices,): the counts at every level.
    Raises PSCError naming the first split that does not replay."""
    n = psc.n_vertices
    native, arrays = core.native(), psc.split_arrays()
    if native is not None and arrays is not None:
        try:
            raw = native.timeline(*arrays.native_args(psc.root))
        except ValueError as exc:
            raise PSCError(str(exc)) from None
    else:
        raw = _replayed_timeline(psc)
    tri, tri_birth, tri_death = raw["triangles"], raw["triangle_birth"], raw["triangle_death"]
    edge, edge_birth, edge_death = raw["edges"], raw["edge_birth"], raw["edge_death"]
    wires, wire_birth, wire_death = _wires(edge, edge_birth, edge_death, tri, tri_birth,
                                           tri_death, n)
    points, point_birth, point_death = _uncovered(
        np.arange(n), np.arange(n), np.full(n, n), edge.ravel(),
        np.repeat(edge_birth, 2), np.repeat(edge_death, 2))
    return {
        "triangles": tri, "triangle_birth": tri_birth, "triangle_death": tri_death,
        "edges": edge, "edge_birth": edge_birth, "edge_death": edge_death,
        **dict(zip(("wires", "wire_birth", "wire_death"),
                   _by_birth(wires, wire_birth, wire_death))),
        **dict(zip(("points", "point_birth", "point_death"),
                   _by_birth(points, point_birth, point_death))),
        **{key: raw[key] for key in ("position_level", "position_vertex", "positions",
                                     "n_triangles", "n_edges")},
    }


def _replayed_timeline(psc: PSC) -> dict:
    """The occurrences, moves and counts of `timeline`, replayed in Python (the
    reference of the compiled core's `timeline`)."""
    n = psc.n_vertices
    state = Replay(psc.root)
    edges, triangles, moves = _Occurrences(), _Occurrences(), [(0, 0, state.positions[0])]
    n_edges, n_triangles, records = [0], [0], []
    for level, split in enumerate(psc.splits, 1):
        try:
            state.apply(split, undo=records)
        except PSCError as exc:
            raise PSCError(f"split {level - 1}: {exc}") from None
        _record(state, records.pop(), level, edges, triangles, moves)
        n_edges.append(len(state.edges))
        n_triangles.append(len(state.triangles))
    tri, tri_birth, tri_death = triangles.arrays(3, n)
    edge, edge_birth, edge_death = edges.arrays(2, n)
    return {
        "triangles": tri, "triangle_birth": tri_birth, "triangle_death": tri_death,
        "edges": edge, "edge_birth": edge_birth, "edge_death": edge_death,
        "position_level": np.array([m[0] for m in moves], dtype=np.int64),
        "position_vertex": np.array([m[1] for m in moves], dtype=np.int64),
        "positions": np.array([m[2] for m in moves], dtype=np.float64).reshape(-1, 3),
        "n_triangles": np.array(n_triangles, dtype=np.int64),
        "n_edges": np.array(n_edges, dtype=np.int64),
    }


def _wires(edge, edge_birth, edge_death, tri, tri_birth, tri_death, n):
    """Edge occurrences' ranges outside every alive triangle, as (W, 2), birth, death."""
    def key(a, b):
        return np.minimum(a, b) * n + np.maximum(a, b)

    sides = [(0, 1), (1, 2), (0, 2)]
    cover = np.concatenate([key(tri[:, i], tri[:, j]) for i, j in sides])
    which, birth, death = _uncovered(key(edge[:, 0], edge[:, 1]), edge_birth, edge_death,
                                     cover, np.tile(tri_birth, 3), np.tile(tri_death, 3))
    return edge[which], birth, death


def at_level(tl: dict, level: int) -> dict:
    """The state at one level from a timeline (what the page shows): positions (L+1, 3),
    triangles, wires and points alive there. O(size); for tests and scripts."""
    seen = np.flatnonzero(tl["position_level"] <= level)  # every vertex has its birth
    latest = np.zeros(level + 1, dtype=np.int64)
    np.maximum.at(latest, tl["position_vertex"][seen], seen)
    positions = tl["positions"][latest]

    def alive(name, birth):
        return tl[name][(tl[birth + "_birth"] <= level) & (level < tl[birth + "_death"])]

    return {"positions": positions, "triangles": alive("triangles", "triangle"),
            "edges": alive("edges", "edge"), "wires": alive("wires", "wire"),
            "points": alive("points", "point")}


# ---------------------------------------------------------------------- page
def _packed(array, dtype) -> list:
    """[dtype, base64 of the little-endian bytes]: the page makes a typed array of it."""
    data = np.ascontiguousarray(array, dtype=dtype).tobytes()
    return [dtype, base64.b64encode(data).decode()]


def _payload(psc: PSC, tl: dict, title: str, initial_vertices: int) -> dict:
    """The JSON the page reads: sizes, frame, and the timeline as typed arrays.

    Vertex ids and levels are below n_vertices (deaths equal it), so they are stored as
    16-bit integers whenever that fits, which halves the file for up to 65535 vertices.
    The page counts triangles itself; it gets the edge count per level."""
    n = psc.n_vertices
    final = at_level(tl, n - 1)["positions"]
    ids = "<u2" if n <= 0xFFFF else "<i4"
    names = ["triangles", "triangle_birth", "triangle_death", "wires", "wire_birth",
             "wire_death", "points", "point_birth", "point_death", "position_level",
             "position_vertex"]
    arrays = {name: _packed(tl[name], ids) for name in names}
    arrays["n_edges"] = _packed(tl["n_edges"], "<i4")
    arrays["positions"] = _packed(tl["positions"], "<f4")
    return {"title": title, "nVertices": n, "initialVertices": initial_vertices,
            "bboxMin": final.min(axis=0).tolist(), "bboxMax": final.max(axis=0).tolist(),
            "arrays": arrays}


def viewer_html(psc: PSC, title: str = "ARMesh PSC", initial_vertices: int | None = None,
                tl: dict | None = None) -> str:
    """The page as one string: inline style, data and script, nothing fetched."""
    tl = timeline(psc) if tl is None else tl
    n = psc.n_vertices
    k = n if initial_vertices is None else int(initial_vertices)
    if not 1 <= k <= n:
        raise ValueError(f"initial_vertices must lie in [1, {n}], got {initial_vertices}")
    data = json.dumps(_payload(psc, tl, title, k), separators=(",", ":"))
    script = _SCRIPT.read_text(encoding="utf-8")
    return _TEMPLATE.format(title=html.escape(title), data=data.replace("<", "\\u003c"),
                            script=script.replace("</script", "<\\/script"))


def write_viewer(psc: PSC, path, title: str | None = None,
                 initial_vertices: int | None = None) -> None:
    """Write the self-contained viewer page for `psc` to `path` (atomically).

    Raises ValueError naming `path` when the PSC does not replay."""
    path = Path(path)
    try:
        tl = timeline(psc)
    except PSCError as exc:
        raise ValueError(f"{path}: cannot build the viewer, the PSC does not replay: "
                         f"{exc}") from None
    page = viewer_html(psc, title or path.name.split(".")[0] or "ARMesh PSC",
                       initial_vertices, tl)
    with atomic_write(path, "w") as f:
        f.write(page)


def write_index(path, entries, title: str = "armesh") -> None:
    """A page linking viewer pages: `entries` are (label, relative href) pairs; a PNG
    beside a viewer (same stem) is shown as its thumbnail."""
    path = Path(path)
    items = []
    for label, href in entries:
        thumb = Path(href).with_suffix(".png")
        image = (f'<img src="{html.escape(thumb.as_posix())}" alt="">'
                 if (path.parent / thumb).exists() else "")
        items.append(f'<a href="{html.escape(str(href))}">{image}<span>'
                     f"{html.escape(label)}</span></a>")
    page = _INDEX.format(title=html.escape(title), items="\n".join(items))
    with atomic_write(path, "w") as f:
        f.write(page)


_INDEX = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">
<title>{title}</title>
<style>
body {{ font: 14px/1.3 system-ui, sans-serif; margin: 16px; color: #223; }}
main {{ display: flex; flex-wrap: wrap; gap: 12px; }}
a {{ display: flex; flex-direction: column; align-items: center; padding: 6px;
  border: 1px solid #ccd; border-radius: 6px; text-decoration: none; color: inherit; }}
a:hover {{ background: #eef; }}
img {{ width: 160px; height: 160px; object-fit: contain; }}
</style></head>
<body><h1>{title}</h1><main>
{items}
</main></body></html>
"""


_TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; background: #fff;
  font: 14px/1.3 system-ui, sans-serif; color: #223; }}
#view {{ position: fixed; left: 0; top: 0; width: 100%; height: calc(100% - 56px);
  display: block;
  touch-action: none; cursor: grab; }}
#view.dragging {{ cursor: grabbing; }}
.panel {{ position: fixed; background: rgba(255,255,255,0.85); border-radius: 6px;
  padding: 6px 10px; box-shadow: 0 1px 4px rgba(0,0,0,0.15); }}
#top {{ top: 10px; left: 10px; }}
#title {{ font-weight: 600; }}
#controls {{ left: 10px; right: 10px; bottom: 10px; display: flex; gap: 10px;
  align-items: center; flex-wrap: wrap; }}
#slider {{ flex: 1 1 120px; min-width: 80px; }}
#label {{ font-variant-numeric: tabular-nums; white-space: nowrap; }}
#renderer {{ top: 10px; right: 10px; font-size: 12px; color: #556; }}
button {{ font: inherit; padding: 3px 10px; }}
</style>
</head>
<body>
<canvas id="view"></canvas>
<div id="top" class="panel"><div id="title"></div><div id="label"></div></div>
<div id="renderer" class="panel"></div>
<div id="controls" class="panel">
  <button id="play" type="button">Play</button>
  <input id="slider" type="range" min="1" step="1" aria-label="vertices">
  <label><input id="wireframe" type="checkbox"> wireframe</label>
  <button id="reset" type="button" title="frame the mesh (double-click)">Reset view</button>
</div>
<script type="application/json" id="armesh-data">{data}</script>
<script>
{script}
</script>
</body>
</html>
"""
