"""Issue 10's GPU run, prepared for one call of a lent device: the committed
`procedural_generalize` config with the paper's model (`model=paper trainer=gpu`), trained
for what the call's time allows (a `TimeBudget` ends it annealed), then its 64 samples.

    # here, with the package registries reachable: the cache's shards and the wheels
    # the device image lacks, into .device/ (git-ignored; the device tool's carry)
    python experiments/gpu_generalize.py bundle [--cache-root data/cache]
    # on the device (run: carry [".device"], timeout_s 600), with its own python3:
    python3 experiments/gpu_generalize.py device --deadline 560
    # here again, on the tar that came back: pictures, then the held-out evaluation
    python experiments/gpu_generalize.py fetch FILES_AT/gpu_generalize.tar.gz \
        -o experiments/results/gpu_generalize

The device's image holds torch, lightning, tokenizers, scipy and numpy but not Hydra,
OmegaConf, trimesh or webdataset (the device tool's KINDS.md), and it has no internet;
the token cache (92 MB with its stage-1 units) travels as its shards alone (33 MB). The
device runs the package from source with the Python reference of the geometric core
(bit-identical to the compiled one), since training reads tokens only. `device
--dry-run` runs the same steps on the CPU with the tiny model, to check the script.

Time: a session has 15 minutes of device time (the start, 1-2 min, included) and 10 per
command. Of `--deadline` seconds, gpu_check takes at most `--check-s` (240), and 45 s of
setup, 120 s for the 64 samples and 10 s for the tar are kept back: training gets about
2.5 min after gpu_check, or 6.5 min with `--skip-check` where gpu_check has already run
(its report is experiments/results/gpu_check.md).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BUNDLE = ROOT / ".device"
EXPERIMENT = "+experiment=procedural_generalize"
# what the device image lacks; versions are the ones installed here (what CI tests)
WHEELS = ("hydra-core", "omegaconf", "trimesh", "webdataset", "braceexpand")
SDIST_ONLY = ("antlr4-python3-runtime",)  # OmegaConf's parser: no wheel on PyPI
PLATFORMS = ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64")
CARRY_LIMIT = 64 * 2**20
SAMPLE_S, SETUP_S, PACK_S = 120.0, 45.0, 10.0  # reserved from the deadline


def cache_of(overrides, cache_root: Path) -> Path:
    from armesh.data.preprocess import cache_dir
    from armesh.train import build_datamodule, compose

    cfg = compose([EXPERIMENT, *overrides])
    return cache_dir(cache_root, build_datamodule(cfg).settings)


def tracked_bytes() -> int:
    names = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.split(b"\0")
    return sum((ROOT / n.decode()).stat().st_size for n in names
               if n and (ROOT / n.decode()).is_file())


def bundle(args) -> int:
    from importlib.metadata import version

    from armesh.data.preprocess import ShardError, verify_shards

    source = cache_of(args.overrides, args.cache_root.resolve())
    folder = args.bundle
    try:
        verify_shards(source)
    except ShardError as exc:
        raise SystemExit(f"gpu_generalize: {source}: no complete token cache ({exc}); build "
                         f"it first: armesh preprocess --experiment procedural_generalize")
    target = folder / "cache" / source.name
    shutil.rmtree(folder / "cache", ignore_errors=True)
    shutil.copytree(source / "shards", target / "shards")
    for name in ("meta.json", "tokenizer.json"):
        shutil.copy2(source / name, target / name)
    wheels = folder / "wheels"
    if not args.no_wheels:
        shutil.rmtree(wheels, ignore_errors=True)
        pip = [sys.executable, "-m", "pip", "-q"]
        platforms = [a for p in PLATFORMS for a in ("--platform", p)]
        subprocess.run([*pip, "download", "--no-deps", "--only-binary=:all:", "--python-version",
                        "3.12", "--implementation", "cp", *platforms, "-d", str(wheels),
                        *(f"{n}=={version(n)}" for n in WHEELS)], check=True)
        subprocess.run([*pip, "wheel", "--no-deps", "-w", str(wheels),
                        *(f"{n}=={version(n)}" for n in SDIST_ONLY)], check=True)
    size = tracked_bytes() + sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    print(f"bundle: {target} and {len(list(wheels.glob('*.whl')))} wheels; the call carries "
          f"{size / 2**20:.1f} MiB of {CARRY_LIMIT / 2**20:.0f}")
    if size > CARRY_LIMIT:
        raise SystemExit("gpu_generalize: the bundle is over the device tool's carry limit")
    return 0


def source_tree(staging: Path) -> Path:
    """The package as `armesh` + `armesh.conf` without an install (the wheel's layout)."""
    package = staging / "armesh"
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(ROOT / "src" / "armesh", package,
                    ignore=shutil.ignore_patterns("__pycache__", "*.so"))
    shutil.copytree(ROOT / "conf", package / "conf", ignore=shutil.ignore_patterns("__pycache__"))
    return staging


def train_overrides(args, cache_root: Path, run_dir: Path, minutes: float) -> list[str]:
    hardware = (["model=tiny", "trainer=cpu", "data.num_workers=0", "data.rows_per_batch=1"]
                if args.dry_run else
                ["model=paper", "trainer=gpu", f"data.num_workers={args.workers}",
                 f"data.rows_per_batch={args.rows}", f"module.lr={args.lr}"])
    return [EXPERIMENT, *hardware, "task_name=gpu_generalize", f"paths.cache={cache_root}",
            f"hydra.run.dir={run_dir}", "ckpt_path=null", "~callbacks.sample_metrics",
            "~callbacks.checkpoint", "logger=csv", "callbacks.sample_at_end.pictures=false",
            "+callbacks@callbacks.time_budget=time_budget",
            f"callbacks.time_budget.minutes={minutes:.2f}", "trainer.max_steps=100000",
            f"trainer.val_check_interval={args.val_every}", "trainer.enable_progress_bar=false",
            *args.overrides]


def device(args) -> int:
    start = time.monotonic()
    out = Path(args.out or os.environ.get("OUT") or ROOT / "device_out")
    out.mkdir(parents=True, exist_ok=True)
    work = Path(args.work)
    log = out / "gpu_generalize.log"
    log.write_text("")

    def note(text):
        line = f"[{time.monotonic() - start:6.1f} s] {text}"
        print(line, flush=True)
        with log.open("a") as f:  # a killed command still leaves what it got to
            f.write(line + "\n")

    folder, site = args.bundle, work / "site"
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "WANDB_MODE": "offline"}
    wheels = sorted((folder / "wheels").glob("*.whl"))
    if wheels and not args.dry_run:
        subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-index", "--no-deps",
                        "--no-compile", "--target", str(site), *map(str, wheels)], check=True)
    env["PYTHONPATH"] = os.pathsep.join([str(source_tree(work / "src")), str(site)])
    note(f"{len(wheels)} wheels, the package from source")
    if not args.dry_run and not args.skip_check:
        check = [sys.executable, str(ROOT / "experiments" / "gpu_check.py"), "--out",
                 str(out / "gpu_check.md")]
        try:
            subprocess.run(check, env=env, timeout=args.check_s, check=False)
        except subprocess.TimeoutExpired:
            note(f"gpu_check stopped at its {args.check_s:.0f} s")
        note("gpu_check done")
    caches = sorted((folder / "cache").iterdir()) if (folder / "cache").exists() else []
    if len(caches) != 1:
        raise SystemExit(f"gpu_generalize: {folder / 'cache'} must hold one cache (run bundle)")
    left = args.deadline - (time.monotonic() - start)
    minutes = args.minutes or (left - SETUP_S - SAMPLE_S - PACK_S) / 60
    if minutes < 0.05:
        raise SystemExit(f"gpu_generalize: {left:.0f} s left, too little to train")
    run_dir = work / "run"
    shutil.rmtree(run_dir, ignore_errors=True)
    command = [sys.executable, "-m", "armesh.train",
               *train_overrides(args, caches[0].parent.resolve(), run_dir, minutes)]
    note(f"training for {minutes:.2f} min: {' '.join(command[1:])}")
    with open(out / "train_stdout.log", "w") as stdout:
        try:
            code = subprocess.run(command, env=env, stdout=stdout, stderr=subprocess.STDOUT,
                                  timeout=max(1.0, args.deadline - PACK_S -
                                              (time.monotonic() - start))).returncode
        except subprocess.TimeoutExpired:
            code = "timeout"
    note(f"training and sampling ended: {code}")
    pack(run_dir, out / "gpu_generalize.tar.gz", [log, out / "train_stdout.log"])
    note(f"packed {out / 'gpu_generalize.tar.gz'}")
    return 0 if code == 0 else 1


