"""The `armesh` command line. Errors print one line and exit with status 2."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


class CLIError(Exception):
    """A problem with the user's input, reported without a traceback."""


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


def cmd_preprocess(args):
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict

    from .data.preprocess import preprocess, read_meta
    from .train import CONF_DIR, build_datamodule

    try:
        index, count = (int(x) for x in args.shard.split("/"))
        if not 0 <= index < count:
            raise ValueError
    except ValueError:
        raise CLIError(f"--shard must be i/n with 0 <= i < n, got {args.shard!r}") from None
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    overrides = ([f"+experiment={args.experiment}"] if args.experiment else []) + args.overrides
    try:
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose("train", overrides=overrides)
        with open_dict(cfg):
            cfg.paths.root = str(Path.cwd())
            cfg.paths.cache = args.cache or str(Path.cwd() / "data" / "cache")
            cfg.paths.output = str(Path.cwd())
        datamodule = build_datamodule(cfg)
        shapes = datamodule.source()
        out = preprocess(shapes, cfg.paths.cache, datamodule.settings,
                         workers=args.workers or cfg.data.preprocess_workers,
                         shard=(index, count), progress=not args.quiet)
    except (HydraException, OmegaConfBaseException) as exc:
        raise CLIError(f"config: {str(exc).splitlines()[0]}") from None
    meta = read_meta(out)
    if meta.get("status") != "complete":
        print(f"{out}: work units of shard {index}/{count} done; run the remaining shards, "
              "then once more without --shard to build the BPE and token shards")
        return
    print(f"{out}: {meta['counts']['train']} train / {meta['counts']['val']} val sequences, "
          f"vocabulary {meta['vocab_size']}, longest {meta['longest_sequence']} tokens, "
          f"{meta['dropped_too_long']} dropped as longer than data.max_tokens")


def _ratios(text):
    try:
        ratios = [float(r) for r in text.split(",")]
    except ValueError:
        raise CLIError(f"--ratios must be comma-separated numbers, got {text!r}") from None
    if not all(0 <= r <= 1 for r in ratios):
        raise CLIError("--ratios must lie in [0, 1]")
    return ratios


def cmd_generate(args):
    import json as _json

    from tqdm import tqdm

    from .io import atomic_write, save
    from .sample import SampleSettings, load_checkpoint, sample
    from .viewer import write_index, write_viewer

    ratios = _ratios(args.ratios)
    model, tokenizer, info = load_checkpoint(args.checkpoint, device=args.device)
    category, n_categories = None, int(info.get("n_categories", 0))
    if args.category is not None:
        names = list(info.get("categories", []))
        if not n_categories or args.category not in names:
            raise CLIError(f"--category {args.category!r}: the model knows "
                           f"{names if n_categories else 'no categories (unconditional)'}")
        category = names.index(args.category)
    elif n_categories:
        category = 0
    settings = SampleSettings(temperature=args.temperature, top_k=args.top_k, top_p=args.top_p,
                              max_tokens=args.max_tokens, max_vertices=args.max_vertices,
                              min_vertices=args.min_vertices, seed=args.seed,
                              batch_size=args.batch_size, stop_ratio=args.stop_ratio,
                              expected_vertices=args.expected_vertices)
    with tqdm(total=args.n, desc="samples", unit="shape", disable=args.quiet) as bar:
        samples = sample(model, tokenizer, args.n, settings, category=category,
                         n_categories=n_categories, device=args.device, progress=bar)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    summary, pictures = [], []
    for i, s in enumerate(samples):
        stem = out / f"sample_{i:03d}"
        s.psc.meta["sampling"] = {"checkpoint": str(args.checkpoint), "seed": args.seed,
                                  "stop": s.stop, "category": args.category}
        s.psc.save(f"{stem}.psc.jsonl")
        for r in ratios:
            save(f"{stem}_r{round(r * 100):03d}.obj", s.psc.lod(ratio=r))
        write_viewer(s.psc, f"{stem}.html", title=f"sample {i}")
        summary.append({"sample": i, "stop": s.stop, "tokens": len(s.ids),
                        "vertices": s.psc.n_vertices, "triangles": s.psc.lod().n_triangles,
                        "viewer": f"{stem.name}.html"})
        if not args.no_render:
            from .render import lod_strip, render, save_png

            full = s.psc.lod()
            pictures.append(render(full, size=192))
            save_png(f"{stem}.png", pictures[-1])
            save_png(f"{stem}_lods.png", lod_strip([s.psc.lod(ratio=r) for r in ratios], size=160))
    if pictures:
        from .render import contact_sheet, save_png

        save_png(out / "contact_sheet.png",
                 contact_sheet(pictures, columns=min(8, len(pictures)),
                               labels=[f"{d['sample']}: {d['vertices']} v" for d in summary]))
    with atomic_write(out / "samples.json", "w") as f:
        _json.dump(summary, f, indent=1)
    write_index(out / "index.html", [(f"sample {d['sample']}: {d['vertices']} vertices",
                                      d["viewer"]) for d in summary], "armesh samples")
    print(f"{len(samples)} samples -> {out} (stops: "
          + ", ".join(f"{k} {sum(d['stop'] == k for d in summary)}"
                      for k in ("eos", "vertices", "budget")) + ")")


