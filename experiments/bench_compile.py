"""Is a CPU training step of procedural_generalize's model bound by its matmuls?

    python experiments/bench_compile.py [--steps 12]

The committed model (4 x 256, 2,048 BPE ids, grammar-state input, 2,048-token packed
rows) trained eagerly and under `torch.compile(dynamic=True)` (the config's `compile:
true`), and two smaller models eagerly, for the size / step-time trade at a fixed wall
time. Every step gets a new row whose four document boundaries move, as real packed
batches do, so the compiled model meets changing shapes. Reports seconds per step over
the timed steps (after the warm-up, whose time is reported apart) and the model's matmul
rate, 6 x (matmul parameters) x tokens per second (attention's own FLOPs not counted).
Writes experiments/results/bench_compile.md.
"""

from __future__ import annotations

import argparse
import time

import torch

from _shared import ROOT, machine, train_step

CONTEXT, VOCAB, WARMUP = 2048, 2048, 4
MODELS = {"4 x 256 (committed)": (4, 256), "4 x 192": (4, 192), "3 x 256": (3, 256)}


def packed_row(generator):
    """(idx, doc_ids, state), each (1, CONTEXT): four documents, boundaries drawn anew."""
    from armesh.tokens.state import STATE_SIZES

    cuts = torch.randint(200, CONTEXT - 200, (3,), generator=generator)
    doc = (torch.arange(CONTEXT)[:, None] >= cuts[None, :]).sum(dim=1)[None]
    idx = torch.randint(0, VOCAB, (1, CONTEXT), generator=generator)
    state = torch.stack([torch.randint(0, size, (1, CONTEXT), generator=generator)
                         for size in STATE_SIZES], dim=-1)
    return idx, doc, state


def measure(name, n_layer, n_embd, compiled, steps):
    from armesh.model.network import GPT, GPTConfig

    torch.manual_seed(0)
    model = GPT(GPTConfig(vocab_size=VOCAB, max_seq_len=CONTEXT, n_layer=n_layer, n_head=4,
                          n_embd=n_embd, grammar_state=True))
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)
    forward = torch.compile(model, dynamic=True) if compiled else model
    generator = torch.Generator().manual_seed(1)
    times = []
    for _ in range(WARMUP + steps):
        idx, doc, state = packed_row(generator)
        t0 = time.perf_counter()
        train_step(forward, optimizer, idx, doc, state)
        times.append(time.perf_counter() - t0)
    step_s = sum(times[WARMUP:]) / steps
    matmul_params = n_layer * 12 * n_embd ** 2 + n_embd * VOCAB  # blocks + output head
    return dict(name=name, compiled=compiled, params=model.num_parameters(), step_s=step_s,
                warmup_s=sum(times[:WARMUP]),
                gflops=6 * matmul_params * (CONTEXT - 1) / step_s / 1e9)


def plain_matmul_gflops(n_embd=256, repeats=50):
    """fp32 GFLOP/s of one (CONTEXT, C) x (C, 4C) matmul, the MLP's shape: what the host's
    BLAS gives the model's largest products."""
    a, b = torch.randn(CONTEXT, n_embd), torch.randn(n_embd, 4 * n_embd)
    a @ b
    t0 = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * CONTEXT * n_embd * 4 * n_embd * repeats / (time.perf_counter() - t0) / 1e9


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=12)
    args = parser.parse_args()
    runs = [("4 x 256 (committed)", True)] + [(name, False) for name in MODELS]
    rows = []
    for name, compiled in runs:
        rows.append(measure(name, *MODELS[name], compiled, args.steps))
        print(rows[-1], flush=True)
    base = next(r["step_s"] for r in rows if r["name"] == "4 x 256 (committed)"
                and not r["compiled"])
    lines = ["# A CPU training step of procedural_generalize's model: eager, compiled, smaller",
             "", f"Command: `python experiments/bench_compile.py --steps {args.steps}` on "
             f"{machine()}, torch {torch.__version__}, {torch.get_num_threads()} threads, fp32; "
             f"{CONTEXT}-token rows of four documents whose boundaries change every step; "
             f"{WARMUP} warm-up steps (compilation included), then {args.steps} timed.", "",
             "| model | parameters | torch.compile | warm-up s | step s | vs eager 4 x 256 "
             "| matmul GFLOP/s |", "|---|---|---|---|---|---|---|"]
    matmul = plain_matmul_gflops()
    lines += [f"| {r['name']} | {r['params'] / 1e6:.2f}M | {'yes' if r['compiled'] else 'no'} "
              f"| {r['warmup_s']:.1f} | {r['step_s']:.3f} | {r['step_s'] / base:.2f}x | "
              f"{r['gflops']:.0f} |" for r in rows]
    lines += ["", f"A plain (2048, 256) x (256, 1024) fp32 matmul runs at {matmul:.0f} "
              "GFLOP/s here."]
    (ROOT / "experiments" / "results" / "bench_compile.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
