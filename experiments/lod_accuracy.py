"""Level-of-detail accuracy: GSlim (armesh) vs QSlim (fast-simplification) vs libpsc.

    python experiments/lod_accuracy.py [--meshes ...] [--fractions 0.01 0.02 ...]

For each shared mesh and each fraction of its vertices, the simplified mesh is compared
with the original by Chamfer distance (PointFlow style: mean squared nearest-neighbour
distance both ways, summed; 100k area-sampled points each side, unit-cube coordinates)
and Hausdorff distance. GSlim and libpsc LODs are read from their PSCs at the same vertex
count; QSlim is run to the triangle budget whose output vertex count is nearest.
GSlim LODs may hold isolated edges and points: they are sampled by length, or as
points, only when a LOD has no triangles. Writes experiments/results/lod_accuracy.md.
"""

from __future__ import annotations

import argparse

import numpy as np

from armesh.eval.surface import sample_surface
from armesh.geometry.libpsc import import_libpsc, libpsc_input

from _shared import MESHES, ROOT, chamfer_hausdorff, load_mesh, machine

FRACTIONS = (0.01, 0.02, 0.05, 0.10, 0.20, 0.50)
N_POINTS = 100_000


def qslim_at(sc, n_vertices):
    """fast-simplification output whose referenced vertex count is nearest n_vertices."""
    import fast_simplification

    best = None
    lo, hi = 1, sc.n_triangles
    for _ in range(12):
        count = (lo + hi) // 2
        points, faces = fast_simplification.simplify(sc.vertices, sc.triangles.astype("int32"),
                                                     target_count=max(count, 1))
        used = np.unique(faces)
        if best is None or abs(len(used) - n_vertices) < abs(best[2] - n_vertices):
            best = (points, faces, len(used))
        if len(used) < n_vertices:
            lo = count + 1
        elif len(used) > n_vertices:
            hi = count - 1
        else:
            break
        if lo > hi:
            break
    return best


def libpsc_lods(sc, counts):
    libpsc = import_libpsc()
    ops, pt = libpsc.PSC(*libpsc_input(sc)).simplify()
    out = {}
    for n in counts:
        state = libpsc.reconstruct(ops, pt, ratio=(n - 1) / len(ops))
        v, e, f = (np.asarray(a) for a in state.write())
        out[n] = (v, e.reshape(-1, 2).astype(int), f.reshape(-1, 3).astype(int))
    return out


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--meshes", nargs="*", default=MESHES)
    parser.add_argument("--fractions", nargs="*", type=float, default=FRACTIONS)
    parser.add_argument("--no-libpsc", action="store_true")
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "lod_accuracy.md"))
    args = parser.parse_args()

    from armesh.geometry.gslim import encode

    lines = [
        "# LOD accuracy: Chamfer (x1e3) and Hausdorff (x1e2) to the original",
        "",
        f"Command: `python experiments/lod_accuracy.py` on {machine()}.",
        "Unit-cube coordinates; 100k area-sampled points per shape. Lower is better. "
        "'ratio' = GSlim Chamfer / QSlim Chamfer. 'floor' = Chamfer between two samplings "
        "of the original itself (the sampling noise every figure includes).",
        "",
        "| mesh | % vertices | n | GSlim CD | QSlim CD (n) | libpsc CD | ratio | floor | "
        "GSlim HD | QSlim HD | libpsc HD |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    summary = []
    for name in args.meshes:
        sc = load_mesh(name)
        reference = sample_surface(sc.vertices, sc.edges, sc.triangles, n=N_POINTS, seed=1)
        floor, _ = chamfer_hausdorff(
            sample_surface(sc.vertices, sc.edges, sc.triangles, n=N_POINTS, seed=2), reference)
        psc = encode(sc)
        counts = [max(4, round(f * sc.n_vertices)) for f in args.fractions]
        ref_lods = {}
        if not args.no_libpsc and name != "stanford-bunny":  # libpsc does not finish on it
            ref_lods = libpsc_lods(sc, counts)
        for fraction, n in zip(args.fractions, counts):
            lod = psc.lod(n_vertices=n)
            g_cd, g_hd = chamfer_hausdorff(
                sample_surface(lod.vertices, lod.isolated_edges(), lod.triangles, n=N_POINTS),
                reference)
            qv, qf, qn = qslim_at(sc, n)
            q_cd, q_hd = chamfer_hausdorff(
                sample_surface(qv, np.zeros((0, 2), int), qf, n=N_POINTS), reference)
            if n in ref_lods:
                v, e, f = ref_lods[n]
                l_cd, l_hd = chamfer_hausdorff(sample_surface(v, e, f, n=N_POINTS), reference)
                lib = (f"{l_cd * 1e3:.3f}", f"{l_hd * 1e2:.2f}")
            else:
                lib = ("-", "-")
            ratio = g_cd / q_cd if q_cd > 0 else float("nan")
            if fraction == 0.10:
                summary.append((name, ratio))
            lines.append(f"| {name} | {fraction * 100:g} | {n} | {g_cd * 1e3:.3f} | "
                         f"{q_cd * 1e3:.3f} ({qn}) | {lib[0]} | {ratio:.2f} | {floor * 1e3:.3f} | "
                         f"{g_hd * 1e2:.2f} | {q_hd * 1e2:.2f} | {lib[1]} |")
            print(lines[-1], flush=True)
    lines += ["", "Chamfer ratio GSlim / QSlim at 10% of the vertices: "
              + ", ".join(f"{n} {r:.2f}" for n, r in summary)]
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
