"""The paper's tokenization table from a `+experiment=tokenization_table` sweep.

    python experiments/tokenization_table.py multirun/tokenization_table/<date> \
        -o experiments/results/tokenization_table

For every job of the sweep (one per tokenizer) it reads the 64 samples the run wrote at
the end of training (their model ids, `sample_XXX.ids.json`) and its checkpoint, cuts
each sample to the first 10/20/50/100% of its own model tokens (back to the last complete
split or face: `armesh.generate.samples.Sample.token_prefix`), samples each prefix's
points in the FULL sample's frame (a partial shape is not re-normalized), and measures
COV / MMD x1e3 / 1-NNA (Chamfer) against the same held-out procedural shapes (seeds in
neither train nor val), tokens per shape and per element (vertex for PSC, triangle for
the others), and the "near the data" / "copies" shares of the full samples against the
training shapes (`armesh.eval.novelty`). A tokenizer whose full samples are less than
40% near the data is reported as under-trained and not ranked. Writes `table.md`,
`table.json` and a contact sheet per tokenizer (rows 10/20/50/100%).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from datetime import datetime
from pathlib import Path

import numpy as np

from armesh.data.datamodule import TokenShards, decoded_records, pack_rows
from armesh.data.sources import procedural
from armesh.eval.metrics import content_seed, mmd_cov_1nna
from armesh.eval.novelty import novelty
from armesh.eval.render import contact_sheet, normalization, render, save_png
from armesh.eval.surface import sample_surface
from armesh.generate.samples import Sample
from armesh.geometry.psc import PSC
from armesh.model.checkpoint import read_checkpoint

FRACTIONS = (0.1, 0.2, 0.5, 1.0)
NEAR_FLOOR = 40.0  # % near the data below which a tokenizer is under-trained
ORDER = ("face_order", "bpt", "psc")  # the paper's rows: baselines first, ours last
PAPER = {  # the paper's Table (ShapeNet bench): COV 10/20/50/100, MMD 10/20/50/100, tokens
    "EdgeRunner": ((9.43, 30.99, 40.33, 54.90), (10.32, 4.87, 2.59, 0.81), 5840, 4.5),
    "BPT": ((15.15, 26.65, 34.11, 56.35), (3.02, 1.97, 1.26, 0.76), 3235, 2.73),
    "ARMesh": ((41.07, 47.40, 54.84, 56.29), (1.67, 1.15, 0.87, 0.75), 2556, 9.1),
}


def checkpoint_of(job: Path) -> Path:
    """The job's last.ckpt, else the one its samples name (a resumed run that had
    already finished saves none)."""
    own = job / "checkpoints" / "last.ckpt"
    if own.exists():
        return own
    first = next((job / "samples").glob("sample_*.ids.json"), None)
    named = json.loads(first.read_text())["sampling"].get("checkpoint") if first else None
    if not named or not Path(named).exists():
        raise SystemExit(f"{job}: no checkpoints/last.ckpt and no checkpoint named by samples")
    return Path(named)


def load_samples(job: Path):
    """(checkpoint info, Samples) of one job: ids from the writer's files, PSCs beside
    them."""
    _, info = read_checkpoint(checkpoint_of(job))
    tokenizer = info.tokenizer()
    samples = []
    for path in sorted((job / "samples").glob("sample_*.ids.json")):
        record = json.loads(path.read_text())
        psc = None
        if info.is_psc:
            psc = PSC.load(path.with_name(path.name.replace(".ids.json", ".psc.jsonl")))
        samples.append(Sample(record["ids"], psc, record["sampling"].get("stop", ""),
                              tokenizer=tokenizer))
    if not samples:
        raise SystemExit(f"{job}/samples: no sample_*.ids.json (did the run finish?)")
    return info, samples


def cloud_in_frame(sc, frame, n: int, seed: int) -> np.ndarray:
    """Points on `sc` mapped by the full shape's (center, scale); an empty prefix is
    one point, the shape's centre."""
    center, scale = frame
    if sc.n_vertices == 0:
        return np.zeros((n, 3), dtype=np.float32)
    points = sample_surface(sc.vertices, sc.edges, sc.triangles, n, seed)
    return ((points - center) * scale).astype(np.float32)


def clouds_in_own_frames(shapes, n: int, seed: int | None) -> np.ndarray:
    """Point clouds of whole shapes, each in its own frame (as the full samples are),
    seeds `seed + i`; or, `seed=None`, each drawn by its content (an exact copy of a
    training shape lies at distance 0: novelty's copies)."""
    return np.stack([cloud_in_frame(sc, normalization(sc), n,
                                    content_seed(sc) if seed is None else seed + i)
                     for i, sc in enumerate(shapes)])


