"""Token commands: tokenize, detokenize, bpe train."""

from __future__ import annotations

from pathlib import Path

from armesh.cli.common import (CLIError, add_gslim_options, add_mesh_options, add_target,
                               count_or_zero, level_of_detail, psc_of)


def save_npy(path, array) -> None:
    import numpy as np

    from armesh.geometry.io import atomic_write

    with atomic_write(path, "wb") as f:
        np.save(f, array)


def load_npy(path):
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


def load_bpe(path):
    from armesh.tokens.bpe import BPETokenizer

    return BPETokenizer.load(path) if path else None


def cmd_tokenize(args):
    from armesh.tokens.layout import TokenError, encode_psc

    if args.category is not None and args.category < 0:  # before the input is encoded
        raise CLIError(f"--category must be >= 0 (a category index), got {args.category}")
    bpe = load_bpe(args.bpe)
    psc = psc_of(args.input, args)
    try:
        tokens, segments = encode_psc(psc, category=args.category)
    except TokenError as exc:  # e.g. an offset beyond fp16 in a --no-normalize file
        raise CLIError(f"{args.input}: {exc}") from None
    counts = {"splits": len(psc.splits), "vertices": psc.n_vertices,
              "base_tokens": len(tokens), "base_tokens_per_vertex": len(tokens) / psc.n_vertices}
    out = tokens
    if bpe is not None:
        out = bpe.encode(tokens, segments)
        counts.update(bpe_tokens=len(out), bpe_tokens_per_vertex=len(out) / psc.n_vertices,
                      compression=len(tokens) / len(out))
    if args.output:
        save_npy(args.output, out.astype("int32"))
    for key, value in counts.items():
        print(f"{key.replace('_', ' '):<24} {value:.2f}" if isinstance(value, float)
              else f"{key.replace('_', ' '):<24} {value}")


def cmd_detokenize(args):
    from armesh.geometry.io import save
    from armesh.geometry.psc import is_psc_path
    from armesh.tokens.decode import decode_tokens

    tokens = load_npy(args.tokens)
    bpe = load_bpe(args.bpe)
    if bpe is not None:
        tokens = bpe.decode(tokens)
    try:
        psc = decode_tokens(tokens, n_categories=args.categories)
    except ValueError as exc:
        raise CLIError(f"{args.tokens}: {exc}") from None
    if is_psc_path(args.output):
        psc.save(args.output)
        print(f"{args.tokens}: {len(psc.splits)} splits -> {args.output}")
        return
    if args.vertices is None and args.ratio is None:
        args.ratio = 1.0
    sc = level_of_detail(psc, args)
    save(args.output, sc)
    print(f"{args.tokens}: {sc.n_vertices} vertices, {sc.n_edges} edges, "
          f"{sc.n_triangles} triangles -> {args.output}")


def bpe_inputs(paths, args):
    """Segmented base sequences of meshes, PSCs and token files (folders walked)."""
    from armesh.geometry.io import MESH_SUFFIXES
    from armesh.geometry.psc import is_psc_path
    from armesh.tokens.decode import segments_of
    from armesh.tokens.layout import encode_psc, split_segments

    files = []
    for path in map(Path, paths):
        if path.is_dir():
            files += sorted(p for p in path.rglob("*") if p.is_file() and (
                p.suffix.lower() in MESH_SUFFIXES + (".npy",) or is_psc_path(p)))
        elif path.exists():
            files.append(path)
        else:
            raise CLIError(f"{path}: no such file or folder")
    if not files:
        raise CLIError("no mesh, PSC or token files among the inputs")
    for path in files:
        if path.suffix.lower() == ".npy":
            tokens = load_npy(path)
            try:
                segments = segments_of(tokens)
            except ValueError as exc:  # a corrupt token stream: which file holds it
                raise CLIError(f"{path}: {exc}") from None
            yield split_segments(tokens, segments)
        else:
            tokens, segments = encode_psc(psc_of(path, args))
            yield split_segments(tokens, segments)


def cmd_bpe_train(args):
    from armesh.tokens.bpe import BPETokenizer

    sequences = list(bpe_inputs(args.inputs, args))
    bpe = BPETokenizer.train(sequences, vocab_size=args.vocab_size, cross_splits=args.cross_splits)
    bpe.save(args.output)
    base = sum(len(seg) for seq in sequences for seg in seq)
    merged = sum(len(ids) for ids in bpe.encode_segments(sequences))
    print(f"{len(sequences)} sequences, {base} base tokens -> {merged} BPE tokens "
          f"(compression {base / merged:.2f}x), vocabulary {bpe.vocab_size} -> {args.output}")


def add_parsers(sub) -> None:
    p = sub.add_parser("tokenize", help="mesh or PSC -> base (or BPE) tokens")
    p.add_argument("input", metavar="MESH_OR_PSC")
    p.add_argument("--bpe", metavar="TOKENIZER.json")
    p.add_argument("-o", "--output", metavar="OUT.npy")
    p.add_argument("--category", type=int, help="category index (a token after BOS)")
    add_mesh_options(p)
    add_gslim_options(p)
    p.set_defaults(func=cmd_tokenize)

    p = sub.add_parser("detokenize", help="tokens (.npy) -> mesh at a level of detail, or PSC")
    p.add_argument("tokens", metavar="TOKENS.npy")
    p.add_argument("--bpe", metavar="TOKENIZER.json")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--categories", type=count_or_zero, default=0,
                   help="number of category tokens the sequence was made with")
    add_target(p)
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
    add_mesh_options(p)
    add_gslim_options(p)
    p.set_defaults(func=cmd_bpe_train)
