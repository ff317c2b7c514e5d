"""The `armesh` command line. Errors print one line and exit with status 2."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


class CLIError(ValueError):
    """A problem with the user's input, reported without a traceback.

    A ValueError, so `main` catches it even from modules that import `armesh.cli` while
    it runs as `python -m armesh.cli` (where this module is `__main__`)."""


def _load_mesh(path, args):
    from .io import load

    return load(path, normalize=not args.no_normalize, merge_tolerance=args.merge_tolerance)


def _settings(args):
    from .gslim import GSlimSettings

    return GSlimSettings(penalties=tuple(args.penalties), tie_break=args.tie_break,
                         cost_bins_per_octave=args.cost_bins)


def _encode(path, args):
    from .gslim import encode

    sc, report = _load_mesh(path, args)
    psc = encode(sc, _settings(args), progress=not args.quiet)
    psc.meta["source"] = {"path": str(path), **sc.summary(), "load": report.as_dict()}
    return sc, psc


def cmd_encode(args):
    sc, psc = _encode(args.mesh, args)
    psc.save(args.output)
    print(f"{args.mesh}: {sc.n_vertices} vertices -> {len(psc.splits)} splits -> {args.output}")


def _check_target(args):
    if args.vertices is None and args.ratio is None:
        raise CLIError("give --vertices N or --ratio R")


def cmd_lod(args):
    from .io import save
    from .psc import PSC

    _check_target(args)
    psc = PSC.load(args.psc)
    sc = psc.lod(n_vertices=args.vertices, ratio=args.ratio)
    save(args.output, sc)
    print(f"{args.psc}: LOD with {sc.n_vertices} vertices, {sc.n_edges} edges, "
          f"{sc.n_triangles} triangles -> {args.output}")


def cmd_simplify(args):
    from .gslim import simplify_to
    from .io import save

    _check_target(args)
    sc, _ = _load_mesh(args.mesh, args)
    target = args.vertices if args.vertices is not None else max(1, round(args.ratio * sc.n_vertices))
    if not 1 <= target <= sc.n_vertices:
        raise CLIError(f"--vertices must lie in [1, {sc.n_vertices}], got {target}")
    out = simplify_to(sc, target, _settings(args), progress=not args.quiet)
    save(args.output, out)
    print(f"{args.mesh}: {sc.n_vertices} -> {out.n_vertices} vertices, {out.n_triangles} "
          f"triangles -> {args.output}")


def cmd_info(args):
    path = Path(args.path)
    if path.name.endswith(".psc.jsonl") or path.suffix == ".psc":
        from .psc import PSC

        psc = PSC.load(path)
        sc = psc.lod()
        info = {"path": str(path), "splits": len(psc.splits), **sc.summary(),
                "raw_tokens_per_vertex": psc.raw_tokens_per_vertex()}
    else:
        sc, report = _load_mesh(path, args)
        info = {"path": str(path), **sc.summary(),
                "unreferenced_vertices_dropped": report.unreferenced_vertices,
                "duplicate_vertices_merged": report.merged_vertices,
                "degenerate_triangles_dropped": report.degenerate_triangles,
                "duplicate_triangles_dropped": report.duplicate_triangles}
    if args.json:
        print(json.dumps(info))
    else:
        width = max(map(len, info))
        for key, value in info.items():
            print(f"{key.replace('_', ' '):<{width}}  {value}")


def cmd_demo(args):
    from .gslim import encode
    from .io import save
    from .examples import chair

    out = Path(args.output)
    sc = chair()
    psc = encode(sc, _settings(args), progress=not args.quiet)
    psc.meta["source"] = {"path": "armesh.examples.chair", **sc.summary()}
    psc.save(out / "chair.psc.jsonl")
    save(out / "chair.obj", sc)
    for ratio in (0.0, 0.1, 0.25, 0.5, 0.75, 1.0):
        lod = psc.lod(ratio=ratio)
        save(out / f"chair_lod_{int(ratio * 100):03d}.obj", lod)
        print(f"ratio {ratio:4.2f}: {lod.n_vertices:3d} vertices, {lod.n_edges:3d} edges, "
              f"{lod.n_triangles:3d} triangles")
    print(f"wrote {out}/chair.psc.jsonl and the LOD series chair_lod_*.obj")


def _psc_of(path, args):
    """A PSC from a .psc.jsonl/.psc file, or by encoding a mesh file."""
    from .psc import PSC

    name = Path(path).name
    if name.endswith(".psc.jsonl") or Path(path).suffix == ".psc":
        return PSC.load(path)
    return _encode(path, args)[1]


def _save_npy(path, array):
    import numpy as np

    from .io import atomic_write

    with atomic_write(path, "wb") as f:
        np.save(f, array)


def _load_npy(path):
    import numpy as np

    path = Path(path)
    if not path.exists():
        raise CLIError(f"{path}: no such file")
    try:
        array = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise CLIError(f"{path}: not a NumPy .npy token file ({exc})") from None
    if array.ndim != 1 or array.dtype.kind not in "iu":
        raise CLIError(f"{path}: expected a 1-D integer token array, got {array.dtype} "
                       f"with shape {array.shape}")
    return array


def _load_bpe(path):
    from .bpe import BPETokenizer

    return BPETokenizer.load(path) if path else None


def cmd_tokenize(args):
    from .tokens import encode_psc

    bpe = _load_bpe(args.bpe)
    psc = _psc_of(args.input, args)
    tokens, segments = encode_psc(psc, category=args.category)
    counts = {"splits": len(psc.splits), "vertices": psc.n_vertices,
              "base_tokens": len(tokens), "base_tokens_per_vertex": len(tokens) / psc.n_vertices}
    out = tokens
    if bpe is not None:
        out = bpe.encode(tokens, segments)
        counts.update(bpe_tokens=len(out), bpe_tokens_per_vertex=len(out) / psc.n_vertices,
                      compression=len(tokens) / len(out))
    if args.output:
        _save_npy(args.output, out.astype("int32"))
    for key, value in counts.items():
        print(f"{key.replace('_', ' '):<24} {value:.2f}" if isinstance(value, float)
              else f"{key.replace('_', ' '):<24} {value}")


def cmd_detokenize(args):
    from .io import save
    from .tokens import decode_tokens

    tokens = _load_npy(args.tokens)
    bpe = _load_bpe(args.bpe)
    if bpe is not None:
        tokens = bpe.decode(tokens)
    try:
        psc = decode_tokens(tokens, n_categories=args.categories)
    except ValueError as exc:
        raise CLIError(f"{args.tokens}: {exc}") from None
    if args.output.endswith(".psc.jsonl") or args.output.endswith(".psc"):
        psc.save(args.output)
        print(f"{args.tokens}: {len(psc.splits)} splits -> {args.output}")
        return
    if args.vertices is None and args.ratio is None:
        args.ratio = 1.0
    sc = psc.lod(n_vertices=args.vertices, ratio=args.ratio)
    save(args.output, sc)
    print(f"{args.tokens}: {sc.n_vertices} vertices, {sc.n_edges} edges, "
          f"{sc.n_triangles} triangles -> {args.output}")


def _bpe_inputs(paths, args):
    """Segmented base sequences of meshes, PSCs and token files (folders walked)."""
    from .io import MESH_SUFFIXES
    from .tokens import encode_psc, segments_of, split_segments

    files = []
    for path in map(Path, paths):
        if path.is_dir():
            files += sorted(p for p in path.rglob("*") if p.is_file() and (
                p.suffix.lower() in MESH_SUFFIXES + (".npy", ".psc") or p.name.endswith(".psc.jsonl")))
        elif path.exists():
            files.append(path)
        else:
            raise CLIError(f"{path}: no such file or folder")
    if not files:
        raise CLIError("no mesh, PSC or token files among the inputs")
    for path in files:
        if path.suffix == ".npy":
            tokens = _load_npy(path)
            yield split_segments(tokens, segments_of(tokens))
        else:
            tokens, segments = encode_psc(_psc_of(path, args))
            yield split_segments(tokens, segments)


def cmd_bpe_train(args):
    from .bpe import BPETokenizer

    sequences = list(_bpe_inputs(args.inputs, args))
    bpe = BPETokenizer.train(sequences, vocab_size=args.vocab_size, cross_splits=args.cross_splits)
    bpe.save(args.output)
    base = sum(len(seg) for seq in sequences for seg in seq)
    merged = sum(len(ids) for ids in bpe.encode_segments(sequences))
    print(f"{len(sequences)} sequences, {base} base tokens -> {merged} BPE tokens "
          f"(compression {base / merged:.2f}x), vocabulary {bpe.vocab_size} -> {args.output}")


def _add_mesh_options(p):
    p.add_argument("--no-normalize", action="store_true",
                   help="keep the file's coordinates (default: fit into [-0.5, 0.5]^3)")
    p.add_argument("--merge-tolerance", type=float, default=0.0,
                   help="merge vertices closer than this (default 0: exact duplicates only)")


def _add_gslim_options(p):
    p.add_argument("--penalties", type=float, nargs=3, default=(0.0, 1.0, 1.0),
                   metavar=("V", "E", "F"), help="vertex, edge, face penalties (default 0 1 1)")
    p.add_argument("--tie-break", choices=("small-star", "short-edge", "none"),
                   default="small-star",
                   help="order of equal-cost collapses (default: smaller stars, then shorter)")
    p.add_argument("--cost-bins", type=int, default=8, metavar="K",
                   help="costs within one 2^(1/K) bin count as equal (default 8; 0: exact, "
                        "libpsc's order with --tie-break none)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")


def _add_target(p):
    g = p.add_mutually_exclusive_group()
    g.add_argument("--vertices", type=int, help="vertex count of the output")
    g.add_argument("--ratio", type=float, help="fraction of the splits (lod) or vertices (simplify)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="armesh", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("encode", help="mesh -> progressive simplicial complex (.psc.jsonl)")
    p.add_argument("mesh")
    p.add_argument("-o", "--output", required=True)
    _add_mesh_options(p)
    _add_gslim_options(p)
    p.set_defaults(func=cmd_encode)

    p = sub.add_parser("lod", help="PSC -> mesh at a level of detail")
    p.add_argument("psc")
    p.add_argument("-o", "--output", required=True)
    _add_target(p)
    p.set_defaults(func=cmd_lod)

    p = sub.add_parser("simplify", help="mesh -> GSlim-simplified mesh")
    p.add_argument("mesh")
    p.add_argument("-o", "--output", required=True)
    _add_target(p)
    _add_mesh_options(p)
    _add_gslim_options(p)
    p.set_defaults(func=cmd_simplify)

    p = sub.add_parser("info", help="statistics of a mesh or PSC file")
    p.add_argument("path")
    p.add_argument("--json", action="store_true")
    _add_mesh_options(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("tokenize", help="mesh or PSC -> base (or BPE) tokens")
    p.add_argument("input", metavar="MESH_OR_PSC")
    p.add_argument("--bpe", metavar="TOKENIZER.json")
    p.add_argument("-o", "--output", metavar="OUT.npy")
    p.add_argument("--category", type=int, help="category index (a token after BOS)")
    _add_mesh_options(p)
    _add_gslim_options(p)
    p.set_defaults(func=cmd_tokenize)

    p = sub.add_parser("detokenize", help="tokens (.npy) -> mesh at a level of detail, or PSC")
    p.add_argument("tokens", metavar="TOKENS.npy")
    p.add_argument("--bpe", metavar="TOKENIZER.json")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--categories", type=int, default=0,
                   help="number of category tokens the sequence was made with")
    _add_target(p)
    p.set_defaults(func=cmd_detokenize)

    p = sub.add_parser("bpe", help="byte-pair encoding over base tokens")
    bpe_sub = p.add_subparsers(dest="bpe_command", required=True)
    p = bpe_sub.add_parser("train", help="train a BPE tokenizer")
    p.add_argument("inputs", nargs="+", metavar="INPUTS",
                   help="meshes, PSC files, .npy base-token files, or folders of them")
    p.add_argument("-o", "--output", required=True, metavar="TOKENIZER.json")
    p.add_argument("--vocab-size", type=int, default=16384)
    p.add_argument("--cross-splits", action="store_true",
                   help="let merges cross vertex-split boundaries (default: never)")
    _add_mesh_options(p)
    _add_gslim_options(p)
    p.set_defaults(func=cmd_bpe_train)

    p = sub.add_parser("demo", help="encode the built-in chair and write its LOD series")
    p.add_argument("-o", "--output", default="demo_out")
    _add_gslim_options(p)
    p.set_defaults(func=cmd_demo)

    from . import cli_apps, cli_model

    cli_model.add_parsers(sub)
    cli_apps.add_parsers(sub)
    return parser


def main(argv=None) -> int:
    from .io import MeshError
    from .psc import PSCError

    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except (CLIError, MeshError, PSCError, ValueError, OSError) as exc:
        print(f"armesh {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("armesh: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