def held_out(n: int, seed: int):
    return [s.complex for s in procedural(n_per_category=n, seed=seed, categories=["bench"])]


def training_shapes(info):
    """The original (unaugmented) training shapes as the job's model saw them: decoded
    from its cache, so a sample that repeats one is equal to it array for array."""
    return [s.complex for s in decoded_records(info.cache_dir, "train", originals=True)]


def log_span(job: Path) -> int:
    """Seconds one folder's leg of a job ran: from the first timestamp of its log to the
    newest file it wrote (samples, checkpoints, metrics: a cut-off leg counts too)."""
    log = job / "train.log"
    stamps = re.findall(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d)",
                        log.read_text() if log.exists() else "", flags=re.M)
    if not stamps:
        return 0
    newest = max(p.stat().st_mtime for p in job.rglob("*") if p.is_file())
    return max(0, int(newest - datetime.fromisoformat(stamps[0]).timestamp()))


def wall_time(legs) -> str:
    """The job's wall time: every session's leg (one date folder each) added up."""
    seconds = sum(log_span(job) for job in legs)
    return f"{seconds // 60} min {seconds % 60} s" if seconds else "-"


def real_tokens_per_step(job: Path, info) -> float:
    """Mean predicted (not padding) tokens per training step: one epoch of the job's train
    split packed as training packs it (whole sequences, greedy, its context and rows)."""
    from omegaconf import OmegaConf

    data = OmegaConf.load(job / ".hydra" / "config.yaml").data
    shards = TokenShards(info.cache_dir, "train", shuffle=True, seed=0)
    counts = [int((batch["targets"] != -100).sum())
              for batch in pack_rows(shards, int(data.context), int(data.rows_per_batch))]
    return float(np.mean(counts)) if counts else 0.0


def evaluate_job(legs, references, heldout_clouds, points, out):
    """One tokenizer's row; `legs`: its folder in every sweep, the newest last (its samples)."""
    job = legs[-1]
    info, samples = load_samples(job)
    kind = info.tokenizer_kind
    full = [s.lod(1.0) for s in samples]
    frames = [normalization(c) for c in full]
    row = {"tokenizer": kind, "n_samples": len(samples), "wall_time": wall_time(legs),
           "stops": {k: sum(s.stop == k for s in samples) for k in ("eos", "budget")}}
    images = []
    for fraction in FRACTIONS:
        prefixes = [s.token_prefix(fraction) for s in samples]
        clouds = np.stack([cloud_in_frame(c, f, points, i)
                           for i, (c, f) in enumerate(zip(prefixes, frames))])
        metrics = mmd_cov_1nna(clouds, references)
        tag = f"{round(fraction * 100)}"
        row[f"cov_{tag}"], row[f"mmd_{tag}"] = metrics["cov_cd_pct"], metrics["mmd_cd_x1e3"]
        row[f"1nna_{tag}"] = metrics["1nna_cd_pct"]
        images += [render(c, size=112, frame=f) for c, f in zip(prefixes[:8], frames[:8])]
        if fraction == 1.0:
            nov = novelty(clouds_in_own_frames(full, points, None), heldout_clouds,
                          clouds_in_own_frames(training_shapes(info), points, None))
            row.update(near_pct=nov.near_pct, copies_pct=nov.copies_pct)
    tokens = np.array([len(s.ids) for s in samples], dtype=float)
    elements = np.array([s.psc.n_vertices if s.psc is not None else c.n_triangles
                         for s, c in zip(samples, full)], dtype=float)
    row["real_tokens_per_step"] = real_tokens_per_step(job, info)
    row["tokens_per_shape"] = float(tokens.mean())
    row["tokens_per_element"] = float((tokens / np.maximum(elements, 1)).mean())
    row["element"] = "vertex" if kind == "psc" else "triangle"
    row["ranked"] = row["near_pct"] >= NEAR_FLOOR
    labels = [f"{round(f * 100)}% #{i}" for f in FRACTIONS for i in range(min(8, len(samples)))]
    save_png(out / f"sheet_{kind}.png", contact_sheet(images, columns=min(8, len(samples)),
                                                      labels=labels))
    return row


def row_path(out: Path, job_name: str) -> Path:
    """Where a job's evaluated row is stored: one file per job (tokenizer) name."""
    return out / "rows" / f"{job_name}.json"


def stored_row(path: Path) -> dict | None:
    """The stored {"key", "row"} record at `path`, or None."""
    return json.loads(path.read_text()) if path.exists() else None


