"""One prepared CUDA check (under 5 minutes): attention backends and 12x768 training MFU.

    python experiments/gpu_check.py [--out experiments/results/gpu_check.md]

1. Every attention backend available on the card ("segments", "sdpa_mask", "flex",
   "varlen") is compared with the fp32 "reference" on a packed bf16 batch: forward
   outputs and input gradients, max abs error.
2. The paper's model (12 layers x 768, 16,384 vocabulary) trains on packed rows under
   bf16 autocast at the paper's batch (about 60 sequences of ~1k tokens per GPU: 8 rows
   of 8,192 tokens, 8 documents per row), with the "auto" backend, eager and compiled:
   tokens/s and MFU = (6 N + 12 L d T_doc) tokens/s / peak bf16 FLOP/s.
3. Constrained generation with the 12x768 model at batch 64 (200-vertex shapes): seconds
   per shape (paper: about 60 s; target <= 2 s amortized) and the sampler's CPU share.
Prints a markdown report and writes it to --out. On a machine without CUDA it says so
and exits 0 without numbers.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F

GEN_HEADER = "| model | batch | vertices | tokens | tokens/s | s per shape | sampler share |"
GEN_RULE = "|---|---|---|---|---|---|---|"
PEAK_BF16 = {"H100": 989e12, "H200": 989e12, "A100": 312e12, "L40S": 362e12, "A10": 125e12}


def peak_flops(name: str) -> float | None:
    return next((v for k, v in PEAK_BF16.items() if k in name), None)


def packed(rows, context, docs, vocab, device):
    idx = torch.randint(0, vocab, (rows, context), device=device)
    doc = (torch.arange(context, device=device) * docs // context).repeat(rows, 1)
    return idx, doc


def _sync(device):
    if device.type == "cuda":
        torch.cuda.synchronize()


def check_backends(lines, device, context=2048):
    from armesh.model.network import GPT, GPTConfig, autocast_context

    lines += ["## Attention backends vs reference (bf16 autocast, packed 2 x 2048, 4 docs)", "",
              "| backend | forward max err | grad max err | status |", "|---|---|---|---|"]
    torch.manual_seed(0)
    base = GPT(GPTConfig(vocab_size=1024, n_layer=2, n_head=8, n_embd=512, max_seq_len=4096,
                         attention="reference")).to(device)
    idx, doc = packed(2, context, 4, 1024, device)

    def run(backend):
        base.cfg.attention = backend  # the backend is resolved at every forward
        base.zero_grad(set_to_none=True)
        with autocast_context(device):
            out = base(idx, doc_ids=doc)
        out.float().pow(2).mean().backward()
        return out.detach().float(), base.transformer.wte.weight.grad.detach().float().clone()

    ref_out, ref_grad = run("reference")
    for backend in ("segments", "sdpa_mask", "flex", "varlen"):
        try:
            out, grad = run(backend)
            lines.append(f"| {backend} | {(out - ref_out).abs().max():.3e} | "
                         f"{(grad - ref_grad).abs().max():.3e} | ok |")
        except Exception as exc:  # report, do not stop: the next checks still matter
            lines.append(f"| {backend} | - | - | {type(exc).__name__}: {str(exc)[:80]} |")
    lines.append("")


def train_speed(lines, device, compile_model, steps=8, size=(12, 12, 768, 8, 8192)):
    from armesh.model.network import GPT, GPTConfig, autocast_context, maybe_compile

    n_layer, n_head, n_embd, rows, context = size
    docs = 8
    cfg = GPTConfig(vocab_size=16384, n_layer=n_layer, n_head=n_head, n_embd=n_embd,
                    max_seq_len=context, attention="auto", compile=compile_model)
    model = GPT(cfg).to(device)
    model = maybe_compile(model, cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, fused=device.type == "cuda")
    idx, doc = packed(rows, context, docs, cfg.vocab_size, device)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats()
    times = []
    for step in range(steps + 2):
        _sync(device)
        t0 = time.perf_counter()
        with autocast_context(device):
            logits = model(idx[:, :-1], doc_ids=doc[:, :-1])
            loss = F.cross_entropy(logits.float().flatten(0, 1), idx[:, 1:].flatten())
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        optimizer.zero_grad(set_to_none=True)
        _sync(device)
        times.append(time.perf_counter() - t0)
    step_s = sum(times[2:]) / steps
    tokens_per_s = rows * (context - 1) / step_s
    n_params = sum(p.numel() for p in model.parameters())
    doc_len = context / docs
    flops_per_token = 6 * n_params + 12 * cfg.n_layer * cfg.n_embd * doc_len
    cuda = device.type == "cuda"
    peak = peak_flops(torch.cuda.get_device_name()) if cuda else None
    mfu = tokens_per_s * flops_per_token / peak if peak else float("nan")
    memory = torch.cuda.max_memory_allocated() / 2**30 if cuda else float("nan")
    lines.append(f"| {'compiled' if compile_model else 'eager'} | {step_s:.3f} | "
                 f"{tokens_per_s:,.0f} | {mfu * 100:.1f}% | {memory:.1f} |")


def generation_speed(lines, device, batch=64, n_vertices=200, size=(12, 12, 768)):
    """Seconds per shape for constrained sampling of `batch` shapes of `n_vertices`."""
    from armesh.tokens.bpe import BPETokenizer
    from armesh.data.procedural import generate
    from armesh.geometry.gslim import encode
    from armesh.model.network import GPT, GPTConfig, autocast_context
    from armesh.generate.sampler import SampleSettings, sample
    from armesh.tokens.layout import encode_psc, split_segments

    shapes = [generate(c, k) for c in ("chair", "table", "bench", "lamp") for k in range(6)]
    tokenizer = BPETokenizer.train([split_segments(*encode_psc(encode(sc))) for sc in shapes],
                                   vocab_size=16384)
    n_layer, n_head, n_embd = size
    model = GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=n_layer, n_head=n_head,
                          n_embd=n_embd, max_seq_len=8192)).to(device).eval()
    settings = SampleSettings(max_vertices=n_vertices, min_vertices=n_vertices,
                              max_tokens=8192, batch_size=batch)
    timing = {}
    t0 = time.perf_counter()
    with autocast_context(device):
        samples = sample(model, tokenizer, batch, settings, device=device, timing=timing)
    seconds = time.perf_counter() - t0
    share = timing["grammar_s"] / max(1e-9, timing["grammar_s"] + timing["model_s"])
    lines.append(f"| {n_layer}x{n_embd} | {batch} | {n_vertices} | {timing['tokens']} | "
                 f"{timing['tokens'] / seconds:,.0f} | {seconds / batch:.3f} | "
                 f"{share * 100:.1f}% |")
    assert all(s.psc.n_vertices == n_vertices for s in samples if s.stop == "vertices")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", default="experiments/results/gpu_check.md")
    parser.add_argument("--dry-run", action="store_true",
                        help="run every step on the CPU at toy sizes (checks the script itself)")
    args = parser.parse_args()
    if args.dry_run:
        lines = ["# gpu_check dry run on the CPU (toy sizes)", ""]
        check_backends(lines, torch.device("cpu"), context=256)
        lines += ["| mode | step s | tokens/s | MFU | peak GiB |", "|---|---|---|---|---|"]
        train_speed(lines, torch.device("cpu"), False, steps=1, size=(2, 2, 64, 1, 512))
        lines += ["", GEN_HEADER, GEN_RULE]
        generation_speed(lines, torch.device("cpu"), batch=2, n_vertices=10, size=(2, 2, 64))
        print("\n".join(lines))
        return 0
    if not torch.cuda.is_available():
        print("gpu_check: no CUDA device here; nothing measured")
        return 0
    device = torch.device("cuda")
    name = torch.cuda.get_device_name()
    lines = [f"# GPU check on {name}", "",
             f"torch {torch.__version__}, CUDA {torch.version.cuda}; command "
             f"`python experiments/gpu_check.py`.", ""]
    t0 = time.time()
    check_backends(lines, device)
    lines += ["## 12x768 training, bf16, packed 8 x 8192 (8 docs per row)", "",
              "| mode | step s | tokens/s | MFU | peak GiB |", "|---|---|---|---|---|"]
    for compile_model in (False, True):
        try:
            train_speed(lines, device, compile_model)
        except Exception as exc:
            lines.append(f"| {'compiled' if compile_model else 'eager'} | failed: "
                         f"{type(exc).__name__}: {str(exc)[:100]} | | | |")
    lines += ["", "## Constrained generation (untrained weights, EOS held back to the vertex "
              "count)", "", GEN_HEADER, GEN_RULE]
    try:
        generation_speed(lines, device)
    except Exception as exc:
        lines.append(f"| failed: {type(exc).__name__}: {str(exc)[:100]} | | | | | | |")
    lines += ["", f"Total {time.time() - t0:.0f} s. MFU counts 6N + 12 L d T_doc FLOPs per token "
              f"against {peak_flops(name) or 'unknown'} peak bf16 FLOP/s."]
    report = "\n".join(lines) + "\n"
    print(report)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
