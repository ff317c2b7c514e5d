"""Reference "samples" for judging a generative run, written like `armesh generate`'s
output so that `armesh evaluate` measures them the same way:

    python experiments/reference_samples.py training CACHE -n 16 -o DIR     # all copies
    python experiments/reference_samples.py untrained CKPT -n 64 -o DIR     # no learning
    python experiments/reference_samples.py generator CACHE --shapes procedural:200000:16 -o DIR
    python experiments/reference_samples.py generator CACHE --augment-scale 0.75 1.25 -o DIR

`training`: the first N original (unaugmented) training shapes per category of a token
cache, decoded from their tokens: what a model that only copies would give (copies
near 100%). `untrained`: the checkpoint's model with freshly initialized weights
(seed 0), sampled with the checkpoint's own settings, category blocks as at the end of
training: what no learning gives. `generator`: new shapes of the data's own generator
(`--shapes`: pick seeds in neither train, val nor the held-out set), encoded with the
cache's GSlim penalties and tokenizer and decoded back, so they carry the model's fp16
rounding: what a model that had learned the data distribution exactly would give, the
best that COV / 1-NNA / "near" can read for a draw of that size. With `--augment-scale LO
HI`, each new shape is first made an augmented copy as the cache makes them (per-axis
scale in [LO, HI], back to the unit cube, the small shift; numpy seed 0): what a model
that had learned only the augmented copies would give.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch

from armesh.data.datamodule import TokenShards, cache_tokenizer
from armesh.data.preprocess import (ORIGINAL_SUFFIX, PreprocessSettings, augment,
                                    check_augment_scale, read_meta, shape_encoder)
from armesh.data.sources import DataError
from armesh.eval.shapesets import load_shapes
from armesh.generate.sampler import resolve_categories, sample_categories, settings_for
from armesh.generate.samples import Sample
from armesh.generate.writer import write_samples
from armesh.model.checkpoint import load_checkpoint
from armesh.model.network import GPT, GPTConfig
from armesh.tokens.decode import decode_tokens


def psc_cache(cache: Path):
    """(metadata, tokenizer) of a finished cache of PSC tokens, the only kind these
    references decode. A face-order cache stops here; an unfinished or corrupt one stops
    in `cache_tokenizer`, which checks every shard (one line each, by `run_script`)."""
    meta = read_meta(cache)
    if meta.get("tokenizer", "psc") != "psc":
        raise SystemExit(f"{cache}: a {meta['tokenizer']} cache; reference samples are "
                         "decoded as PSC splits, so they need a psc cache")
    return meta, cache_tokenizer(cache)


def training_samples(cache: Path, per_category: int):
    meta, tokenizer = psc_cache(cache)
    categories = meta["settings"]["categories"]
    taken = {c: [] for c in categories}
    for ids, info in TokenShards(cache, "train", shuffle=False).samples(with_info=True):
        bucket = taken[info["category"]]
        if info["name"].endswith(ORIGINAL_SUFFIX) and len(bucket) < per_category:
            psc = decode_tokens(tokenizer.decode(ids), meta["n_categories"])
            bucket.append(Sample(list(ids), psc, "training shape",
                                 categories.index(info["category"]), tokenizer=tokenizer))
    return [s for c in categories for s in taken[c]], categories


def generator_samples(cache: Path, spec: str, augment_scale=None):
    meta, tokenizer = psc_cache(cache)
    settings = PreprocessSettings(**meta["settings"])
    encode_shape = shape_encoder(settings)  # as the cache's own shapes were encoded
    shapes = [shape for shape in load_shapes(spec) if shape.category in settings.categories]
    if not shapes:
        raise SystemExit(f"{spec}: no shape of the cache's categories "
                         f"({', '.join(settings.categories)})")
    rng = np.random.default_rng(0)
    samples = []
    for shape in shapes:
        category = settings.categories.index(shape.category)
        complex_ = shape.complex
        if augment_scale is not None:
            complex_ = augment(complex_, rng, augment_scale)
        ids = tokenizer.encode(*encode_shape(complex_, category if settings.conditional else None))
        psc = decode_tokens(tokenizer.decode(ids), meta["n_categories"])
        samples.append(Sample(list(ids), psc, "generator shape", category, tokenizer=tokenizer))
    return samples, settings.categories


def untrained_samples(checkpoint: Path, n: int):
    trained, tokenizer, info = load_checkpoint(checkpoint)
    torch.manual_seed(0)
    model = GPT(GPTConfig.from_dict(info.model)).eval()
    categories, n_categories = resolve_categories(None, info)
    settings = settings_for(info, seed=0, batch_size=n, max_tokens=trained.cfg.max_seq_len)
    return sample_categories(model, tokenizer, n, settings, categories, n_categories), \
        info.categories


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("kind", choices=["training", "untrained", "generator"])
    parser.add_argument("source", type=Path,
                        help="a token cache (training, generator) or a checkpoint (untrained)")
    parser.add_argument("--shapes", default="procedural:200000:16",
                        help="generator: the new shapes (what --reference takes)")
    parser.add_argument("--augment-scale", type=float, nargs=2, metavar=("LO", "HI"),
                        help="generator: make each new shape an augmented copy first")
    parser.add_argument("-n", type=int, default=16, help="per category (training) or in all")
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.augment_scale:
        try:
            check_augment_scale(args.augment_scale, "--augment-scale")
        except DataError as exc:
            parser.error(str(exc))
    if args.kind == "training":
        samples, names = training_samples(args.source, args.n)
    elif args.kind == "generator":
        samples, names = generator_samples(args.source, args.shapes, args.augment_scale)
    else:
        samples, names = untrained_samples(args.source, args.n)
    meta = {"reference": args.kind, "source": str(args.source)}
    if args.kind == "generator":
        meta["shapes"] = args.shapes
        if args.augment_scale:
            meta["augment_scale"] = args.augment_scale
    summary = write_samples(samples, args.output, (0.1, 0.2, 0.5, 1.0), category_names=names,
                            sampling_meta=meta)
    print(f"{len(summary)} {args.kind} reference samples -> {args.output}")


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
