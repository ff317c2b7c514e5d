"""Sample-and-rank pickers compared on ONE pool of candidates, on the VALIDATION split.

    python experiments/pool_picks.py CKPT --cache CACHE -o DIR [-n 64 --rerank 4 \
        --spread 0.1 --trade 1 --reference-per-category 16] [--setting top_p=0.9]

`armesh generate -n n*K` draws the pool once (DIR/pool: per category the n/4 * K draws
that `--rerank K` draws with the same seed); then each picker keeps n of it and is
evaluated like `experiments/sampling_settings.py` does (against the cache's val split,
novelty against its train split): `group` keeps each K consecutive draws' likeliest
(what `--rerank K` keeps), `spread-Q` what `--rerank K --rerank-spread Q` keeps
(`armesh.generate.rank.spread_pick`), `trade-W` the soft trade-off between likelihood
and distance to the kept ones (`armesh.generate.rank.trade_pick`, weight W), `local`
(with --local) the likeliest of each neighbourhood of K look-alikes
(`armesh.generate.rank.local_pick`). Drawing the pool once instead of once per picker
saves K-1 of every K sampling minutes. A rerun keeps what is already written.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
from sampling_settings import (ARMESH, evaluate_on_val, flag_args, parse_setting,
                               read_result, run, table)

from armesh.generate.rank import (candidate_distances, closed_by_sampler, local_pick, mean_nll,
                                  spread_pick, trade_pick)
from armesh.geometry.psc import PSC
from armesh.model.checkpoint import load_checkpoint

SUFFIXES = (".psc.jsonl", ".ids.json", "_r100.obj", ".html")


def pool_scores(checkpoint: Path, pool: Path, rows: list[dict]) -> list[float]:
    """Each pool sample's mean NLL per drawn id (after BOS and its category, without the
    EOS the sampler appended to a cut one), as the sampler scores candidates."""
    model, tokenizer, _ = load_checkpoint(checkpoint)
    model.eval()
    scores = []
    for row in rows:
        ids = json.loads((pool / f"sample_{row['sample']:03d}.ids.json").read_text())["ids"]
        scores.append(mean_nll(model, ids, tokenizer, start=1 + (row["category"] is not None),
                               closed=closed_by_sampler(row["stop"])))
    return scores


def picks(rows, scores, pool: Path, n_per: int, k: int, spreads,
          trades=(), local: bool = False) -> dict[str, list[int]]:
    """picker name -> pool sample numbers kept, per category in draw order."""
    by_category: dict = {}
    for row in rows:
        by_category.setdefault(row["category"], []).append(row["sample"])
    out = {"group": [], **{f"spread-{q:g}": [] for q in spreads},
           **{f"trade-{w:g}": [] for w in trades}, **({"local": []} if local else {})}
    for members in by_category.values():
        if len(members) != n_per * k:
            raise SystemExit(f"{pool}: {len(members)} draws of a category, expected {n_per * k}")
        s = np.array([scores[i] for i in members])
        out["group"] += [members[g * k + int(np.argmin(s[g * k:(g + 1) * k]))]
                         for g in range(n_per)]
        if spreads or trades or local:
            shapes = [PSC.load(pool / f"sample_{i:03d}.psc.jsonl").lod() for i in members]
            distances = candidate_distances(shapes)
            for q in spreads:
                kept, _ = spread_pick(s, distances, n_per, q)
                out[f"spread-{q:g}"] += [members[j] for j in sorted(kept)]
            for w in trades:
                kept, _ = trade_pick(s, distances, n_per, w)
                out[f"trade-{w:g}"] += [members[j] for j in sorted(kept)]
            if local:
                out["local"] += [members[j] for j in sorted(local_pick(s, distances, k))]
    return out


def write_subset(pool: Path, rows: list[dict], kept: list[int], out: Path) -> None:
    """The kept pool samples as a samples folder of their own, renumbered."""
    out.mkdir(parents=True, exist_ok=True)
    subset = []
    for new, old in enumerate(kept):
        for suffix in SUFFIXES:
            source = pool / f"sample_{old:03d}{suffix}"
            if source.exists():
                shutil.copyfile(source, out / f"sample_{new:03d}{suffix}")
        subset.append({**rows[old], "sample": new, "pool_sample": old})
    (out / "samples.json").write_text(json.dumps(subset, indent=1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--cache", type=Path, required=True, help="the run's token cache")
    parser.add_argument("--setting", default=None, help="key=value[,...] for the pool's draws")
    parser.add_argument("-n", type=int, default=64)
    parser.add_argument("--rerank", type=int, default=4, metavar="K")
    parser.add_argument("--spread", type=float, action="append", default=[], metavar="Q")
    parser.add_argument("--trade", type=float, action="append", default=[], metavar="W")
    parser.add_argument("--local", action="store_true", help="add the local-K picker")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--points", type=int, default=512)
    parser.add_argument("--reference-per-category", type=int, metavar="N")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--novelty-cache", type=Path, metavar="DIR",
                        help="default OUTPUT/novelty_cache; studies of one cache can share it")
    args = parser.parse_args()
    pool = args.output / "pool"
    if not (pool / "samples.json").exists():
        flags = [x for key, value in (parse_setting(args.setting).items() if args.setting
                                      else []) for x in flag_args(key, value)]
        run([*ARMESH, "generate", str(args.checkpoint), "-n", str(args.n * args.rerank),
             "--seed", str(args.seed), "--rerank", "1", "--no-render", "-q", "-o", str(pool),
             *flags])
    rows = json.loads((pool / "samples.json").read_text())
    n_categories = len({row["category"] for row in rows})
    scores = pool_scores(args.checkpoint, pool, rows)
    (args.output / "pool_scores.json").write_text(json.dumps(scores))
    chosen = picks(rows, scores, pool, args.n // n_categories, args.rerank, args.spread,
                   args.trade, args.local)
    results = {}
    for name, kept in chosen.items():
        out = args.output / name
        write_subset(pool, rows, kept, out / "samples")
        if not (out / "evaluation.json").exists():
            evaluate_on_val(args, out)
        results[name] = read_result(out)
    report = (f"# Pickers on one pool of {args.checkpoint}\n\n{args.n} of {len(rows)} draws "
              f"(seed {args.seed}, {args.rerank} per shape) against the val split of "
              f"{args.cache}; 100% of the splits.\n\n{table(results)}\n")
    (args.output / "pool_picks.md").write_text(report)
    print(report)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
