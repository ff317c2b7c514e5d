"""The model commands of `armesh`: preprocess, generate and evaluate.

Kept apart from `armesh.cli` (the geometry and token commands) so each file stays short;
`armesh.cli.build_parser` adds these parsers and reports their errors the same way.
"""

from __future__ import annotations

from pathlib import Path

from .cli import CLIError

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
    from .sample import SampleSettings, load_checkpoint, resolve_category, sample
    from .viewer import write_index, write_viewer

    ratios = _ratios(args.ratios)
    model, tokenizer, info = load_checkpoint(args.checkpoint, device=args.device)
    category, n_categories = resolve_category(args.category, info)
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


# ------------------------------------------------------------------ parser
def add_sampling_options(p, batch_size: int, max_tokens_help: str) -> None:
    """The options `generate` and `refine` share: category, filters, budget, run."""
    p.add_argument("--category", help="category name (conditional models)")
    p.add_argument("--temperature", type=float, default=1.0)
    p.add_argument("--top-k", type=int)
    p.add_argument("--top-p", type=float)
    p.add_argument("--max-tokens", type=int, help=max_tokens_help)
    p.add_argument("--batch-size", type=int, default=batch_size)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu")
    p.add_argument("--no-render", action="store_true", help="no PNG pictures")
    p.add_argument("-q", "--quiet", action="store_true")


def add_parsers(sub) -> None:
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
    p.add_argument("--ratios", default="0.1,0.2,0.5,1.0",
                   help="levels of detail written per sample (fractions of the splits)")
    p.add_argument("--max-vertices", type=int, help="stop each shape at this vertex count")
    p.add_argument("--min-vertices", type=int, default=0, help="no EOS before this vertex count")
    p.add_argument("--stop-ratio", type=float,
                   help="stop at this fraction of --expected-vertices (early stop at a LOD)")
    p.add_argument("--expected-vertices", type=int, help="the full shapes' vertex count")
    add_sampling_options(p, batch_size=16, max_tokens_help="token budget per shape")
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