def _reference_complexes(path):
    """Reference shapes: a folder of meshes / PSC files, or a token cache (val split)."""
    from .io import MESH_SUFFIXES, load
    from .psc import PSC

    path = Path(path)
    if not path.exists():
        raise CLIError(f"{path}: no such file or folder")
    if (path / "meta.json").exists():  # a preprocessing cache: decode its val sequences
        from .data.datamodule import decoded_shapes

        return decoded_shapes(path, "val")
    files = sorted(p for p in path.rglob("*") if p.suffix.lower() in MESH_SUFFIXES
                   or p.name.endswith(".psc.jsonl"))
    if not files:
        raise CLIError(f"{path}: no meshes or PSC files")
    return [PSC.load(f).lod() if f.name.endswith(".psc.jsonl") else load(f)[0] for f in files]


def _relative(path: Path, start: Path) -> str:
    import os

    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def _viewer_for(psc_file: Path, psc, out: Path) -> Path:
    """The sample's viewer page beside it (from generate), else one written to `out`."""
    from .viewer import write_viewer

    name = psc_file.name.removesuffix(".psc.jsonl") + ".html"
    if (psc_file.parent / name).exists():
        return psc_file.parent / name
    out.mkdir(parents=True, exist_ok=True)
    write_viewer(psc, out / name, title=name.removesuffix(".html"))
    return out / name


