"""Grammar cost per generated token, at the base level and over a BPE vocabulary.

    python experiments/bench_grammar.py

A trained BPE (16,384 vocabulary) is replayed over real GSlim sequences of the shared
meshes simplified to <= 800 triangles, one BPE token at a time, as a sampler would:
- `first_valid`: the sampler's candidates are checked in order (the paper's DFS); the
  candidate list puts K random vocabulary entries before the true token, K drawn
  geometric with mean 1 (a model that is right about half the time), so rejections are
  exercised;
- `mask`: the exact mask over the whole vocabulary from the trie.
Both are timed per BPE token (mean and worst). Also: base-level decode throughput.
Writes experiments/results/bench_grammar.md.
"""

from __future__ import annotations

import time

import numpy as np

from _shared import MESHES, ROOT, load_mesh, machine
from tokens_report import augment, simplify_to_triangles


def main():
    from armesh.tokens.bpe import BPETokenizer
    from armesh.tokens.grammar import Grammar, VocabularyTrie
    from armesh.geometry.gslim import encode
    from armesh.tokens.layout import encode_psc, split_segments
    from armesh.tokens.decode import decode_tokens

    rng = np.random.default_rng(0)
    small = {name: simplify_to_triangles(load_mesh(name)) for name in MESHES}
    training = [split_segments(*encode_psc(encode(augment(sc, rng))))
                for sc in small.values() for _ in range(12)]
    bpe = BPETokenizer.train(training)
    trie = VocabularyTrie(bpe.expansions)
    specials = {bpe.bos_id: (523,), bpe.eos_id: (524,)}

    def expansion(i):
        return specials.get(i) or bpe.expansions[i]

    rows, first_times, mask_times, base_rate = [], [], [], []
    for name, sc in small.items():
        tokens, segments = encode_psc(encode(sc))
        t0 = time.perf_counter()
        decode_tokens(tokens)
        base_rate.append(len(tokens) / (time.perf_counter() - t0))
        ids = bpe.encode(tokens, segments).tolist()
        grammar = Grammar()
        f_times, m_times = [], []
        for step, true_id in enumerate(ids):
            if step % 4 == 0 and true_id < bpe.n_bpe:  # exact masks on a sample of steps
                t0 = time.perf_counter()
                mask = trie.mask(grammar)
                m_times.append(time.perf_counter() - t0)
                assert mask[true_id]
            k = int(rng.geometric(0.5)) - 1
            candidates = rng.integers(0, bpe.n_bpe, size=k).tolist() + [true_id]
            candidates = [c for c in candidates if c != true_id] + [true_id]
            t0 = time.perf_counter()
            chosen = None
            for cand in candidates:
                if grammar.push_run(expansion(cand)):
                    chosen = cand
                    break
            f_times.append(time.perf_counter() - t0)
            if chosen != true_id:  # a random candidate happened to be valid: take the truth
                grammar.rollback(grammar.n_tokens - len(expansion(chosen)))
                grammar.push_run(expansion(true_id))
        assert grammar.done
        first_times += f_times
        mask_times += m_times
        rows.append((name, len(ids), np.mean(f_times) * 1e6, np.max(f_times) * 1e6,
                     np.mean(m_times) * 1e6, np.max(m_times) * 1e6))
        print(rows[-1], flush=True)
    lines = ["# Grammar cost per generated BPE token (one sequence)", "",
             f"Command: `python experiments/bench_grammar.py` on {machine()}. "
             f"BPE vocabulary {bpe.vocab_size}; base-level decode with full checks: "
             f"{np.mean(base_rate) / 1e3:.0f}k base tokens/s.", "",
             "| shape (<= 800 tri) | BPE tokens | first_valid mean us | worst us | "
             "full mask mean us | worst us |", "|---|---|---|---|---|---|"]
    lines += [f"| {n} | {c} | {a:.1f} | {b:.0f} | {m:.0f} | {w:.0f} |" for n, c, a, b, m, w in rows]
    first_us, mask_us = np.asarray(first_times) * 1e6, np.asarray(mask_times) * 1e6
    lines += ["", f"All: first_valid mean {first_us.mean():.1f} us "
              f"(p99 {np.percentile(first_us, 99):.0f}, worst {first_us.max():.0f}); "
              f"full mask mean {mask_us.mean():.0f} us "
              f"(p99 {np.percentile(mask_us, 99):.0f}, worst {mask_us.max():.0f})."]
    (ROOT / "experiments" / "results" / "bench_grammar.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-1:]))


if __name__ == "__main__":
    main()
