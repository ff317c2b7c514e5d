"""Before/after pictures of local skeleton edits (the ARMesh paper's editing application).

    python experiments/edit_demo.py [--mesh stanford-bunny] [--vertices 200]

Makes the skeleton with --vertices vertices of a shared mesh and applies two local edits
through the files, as `armesh skeleton` and `armesh edit` do:

- drag: the skeleton vertex at the top (the tip of the bunny's ear) is pulled up and
  back by --drag mean skeleton edge lengths (a stretching edit);
- bend: the skeleton vertices within --rings rings of that tip are turned by --bend
  degrees about the centre of the next ring (the ear bends forward; a rigid sub-motion).

Writes experiments/results/edit_demo.png: per edit, the rest and the moved skeleton
(edges only), the edited mesh, and close-ups before and after, all in the input's frame;
prints timings and distortion statistics.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.apps.edit import edit_file
from armesh.geometry.io import clean, read_arrays, save
from armesh.eval.render import contact_sheet, normalization, render, save_png
from armesh.apps.skeleton import load_skeleton, make_skeleton, save_skeleton

from _shared import MESH_DIR

RESULTS = Path(__file__).resolve().parent / "results"
VIEW, SIDE_VIEW = (15, -70), (10, 10)


def wire(vertices, sc: SimplicialComplex) -> SimplicialComplex:
    """The edges of a complex as loose edges, so render draws them as cylinders."""
    return SimplicialComplex(np.asarray(vertices, float), sc.edges, np.zeros((0, 3), int))


def mean_edge(sc: SimplicialComplex) -> float:
    e = sc.edges
    return float(np.linalg.norm(sc.vertices[e[:, 0]] - sc.vertices[e[:, 1]], axis=1).mean())


def rings_around(sc: SimplicialComplex, center: int, rings: int) -> np.ndarray:
    """Graph distance (in edges) of every skeleton vertex from `center`, capped."""
    dist = np.full(sc.n_vertices, rings + 1)
    dist[center] = 0
    for r in range(1, rings + 1):
        near = np.isin(sc.edges, np.flatnonzero(dist < r)).any(axis=1)
        reached = np.unique(sc.edges[near])
        dist[reached] = np.minimum(dist[reached], r)
    return dist


def drag(sc: SimplicialComplex, tip: int, amount: float) -> np.ndarray:
    """The tip pulled up and back by `amount` mean edge lengths."""
    moved = sc.vertices.copy()
    moved[tip] += amount * mean_edge(sc) * np.array([0.0, 0.6, -0.8])
    return moved


def bend(sc: SimplicialComplex, tip: int, rings: int, degrees: float) -> np.ndarray:
    """The cap of `rings` rings around the tip turned about the next ring's centre,
    in the picture's plane (about the view direction)."""
    dist = rings_around(sc, tip, rings + 1)
    pivot = sc.vertices[dist == rings + 1].mean(axis=0)
    e, a = np.radians(VIEW)
    axis = np.array([np.cos(e) * np.cos(a), np.sin(e), -np.cos(e) * np.sin(a)])
    a = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
    moved = sc.vertices.copy()
    cap = dist <= rings
    moved[cap] = (moved[cap] - pivot) @ rot.T + pivot
    return moved


def edge_stretch(vertices, new, triangles):
    """Max and 99.9th percentile of the edge-length ratio (>= 1: longer or shorter)."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    old = np.linalg.norm(vertices[e[:, 0]] - vertices[e[:, 1]], axis=1)
    now = np.linalg.norm(new[e[:, 0]] - new[e[:, 1]], axis=1)
    keep = old > 0
    ratio = np.abs(np.log(now[keep] / old[keep]))
    return float(np.exp(ratio.max())), float(np.exp(np.percentile(ratio, 99.9)))


def run_edit(fine_path, tmp, name, skeleton, moved, options):
    """Write the moved skeleton, run edit_file, return (new raw vertices, seconds)."""
    save(tmp / f"{name}.obj", SimplicialComplex(moved, skeleton.complex.edges,
                                                skeleton.complex.triangles))
    t = time.perf_counter()
    new = edit_file(fine_path, tmp / "skeleton.obj", tmp / f"{name}.obj",
                    tmp / f"{name}-out.obj", **options)
    return new, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", default="stanford-bunny")
    ap.add_argument("--vertices", type=int, default=200)
    ap.add_argument("--drag", type=float, default=1.5)
    ap.add_argument("--rings", type=int, default=2)
    ap.add_argument("--bend", type=float, default=40.0)
    ap.add_argument("--smoothing", type=float, default=None, help="edit_file's default")
    ap.add_argument("--size", type=int, default=300)
    ap.add_argument("--out", default=str(RESULTS / "edit_demo.png"))
    args = ap.parse_args(argv)
    options = {} if args.smoothing is None else {"smoothing": args.smoothing}
    fine_path = MESH_DIR / f"{args.mesh}.obj"
    vertices, edges, triangles = read_arrays(fine_path)
    before = clean(vertices, edges, triangles)
    frame = normalization(before)
    shots, labels = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        save_skeleton(make_skeleton(fine_path, args.vertices), tmp / "skeleton.obj")
        print(f"{args.mesh}: {len(vertices)} vertices, skeleton K={args.vertices} in "
              f"{time.perf_counter() - t0:.2f} s")
        skeleton = load_skeleton(tmp / "skeleton.obj")
        sc = skeleton.complex
        tip = int(np.argmax(sc.vertices[:, 1]))
        close = (sc.vertices[tip] + np.array([0.0, -0.05, 0.0]) / frame[1], frame[1] * 2.5)
        edits = {"drag": drag(sc, tip, args.drag), "bend": bend(sc, tip, args.rings, args.bend)}
        for name, moved in edits.items():
            new, seconds = run_edit(fine_path, tmp, name, skeleton, moved, options)
            after = clean(new, edges, triangles)
            shift = np.linalg.norm(new - vertices, axis=1)
            worst, p999 = edge_stretch(vertices, new, triangles)
            print(f"{name}: edit {seconds:.2f} s; skeleton moved up to "
                  f"{np.linalg.norm(moved - sc.vertices, axis=1).max():.4g}, fine up to "
                  f"{shift.max():.4g}; edge-length ratio max {worst:.3f}, "
                  f"99.9th percentile {p999:.3f}")
            shots += [render(wire(moved, sc), args.size, VIEW, frame=frame),
                      render(after, args.size, VIEW, frame=frame),
                      render(after, args.size, VIEW, frame=close),
                      render(after, args.size, SIDE_VIEW, frame=close)]
            labels += [f"{name}: moved skeleton", f"{name}: edited mesh", f"{name}: close-up",
                       f"{name}: other side"]
    shots = [render(wire(sc.vertices, sc), args.size, VIEW, frame=frame),
             render(before, args.size, VIEW, frame=frame),
             render(before, args.size, VIEW, frame=close),
             render(before, args.size, SIDE_VIEW, frame=close)] + shots
    labels = [f"skeleton (K={args.vertices})", f"fine mesh ({len(vertices)} v)",
              "close-up", "other side"] + labels
    save_png(args.out, contact_sheet(shots, columns=4, labels=labels))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
