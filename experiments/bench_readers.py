"""Reading speed of the file formats armesh reads itself (OFF, ASCII PLY, binary and ASCII STL)
against trimesh, on shared meshes exported by trimesh.

    python experiments/bench_readers.py [--meshes suzanne stanford-bunny] [--repeats 7]

Each row is the best of `--repeats` reads after one untimed read (the page cache warm),
in one process: `armesh.geometry.io.read_arrays` (the raw arrays, before cleanup) against
`trimesh.load(process=False)`. Writes experiments/results/bench_readers.md.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from _shared import MESH_DIR, ROOT, machine

FORMATS = (("OFF", ".off", {"file_type": "off"}),
           ("ASCII PLY", ".ply", {"file_type": "ply", "encoding": "ascii"}),
           ("binary STL", ".stl", {"file_type": "stl"}),
           ("ASCII STL", ".stl", {"file_type": "stl_ascii"}))


def best_seconds(read, repeats: int) -> float:
    read()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        read()
        times.append(time.perf_counter() - start)
    return min(times)


def rows(meshes, repeats: int, folder: Path):
    import trimesh

    from armesh.geometry.io import read_arrays

    for name in meshes:
        mesh = trimesh.load(MESH_DIR / f"{name}.obj", process=False, force="mesh")
        for label, suffix, options in FORMATS:
            data = mesh.export(**options)
            path = folder / f"{name}{suffix}"
            path.write_bytes(data.encode() if isinstance(data, str) else data)
            ours = best_seconds(lambda: read_arrays(path), repeats)
            theirs = best_seconds(lambda: trimesh.load(str(path), process=False,
                                                       force="mesh"), repeats)
            yield (name, len(mesh.vertices), len(mesh.faces), label,
                   path.stat().st_size / 2**20, ours, theirs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--meshes", nargs="+", default=["suzanne", "stanford-bunny"])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    lines = [f"# Mesh readers: armesh against trimesh ({time.strftime('%Y-%m-%d')})", "",
             f"Machine: {machine()}. Command: `python experiments/bench_readers.py "
             f"--meshes {' '.join(args.meshes)} --repeats {args.repeats}` (best of "
             f"{args.repeats} reads after a warm-up).", "",
             "| mesh | vertices | triangles | format | MB | armesh ms | trimesh ms | "
             "trimesh / armesh |", "|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as folder:
        for name, n_v, n_t, label, mb, ours, theirs in rows(args.meshes, args.repeats,
                                                           Path(folder)):
            lines.append(f"| {name} | {n_v:,} | {n_t:,} | {label} | {mb:.2f} | "
                         f"{ours * 1e3:.2f} | {theirs * 1e3:.2f} | {theirs / ours:.1f}x |")
            print(lines[-1], flush=True)
    out = ROOT / "experiments" / "results" / "bench_readers.md"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