def cached_row(legs, settings: dict, out: Path, evaluate) -> dict:
    """A job's row, evaluated again only when its samples or the settings changed: a
    sweep's jobs finish hours apart, and each evaluation takes minutes."""
    samples = sorted((legs[-1] / "samples").glob("sample_*.ids.json"))
    key = {"legs": [str(j.resolve()) for j in legs], "settings": settings,
           "samples": [[p.name, p.stat().st_mtime_ns] for p in samples]}
    path = row_path(out, legs[-1].name)
    cached = stored_row(path)
    if cached and cached.get("key") == key and \
            (out / f"sheet_{cached['row']['tokenizer']}.png").exists():
        print(f"{legs[-1]}: unchanged, row reused", flush=True)
        return cached["row"]
    row = evaluate(legs)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"key": key, "row": row}, indent=1))
    return row


def kept_row(kind: str, settings: dict, out: Path) -> dict | None:
    """The row an earlier evaluation stored for `kind`, if it was measured with the same
    settings (references, points) as this one: only then do the rows compare."""
    path = row_path(out, kind)
    cached = stored_row(path)
    if cached is None:
        return None
    if cached["key"]["settings"] != settings:
        sys.exit(f"{path}: measured with {cached['key']['settings']}, not {settings}")
    print(f"{kind}: no job in the sweeps given, row kept from {path}", flush=True)
    return cached["row"]


def table_lines(rows) -> list[str]:
    head = ("| Method | COV 10% | 20% | 50% | 100% | MMD 10% | 20% | 50% | 100% | "
            "1-NNA 10% | 20% | 50% | 100% | #Token per shape | per elem. | near % | copies % | "
            "tokens / step | wall time |")
    lines = [head, "|" + "---|" * 19]
    for r in rows:
        name = r["tokenizer"] + ("" if r["ranked"] else " (under-trained, not ranked)")
        cells = [f"{r[f'{m}_{p}']:.1f}" if m != "mmd" else f"{r[f'{m}_{p}']:.2f}"
                 for m in ("cov", "mmd", "1nna") for p in (10, 20, 50, 100)]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {r['tokens_per_shape']:.0f} | "
                     f"{r['tokens_per_element']:.2f} / {r['element']} | {r['near_pct']:.0f} | "
                     f"{r['copies_pct']:.0f} | {r['real_tokens_per_step']:.0f} | "
                     f"{r['wall_time']} |")
    return lines


def paper_lines() -> list[str]:
    lines = ["| Method (paper, ShapeNet bench) | COV 10% | 20% | 50% | 100% | MMD 10% | 20% | "
             "50% | 100% | #Token per shape | per elem. |", "|" + "---|" * 11]
    for name, (cov, mmd, per_shape, per_elem) in PAPER.items():
        lines.append(f"| {name} | " + " | ".join(f"{c:.2f}" for c in cov + mmd)
                     + f" | {per_shape} | {per_elem} |")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", type=Path, nargs="+",
                        help="multirun/tokenization_table/<date>; a sweep resumed in later "
                             "sessions: every date folder (a later folder's job wins)")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--n-reference", type=int, default=64)
    parser.add_argument("--reference-seed", type=int, default=100_000)
    parser.add_argument("--points", type=int, default=2048)
    parser.add_argument("--keep-rows", action="store_true",
                        help="a tokenizer with no job in the sweeps given keeps its row from "
                             "OUTPUT/rows/ (its run folder is gone, e.g. another machine's)")
    args = parser.parse_args(argv)
    legs = {}
    for sweep in args.sweeps:
        for job in sorted(p for p in sweep.iterdir() if p.is_dir()):
            legs.setdefault(job.name, []).append(job)
    jobs = {}
    for name, found in legs.items():
        with_samples = [j for j in found if list((j / "samples").glob("sample_*.ids.json"))]
        if with_samples:  # the newest folder with samples holds the final ones
            jobs[name] = [j for j in found if j != with_samples[-1]] + [with_samples[-1]]
    if not jobs and not args.keep_rows:
        sys.exit(f"{' '.join(map(str, args.sweeps))}: no job with samples (sample_*.ids.json)")
    args.output.mkdir(parents=True, exist_ok=True)
    references = held_out(args.n_reference, args.reference_seed)
    ref_clouds = clouds_in_own_frames(references, args.points, seed=1)
    heldout_by_content = clouds_in_own_frames(references, args.points, None)
    settings = {"n_reference": args.n_reference, "reference_seed": args.reference_seed,
                "points": args.points}
    rows = []
    for kind in ORDER:
        if kind in jobs:
            rows.append(cached_row(jobs[kind], settings, args.output,
                                   lambda legs: evaluate_job(legs, ref_clouds,
                                                             heldout_by_content,
                                                             args.points, args.output)))
        elif args.keep_rows and (kept := kept_row(kind, settings, args.output)):
            rows.append(kept)
    (args.output / "table.json").write_text(json.dumps(rows, indent=1))
    lines = table_lines(rows)
    (args.output / "table.md").write_text("\n".join(lines + [""] + paper_lines()) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
