"""What several commands share: the error type, option groups and argument helpers."""

from __future__ import annotations

import argparse
from pathlib import Path

from armesh.errors import InputError

EXIT_BAD_INPUT = 2


class CLIError(InputError):
    """A problem with the user's input, reported in one line without a traceback."""


def existing_file(path, what: str) -> None:
    """The one-line error unless `path` is a file: checked before a command imports
    torch (about 2 s on 2 cores), so a mistyped path stops at once."""
    if not Path(path).is_file():
        raise CLIError(f"{path}: no such {what}")


def folder_option(path, flag: str, what: str) -> None:
    """The one-line error if `path` exists but is not a folder: checked before the work
    (a generate run found it only when writing, after all its sampling)."""
    if path is not None and Path(path).exists() and not Path(path).is_dir():
        raise CLIError(f"{path}: not a folder ({flag} names the folder {what})")


def check_device(name: str) -> None:
    """The one-line error unless torch can place a model on `name` here (torch raises
    an AssertionError for `cuda` on a CPU build, a RuntimeError for an unknown name)."""
    import torch

    try:
        device = torch.device(name)
    except (RuntimeError, ValueError):
        raise CLIError(f"--device {name!r}: not a torch device (e.g. cpu, cuda, cuda:1, "
                       "mps)") from None
    if device.type == "cpu":
        return
    backend = getattr(torch, device.type, None)
    if device.type == "mps":
        backend = torch.backends.mps
    if backend is None or not hasattr(backend, "is_available") or not backend.is_available():
        raise CLIError(f"--device {name}: no {device.type} device here (torch "
                       f"{torch.__version__}); use --device cpu")
    count = backend.device_count() if hasattr(backend, "device_count") else 1
    if device.index is not None and device.index >= count:
        raise CLIError(f"--device {name}: there are {count} {device.type} devices "
                       f"({device.type}:0 .. {device.type}:{count - 1})")


def add_mesh_options(p) -> None:
    p.add_argument("--no-normalize", action="store_true",
                   help="keep the file's coordinates (default: fit into [-0.5, 0.5]^3)")
    add_merge_tolerance(p)
    p.add_argument("--quantize", type=int, metavar="L",
                   help="snap the normalized mesh to L grid cells per axis, as a cache with "
                        "data.quantize=L does before GSlim (default: no snapping)")


def add_merge_tolerance(p) -> None:
    p.add_argument("--merge-tolerance", type=float, default=0.0,
                   help="merge vertices closer than this (default 0: exact duplicates only)")


def add_gslim_options(p) -> None:
    p.add_argument("--penalties", type=float, nargs=3, default=(0.0, 1.0, 1.0),
                   metavar=("V", "E", "F"), help="vertex, edge, face penalties (default 0 1 1)")
    p.add_argument("--tie-break", choices=("small-star", "short-edge", "none"),
                   default="small-star",
                   help="order of equal-cost collapses (default: smaller stars, then shorter)")
    p.add_argument("--cost-bins", type=int, default=8, metavar="K",
                   help="costs within one 2^(1/K) bin count as equal (default 8; 0: exact, "
                        "libpsc's order with --tie-break none)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def add_target(p) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--vertices", type=int, help="vertex count of the output")
    g.add_argument("--ratio", type=float,
                   help="fraction of the splits (lod) or vertices (simplify)")


def check_target(args) -> None:
    if args.vertices is None and args.ratio is None:
        raise CLIError("give --vertices N or --ratio R")
    if args.ratio is not None and not 0 <= args.ratio <= 1:
        raise CLIError(f"--ratio must lie in [0, 1], got {args.ratio}")


def level_of_detail(psc, args):
    """The complex at `--vertices N` or `--ratio R` of a PSC; N is checked against the
    PSC's own range with the flag's name (PSC.lod says `n_vertices`)."""
    if args.vertices is not None and not 1 <= args.vertices <= psc.n_vertices:
        raise CLIError(f"--vertices must lie in [1, {psc.n_vertices}] (the PSC's vertex "
                       f"counts), got {args.vertices}")
    return psc.lod(n_vertices=args.vertices, ratio=args.ratio)


def gslim_settings(args):
    """The GSlim settings of the `add_gslim_options` group."""
    from armesh.geometry.gslim import GSlimSettings

    return GSlimSettings(penalties=tuple(args.penalties), tie_break=args.tie_break,
                         cost_bins_per_octave=args.cost_bins)