def cmd_evaluate(args):
    import json as _json

    import numpy as np

    from .io import atomic_write
    from .metrics import InceptionFeatures, fid_kid, mmd_cov_1nna, sample_point_clouds
    from .psc import PSC

    ratios = _ratios(args.ratios)
    files = sorted(Path(args.samples).glob("*.psc.jsonl"))
    if not files:
        raise CLIError(f"{args.samples}: no .psc.jsonl samples (run armesh generate first)")
    pscs = [PSC.load(f) for f in files]
    references = _reference_complexes(args.reference)
    ref_clouds = sample_point_clouds(references, n=args.points, seed=1)
    features = InceptionFeatures() if not args.no_fid else None
    ref_images = None
    if features is not None and features.available():
        from .render import render

        ref_images = np.concatenate([render(r, size=128, views="fid") for r in references])
    rows = []
    for r in ratios:
        lods = [p.lod(ratio=r) for p in pscs]
        row = {"ratio": r, **mmd_cov_1nna(sample_point_clouds(lods, n=args.points), ref_clouds),
               "vertices": float(np.mean([c.n_vertices for c in lods])),
               "triangles": float(np.mean([c.n_triangles for c in lods])),
               "raw_tokens": float(np.mean([sum(9 + len(x.topo) for x in
                                                p.splits[:p.n_splits_for(ratio=r)])
                                            for p in pscs]))}
        if ref_images is not None:
            from .render import render

            images = np.concatenate([render(c, size=128, views="fid") for c in lods])
            row.update(fid_kid(images, ref_images, features,
                               kid_subset_size=min(len(images), len(ref_images), 1000)))
        rows.append(row)
    note = ("FID/KID skipped: " + (features.reason if features is not None else "--no-fid")
            if ref_images is None else "FID/KID on 4 fixed views at 128 px (see armesh.render)")
    lines = [f"# Evaluation of {len(pscs)} samples against {len(references)} references", "",
             note, "", "| % steps | COV % | MMD x1e3 | 1-NNA % | FID | KID x1e3 | |V| | |F| | "
             "raw tokens |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        fid = f"{row['fid']:.1f}" if "fid" in row else "-"
        kid = f"{row['kid_mean'] * 1e3:.2f}" if "kid_mean" in row else "-"
        lines.append(f"| {row['ratio'] * 100:g} | {row['cov_cd_pct']:.1f} | "
                     f"{row['mmd_cd_x1e3']:.2f} | {row['1nna_cd_pct']:.1f} | {fid} | {kid} | "
                     f"{row['vertices']:.0f} | {row['triangles']:.0f} | {row['raw_tokens']:.0f} |")
    out = Path(args.output or args.samples)
    viewers = [_relative(_viewer_for(f, psc, out), out) for f, psc in zip(files, pscs)]
    lines += ["", "Samples (level-of-detail viewers): "
              + ", ".join(f"[{f.name.removesuffix('.psc.jsonl')}]({v})"
                          for f, v in zip(files, viewers))]
    with atomic_write(out / "evaluation.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    with atomic_write(out / "evaluation.json", "w") as f:
        _json.dump({"rows": rows, "note": note, "viewers": viewers}, f, indent=1,
                   default=float)
    print("\n".join(lines))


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

    p = sub.add_parser("preprocess", help="build the token cache of a training config")
    p.add_argument("--experiment", help="an experiment config (conf/experiment/NAME.yaml)")
    p.add_argument("--shard", default="0/1", help="i/n: do only this part (job arrays)")
    p.add_argument("--workers", type=int, help="processes (default: data.preprocess_workers)")
    p.add_argument("--cache", help="cache root (default: ./data/cache)")
    p.add_argument("-q", "--quiet", action="store_true")
    p.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. data.penalties=[0,10,1]")
    p.set_defaults(func=cmd_preprocess)

    p = sub.add_parser("generate", help="sample shapes from a trained checkpoint")
    p.add_argument("checkpoint", metavar="CKPT")
    p.add_argument("-n", type=int, default=16)
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--category", help="category name (conditional models)")
    p.add_argument("--ratios", default="0.1,0.2,0.5,1.0",
                   help="levels of detail written per sample (fractions of the splits)")
    p.add_argument("--temperature", type=float, default=1.0)
    p.add_argument("--top-k", type=int)
    p.add_argument("--top-p", type=float)
    p.add_argument("--max-tokens", type=int, help="token budget per shape")
    p.add_argument("--max-vertices", type=int, help="stop each shape at this vertex count")
    p.add_argument("--min-vertices", type=int, default=0, help="no EOS before this vertex count")
    p.add_argument("--stop-ratio", type=float,
                   help="stop at this fraction of --expected-vertices (early stop at a LOD)")
    p.add_argument("--expected-vertices", type=int, help="the full shapes' vertex count")
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-render", action="store_true", help="no PNG pictures")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("evaluate", help="COV / MMD / 1-NNA (and FID / KID) of samples")
    p.add_argument("samples", metavar="SAMPLES_DIR")
    p.add_argument("--reference", required=True, metavar="DATA",
                   help="a folder of meshes or PSC files, or a token cache (its val split)")
    p.add_argument("--ratios", default="0.1,0.2,0.5,1.0")
    p.add_argument("--points", type=int, default=2048)
    p.add_argument("--no-fid", action="store_true")
    p.add_argument("-o", "--output", help="where evaluation.md/json go (default: SAMPLES_DIR)")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("demo", help="encode the built-in chair and write its LOD series")
    p.add_argument("-o", "--output", default="demo_out")
    _add_gslim_options(p)
    p.set_defaults(func=cmd_demo)

    from .cli_apps import add_parsers

    add_parsers(sub)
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
