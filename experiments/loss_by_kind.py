"""Where a PSC model's loss goes: teacher-forced NLL per token kind, on train and val
sequences of its cache and on the model's own samples.

    python experiments/loss_by_kind.py CKPT --samples RUN/samples [-n 128] [-o OUT.md]
        [--by-category]

Each BPE id is charged to the kind of its first base token (tokens.layout): vsid bytes,
fp16 high / low bytes (x, y, z high bytes come first in an offset), vertex / triangle /
edge labels, midpoint flag, EOS; the root's bytes count as offsets. Also the mean NLL
per token and per vertex of whole sequences: a model that rates its own samples far
likelier than real shapes samples from a mode it made up; one that rates real shapes
likelier than its samples is under-sampled (temperature / top-p matter).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from armesh.data.datamodule import TokenShards
from armesh.data.sources import first_per_category
from armesh.generate.rank import closed_by_sampler, token_nll
from armesh.model.checkpoint import load_checkpoint
from armesh.tokens.layout import BOS, CATEGORY0, ELABEL0, EOS, FLABEL0, FP16_0, MID0, VLABEL0

KINDS = ("vsid", "offset_high", "offset_low", "vertex_label", "triangle_label", "edge_label",
         "midpoint", "eos")


def base_kinds(base) -> list[str]:
    """The kind of every base token of a sequence (BOS and category tokens: None)."""
    out, run = [], 0
    for token in base:
        if token in (BOS,) or token >= CATEGORY0:
            out.append(None)
            continue
        if FP16_0 <= token < VLABEL0:
            out.append("offset_high" if run % 6 < 3 else "offset_low")
            run += 1
            continue
        run = 0
        if token < FP16_0:
            out.append("vsid")
        elif token < FLABEL0:
            out.append("vertex_label")
        elif token < ELABEL0:
            out.append("triangle_label")
        elif token < MID0:
            out.append("edge_label")
        elif token < BOS:
            out.append("midpoint")
        else:
            out.append("eos" if token == EOS else None)
    return out


def id_kinds(ids, tokenizer) -> tuple[list, int]:
    """(the kind charged to each model id: that of its first base token, the number of
    vertices the sequence describes)."""
    runs = [tokenizer.expansions[t] if t < tokenizer.n_bpe else
            ((EOS,) if t == tokenizer.eos_id else (BOS,)) for t in ids]
    kinds = base_kinds([b for run in runs for b in run])
    starts = np.cumsum([0] + [len(run) for run in runs])[:-1]
    return [kinds[s] for s in starts], 1 + sum(k == "vsid" for k in kinds) // 2


def wrong_category(ids, tokenizer, n_categories):
    """The sequence with its category token moved to the next category."""
    ids = [int(t) for t in ids]
    first = tokenizer.category_id(0)
    if len(ids) > 1 and first <= ids[1] < first + n_categories:
        ids[1] = first + (ids[1] - first + 1) % n_categories
    return ids


def sequence_stats(model, tokenizer, ids) -> tuple:
    """(NLL of each predicted id, the kind charged to it, the sequence's vertices)."""
    ids = [int(t) for t in ids]
    kinds, n_vertices = id_kinds(ids, tokenizer)
    return token_nll(model, ids, tokenizer), kinds[1:], n_vertices


def combine(stats) -> dict:
    """The summary of some sequences' `sequence_stats`."""
    totals = {k: [0.0, 0] for k in KINDS}
    per_token, per_vertex, ids_per_vertex = [], [], []
    for nll, kinds, n_vertices in stats:
        for value, kind in zip(nll, kinds):
            if kind in totals:
                totals[kind][0] += float(value)
                totals[kind][1] += 1
        per_token.append(float(nll.mean()))
        per_vertex.append(float(nll.sum()) / max(n_vertices, 1))
        ids_per_vertex.append(len(nll) / max(n_vertices, 1))
    return {"n": len(per_token), "nll_per_token": float(np.mean(per_token)),
            "nll_per_vertex": float(np.mean(per_vertex)),
            "ids_per_vertex": float(np.mean(ids_per_vertex)),
            "by_kind": {k: {"nll": s / n if n else None, "share_of_loss": s, "tokens": n}
                        for k, (s, n) in totals.items()}}


def summarize(model, tokenizer, sequences) -> dict:
    return combine([sequence_stats(model, tokenizer, ids) for ids in sequences])


def summaries(model, tokenizer, name: str, sequences, categories, by_category: bool) -> dict:
    """{name: pooled summary} and, `by_category`, {"name, CATEGORY": its summary}; each
    sequence is scored once."""
    stats = [sequence_stats(model, tokenizer, ids) for ids in sequences]
    out = {name: combine(stats)}
    if by_category:
        for category in dict.fromkeys(categories):
            out[f"{name}, {category}"] = combine(
                [s for s, c in zip(stats, categories) if c == category])
    return out


def per_category(cache_dir, split: str, n: int, n_categories: int) -> dict:
    """Category -> its share of n sequences of a split (an equal share each: shards are
    written category by category, so the split's head would be its first category only)."""
    records = TokenShards(cache_dir, split, shuffle=False).samples(with_info=True)
    groups = first_per_category(records, max(1, n // max(n_categories, 1)),
                                lambda record: record[1]["category"])
    return {category: [ids for ids, _ in group] for category, group in groups.items()}


def drawn_ids(record: dict, eos_id: int) -> list:
    """A sample's ids as the model drew them: the sampler closes a sequence cut at its
    token or vertex budget with an EOS the model did not choose, which is dropped."""
    ids = [int(t) for t in record["ids"]]
    if closed_by_sampler(record.get("sampling", {}).get("stop")) and ids and ids[-1] == eos_id:
        ids = ids[:-1]
    return ids


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--samples", type=Path, help="a folder of sample_*.ids.json")
    parser.add_argument("-n", type=int, default=128,
                        help="sequences per split, spread evenly over the categories")
    parser.add_argument("-o", "--output", type=Path)
    parser.add_argument("--by-category", action="store_true",
                        help="also a row per category of each set of sequences")
    args = parser.parse_args(argv)
    model, tokenizer, info = load_checkpoint(args.checkpoint)
    if not info.is_psc:
        raise SystemExit("loss_by_kind reads PSC models only")
    result = {}
    for split in ("train", "val"):
        groups = per_category(info.cache_dir, split, args.n, info.n_categories)
        seqs = [ids for group in groups.values() for ids in group]
        categories = [c for c, group in groups.items() for _ in group]
        result.update(summaries(model, tokenizer, split, seqs, categories, args.by_category))
        if split == "val" and info.n_categories > 1:  # does the category token matter?
            result["val, wrong category"] = summarize(
                model, tokenizer, [wrong_category(ids, tokenizer, info.n_categories)
                                   for ids in seqs])
    if args.samples:
        records = [json.loads(p.read_text())
                   for p in sorted(args.samples.glob("sample_*.ids.json"))[:args.n]]
        seqs = [drawn_ids(record, tokenizer.eos_id) for record in records]
        categories = [record.get("sampling", {}).get("category") for record in records]
        result.update(summaries(model, tokenizer, "own samples", seqs, categories,
                                args.by_category))
    lines = ["| sequences | n | NLL/token | NLL/vertex | ids/vertex | " + " | ".join(KINDS) + " |",
             "|" + "---|" * (5 + len(KINDS))]
    for name, r in result.items():
        cells = []
        for k in KINDS:
            entry = r["by_kind"][k]
            total = sum(e["share_of_loss"] for e in r["by_kind"].values()) or 1
            cells.append("-" if entry["nll"] is None else
                         f"{entry['nll']:.2f} ({100 * entry['share_of_loss'] / total:.0f}%)")
        lines.append(f"| {name} | {r['n']} | {r['nll_per_token']:.3f} | "
                     f"{r['nll_per_vertex']:.1f} | {r['ids_per_vertex']:.2f} | "
                     + " | ".join(cells) + " |")
    text = "\n".join(lines)
    print(text)
    if args.output:
        args.output.write_text(text + "\n\nNLL per kind in nats per model id (share of the "
                               "total loss).\n")
        args.output.with_suffix(".json").write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
