"""Runs that differ in their BPE vocabulary, compared at equal steps: which one learns the
shapes better for the same compute?

    python experiments/vocab_study.py NAME=RUN_DIR [NAME=RUN_DIR ...] -o OUT.md \
        [--reference-per-category 16] [--points 512]

NLL per model id cannot be compared across vocabularies (a larger one packs more base
tokens into an id), so the table's yardstick is teacher-forced NLL per VERTEX of the
run's val sequences (`loss_by_kind.py`), with ids per vertex and training tokens per
second beside it. Each run's 64 end samples are evaluated against its own cache's val
split (balanced per category), never the held-out shapes, with novelty against its train
split. Kept in RUN_DIR/study_val/ and reused by a rerun (state_study.study).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

from state_study import study

from armesh.model.checkpoint import read_checkpoint


def tokens_per_s(run_dir: Path) -> float:
    """Median training tokens per second over the run's CSV log."""
    values = [float(row["train/tokens_per_s"])
              for path in sorted(run_dir.glob("csv/*/metrics.csv"))
              for row in csv.DictReader(path.open()) if row.get("train/tokens_per_s")]
    return statistics.median(values) if values else float("nan")


def row(name: str, run_dir: Path, result: dict) -> str:
    _, info = read_checkpoint(run_dir / "checkpoints" / "last.ckpt")
    full = max(result["evaluation"]["rows"], key=lambda r: r["ratio"])
    novelty = result["evaluation"]["novelty"]["training shapes"]
    loss = result["loss"]
    return (f"| {name} | {info.model['vocab_size']} | {loss['val']['n']} | "
            f"{loss['train']['nll_per_vertex']:.2f} | **{loss['val']['nll_per_vertex']:.2f}** | "
            f"{loss['val']['nll_per_token']:.3f} | {loss['val']['ids_per_vertex']:.2f} | "
            f"{tokens_per_s(run_dir):.0f} | {full['cov_cd_pct']:.1f} | "
            f"{full['mmd_cd_x1e3']:.2f} | {full['1nna_cd_pct']:.1f} | "
            f"{novelty['near_pct']:.1f} | {novelty['copies_pct']:.1f} | "
            f"{result['eos_pct']:.0f} |")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="NAME=RUN_DIR")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--reference-per-category", type=int, default=16)
    parser.add_argument("--points", type=int, default=512)
    args = parser.parse_args(argv)
    lines = ["| run | vocabulary | val n | train NLL/vertex | val NLL/vertex | val NLL/id | "
             "ids/vertex | tokens/s | COV % | MMD x1e3 | 1-NNA % | near % | copies % | "
             "stop at EOS % |", "|" + "---|" * 14]
    for item in args.runs:
        name, sep, folder = item.partition("=")
        run_dir = Path(folder)
        if not sep or not (run_dir / "checkpoints" / "last.ckpt").exists():
            raise SystemExit(f"{item!r}: expected NAME=RUN_DIR with checkpoints/last.ckpt")
        result = study(run_dir, None, args.points, args.reference_per_category, "study_val")
        lines.append(row(name, run_dir, result))
    text = "\n".join(lines)
    print(text)
    args.output.write_text(text + "\n")


if __name__ == "__main__":
    main()
