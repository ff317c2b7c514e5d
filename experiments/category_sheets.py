"""One contact sheet per category from a folder `armesh generate` (or SampleAtEnd) wrote:

    python experiments/category_sheets.py RUN/samples -o OUT_PREFIX

reads `samples.json` and each sample's `sample_XXX.png`, writes OUT_PREFIX_<category>.png
(labels: sample number, vertex count, stop)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from PIL import Image

from armesh.eval.render import contact_sheet, save_png


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("samples", type=Path)
    parser.add_argument("-o", "--output", required=True, help="prefix of the PNG files")
    parser.add_argument("--columns", type=int, default=8)
    args = parser.parse_args(argv)
    rows = json.loads((args.samples / "samples.json").read_text())
    by_category: dict = {}
    for row in rows:
        by_category.setdefault(row["category"] or "all", []).append(row)
    for category, group in by_category.items():
        images = [np.asarray(Image.open(args.samples / f"sample_{r['sample']:03d}.png")
                             .convert("RGB")) for r in group]
        labels = [f"{r['sample']}: {r['vertices']} v, {r['stop']}" for r in group]
        path = Path(f"{args.output}_{category}.png")
        save_png(path, contact_sheet(images, columns=min(args.columns, len(images)),
                                     labels=labels))
        print(path)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