def pack(run_dir: Path, path: Path, extra) -> None:
    """The run's samples (no viewer pages: fetch needs the PSCs and OBJs), its CSV log and
    config, and the logs, in one tar (the device tool brings back at most 8 files)."""
    with tarfile.open(path, "w:gz") as tar:
        for item in sorted(run_dir.rglob("*")):
            if item.is_file() and item.suffix != ".html":
                tar.add(item, arcname=str(item.relative_to(run_dir)))
        for item in extra:
            if Path(item).exists():
                tar.add(item, arcname=Path(item).name)


def fetch(args) -> int:
    from armesh.generate.writer import write_pictures

    target = args.output
    target.mkdir(parents=True, exist_ok=True)
    with tarfile.open(args.tar) as tar:
        tar.extractall(target, filter="data")
    samples = target / "samples"
    if not (samples / "samples.json").exists():
        raise SystemExit(f"gpu_generalize: {args.tar} holds no samples (see its logs in "
                         f"{target})")
    sheet = write_pictures(samples)  # the ratios the device wrote OBJs for
    print(f"contact sheet: {sheet}")
    if args.reference:
        train = args.train or str(cache_of(args.overrides, args.cache_root.resolve()))
        subprocess.run([sys.executable, "-m", "armesh.cli.main", "evaluate", str(samples),
                        "--reference", args.reference, "--train", train, "--no-fid",
                        "--points", str(args.points)], check=True)
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("bundle", help="here: .device/ with the cache's shards and the wheels")
    p.add_argument("--cache-root", type=Path, default=ROOT / "data" / "cache")
    p.add_argument("--no-wheels", action="store_true")
    p.set_defaults(func=bundle)
    p = sub.add_parser("device", help="there: gpu_check, the timed run, its samples, a tar")
    p.add_argument("--deadline", type=float, default=560, help="seconds for the whole command")
    p.add_argument("--check-s", type=float, default=240, help="seconds gpu_check may take")
    p.add_argument("--skip-check", action="store_true")
    p.add_argument("--rows", type=int, default=16, help="packed rows per step (2,048 ids each)")
    p.add_argument("--workers", type=int, default=12, help="loader processes (grammar states)")
    p.add_argument("--lr", type=float, default=6e-4, help="GPT-2 small's rate for 12 x 768")
    p.add_argument("--val-every", type=int, default=250)
    p.add_argument("--minutes", type=float, help="training budget (default: what the deadline "
                   "leaves after gpu_check, the setup, the sampling and the tar)")
    p.add_argument("--work", default="/tmp/gpu_generalize")
    p.add_argument("--out", help="default $OUT")
    p.add_argument("--dry-run", action="store_true", help="the CPU and the tiny model")
    p.set_defaults(func=device)
    p = sub.add_parser("fetch", help="here: unpack, draw the pictures, evaluate")
    p.add_argument("tar", type=Path)
    p.add_argument("-o", "--output", type=Path, required=True)
    p.add_argument("--reference", default="procedural:100000:16",
                   help="'' skips the evaluation")
    p.add_argument("--train", help="default: the config's cache under --cache-root")
    p.add_argument("--cache-root", type=Path, default=ROOT / "data" / "cache")
    p.add_argument("--points", type=int, default=2048)
    p.set_defaults(func=fetch)
    for p in sub.choices.values():
        p.add_argument("--bundle", type=Path, default=DEFAULT_BUNDLE, help="default .device/")
        p.add_argument("overrides", nargs="*", help="more config overrides (key=value)")
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
