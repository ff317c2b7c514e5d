"""Cut each drawn sample where the model itself is surest the shape is done.

    python experiments/eos_peak.py CKPT SAMPLES --cache VAL_CACHE -o OUT [--floor-quantile 0.05]

Why: the samples of issue 10's models run to the token budget with about twice a
training shape's vertices, and every PSC prefix is a valid coarser complex. Each sample
is cut at the split boundary of highest P(EOS) (the model's raw softmax, teacher-forced,
no reference shape; ties: the earliest), once over all boundaries ("peak") and once over
the boundaries with at least F vertices ("peak-floor", F the `--floor-quantile` of the
vertex counts of the model's own cache's train split). Both cut folders are evaluated
against VAL_CACHE's val split as `sampling_settings.py` does (report section 24 of
experiments/results/procedural_generalize.md).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from eos_probe import boundary_eos
from loss_by_kind import id_kinds
from sampling_settings import evaluate_on_val, read_result, table

from armesh.data.datamodule import TokenShards
from armesh.geometry.psc import PSC
from armesh.model.checkpoint import load_checkpoint


def train_vertex_counts(cache: Path, tokenizer) -> np.ndarray:
    """Vertices of every sequence of a cache's train split, counted from its vsid bytes
    (`loss_by_kind.id_kinds`: no replay of the grammar state)."""
    return np.array([id_kinds([int(t) for t in ids], tokenizer)[1]
                     for ids in TokenShards(cache, "train", shuffle=False).samples()])


def peak_vertices(p_eos: np.ndarray, vertices: np.ndarray, floor: int) -> int:
    """The vertex count at the boundary of highest P(EOS) among those with >= floor
    vertices (ties: the earliest); the last boundary when none reaches the floor."""
    allowed = np.flatnonzero(vertices >= floor)
    if not len(allowed):
        return int(vertices[-1])
    return int(vertices[allowed[np.argmax(p_eos[allowed])]])


def write_cut(samples: Path, rows: list[dict], cuts: list[int], out: Path) -> None:
    """Each sample's PSC prefix with cuts[i] vertices, as a samples folder."""
    out.mkdir(parents=True, exist_ok=True)
    kept = []
    for row, n in zip(rows, cuts):
        stem = f"sample_{row['sample']:03d}"
        psc = PSC.load(samples / f"{stem}.psc.jsonl")
        if not 1 <= n <= psc.n_vertices:
            raise SystemExit(f"{stem}: cut at {n} of {psc.n_vertices} vertices")
        stop = row["stop"] if n == psc.n_vertices else "eos-peak"
        meta = dict(psc.meta)
        if isinstance(meta.get("sampling"), dict):
            # the file's header must say how it ended, as samples.json does
            meta["sampling"] = {**meta["sampling"], "stop": stop}
        PSC(psc.root, list(psc.splits[:n - 1]), meta).save(out / f"{stem}.psc.jsonl")
        kept.append({**row, "stop": stop, "vertices": n, "drawn_vertices": psc.n_vertices})
    (out / "samples.json").write_text(json.dumps(kept, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("samples", type=Path, help="a samples folder the model drew")
    parser.add_argument("--cache", type=Path, required=True, help="val references")
    parser.add_argument("--floor-quantile", type=float, default=0.05)
    parser.add_argument("--points", type=int, default=512)
    parser.add_argument("--reference-per-category", type=int, metavar="N")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--novelty-cache", type=Path, metavar="DIR")
    args = parser.parse_args()
    model, tokenizer, info = load_checkpoint(args.checkpoint)
    model.eval()
    floor = int(np.quantile(train_vertex_counts(info.cache_dir, tokenizer),
                            args.floor_quantile))
    rows = json.loads((args.samples / "samples.json").read_text())
    probes = [boundary_eos(model, tokenizer, json.loads(
        (args.samples / f"sample_{row['sample']:03d}.ids.json").read_text())["ids"])
        for row in rows]
    results, summary = {}, {"floor": floor}
    for name, low in (("peak", 0), ("peak-floor", floor)):
        cuts = [peak_vertices(p, v, low) for p, v in probes]
        summary[name] = {"cut_vertices": cuts,
                         "peak_p_eos": [float(p[v >= low].max()) if (v >= low).any()
                                        else None for p, v in probes]}
        out = args.output / name
        write_cut(args.samples, rows, cuts, out / "samples")
        if not (out / "evaluation.json").exists():
            evaluate_on_val(args, out)
        results[name] = read_result(out)
    (args.output / "eos_peak.json").write_text(json.dumps(summary))
    cut = {name: np.median(summary[name]["cut_vertices"]) for name in ("peak", "peak-floor")}
    report = (f"# EOS-peak cuts of {args.samples}\n\nfloor F = {floor} vertices; median "
              f"cut: peak {cut['peak']:.0f}, peak-floor {cut['peak-floor']:.0f} vertices "
              f"(drawn: {np.median([r['vertices'] for r in rows]):.0f}).\n\n"
              f"{table(results)}\n")
    (args.output / "eos_peak.md").write_text(report)
    print(report)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
