"""Runs compared on their final samples: does the grammar-state input (model.grammar_state)
fix what issue 10 measured (label runs the model rates unlikely, too many triangles per
vertex, samples that never stop)?

    python experiments/state_study.py NAME=RUN_DIR [NAME=RUN_DIR ...] -o OUT.md \
        [--reference procedural:100000:16] [--points 512]

Each RUN_DIR is a training run's output folder (checkpoints/last.ckpt, samples/ written by
its SampleAtEnd callback). Per run: `armesh evaluate` of the samples against the held-out
reference with novelty against the run's own cache, and `experiments/loss_by_kind.py`
(teacher-forced NLL per token kind on train, val and the model's own samples); both are
kept in RUN_DIR/study/ and reused by a rerun. Writes one table of all runs to OUT.md.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from sampling_settings import ARMESH, run, subset_args

from armesh.model.checkpoint import read_checkpoint

HERE = Path(__file__).resolve().parent
LABELS = ("vertex_label", "triangle_label", "edge_label", "midpoint")


def study(run_dir: Path, reference: str | None, points: int, per_category: int | None = None,
          folder: str = "study", loss: bool = True) -> dict:
    """The run's evaluation and (if loss) loss by kind, kept in run_dir/folder. reference
    None: the run's own cache (its val split), balanced to per_category shapes if given."""
    out = run_dir / folder
    out.mkdir(exist_ok=True)
    checkpoint = run_dir / "checkpoints" / "last.ckpt"
    _, info = read_checkpoint(checkpoint)
    if not (out / "evaluation.json").exists():
        run([*ARMESH, "evaluate", str(run_dir / "samples"),
             "--reference", reference or info.cache_dir, "--train", info.cache_dir, "--no-fid",
             "--points", str(points), "-o", str(out), *subset_args(per_category)])
    if loss and not (out / "loss_by_kind.json").exists():
        run([sys.executable, str(HERE / "loss_by_kind.py"), str(checkpoint), "--samples",
             str(run_dir / "samples"), "-n", "128", "-o", str(out / "loss_by_kind.md")])
    rows = json.loads((run_dir / "samples" / "samples.json").read_text())
    return {"evaluation": json.loads((out / "evaluation.json").read_text()),
            "loss": json.loads((out / "loss_by_kind.json").read_text()) if loss else None,
            "eos_pct": 100 * sum(r["stop"] == "eos" for r in rows) / len(rows)}


def nll(loss: dict, split: str, kind: str) -> str:
    value = loss[split]["by_kind"][kind]["nll"]
    return "-" if value is None else f"{value:.2f}"


def table(results: dict[str, dict]) -> str:
    lines = ["| run | COV % | MMD x1e3 | 1-NNA % | near % | copies % | vertices | "
             "triangles / vertex | stop at EOS % | val NLL/id | own samples NLL/id | "
             "labels, val (V / F / E / mid) | labels, own samples |",
             "|" + "---|" * 13]
    for name, r in results.items():
        full = max(r["evaluation"]["rows"], key=lambda row: row["ratio"])
        novelty = r["evaluation"]["novelty"]["training shapes"]
        loss = r["loss"]
        labels = {split: " / ".join(nll(loss, split, k) for k in LABELS)
                  for split in ("val", "own samples")}
        lines.append(
            f"| {name} | {full['cov_cd_pct']:.1f} | {full['mmd_cd_x1e3']:.2f} | "
            f"{full['1nna_cd_pct']:.1f} | {novelty['near_pct']:.1f} | "
            f"{novelty['copies_pct']:.1f} | {full['vertices']:.0f} | "
            f"{full['triangles'] / full['vertices']:.2f} | {r['eos_pct']:.0f} | "
            f"{loss['val']['nll_per_token']:.2f} | {loss['own samples']['nll_per_token']:.2f} | "
            f"{labels['val']} | {labels['own samples']} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="NAME=RUN_DIR")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--reference", default="procedural:100000:16")
    parser.add_argument("--points", type=int, default=512)
    args = parser.parse_args(argv)
    results = {}
    for item in args.runs:
        name, sep, folder = item.partition("=")
        if not sep or not (Path(folder) / "checkpoints" / "last.ckpt").exists():
            raise SystemExit(f"{item!r}: expected NAME=RUN_DIR with checkpoints/last.ckpt")
        results[name] = study(Path(folder), args.reference, args.points)
    text = table(results)
    print(text)
    args.output.write_text(text + "\n")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
