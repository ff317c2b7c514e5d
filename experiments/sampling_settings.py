"""Sampling settings of one checkpoint, compared on the VALIDATION split (never on the
held-out shapes that judge the run): `armesh generate` per setting, then `armesh evaluate`
against the cache's val split with novelty against its train split.

    python experiments/sampling_settings.py CKPT --cache CACHE -o DIR \
        --setting top_p=0.9 --setting temperature=0.7,top_p=0.9 --setting top_k=5 \
        [-n 64 --reference-per-category 16]

Writes DIR/<setting>/ (samples and evaluation) and DIR/sampling_settings.md (one row
per setting at 100% of the splits). The val shapes' distances to the training shapes
are the same for every setting: they are computed once, into DIR/novelty_cache (or
--novelty-cache, which studies against one cache can share). A rerun keeps the samples
and evaluations already written (a cut-off run goes on where it stopped). An analysis:
the run's reported figures keep the setting its config fixed before training.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from armesh.generate.sampler import SAMPLING_DEFAULTS
from armesh.generate.samples import SampleSettings

# what a checkpoint may set, plus the vertex cap; each is `armesh generate`'s option of
# the same name (tests/test_sample.py checks that the parser knows every one)
FLAGS = {key: "--" + key.replace("_", "-") for key in (*SAMPLING_DEFAULTS, "max_vertices")}
# true / false: --flag / --no-flag (the settings whose default is a bool)
_DEFAULTS = SampleSettings()
SWITCHES = {key for key in FLAGS if isinstance(getattr(_DEFAULTS, key), bool)}
ARMESH = [sys.executable, "-m", "armesh.cli.main"]


def parse_setting(text: str) -> dict[str, str]:
    """'temperature=0.7,top_p=0.9' -> {'temperature': '0.7', 'top_p': '0.9'}."""
    setting = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        if not sep or key not in FLAGS:
            raise SystemExit(f"setting {text!r}: expected key=value pairs of {sorted(FLAGS)}")
        setting[key] = value
    return setting


def flag_args(key: str, value: str) -> list[str]:
    """One setting as `armesh generate` options."""
    if key not in SWITCHES:
        return [FLAGS[key], value]
    if value.lower() not in ("true", "false"):
        raise SystemExit(f"{key}={value}: expected true or false")
    return [FLAGS[key] if value.lower() == "true" else FLAGS[key].replace("--", "--no-", 1)]


def run(cmd: list[str]) -> None:
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def subset_args(per_category: int | None) -> list[str]:
    return [] if per_category is None else ["--reference-per-category", str(per_category)]


def evaluate_on_val(args, out: Path) -> None:
    """`armesh evaluate` of out/samples against the cache's val split, novelty against its
    train split, into out (the study's shared novelty cache)."""
    run([*ARMESH, "evaluate", str(out / "samples"), "--reference", str(args.cache),
         "--train", str(args.cache), "--no-fid", "--points", str(args.points),
         "--novelty-cache", str(args.novelty_cache or args.output / "novelty_cache"),
         "-o", str(out), *subset_args(args.reference_per_category)])


def read_result(out: Path) -> dict:
    """out's evaluation, with the share of its samples stopped by the token budget."""
    result = json.loads((out / "evaluation.json").read_text())
    rows = json.loads((out / "samples" / "samples.json").read_text())
    result["budget_pct"] = 100 * sum(r["stop"] == "budget" for r in rows) / len(rows)
    return result


def evaluate_setting(args, name: str, setting: dict[str, str]) -> dict:
    out = args.output / name
    samples, evaluation = out / "samples" / "samples.json", out / "evaluation.json"
    if not samples.exists():
        flags = [x for key, value in setting.items() for x in flag_args(key, value)]
        run([*ARMESH, "generate", str(args.checkpoint), "-n", str(args.n), "--seed",
             str(args.seed), "--no-render", "-q", "-o", str(out / "samples"), *flags])
    if not evaluation.exists() or evaluation.stat().st_mtime < samples.stat().st_mtime:
        evaluate_on_val(args, out)
    return read_result(out)


def table(results: dict[str, dict]) -> str:
    lines = ["| setting | COV % | MMD x1e3 | 1-NNA % | near % | copies % | |V| | |F| / |V| "
             "| at the token budget % |", "|---|---|---|---|---|---|---|---|---|"]
    for name, result in results.items():
        full = max(result["rows"], key=lambda r: r["ratio"])
        novelty = result["novelty"]["training shapes"]
        lines.append(f"| {name} | {full['cov_cd_pct']:.1f} | {full['mmd_cd_x1e3']:.2f} | "
                     f"{full['1nna_cd_pct']:.1f} | {novelty['near_pct']:.1f} | "
                     f"{novelty['copies_pct']:.1f} | {full['vertices']:.0f} | "
                     f"{full['triangles'] / full['vertices']:.2f} | {result['budget_pct']:.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--cache", type=Path, required=True, help="the run's token cache")
    parser.add_argument("--setting", action="append", required=True,
                        help="key=value[,key=value] of temperature, geometry_temperature, "
                        "label_temperature, coarse_temperature, coarse_vertices, "
                        "top_k, top_p, keep_eos (true/false), max_vertices")
    parser.add_argument("-n", type=int, default=64)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--points", type=int, default=512)
    parser.add_argument("--reference-per-category", type=int, metavar="N",
                        help="judge against the first N unaugmented val shapes of each "
                        "category: with -n 4N samples, as many as references, 1-NNA can "
                        "see a loss of variety (all 214 val sequences against 32 samples "
                        "could not: report section 13)")
    parser.add_argument("-o", "--output", type=Path, required=True)
    parser.add_argument("--novelty-cache", type=Path, metavar="DIR",
                        help="default OUTPUT/novelty_cache; studies of one cache can share it")
    args = parser.parse_args()
    settings = {text.replace(",", "_").replace("=", "-"): parse_setting(text)
                for text in args.setting}
    results = {name: evaluate_setting(args, name, s) for name, s in settings.items()}
    against = f"the val split of {args.cache}"
    if args.reference_per_category is not None:
        against += f" (its first {args.reference_per_category} unaugmented shapes per category)"
    report = (f"# Sampling settings of {args.checkpoint}\n\n{args.n} samples each (seed "
              f"{args.seed}) against {against}, novelty against its train split; 100% of "
              f"the splits.\n\n{table(results)}\n")
    (args.output / "sampling_settings.md").write_text(report)
    print(report)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
