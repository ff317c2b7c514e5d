"""Whole commands, file in and file out, and preprocessing throughput, with the compiled
core and with the Python reference (ARMESH_CORE=python), in one run.

    python experiments/bench_commands.py [--big-faces 1000000] [--skip-reference-big]

Commands on the bunny: `armesh encode`, `armesh view` of its PSC, `armesh skeleton
--vertices 200`; and `armesh encode` of a mesh of at least --big-faces triangles made by
midpoint subdivision of the bunny (flat regions with many exact ties). Wall time and peak
memory (max RSS) come from /usr/bin/time. Throughput: GSlim encodes per second of the
procedural set, and shapes per second of `data.sources.mesh_folder` over data/meshes
(load, clean, simplify to 800 faces). Writes experiments/results/bench_commands.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _shared import MESH_DIR, ROOT, machine

ARMESH = [str(Path(sys.executable).parent / "armesh")]  # the console script


def timed(args, implementation: str) -> tuple[float, float]:
    """(seconds, peak MB) of one command."""
    env = {**os.environ, "ARMESH_CORE": "python" if implementation == "python" else "native"}
    with tempfile.NamedTemporaryFile(suffix=".time") as out:
        proc = subprocess.run(["/usr/bin/time", "-f", "%e %M", "-o", out.name, *args],
                              env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(map(str, args))}: {proc.stderr[-500:]}")
        seconds, kb = Path(out.name).read_text().split()[-2:]
    return float(seconds), float(kb) / 1024


def big_mesh(path: Path, faces: int) -> int:
    sys.path.insert(0, str(ROOT / "experiments"))
    from bench_gslim import subdivided

    from armesh.geometry.io import load, save

    sc = load(MESH_DIR / "stanford-bunny.obj")[0]
    while sc.n_triangles < faces:
        sc = subdivided(sc, sc.n_vertices + 1)
    save(path, sc)
    return sc.n_triangles


def throughput(implementation: str) -> tuple[float, float]:
    code = f"""
import time
from armesh.geometry import core
from armesh.data.procedural import generate_set
from armesh.data.sources import mesh_folder
from armesh.geometry.gslim import encode
with core.use({implementation!r}):
    shapes = generate_set(8, seed=0)
    t = time.perf_counter()
    for _, _, sc in shapes:
        encode(sc)
    procedural = len(shapes) / (time.perf_counter() - t)
    t = time.perf_counter()
    n = sum(1 for _ in mesh_folder({str(MESH_DIR)!r}, max_faces=800))
    folder = n / (time.perf_counter() - t)
print(procedural, folder)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    return float(out[0]), float(out[1])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--big-faces", type=int, default=1_000_000)
    parser.add_argument("--note", default="")
    parser.add_argument("--out", default=str(ROOT / "experiments" / "results" /
                                             "bench_commands.md"))
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_commands_"))
    bunny = MESH_DIR / "stanford-bunny.obj"
    rows = []
    for implementation in ("native", "python"):
        psc = tmp / f"bunny_{implementation}.psc.jsonl"
        commands = [
            ("armesh encode (bunny)", [*ARMESH, "encode", bunny, "-o", psc, "-q"]),
            ("armesh view (its PSC)", [*ARMESH, "view", psc, "-o", tmp / "bunny.html"]),
            ("armesh skeleton --vertices 200 (bunny)",
             [*ARMESH, "skeleton", bunny, "--vertices", "200", "-o", tmp / "skel.obj", "-q"]),
        ]
        for name, command in commands:
            rows.append((name, implementation, *timed(command, implementation)))
            print(rows[-1], flush=True)
    big = tmp / "fandisk_big.obj"
    n_faces = big_mesh(big, args.big_faces)
    rows.append((f"armesh encode ({n_faces} faces, subdivided bunny)", "native",
                 *timed([*ARMESH, "encode", big, "-o", tmp / "big.psc.jsonl", "-q"], "native")))
    print(rows[-1], flush=True)
    lines = ["# Whole commands and preprocessing throughput", "",
             f"Command: `python experiments/bench_commands.py` on {machine()}. {args.note}", "",
             "| command | implementation | seconds | peak MB |", "|---|---|---|---|"]
    lines += [f"| {name} | {impl} | {s:.2f} | {mb:.0f} |" for name, impl, s, mb in rows]
    lines += ["", "| throughput | native | Python reference | ratio |", "|---|---|---|---|"]
    t0 = time.perf_counter()
    native, python = throughput("native"), throughput("python")
    print("throughput", native, python, time.perf_counter() - t0, flush=True)
    for i, name in enumerate(["procedural set (32 shapes), GSlim encodes / s",
                              "data/meshes to 800 faces (mesh_folder), shapes / s"]):
        lines.append(f"| {name} | {native[i]:.1f} | {python[i]:.2f} | "
                     f"{native[i] / python[i]:.1f}x |")
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
