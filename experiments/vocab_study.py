"""Runs that differ in their BPE vocabulary, compared at equal steps: which one learns the
shapes better for the same compute?

    python experiments/vocab_study.py NAME=RUN_DIR [NAME=RUN_DIR ...] -o OUT.md \
        [--reference-per-category 16] [--points 512]

NLL per model id cannot be compared across vocabularies (a larger one packs more base
tokens into an id), so the table's yardstick is teacher-forced NLL per VERTEX of the
run's val sequences, with ids per vertex and training tokens per second beside it. A
smaller vocabulary makes longer sequences, so its cache drops more shapes as too long:
the NLL columns are over the val sequences (shape#copy) that every run's cache kept.
Each run's 64 end samples are evaluated against its own cache's val split (balanced per
category), never the held-out shapes, with novelty against its train split. Kept in
RUN_DIR/study_val/ and reused by a rerun.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

from loss_by_kind import summarize
from state_study import study

from armesh.data.datamodule import TokenShards
from armesh.model.checkpoint import load_checkpoint, read_checkpoint


def tokens_per_s(run_dir: Path) -> float:
    """Median training tokens per second over the run's CSV log."""
    values = [float(row["train/tokens_per_s"])
              for path in sorted(run_dir.glob("csv/*/metrics.csv"))
              for row in csv.DictReader(path.open()) if row.get("train/tokens_per_s")]
    return statistics.median(values) if values else float("nan")


def split_names(cache_dir: str, split: str) -> dict[str, object]:
    """A cache's sequences of one split, by name (shape#copy)."""
    shards = TokenShards(cache_dir, split, shuffle=False)
    return {meta["name"]: ids for ids, meta in shards.samples(with_info=True)}


def common_loss(run_dirs: list[Path], caches: list[str], n_train: int) -> list[dict]:
    """Per run, loss_by_kind's summary of the val sequences every run kept and of n_train
    of the train sequences every run kept, spread over the categories; kept in
    RUN_DIR/study_val/."""
    results, by_run = [], [{s: split_names(c, s) for s in ("train", "val")} for c in caches]
    common = {s: sorted(set.intersection(*(set(r[s]) for r in by_run))) for s in by_run[0]}
    # names sort by category, so a head would be benches only: take an even spread
    common["train"] = common["train"][::max(1, len(common["train"]) // n_train)][:n_train]
    for run_dir, sequences in zip(run_dirs, by_run):
        path = run_dir / "study_val" / "common_loss.json"
        kept = json.loads(path.read_text()) if path.exists() else {}
        if kept.get("names") == common:
            results.append(kept)
            continue
        model, tokenizer, _ = load_checkpoint(run_dir / "checkpoints" / "last.ckpt")
        result = {s: summarize(model, tokenizer, [sequences[s][n] for n in names])
                  for s, names in common.items()}
        result["names"] = common
        path.write_text(json.dumps(result))
        results.append(result)
    return results


def row(name: str, run_dir: Path, info, result: dict, loss: dict) -> str:
    full = max(result["evaluation"]["rows"], key=lambda r: r["ratio"])
    novelty = result["evaluation"]["novelty"]["training shapes"]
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
    parser.add_argument("--train-sequences", type=int, default=256)
    args = parser.parse_args(argv)
    lines = ["| run | vocabulary | val n | train NLL/vertex | val NLL/vertex | val NLL/id | "
             "ids/vertex | tokens/s | COV % | MMD x1e3 | 1-NNA % | near % | copies % | "
             "stop at EOS % |", "|" + "---|" * 14]
    runs = {}
    for item in args.runs:
        name, sep, folder = item.partition("=")
        if not sep or not (Path(folder) / "checkpoints" / "last.ckpt").exists():
            raise SystemExit(f"{item!r}: expected NAME=RUN_DIR with checkpoints/last.ckpt")
        runs[name] = Path(folder)
    results = {name: study(d, None, args.points, args.reference_per_category, "study_val",
                           loss=False)
               for name, d in runs.items()}
    infos = {name: read_checkpoint(d / "checkpoints" / "last.ckpt")[1]
             for name, d in runs.items()}
    losses = common_loss(list(runs.values()), [i.cache_dir for i in infos.values()],
                         args.train_sequences)
    for (name, run_dir), loss in zip(runs.items(), losses):
        lines.append(row(name, run_dir, infos[name], results[name], loss))
    text = "\n".join(lines)
    print(text)
    args.output.write_text(text + "\n")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
