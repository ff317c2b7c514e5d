"""Generation speed on this machine: tokens/s, seconds per shape, share of grammar work.

    python experiments/bench_generate.py [--checkpoint CKPT]

An untrained model of each size samples procedural-furniture-sized shapes (60 vertices,
EOS not allowed earlier) with the demo tokenizer's vocabulary; batch 1 and
batch 16/64, after one untimed short draw per model. "grammar share" is the sampler's
own time (Gumbel order, candidate checks against the grammar, bookkeeping) over the
whole. Writes experiments/results/bench_generate.md;
with --checkpoint (e.g. the demo's last.ckpt) the trained model and its tokenizer are
measured instead, at batch 1 and 64, into bench_generate_trained.md.
"""

from __future__ import annotations

import argparse
import time

import torch

from _shared import ROOT, machine


def warm_up(model, tokenizer, n_categories=0):
    """One untimed short draw: the first call of a process pays one-time costs (thread
    pools, kernel selection, the kind masks' first build) that no later shape does."""
    from armesh.generate.sampler import SampleSettings, sample

    sample(model, tokenizer, 1, SampleSettings(max_vertices=10, seed=1),
           category=0 if n_categories else None, n_categories=n_categories)


def run(name, model, tokenizer, batch, n_categories=0):
    from armesh.generate.sampler import SampleSettings, sample

    timing = {}
    settings = SampleSettings(max_vertices=60, min_vertices=60, max_tokens=4096,
                              batch_size=batch, seed=0)
    t0 = time.perf_counter()
    samples = sample(model, tokenizer, batch, settings, timing=timing,
                     category=0 if n_categories else None, n_categories=n_categories)
    seconds = time.perf_counter() - t0
    share = timing["grammar_s"] / (timing["grammar_s"] + timing["model_s"])
    row = (name, batch, timing["tokens"], timing["tokens"] / seconds, seconds / batch,
           share * 100, timing["grammar_s"] / timing["tokens"] * 1e6,
           sum(s.psc.n_vertices for s in samples) / batch)
    print(row, flush=True)
    return row


def write(rows, path, title, vocab):
    lines = [f"# {title}", "",
             f"Command: `python experiments/bench_generate.py` on {machine()}, torch "
             f"{torch.__version__}, {torch.get_num_threads()} threads, vocabulary {vocab}.", "",
             "| model | batch | tokens | tokens/s | s per shape | grammar share % | "
             "sampler us per token | vertices |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {n} | {b} | {t} | {r:.0f} | {s:.2f} | {g:.1f} | {u:.0f} | {v:.0f} |"
              for n, b, t, r, s, g, u, v in rows]
    lines += ["", "\"grammar share\" is the sampler's own time (kind masks, filters and draws "
              "on the device, grammar checks and bookkeeping on the host) over the whole; "
              "\"sampler us per token\" is that time per generated token (per sequence). "
              "CPU timings here vary by about 20% from run to run.", "",
              "On a GPU a batch-64 step of 12x768 takes a few ms, so the per-sequence "
              "host work decides the GPU figure; `experiments/gpu_check.py` measures it there."]
    path.write_text("\n".join(lines) + "\n")


def trained(checkpoint):
    from armesh.model.checkpoint import load_checkpoint

    model, tokenizer, info = load_checkpoint(checkpoint)
    n_categories = info.n_categories
    warm_up(model, tokenizer, n_categories)
    rows = [run("demo (trained)", model, tokenizer, b, n_categories) for b in (1, 64)]
    write(rows, ROOT / "experiments" / "results" / "bench_generate_trained.md",
          f"Generation speed (CPU, trained checkpoint {checkpoint})", tokenizer.vocab_size)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--checkpoint")
    args = parser.parse_args()
    if args.checkpoint:
        return trained(args.checkpoint)
    from armesh.tokens.bpe import BPETokenizer
    from armesh.data.procedural import generate
    from armesh.geometry.gslim import encode
    from armesh.model.network import GPT, GPTConfig
    from armesh.tokens.layout import encode_psc, split_segments

    shapes = [generate(c, s) for c in ("chair", "table", "bench", "lamp") for s in range(6)]
    tokenizer = BPETokenizer.train([split_segments(*encode_psc(encode(sc))) for sc in shapes],
                                   vocab_size=2048)
    rows = []
    for name, cfg, batches in (("demo 4x256", dict(n_layer=4, n_head=4, n_embd=256), (1, 64)),
                               ("paper 12x768", dict(n_layer=12, n_head=12, n_embd=768), (1, 16))):
        torch.manual_seed(0)
        model = GPT(GPTConfig(vocab_size=tokenizer.vocab_size, max_seq_len=4096, **cfg)).eval()
        warm_up(model, tokenizer)
        rows += [run(name, model, tokenizer, batch) for batch in batches]
    write(rows, ROOT / "experiments" / "results" / "bench_generate.md",
          "Generation speed (CPU, untrained models, constrained sampler)", tokenizer.vocab_size)

if __name__ == "__main__":
    main()
