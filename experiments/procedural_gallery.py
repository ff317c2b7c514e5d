"""Contact sheet and statistics of the procedural furniture (armesh.data.procedural).

    python experiments/procedural_gallery.py [--seeds 6] [--stats-seeds 100]

Writes experiments/results/procedural_gallery.png (one row per category, one column per
seed) and experiments/results/procedural_gallery.md (triangle, vertex, component and
boundary-edge statistics per category over --stats-seeds seeds).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from armesh.data.procedural import CATEGORIES, generate  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
COLORS = {"chair": (0.80, 0.55, 0.35), "table": (0.55, 0.40, 0.28),
          "bench": (0.45, 0.60, 0.45), "lamp": (0.85, 0.78, 0.45)}
LIGHT = np.array([0.4, 0.9, 0.6]) / np.linalg.norm([0.4, 0.9, 0.6])  # mesh frame, y up


def to_plot(points):
    """Mesh (x, y up, z toward the viewer) to matplotlib's z-up axes: a proper rotation,
    so the shape is not mirrored."""
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], axis=-1)


def subdivide(tri, levels):
    """Split every triangle into 4, `levels` times: mplot3d orders polygons by their
    mean depth only, so large faces (a table top) would be drawn over parts below them."""
    for _ in range(levels):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(q, 1) for q in
                              ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return tri


def draw(ax, sc, color, levels=2):
    tri = sc.vertices[sc.triangles]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # two-sided Lambert: the complex is unoriented
    shade = np.tile(0.35 + 0.65 * np.abs(normals @ LIGHT), 4 ** levels)
    colors = np.clip(np.outer(shade, color), 0, 1)
    faces = Poly3DCollection(to_plot(subdivide(tri, levels)), facecolors=colors,
                             edgecolors=colors, linewidths=0.15)
    ax.add_collection3d(faces)
    ax.set_xlim(-0.5, 0.5)
    ax.set_ylim(-0.5, 0.5)
    ax.set_zlim(-0.5, 0.5)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(elev=20, azim=-60)
    ax.set_axis_off()


def gallery(path, n_seeds, first=0):
    fig = plt.figure(figsize=(2.2 * n_seeds, 2.3 * len(CATEGORIES)))
    for row, cat in enumerate(CATEGORIES):
        for col in range(n_seeds):
            sc = generate(cat, first + col)
            ax = fig.add_subplot(len(CATEGORIES), n_seeds, row * n_seeds + col + 1, projection="3d")
            draw(ax, sc, COLORS[cat])
            ax.set_title(f"{cat} {first + col}: {sc.n_triangles} tris, {sc.n_components()} comp",
                         fontsize=7)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.97, wspace=0, hspace=0.08)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def statistics(n_seeds):
    rows = []
    for cat in CATEGORIES:
        stats = {k: [] for k in ("triangles", "vertices", "components", "boundary", "nonmanifold")}
        start = time.perf_counter()
        for seed in range(n_seeds):
            sc = generate(cat, seed)
            stats["triangles"].append(sc.n_triangles)
            stats["vertices"].append(sc.n_vertices)
            stats["components"].append(sc.n_components())
            stats["boundary"].append(len(sc.boundary_edges()))
            stats["nonmanifold"].append(len(sc.nonmanifold_edges()))
        ms = 1000 * (time.perf_counter() - start) / n_seeds
        rows.append((cat, {k: np.array(v) for k, v in stats.items()}, ms))
    return rows


def fmt(a):
    return f"{a.mean():.1f} ({a.min()}-{a.max()})"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6, help="columns of the contact sheet")
    parser.add_argument("--first", type=int, default=0, help="seed of the first column")
    parser.add_argument("--stats-seeds", type=int, default=100)
    parser.add_argument("--png", type=Path, default=RESULTS / "procedural_gallery.png")
    args = parser.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    gallery(args.png, args.seeds, args.first)
    if args.png != RESULTS / "procedural_gallery.png":  # a look at other seeds only
        return 0
    rows = statistics(args.stats_seeds)
    lines = [
        "# Procedural furniture (`armesh.data.procedural`)",
        "",
        "```",
        f"python experiments/procedural_gallery.py --seeds {args.seeds} "
        f"--stats-seeds {args.stats_seeds}",
        "```",
        "",
        f"![contact sheet](procedural_gallery.png): rows chair, table, bench, lamp; "
        f"columns seeds 0-{args.seeds - 1}; view elevation 20, azimuth -60, y up.",
        "",
        f"Per category over seeds 0-{args.stats_seeds - 1}: mean (min-max).",
        "",
        "| category | triangles | vertices | components | boundary edges "
        "| non-manifold edges | ms / shape |",
        "|---|---|---|---|---|---|---|",
    ]
    for cat, s, ms in rows:
        lines.append(f"| {cat} | {fmt(s['triangles'])} | {fmt(s['vertices'])} | "
                     f"{fmt(s['components'])} | {fmt(s['boundary'])} | "
                     f"{fmt(s['nonmanifold'])} | {ms:.1f} |")
    lines += ["", "Only lamps have boundary edges: their shades are open cone frustums. "
              "Non-manifold edges come from parts that share a whole edge after coincident "
              "corners are merged.", ""]
    (RESULTS / "procedural_gallery.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
