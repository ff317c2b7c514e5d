"""Model commands: preprocess, generate, evaluate."""

from __future__ import annotations

from armesh.cli.common import (CLIError, add_sampling_options, check_device, count,
                               existing_file, folder_option)
from armesh.cli.common import ratios as parse_ratios


def config_error(exc, overrides) -> str:
    """Hydra's first line, and for a key the config does not have, the keys it does
    have there (Hydra's own text says only "Could not override 'data.source.root'")."""
    from omegaconf import OmegaConf
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    from armesh.train import compose

    message = f"config: {str(exc).splitlines()[0]}"
    missing = exc.__cause__
    if not isinstance(missing, (ConfigAttributeError, ConfigKeyError)) or not missing.full_key:
        return message
    parent, _, key = str(missing.full_key).rpartition(".")
    others = [o for o in overrides if not o.lstrip("+~").startswith(str(missing.full_key))]
    try:
        node = OmegaConf.select(compose(others), parent) if parent else compose(others)
    except Exception:  # the keys are a hint only; Hydra's line stands on its own
        return message
    if not OmegaConf.is_dict(node):
        return message
    return (f"{message.rstrip('.')}: {parent or 'the config'} has no setting {key!r} "
            f"(it has: {', '.join(map(str, node.keys()))})")


def cmd_preprocess(args):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from armesh.data.preprocess import read_meta
    from armesh.errors import input_error_of
    from armesh.train import build_datamodule, compose

    try:
        index, count = (int(x) for x in args.shard.split("/"))
        if not 0 <= index < count:
            raise ValueError
    except ValueError:
        raise CLIError(f"--shard must be i/n with 0 <= i < n, got {args.shard!r}") from None
    overrides = ([f"+experiment={args.experiment}"] if args.experiment else []) + args.overrides
    try:
        cfg = compose(overrides)
        if args.cache:
            cfg.paths.cache = args.cache
        out = build_datamodule(cfg).build_cache(workers=args.workers, shard=(index, count),
                                                progress=not args.quiet)
    except (HydraException, OmegaConfBaseException) as exc:
        cause = input_error_of(exc)  # a data setting, refused inside Hydra's instantiate
        raise CLIError(str(cause) if cause else config_error(exc, overrides)) from None
    meta = read_meta(out)
    if meta.get("status") != "complete":
        print(f"{out}: work units of shard {index}/{count} done; run the remaining shards, "
              "then once more without --shard to build the BPE and token shards")
        return
    print(f"{out}: {meta['counts']['train']} train / {meta['counts']['val']} val sequences, "
          f"vocabulary {meta['vocab_size']}, longest {meta['longest_sequence']} tokens, "
          f"{meta['dropped_too_long']} dropped as longer than data.max_tokens")


def sample_settings(args, info, **overrides):
    """The sampling options of `add_sampling_options` over the checkpoint's defaults."""
    from armesh.generate.sampler import SAMPLING_DEFAULTS, settings_for

    # every key a checkpoint may set has an option of the same name
    given = {key: getattr(args, key) for key in SAMPLING_DEFAULTS}
    return settings_for(info, **given, max_tokens=args.max_tokens, seed=args.seed,
                        batch_size=args.batch_size,
                        canonical=False if args.any_segmentation else None, **overrides)


def cmd_generate(args):
    existing_file(args.checkpoint, "checkpoint")
    folder_option(args.output, "-o", "the samples go to")
    check_device(args.device)
    from tqdm import tqdm

    from armesh.generate.sampler import resolve_categories, sample_categories
    from armesh.generate.writer import stop_counts, write_samples
    from armesh.model.checkpoint import load_checkpoint

    ratios = parse_ratios(args.ratios)
    model, tokenizer, info = load_checkpoint(args.checkpoint, device=args.device)
    categories, n_categories = resolve_categories(args.category, info)
    settings = sample_settings(args, info, max_vertices=args.max_vertices,
                               min_vertices=args.min_vertices, stop_ratio=args.stop_ratio,
                               expected_vertices=args.expected_vertices)
    with tqdm(total=args.n * settings.rerank, desc="samples" if settings.rerank == 1 else
              "candidates", unit="shape", disable=args.quiet) as bar:
        samples = sample_categories(model, tokenizer, args.n, settings, categories,
                                    n_categories, device=args.device, progress=bar)
    summary = write_samples(samples, args.output, ratios, category_names=info.categories,
                            pictures=not args.no_render,
                            sampling_meta={"checkpoint": str(args.checkpoint), "seed": args.seed})
    print(f"{len(samples)} samples -> {args.output} (stops: {stop_counts(summary)})")


def cmd_evaluate(args):
    from armesh.eval.report import write_report

    folder_option(args.output, "-o", "evaluation.md and .json go to")
    folder_option(args.novelty_cache, "--novelty-cache", "the held-out distances are kept in")
    lines = write_report(args.samples, args.reference, args.output,
                         ratios=parse_ratios(args.ratios), points=args.points,
                         fid=not args.no_fid, train=args.train,
                         novelty_cache=args.novelty_cache,
                         reference_per_category=args.reference_per_category)
    print("\n".join(lines))


# ------------------------------------------------------------------ parser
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
    p.add_argument("-n", type=count, default=16)
    p.add_argument("-o", "--output", required=True, metavar="DIR")
    p.add_argument("--ratios", default="0.1,0.2,0.5,1.0",
                   help="levels of detail written per sample (fractions of the splits; of the "
                   "tokens for a face-order model)")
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
                   help="a folder of meshes or PSC files, a token cache (its val split), or "
                   "procedural:SEED:N (N shapes per category, generated)")
    p.add_argument("--train", metavar="DATA",
                   help="the training shapes (as --reference; a cache's train split): adds "
                   "novelty, each sample's distance to its nearest training shape")
    p.add_argument("--reference-per-category", type=int, metavar="N",
                   help="only the first N shapes of each category of --reference (a cache's "
                   "unaugmented ones): a val set balanced like procedural:SEED:N")
    p.add_argument("--novelty-cache", metavar="DIR",
                   help="keep the held-out shapes' distances to the training shapes here, "
                   "by content: evaluating more samples against the same sets reuses them")
    p.add_argument("--ratios", default="0.1,0.2,0.5,1.0")
    p.add_argument("--points", type=count, default=2048)
    p.add_argument("--no-fid", action="store_true")
    p.add_argument("-o", "--output", help="where evaluation.md/json go (default: SAMPLES_DIR)")
    p.set_defaults(func=cmd_evaluate)
