"""Training throughput and peak memory on this machine: the demo model and the paper's.

    python experiments/bench_train.py [--steps 3] [--attention segments,sdpa_mask]

Random packed batches (4 documents per row) through forward + backward + AdamW, with each
attention backend named (the CPU's "segments", one causal SDPA call per document, against
"sdpa_mask", one call per row with a dense document mask). On the CPU in fp32, and also
under bf16 autocast where the CPU has bf16 instructions (what `bf16-mixed` trains with);
bf16 autocast on CUDA. tokens/s over the timed steps after one warm-up step; peak memory
is the process's max RSS (CPU, so it only grows down the table) or
torch.cuda.max_memory_allocated. Writes experiments/results/bench_train.md.
"""

from __future__ import annotations

import argparse
import resource
import time

import torch

from _shared import ROOT, machine, train_step
from armesh.train import cpu_has_native_bf16

CONFIGS = {"demo 4x256": dict(n_layer=4, n_head=4, n_embd=256),
           "paper 12x768": dict(n_layer=12, n_head=12, n_embd=768)}


def packed_batch(rows, context, vocab, device):
    idx = torch.randint(0, vocab, (rows, context), device=device)
    doc = (torch.arange(context, device=device) * 4 // context).repeat(rows, 1)
    return idx, doc


def precision_context(device, precision):
    from armesh.model.network import autocast_context

    if device.type == "cpu" and precision == "bf16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return autocast_context(device)


def measure(name, cfg, context, rows, steps, vocab, device, attention, precision):
    from armesh.model.network import GPT, GPTConfig

    torch.manual_seed(0)
    model = GPT(GPTConfig(vocab_size=vocab, max_seq_len=context, attention=attention,
                          **cfg)).to(device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    idx, doc = packed_batch(rows, context, vocab, device)
    times = []
    for step in range(steps + 1):
        t0 = time.perf_counter()
        train_step(model, optimizer, idx, doc, precision=precision_context(device, precision))
        if device.type == "cuda":
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    tokens = rows * (context - 1)
    rate = tokens / (sum(times[1:]) / steps)
    peak = (torch.cuda.max_memory_allocated() / 2**20 if device.type == "cuda"
            else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
    return dict(name=name, params=model.num_parameters(), context=context, rows=rows,
                attention=attention, precision=precision, tokens_per_s=rate,
                step_s=sum(times[1:]) / steps, peak_mb=peak)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--vocab", type=int, default=16384)
    parser.add_argument("--attention", default="segments,sdpa_mask",
                        help="comma-separated attention backends to time")
    args = parser.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    precisions = ["bf16"] if device.type == "cuda" else ["fp32"]
    if device.type == "cpu" and cpu_has_native_bf16():
        precisions.append("bf16")
    rows = []
    for name, cfg in CONFIGS.items():
        for context in (1024, 2048):
            for precision in precisions:
                for attention in args.attention.split(","):
                    rows.append(measure(name, cfg, context, 1, args.steps, args.vocab, device,
                                        attention, precision))
                    print(rows[-1], flush=True)
    lines = ["# Training throughput (forward + backward + AdamW, packed rows of 4 documents)", "",
             f"Command: `python experiments/bench_train.py --attention {args.attention}` on "
             f"{machine()}, device {device}, torch {torch.__version__}, "
             f"{torch.get_num_threads()} threads, vocabulary {args.vocab}.",
             "", "| model | parameters | context | precision | attention | step s | tokens/s "
             "| peak MB |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['name']} | {r['params'] / 1e6:.1f}M | {r['context']} | {r['precision']} | "
              f"{r['attention']} | {r['step_s']:.2f} | {r['tokens_per_s']:.0f} | "
              f"{r['peak_mb']:.0f} |" for r in rows]
    (ROOT / "experiments" / "results" / "bench_train.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
