"""GSlim speed and memory per shared mesh, side by side with libpsc and a QSlim peer.

    python experiments/bench_gslim.py [--meshes suzanne fandisk ...]

Each measurement runs in its own process (peak memory is that process's max RSS; libpsc
may abort). libpsc gets our cleaned, normalized complex with its own recipe (1e-5
jitter, weighted boundary and sharp edges). fast-simplification (QSlim) reduces the
same mesh to 1% of its vertices (it cannot reach one vertex). Writes
experiments/results/bench_gslim.md.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time

from _shared import MESHES, ROOT, load_mesh, machine


def worker(method: str, name: str) -> dict:
    sc = load_mesh(name)
    out = {"vertices": sc.n_vertices}
    if method == "armesh":
        from armesh.geometry.gslim import GSlim

        t0 = time.perf_counter()
        run = GSlim(sc)
        t1 = time.perf_counter()
        run.run(1)
        t2 = time.perf_counter()
        psc = run.to_psc()
        t3 = time.perf_counter()
        out.update(seconds=t3 - t0, setup=t1 - t0, loop=t2 - t1, to_psc=t3 - t2,
                   tokens_per_vertex=psc.raw_tokens_per_vertex(), splits=len(psc.splits))
    elif method == "libpsc":
        from armesh.geometry.libpsc import import_libpsc, libpsc_input

        libpsc = import_libpsc()
        args = libpsc_input(sc)
        t0 = time.perf_counter()
        ops, _ = libpsc.PSC(*args).simplify()
        out.update(seconds=time.perf_counter() - t0, splits=len(ops),
                   tokens_per_vertex=sum(9 + len(o["code"]) // 2 for o in ops) / (len(ops) + 1))
    elif method == "qslim":
        import fast_simplification

        t0 = time.perf_counter()
        points, faces = fast_simplification.simplify(sc.vertices, sc.triangles.astype("int32"),
                                                     target_reduction=0.99)
        out.update(seconds=time.perf_counter() - t0, faces_out=len(faces))
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def measure(method, name, timeout=300):
    try:
        proc = subprocess.run([sys.executable, __file__, "--worker", method, name],
                              capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"failed": f"no result after {timeout} s"}
    if proc.returncode != 0:
        tail = (proc.stderr or proc.stdout).strip().splitlines()
        return {"failed": (tail[-1] if tail else f"exit {proc.returncode}")[:120]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fmt(x, spec=".2f"):
    return "-" if x is None else format(x, spec)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--meshes", nargs="*", default=MESHES)
    parser.add_argument("--worker", nargs=2)
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" / "bench_gslim.md"))
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(*args.worker)))
        return
    rows = []
    for name in args.meshes:
        ours, ref, qslim = (measure(m, name) for m in ("armesh", "libpsc", "qslim"))
        rows.append((name, ours, ref, qslim))
        print(name, ours, ref, qslim, flush=True)
    lines = [
        "# GSlim benchmark: armesh vs libpsc (full encode to one vertex) and QSlim (to 1%)",
        "",
        f"Command: `python experiments/bench_gslim.py` on {machine()}.",
        "armesh times are setup (quadrics, Delaunay) + heap loop + PSC build; "
        "peak = process max RSS.",
        "",
        "| mesh | vertices | armesh s | splits/s | peak MB | libpsc s | libpsc peak MB | "
        "speed-up | tokens/vertex armesh | tokens/vertex libpsc | QSlim 1% s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, ours, ref, qslim in rows:
        timed = "seconds" in ref and "seconds" in ours
        speedup = ref["seconds"] / ours["seconds"] if timed else None
        lines.append("| " + " | ".join([
            name, str(ours.get("vertices", "-")), fmt(ours.get("seconds")),
            fmt(ours["splits"] / ours["seconds"], ".0f") if "seconds" in ours else "-",
            fmt(ours.get("peak_mb"), ".0f"),
            fmt(ref.get("seconds")) if "failed" not in ref else f"failed: {ref['failed']}",
            fmt(ref.get("peak_mb"), ".0f"), fmt(speedup, ".1f") + "x" if speedup else "-",
            fmt(ours.get("tokens_per_vertex")), fmt(ref.get("tokens_per_vertex")),
            fmt(qslim.get("seconds"), ".3f")]) + " |")
    detail = ["", "armesh phases (s): " + "; ".join(
        f"{n} setup {o['setup']:.2f} loop {o['loop']:.2f} psc {o['to_psc']:.2f}"
        for n, o, _, _ in rows if "setup" in o)]
    with open(args.out, "w") as f:
        f.write("\n".join(lines + detail) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
