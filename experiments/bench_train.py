"""Training throughput and peak memory on this machine: the demo model and the paper's.

    python experiments/bench_train.py [--steps 3]

Random packed batches (4 documents per row) through forward + backward + AdamW, fp32 on
the CPU (bf16 autocast on CUDA); tokens/s over the timed steps after one warm-up step;
peak memory is the process's max RSS (CPU) or torch.cuda.max_memory_allocated.
Writes experiments/results/bench_train.md.
"""

from __future__ import annotations

import argparse
import resource
import time

import torch
import torch.nn.functional as F

from _shared import ROOT, machine

CONFIGS = {"demo 4x256": dict(n_layer=4, n_head=4, n_embd=256),
           "paper 12x768": dict(n_layer=12, n_head=12, n_embd=768)}


def packed_batch(rows, context, vocab, device):
    idx = torch.randint(0, vocab, (rows, context), device=device)
    doc = (torch.arange(context, device=device) * 4 // context).repeat(rows, 1)
    return idx, doc


def measure(name, cfg, context, rows, steps, vocab, device):
    from armesh.model.network import GPT, GPTConfig, autocast_context

    model = GPT(GPTConfig(vocab_size=vocab, max_seq_len=context, **cfg)).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    idx, doc = packed_batch(rows, context, vocab, device)
    times = []
    for step in range(steps + 1):
        t0 = time.perf_counter()
        with autocast_context(device):
            logits = model(idx[:, :-1], doc_ids=doc[:, :-1])
            loss = F.cross_entropy(logits.float().flatten(0, 1), idx[:, 1:].flatten())
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    tokens = rows * (context - 1)
    rate = tokens / (sum(times[1:]) / steps)
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return dict(name=name, params=model.num_parameters(), context=context, rows=rows,
                tokens_per_s=rate, step_s=sum(times[1:]) / steps, peak_mb=peak)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--vocab", type=int, default=16384)
    args = parser.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    rows = []
    for name, cfg in CONFIGS.items():
        for context in (1024, 2048):
            rows.append(measure(name, cfg, context, 1, args.steps, args.vocab, device))
            print(rows[-1], flush=True)
    lines = ["# Training throughput (forward + backward + AdamW, packed rows of 4 documents)", "",
             f"Command: `python experiments/bench_train.py` on {machine()}, device {device}, "
             f"torch {torch.__version__}, {torch.get_num_threads()} threads, "
             f"vocabulary {args.vocab}.",
             "", "| model | parameters | context | step s | tokens/s | peak MB |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['name']} | {r['params'] / 1e6:.1f}M | {r['context']} | {r['step_s']:.2f} | "
              f"{r['tokens_per_s']:.0f} | {r['peak_mb']:.0f} |" for r in rows]
    lines += ["", "Ecosystem notes measured about 2,500 tokens/s (4x256) and 115 tokens/s (12x768) "
              "at 1k context with plain SDPA."]
    (ROOT / "experiments" / "results" / "bench_train.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
