"""Curves over training steps from a run's CSV log: loss (train, val) and the
SampleMetrics figures (COV / MMD / 1-NNA per ratio), as one PNG.

    python experiments/training_curves.py outputs/procedural_generalize/<date> -o curves.png

A run resumed into a new folder (`ckpt_path: last`) is drawn whole by naming every folder.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path


def read_metrics(*runs: Path) -> dict[str, list[tuple[int, float]]]:
    """{metric: [(step, value), ...]} from every metrics.csv below the run folders."""
    series: dict[str, list] = {}
    for path in sorted(p for run in runs for p in run.rglob("metrics.csv")):
        with open(path) as f:
            for row in csv.DictReader(f):
                step = int(float(row["step"]))
                for key, value in row.items():
                    if key in ("step", "epoch") or value in ("", None):
                        continue
                    series.setdefault(key, []).append((step, float(value)))
    return {k: sorted(v) for k, v in series.items()}


def plot(series: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("loss", ["train/loss", "val/loss"]),
              *[(name, sorted(k for k in series if k.startswith(f"val/{name}")))
                for name in ("cov_cd_pct", "mmd_cd_x1e3", "1nna_cd_pct")]]
    panels = [(title, [k for k in keys if k in series]) for title, keys in panels]
    panels = [p for p in panels if p[1]]
    cols = 2
    rows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.5 * rows), squeeze=False)
    for ax, (title, keys) in zip(axes.flat, panels):
        for key in keys:
            steps, values = zip(*series[key])
            ax.plot(steps, values, marker="." if len(steps) < 50 else None, label=key)
        ax.set_title(title)
        ax.set_xlabel("step")
        ax.legend(fontsize=7)
        if title == "loss":
            ax.set_yscale("log")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+",
                        help="run folders (outputs/<task>/<date>), several for a resumed run")
    parser.add_argument("-o", "--output", type=Path, default=Path("curves.png"))
    args = parser.parse_args()
    series = read_metrics(*args.runs)
    if not series:
        raise SystemExit(f"{' '.join(map(str, args.runs))}: no metrics.csv below them")
    plot(series, args.output)
    print(f"{len(series)} series -> {args.output}")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
