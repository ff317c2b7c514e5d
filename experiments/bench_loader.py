"""How fast one loader process makes packed batches with grammar states, from a real cache.

    python experiments/bench_loader.py CACHE [--rows 16] [--batches 30]

The training loader's own path (`pack_rows` over the shuffled train split, with the
states of `grammar_states_of`) and the same batches without the states, one process.
A GPU step must not wait on the loader: with W loader processes a batch is ready every
(ms per batch) / W. Writes experiments/results/bench_loader.md.
"""

from __future__ import annotations

import argparse
import time
from itertools import islice
from pathlib import Path

from _shared import ROOT, machine

from armesh.data.datamodule import TokenShards, grammar_states_of, pack_rows


def time_batches(cache: Path, context: int, rows: int, batches: int,
                 states: bool) -> tuple[float, int, int]:
    """(seconds, batches made, real ids) for up to `batches` packed batches of `rows` x
    `context` ids (fewer where the split runs out)."""
    shards = TokenShards(cache, "train", shuffle=True)
    states_of = grammar_states_of(cache) if states else None
    start, made, ids = time.perf_counter(), 0, 0
    for batch in islice(pack_rows(shards, context, rows, states_of), batches):
        made, ids = made + 1, ids + int((batch["doc_ids"] >= 0).sum())
    return time.perf_counter() - start, made, ids


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("cache", type=Path)
    parser.add_argument("--rows", type=int, default=16, help="packed rows per batch")
    parser.add_argument("--batches", type=int, default=30)
    parser.add_argument("--context", type=int, default=2048, help="ids per row (data.context)")
    parser.add_argument("-o", "--output", type=Path,
                        default=ROOT / "experiments" / "results" / "bench_loader.md")
    args = parser.parse_args(argv)
    lines = [f"# Loader throughput: {args.cache.name}, {args.rows} rows per batch",
             "", f"Machine: {machine()}. Command: `python experiments/bench_loader.py "
             f"CACHE --rows {args.rows} --batches {args.batches} --context {args.context}`.",
             "",
             "| grammar states | batches | ids/s | ms per batch |", "|---|---|---|---|"]
    for states in (False, True):
        seconds, made, ids = time_batches(args.cache, args.context, args.rows, args.batches,
                                          states)
        lines.append(f"| {'yes' if states else 'no'} | {made} | {ids / seconds:,.0f} "
                     f"| {1000 * seconds / max(made, 1):.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    args.output.write_text(text)


if __name__ == "__main__":
    main()