def load_mesh(path, args):
    """(complex, LoadReport) of a mesh file as the mesh options say."""
    from armesh.geometry.grid import levels_problem, snap_to_grid
    from armesh.geometry.io import load

    levels = args.quantize
    if levels is not None:
        problem = levels_problem(levels, "--quantize")
        if problem:
            raise CLIError(problem)
        if args.no_normalize:
            raise CLIError("--quantize snaps the unit cube [-0.5, 0.5]^3: it cannot be used "
                           "with --no-normalize")
    sc, report = load(path, normalize=not args.no_normalize,
                      merge_tolerance=args.merge_tolerance)
    return (snap_to_grid(sc, levels) if levels is not None else sc), report


def encode_file(path, args):
    """(complex, PSC) of a mesh file, its source recorded in the PSC header."""
    from armesh.geometry.gslim import encode

    sc, report = load_mesh(path, args)
    psc = encode(sc, gslim_settings(args), progress=not args.quiet)
    psc.meta["source"] = {"path": str(path), **sc.summary(), "load": report.as_dict(),
                          **({"quantize": args.quantize} if args.quantize else {})}
    return sc, psc


def psc_of(path, args):
    """A PSC from a .psc.jsonl/.psc file, or by encoding a mesh file."""
    from armesh.geometry.psc import PSC, is_psc_path

    return PSC.load(path) if is_psc_path(path) else encode_file(path, args)[1]


def count(text: str, least: int = 1) -> int:
    """An argparse type for a number of things (samples, points, a batch): a whole
    number >= `least` (1), so `-n 0` stops with a usage error instead of writing an empty
    folder."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be >= {least}, got {value}")
    return value


def count_or_zero(text: str) -> int:
    """`count`, where 0 is allowed (e.g. no category tokens)."""
    return count(text, least=0)


def ratios(text: str) -> list[float]:
    try:
        values = [float(r) for r in text.split(",")]
    except ValueError:
        raise CLIError(f"--ratios must be comma-separated numbers, got {text!r}") from None
    if not all(0 <= r <= 1 for r in values):
        raise CLIError("--ratios must lie in [0, 1]")
    return values


def add_sampling_options(p, batch_size: int, max_tokens_help: str) -> None:
    """The options `generate` and `refine` share: category, filters, budget, run."""
    p.add_argument("--category", help="category name of a conditional model (generate: or "
                   "'all', the default: -n shared equally among the categories; refine: "
                   "default the first)")
    p.add_argument("--temperature", type=float,
                   help="default: the checkpoint's (its run's sampling.temperature), else 1")
    p.add_argument("--geometry-temperature", type=float,
                   help="PSC models: the temperature of the coordinate bytes (root and "
                   "offsets); default: the checkpoint's, else --temperature")
    p.add_argument("--label-temperature", type=float,
                   help="PSC models: the temperature of the topology labels and midpoint "
                   "flags; default: the checkpoint's, else --temperature")
    p.add_argument("--coarse-temperature", type=float,
                   help="PSC models: the temperature of every id drawn while the shape has "
                   "fewer than --coarse-vertices vertices; default: the checkpoint's, else none")
    p.add_argument("--coarse-vertices", type=int,
                   help="PSC models: see --coarse-temperature; default: the checkpoint's, else 0")
    p.add_argument("--top-k", type=int, help="default: the checkpoint's, else none")
    p.add_argument("--top-p", type=float, help="default: the checkpoint's, else none")
    p.add_argument("--keep-eos", action=argparse.BooleanOptionalAction, default=None,
                   help="EOS is never cut by --top-k / --top-p, so the model's own stop "
                   "probability decides where a shape ends; default: the checkpoint's, else off")
    p.add_argument("--rerank", type=int, metavar="K",
                   help="draw K candidates per shape and keep the one the model rates "
                   "likeliest (lowest mean NLL per drawn id); default: the checkpoint's, else 1")
    p.add_argument("--rerank-branch", type=int, metavar="N",
                   help="PSC models, with --rerank: the candidates share one draw up to N "
                   "vertices and branch there; default: the checkpoint's, else 0 (whole draws)")
    p.add_argument("--rerank-spread", type=float, metavar="Q",
                   help="with --rerank K: pick the shapes from all n x K candidates of a "
                   "category, likeliest first, refusing one nearer (Chamfer) to a kept one "
                   "than the Q quantile of the candidates' pairwise distances; default: the "
                   "checkpoint's, else 0 (each shape's likeliest of its own K)")
    p.add_argument("--max-tokens", type=int, help=max_tokens_help)
    p.add_argument("--any-segmentation", action="store_true",
                   help="PSC models: also draw ids that BPE would have merged with the id "
                   "before (off by default: the model saw canonical encodings only)")
    p.add_argument("--batch-size", type=count, default=batch_size)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-render", action="store_true", help="no PNG pictures")
    p.add_argument("-q", "--quiet", action="store_true")
