"""Refinement of a coarse chair by a trained checkpoint: a before/after picture.

    python experiments/refine_demo.py --checkpoint outputs/demo/<date>/checkpoints/last.ckpt

A procedural chair (seed 7) is simplified by GSlim to 20 vertices and given to
`armesh refine` (4 refinements, top-k 20, up to 4x the vertices); the command's
before_after.png is copied to experiments/results/refine_demo.png and its refine.json
summary (vertex counts, how far the input vertices moved) to refine_demo.json.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from _shared import ROOT


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--vertices", type=int, default=20)
    args = parser.parse_args()
    from armesh.cli.main import main as armesh
    from armesh.data.procedural import generate
    from armesh.geometry.gslim import simplify_to
    from armesh.geometry.io import save

    results = ROOT / "experiments" / "results"
    with tempfile.TemporaryDirectory() as tmp:
        coarse = Path(tmp) / "coarse_chair.obj"
        save(coarse, simplify_to(generate("chair", 7), args.vertices))
        out = Path(tmp) / "refined"
        code = armesh(["refine", str(coarse), args.checkpoint, "-n", "4", "--top-k", "20",
                       "--ratio", "4", "--category", "chair", "-o", str(out), "-q"])
        if code:
            raise SystemExit(code)
        shutil.copy(out / "before_after.png", results / "refine_demo.png")
        shutil.copy(out / "refine.json", results / "refine_demo.json")
    print(f"wrote {results / 'refine_demo.png'}")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
