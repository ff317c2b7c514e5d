"""How far a sample's vertex splits move vertices, by depth, against training shapes'.

    python experiments/offset_lengths.py CHECKPOINT NAME=SAMPLES_DIR [NAME=SAMPLES_DIR ...]
        [--shapes 16] [--seed 0] [--ranges 0:24,82:150]

A split's offset length is |offset| (the distance between the two vertices it makes, or
half of it for a midpoint split), in the unit cube. For each folder of samples
(`sample_*.psc.jsonl`, as `armesh generate` writes them) and for the checkpoint's
training data as GSlim encodes it (`--shapes` procedural shapes per category from
`--seed`, unaugmented, with the checkpoint's VEF penalties), prints the median offset
length of the splits whose index lies in each range (split i makes vertex i + 2), with the
number of splits it is taken over. Section 31 of experiments/results/procedural_generalize.md
reads it: a sample that still makes long splits past the depth where a training shape has
ended is correcting itself, not adding detail.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from armesh.data.procedural import generate_set
from armesh.errors import InputError
from armesh.geometry.gslim import GSlimSettings, encode
from armesh.geometry.psc import PSC
from armesh.model.checkpoint import read_checkpoint


def offset_lengths(psc: PSC) -> np.ndarray:
    """(k,) |offset| of each of the k splits, in order."""
    arrays = psc.split_arrays()  # the loaded arrays themselves, no Split records made
    offsets = (arrays.offset if arrays is not None
               else np.array([s.offset for s in psc.splits], dtype=np.float64).reshape(-1, 3))
    return np.linalg.norm(offsets, axis=1)


def parse_ranges(text: str) -> list[tuple[int, int]] | None:
    """"0:24,82:150" -> [(0, 24), (82, 150)]: half-open ranges of split indices; None
    unless every part is LO:HI with 0 <= LO < HI."""
    ranges = []
    for part in text.split(","):
        lo, sep, hi = (p.strip() for p in part.partition(":"))
        if not (sep and lo.isdigit() and hi.isdigit() and int(lo) < int(hi)):
            return None
        ranges.append((int(lo), int(hi)))
    return ranges


def medians_by_range(lengths: list[np.ndarray], ranges) -> list[tuple[float, int]]:
    """Per range, (median offset length, splits counted) over every sequence's splits
    with an index in it (at least one sequence); (nan, 0) where none reaches it."""
    out = []
    for lo, hi in ranges:
        pooled = np.concatenate([a[lo:hi] for a in lengths])
        out.append((float(np.median(pooled)) if len(pooled) else float("nan"), len(pooled)))
    return out


def sample_lengths(folder: Path) -> list[np.ndarray]:
    files = sorted(folder.glob("sample_*.psc.jsonl"))
    if not files:
        raise InputError(f"{folder}: no sample_*.psc.jsonl files (a folder that armesh "
                         f"generate wrote?)")
    return [offset_lengths(PSC.load(f)) for f in files]


def training_lengths(penalties, n_per_category: int, seed: int) -> list[np.ndarray]:
    settings = GSlimSettings(penalties=tuple(penalties))
    return [offset_lengths(encode(sc, settings))
            for _, _, sc in generate_set(n_per_category, seed)]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("folders", nargs="+", metavar="NAME=SAMPLES_DIR")
    parser.add_argument("--shapes", type=int, default=16, help="training shapes per category")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--ranges", default="0:24,82:150")
    args = parser.parse_args(argv)
    ranges = parse_ranges(args.ranges)
    if ranges is None:
        parser.error(f"--ranges {args.ranges!r}: expected LO:HI[,LO:HI...] with 0 <= LO < HI")
    if args.shapes < 1:
        parser.error(f"--shapes {args.shapes}: expected >= 1")
    _, info = read_checkpoint(args.checkpoint)
    named = []
    for item in args.folders:
        name, sep, folder = item.partition("=")
        if not (name and sep and folder):
            parser.error(f"{item!r}: expected NAME=SAMPLES_DIR")
        named.append((name, sample_lengths(Path(folder))))
    named.append((f"training shapes ({args.shapes} per category, GSlim {tuple(info.penalties)})",
                  training_lengths(info.penalties, args.shapes, args.seed)))
    print("| sequences | " + " | ".join(f"splits {lo}-{hi - 1}: median (n)" for lo, hi in ranges)
          + " |")
    print("|---|" + "---|" * len(ranges))
    for name, lengths in named:
        cells = [f"{m:.4f} ({n})" for m, n in medians_by_range(lengths, ranges)]
        print(f"| {name} ({len(lengths)}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
