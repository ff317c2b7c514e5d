"""One model's held-out figures over several draws: a row per seed, their mean (SD), and
"near" by how each sample stopped.

    python experiments/heldout_seeds.py EVAL_DIR [EVAL_DIR ...] [--categories A,B,...]

Each EVAL_DIR is what `armesh evaluate SAMPLES --train CACHE -o EVAL_DIR` wrote for one
draw of samples (`armesh generate CKPT -n 64 --seed S`); its samples folder is found
through the evaluation's viewer links, and its `samples.json` says how each sample
stopped (EOS, the token budget, a vertex cap). Prints a markdown table: copies, near (all
and per category, in the order of `--categories`, by default chair,table,bench,lamp),
near against every training sequence, COV, MMD and 1-NNA at 100% of the splits, and how
many samples ended at EOS; then the share of samples that are near among those that
ended at EOS and among the rest, pooled over the draws. Sections 28-32 of
experiments/results/procedural_generalize.md are tables of this kind.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from armesh.errors import InputError

FIELDS = ("copies", "near", "near_every", "cov", "mmd", "nna")


def read_draw(eval_dir: Path, categories) -> dict:
    """The figures of one evaluated draw, and per sample (near, stopped at EOS)."""
    path = eval_dir / "evaluation.json"
    try:
        result = json.loads(path.read_text())
        novelty = result["novelty"]["training shapes"]
        # absent where the cache has no augmented copies: every sequence is a shape then
        every = result["novelty"].get("every training sequence", novelty)
        full = [row for row in result["rows"] if float(row["ratio"]) == 1.0][-1]
        samples_dir = (eval_dir / result["viewers"][0]).parent
    except FileNotFoundError:
        raise InputError(f"{path}: no such file (armesh evaluate ... -o {eval_dir})") from None
    except (ValueError, KeyError, IndexError, TypeError) as exc:
        raise InputError(f"{path}: not what armesh evaluate --train writes, with a 100% "
                         f"row ({type(exc).__name__}: {exc})") from None
    stops = json.loads((samples_dir / "samples.json").read_text())
    per_sample = novelty["per_sample"]
    if len(stops) != len(per_sample):
        raise InputError(f"{eval_dir}: {len(per_sample)} samples evaluated, but "
                         f"{samples_dir / 'samples.json'} lists {len(stops)}")
    threshold = novelty["near_threshold_x1e3"] / 1e3
    by_group = {row["group"]: row["near_pct"] for row in novelty["rows"]}
    return {"copies": novelty["copies_pct"], "near": novelty["near_pct"],
            "near_every": every["near_pct"], "cov": full["cov_cd_pct"],
            "mmd": full["mmd_cd_x1e3"], "nna": full["1nna_cd_pct"],
            "by_category": [by_group.get(c, float("nan")) for c in categories],
            "samples": [(d["distance"] < threshold, s["stop"] == "eos")
                        for d, s in zip(per_sample, stops)]}


def _mean_sd(values, digits: int = 1) -> str:
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.{digits}f} ({sd:.{digits}f})"


def table(names, draws, categories) -> list[str]:
    lines = [f"| draw | copies % | near % | near: {' / '.join(categories)} | near, every "
             "sequence % | COV % | MMD x1e3 | 1-NNA % | end at EOS |",
             "|---" * 9 + "|"]
    eos = [sum(ended for _, ended in d["samples"]) for d in draws]
    for name, d, ended in zip(names, draws, eos):
        lines.append(f"| {name} | {d['copies']:.1f} | {d['near']:.1f} | "
                     + " / ".join(f"{v:.1f}" for v in d["by_category"])
                     + f" | {d['near_every']:.1f} | {d['cov']:.1f} | {d['mmd']:.2f} | "
                     f"{d['nna']:.1f} | {ended} of {len(d['samples'])} |")
    mean = {k: _mean_sd([d[k] for d in draws], 2 if k == "mmd" else 1) for k in FIELDS}
    per_category = " / ".join(f"{statistics.mean(d['by_category'][i] for d in draws):.1f}"
                              for i in range(len(categories)))
    lines.append(f"| **mean (SD)** | {mean['copies']} | **{mean['near']}** | {per_category} | "
                 f"{mean['near_every']} | {mean['cov']} | {mean['mmd']} | {mean['nna']} | "
                 f"{statistics.mean(eos):.1f} |")
    return lines


def _share(flags) -> str:
    return f"{100 * sum(flags) / len(flags):.1f}% of {len(flags)}" if flags else "none"


def near_by_stop(draws) -> str:
    pooled = [s for d in draws for s in d["samples"]]
    ended = [near for near, eos in pooled if eos]
    rest = [near for near, eos in pooled if not eos]
    return f"near among samples that ended at EOS: {_share(ended)}; among the rest: {_share(rest)}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evaluations", nargs="+", type=Path, metavar="EVAL_DIR")
    parser.add_argument("--categories", default="chair,table,bench,lamp")
    args = parser.parse_args(argv)
    categories = [c for c in args.categories.split(",") if c]
    if not categories:
        parser.error("--categories: expected NAME[,NAME...]")
    draws = [read_draw(folder, categories) for folder in args.evaluations]
    print("\n".join(table([str(f) for f in args.evaluations], draws, categories)))
    print(near_by_stop(draws))


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
