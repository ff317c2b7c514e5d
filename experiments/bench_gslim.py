"""GSlim speed and memory per shared mesh: the compiled core beside the Python
reference, libpsc and a QSlim peer, in one run; and splits per second from 1k to 400k
vertices (midpoint subdivisions of a shared mesh: flat regions, many exact ties).

    python experiments/bench_gslim.py [--meshes suzanne fandisk ...] [--no-scaling]

Each measurement runs in its own process (peak memory is that process's max RSS;
libpsc may abort). "ours" is the encode of a loaded complex to a PSC object
(gslim.encode: setup, Delaunay pairs, collapse loop, reverse replay), timed after
scipy.spatial's one-time import (its own line under the table); the candidate pairs of a
multi-component mesh (edges plus Qhull's Delaunay pairs between components) also get
their own column. libpsc gets our cleaned, normalized complex with its own recipe (1e-5
jitter, weighted boundary and sharp edges), capped at 60 s. fast-simplification (QSlim)
reduces the same arrays to 1% of their vertices (it cannot reach one vertex). The ratio
columns divide times of the same run on the same machine. Writes experiments/results/bench_gslim.md.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

from _shared import MESHES, ROOT, load_mesh, machine

LIBPSC_CAP = 60
SCALING_TARGETS = [1_000, 4_000, 16_000, 64_000, 250_000, 400_000]


def subdivided(sc, min_vertices: int):
    """Midpoint subdivisions (every triangle into four) until `min_vertices`."""
    import numpy as np

    from armesh.geometry.complex import SimplicialComplex

    while sc.n_vertices < min_vertices:
        t = sc.triangles
        n, e = sc.n_vertices, sc.edges
        mid = (sc.vertices[e[:, 0]] + sc.vertices[e[:, 1]]) / 2
        key = e[:, 0] * n + e[:, 1]

        def m(a, b):
            lo, hi = np.minimum(a, b), np.maximum(a, b)
            return n + np.searchsorted(key, lo * n + hi)

        ab, bc, ca = m(t[:, 0], t[:, 1]), m(t[:, 1], t[:, 2]), m(t[:, 2], t[:, 0])
        tris = np.concatenate([np.stack(x, axis=1) for x in (
            (t[:, 0], ab, ca), (ab, t[:, 1], bc), (ca, bc, t[:, 2]), (ab, bc, ca))])
        sc = SimplicialComplex.from_simplices(np.concatenate([sc.vertices, mid]), None, tris)
    return sc


def mesh_for(name: str):
    if name.startswith("sub:"):  # sub:MESH:N, the mesh subdivided to at least N vertices
        _, base, target = name.split(":")
        return subdivided(load_mesh(base), int(target))
    return load_mesh(name)


def worker(method: str, name: str) -> dict:
    sc = mesh_for(name)
    out = {"vertices": sc.n_vertices, "triangles": sc.n_triangles}
    if method in ("ours", "python"):
        from armesh.geometry import core
        from armesh.geometry.gslim import candidate_pairs, encode

        labels = sc.component_labels()
        out["components"] = int(labels.max() + 1)
        if labels.max() > 0:
            # encode imports scipy.spatial lazily, for Qhull's pairs between components (the
            # CLI starts faster); time that once-per-process import on its own, or it lands
            # in the first multi-component encode. A one-component encode never imports it.
            t0 = time.perf_counter()
            import scipy.spatial  # noqa: F401

            out["scipy_import"] = time.perf_counter() - t0
        with core.use("native" if method == "ours" else "python"):
            t0 = time.perf_counter()
            psc = encode(sc)
            out.update(seconds=time.perf_counter() - t0, splits=len(psc.splits))
        if method == "ours" and labels.max() > 0:
            t0 = time.perf_counter()
            candidate_pairs(sc)
            out["pairs"] = time.perf_counter() - t0
        if method == "ours":
            out["lod_max_ms"] = slowest_lod_ms(psc, sc.n_vertices)
            out["loaded_lod_ms"] = slowest_lod_of_loaded_ms(psc, sc.n_vertices)
            out["tokens_per_vertex"] = psc.raw_tokens_per_vertex()
    elif method == "libpsc":
        from armesh.geometry.libpsc import import_libpsc, libpsc_input

        libpsc = import_libpsc()
        args = libpsc_input(sc)
        t0 = time.perf_counter()
        ops, _ = libpsc.PSC(*args).simplify()
        out.update(seconds=time.perf_counter() - t0, splits=len(ops))
    elif method == "qslim":
        import fast_simplification

        t0 = time.perf_counter()
        fast_simplification.simplify(sc.vertices, sc.triangles.astype("int32"),
                                     target_reduction=0.99)
        out["seconds"] = time.perf_counter() - t0
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def slowest_lod_ms(psc, n_vertices) -> float:
    times = []
    for n in sorted({1, 2, n_vertices // 10, n_vertices // 2, n_vertices}):
        t0 = time.perf_counter()
        psc.lod(n_vertices=max(1, n))
        times.append(time.perf_counter() - t0)
    return 1000 * max(times)


def slowest_lod_of_loaded_ms(psc, n_vertices) -> float:
    """`slowest_lod_ms` of the PSC read back from a file (its validation's replay is what
    it remembers)."""
    import tempfile
    from pathlib import Path

    from armesh.geometry.psc import PSC

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.psc.jsonl"
        psc.save(path)
        return slowest_lod_ms(PSC.load(path), n_vertices)


def measure(method, name, timeout=600):
    try:
        proc = subprocess.run([sys.executable, __file__, "--worker", method, name],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"failed": f"over {timeout} s"}
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()
        return {"failed": (tail[-1] if tail else f"exit {proc.returncode}")[:80]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fmt(x, spec=".3f"):
    return "-" if x is None else format(x, spec)


def ratio(a: dict, b: dict):
    if "seconds" in a and "seconds" in b and b["seconds"] > 0:
        return f"{a['seconds'] / b['seconds']:.1f}x"
    return "-"


def mesh_table(names) -> list[str]:
    lines = [
        "| mesh | vertices | components | ours s | splits/s | pairs s | lod max ms "
        "| loaded lod max ms | peak MB "
        "| Python reference s | libpsc s | QSlim 1% s | ours / QSlim | Python / ours "
        "| libpsc / ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    imports = []
    for name in names:
        ours, ref, qslim = measure("ours", name), measure("python", name), measure("qslim", name)
        lib = measure("libpsc", name, timeout=LIBPSC_CAP)
        print(name, ours, ref, lib, qslim, flush=True)
        imports.append(ours.get("scipy_import"))
        rate = ours["splits"] / ours["seconds"] if "seconds" in ours else None
        lines.append("| " + " | ".join([
            name, str(ours.get("vertices", "-")), str(ours.get("components", "-")),
            fmt(ours.get("seconds")), fmt(rate, ".0f"), fmt(ours.get("pairs")),
            fmt(ours.get("lod_max_ms"), ".1f"), fmt(ours.get("loaded_lod_ms"), ".1f"),
            fmt(ours.get("peak_mb"), ".0f"),
            fmt(ref.get("seconds"), ".2f"),
            fmt(lib.get("seconds"), ".2f") if "failed" not in lib else lib["failed"],
            fmt(qslim.get("seconds")), ratio(ours, qslim), ratio(ref, ours),
            ratio(lib, ours)]) + " |")
    imports = sorted(x for x in imports if x is not None)
    if imports:
        lines += ["", f"scipy.spatial's import, once per process and in none of the times "
                  f"above: {imports[len(imports) // 2]:.3f} s (median of the {len(imports)} "
                  "multi-component meshes' processes). A user's first multi-component "
                  "encode in a process pays it; peak MB includes it there."]
    return lines


def scaling_table(base: str) -> list[str]:
    lines = ["| mesh | vertices | triangles | ours s | splits/s | peak MB | QSlim 1% s "
             "| ours / QSlim |", "|---|---|---|---|---|---|---|---|"]
    for target in SCALING_TARGETS:
        name = f"sub:{base}:{target}"
        ours, qslim = measure("ours", name), measure("qslim", name)
        print(name, ours, qslim, flush=True)
        rate = ours["splits"] / ours["seconds"] if "seconds" in ours else None
        lines.append("| " + " | ".join([
            f"{base} subdivided", str(ours.get("vertices", "-")), str(ours.get("triangles", "-")),
            fmt(ours.get("seconds")), fmt(rate, ".0f"), fmt(ours.get("peak_mb"), ".0f"),
            fmt(qslim.get("seconds")), ratio(ours, qslim)]) + " |")
    return lines


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--meshes", nargs="*", default=MESHES)
    parser.add_argument("--scaling-base", default="fandisk")
    parser.add_argument("--no-scaling", action="store_true")
    parser.add_argument("--note", default="", help="a line on the conditions of the run")
    parser.add_argument("--worker", nargs=2)
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_gslim.md"))
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return
    lines = [
        "# GSlim benchmark: the compiled core, the Python reference, libpsc, QSlim",
        "",
        f"Command: `python experiments/bench_gslim.py` on {machine()}. {args.note}",
        "",
        "ours = `gslim.encode` of a loaded complex to a PSC object (compiled core); Python "
        "reference = the same encode in `ReferenceGSlim` (bit-identical output); libpsc "
        f"capped at {LIBPSC_CAP} s; QSlim = fast-simplification to 1% of the vertices. "
        "lod max ms = the slowest `PSC.lod(n)` for n in 1, 2, 10%, 50%, 100% of encode's "
        "PSC (which remembers its full complex: a level is its image); loaded lod ms = the "
        "same for that PSC read back from a file (it remembers what its validation "
        "replayed). "
        "Peak = the process's max RSS.",
        "",
        *mesh_table(args.meshes),
    ]
    if not args.no_scaling:
        lines += ["", f"## Splits per second by size ({args.scaling_base}, midpoint "
                  "subdivisions)", "", *scaling_table(args.scaling_base)]
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
