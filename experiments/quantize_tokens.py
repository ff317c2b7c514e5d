"""What snapping the input to a grid (`data.quantize`) does to the PSC tokens, before any
model: per grid size, the fp16 offset bytes' unigram entropy and share of zero low bytes,
and the BPE ids per shape of a tokenizer trained on half the shapes, counted on the other
half.

    python experiments/quantize_tokens.py -n 25 --levels 0 128 256 512 1024 \
        -o experiments/results/quantize_tokens.md

(-n shapes per procedural category, seeds 0..n-1; level 0: coordinates as generated.)"""

from __future__ import annotations

import argparse
import time
from collections import Counter
from pathlib import Path

import numpy as np

from armesh.data.procedural import generate_set
from armesh.geometry.grid import snap_to_grid
from armesh.geometry.gslim import encode
from armesh.geometry.io import atomic_write
from armesh.tokens.bpe import BPETokenizer
from armesh.tokens.layout import (FP16_0, OFFSET_HIGH_BYTES, OFFSET_LOW_BYTES, encode_psc,
                                   split_segments)


def entropy(counts: Counter) -> float:
    """Unigram entropy in nats."""
    p = np.array(list(counts.values()), dtype=np.float64)
    p /= p.sum()
    return float(-(p * np.log(p)).sum())


def measure(shapes, levels: int, vocab_size: int) -> dict:
    """One grid size (0: unsnapped): the row of the table."""
    start = time.perf_counter()
    sequences, high, low, n_vertices, dropped = [], Counter(), Counter(), 0, 0
    for _, _, sc in shapes:
        snapped = snap_to_grid(sc, levels) if levels else sc
        dropped += sc.n_triangles - snapped.n_triangles
        psc = encode(snapped)
        tokens, segments = encode_psc(psc, category=0)
        sequences.append((tokens, segments))
        n_vertices += psc.n_vertices
        for a, b in segments[1:]:
            high.update((tokens[a:b][OFFSET_HIGH_BYTES] - FP16_0).tolist())
            low.update((tokens[a:b][OFFSET_LOW_BYTES] - FP16_0).tolist())
    bpe = BPETokenizer.train([split_segments(t, s) for t, s in sequences[::2]],
                             vocab_size=vocab_size, n_categories=1)
    held_out = sequences[1::2]
    n_ids = sum(len(bpe.encode(t, s)) for t, s in held_out)
    return {"levels": levels or "none", "vertices": n_vertices / len(shapes),
            "dropped": dropped, "base_per_vertex": sum(len(t) for t, _ in sequences) / n_vertices,
            "h_high": entropy(high), "h_low": entropy(low),
            "zero_low": low[0] / sum(low.values()), "ids_per_shape": n_ids / len(held_out),
            "seconds": time.perf_counter() - start}


def table(rows, n: int, vocab_size: int) -> str:
    lines = [f"# Snapping to a grid before GSlim: the tokens ({4 * n} procedural shapes)", "",
             "`python experiments/quantize_tokens.py -n {n} --levels {levels}`".format(
                 n=n, levels=" ".join(str(r["levels"]).replace("none", "0") for r in rows)),
             "", f"BPE: {vocab_size} ids, trained on the even shapes, counted on the odd ones.",
             "", "| grid cells per axis | vertices per shape | triangles dropped | base tokens "
             "per vertex | entropy, high bytes (nats) | entropy, low bytes (nats) | low bytes "
             "= 0 | BPE ids per held-out shape |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['levels']} | {r['vertices']:.0f} | {r['dropped']} | "
              f"{r['base_per_vertex']:.1f} | {r['h_high']:.2f} | {r['h_low']:.2f} | "
              f"{100 * r['zero_low']:.0f}% | {r['ids_per_shape']:.0f} |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-n", type=int, default=25, help="shapes per category")
    parser.add_argument("--levels", type=int, nargs="+", default=[0, 128, 256, 512])
    parser.add_argument("--vocab-size", type=int, default=2048)
    parser.add_argument("-o", "--output", type=Path)
    args = parser.parse_args(argv)
    if args.n < 2:
        parser.error(f"-n {args.n}: at least 2 shapes per category (BPE trains on half)")
    if any(level == 1 or level < 0 for level in args.levels):
        parser.error(f"--levels {args.levels}: 0 (unsnapped) or a grid of >= 2 cells")
    shapes = generate_set(args.n, seed=0)
    rows = [measure(shapes, levels, args.vocab_size) for levels in args.levels]
    text = table(rows, args.n, args.vocab_size)
    print(text, end="")
    if args.output:
        with atomic_write(args.output, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
