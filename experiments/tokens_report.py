"""Tokens per shape and per vertex (raw and after BPE), and prefix quality.

    python experiments/tokens_report.py

Data: every shared mesh, and each one simplified with GSlim to <= 800 triangles (the
paper's data regime). BPE (16,384 total vocabulary, merges inside a split) is trained on
augmented copies of the <= 800-triangle shapes (per-axis scale 0.75-1.25, MeshGPT's
recipe, 12 copies each) and evaluated on the unaugmented shapes, once with the shape's
own copies in training and once with that shape's copies left out.

Prefix quality (the representation-level version of the paper's table 3): the Chamfer
distance between the full shape and what the first 10, 20 and 50% of its tokens decode
to, for our coarse-to-fine order and for a face-by-face order at the same token budget
(vertices sorted bottom to top by (y, z, x), faces by their sorted vertex indices, as
MeshGPT / PolyGen do; 9 coordinate tokens per face). Both are counted in raw tokens.
Writes experiments/results/tokens.md and experiments/results/prefix_quality.png.
"""

from __future__ import annotations

import time

import numpy as np

from armesh.eval.surface import sample_surface

from _shared import MESHES, ROOT, chamfer_hausdorff, load_mesh, machine

RESULTS = ROOT / "experiments" / "results"
FRACTIONS = (0.1, 0.2, 0.5)


def simplify_to_triangles(sc, max_triangles=800):
    from armesh.geometry.gslim import GSlim

    run = GSlim(sc)
    target = min(sc.n_vertices, max_triangles // 2 + 40)
    while True:
        run.run(target)
        alive = [v for v in range(run.n_input) if run.alive[v]]
        n_tri = sum(len(run.tris[v]) for v in alive) // 3
        if n_tri <= max_triangles or target <= 4:
            return run.current_complex()[0]
        target -= 5


def augment(sc, rng):
    from armesh.geometry.complex import SimplicialComplex
    from armesh.geometry.io import normalize_unit_cube

    v = sc.vertices * rng.uniform(0.75, 1.25, size=3)
    return SimplicialComplex(normalize_unit_cube(v)[0], sc.edges, sc.triangles)


def face_order_prefix(sc, budget_tokens):
    """The first faces of a bottom-to-top face-by-face sequence within a token budget."""
    order = np.lexsort((sc.vertices[:, 0], sc.vertices[:, 2], sc.vertices[:, 1]))
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    faces = np.sort(rank[sc.triangles], axis=1)
    faces = faces[np.lexsort(faces.T[::-1])]
    keep = faces[: budget_tokens // 9]
    return sc.vertices[order], keep


def our_prefix(psc, tokens, segments, budget_tokens):
    """The LOD after the splits whose tokens fit in the budget."""
    n_splits = sum(1 for a, b in segments[1:] if b <= budget_tokens)
    return psc.lod(n_vertices=n_splits + 1)


def main():
    from armesh.tokens.bpe import BPETokenizer
    from armesh.geometry.gslim import encode
    from armesh.tokens.layout import encode_psc, split_segments

    rng = np.random.default_rng(0)
    shapes, small = {}, {}
    for name in MESHES:
        sc = load_mesh(name)
        shapes[name] = sc
        small[name] = simplify_to_triangles(sc)
    t0 = time.perf_counter()
    encoded = {name: encode_psc(encode(sc)) for name, sc in small.items()}
    tokenize_seconds = time.perf_counter() - t0
    training = {name: [split_segments(*encode_psc(encode(augment(sc, rng)))) for _ in range(12)]
                for name, sc in small.items()}
    t0 = time.perf_counter()
    bpe_all = BPETokenizer.train([s for seqs in training.values() for s in seqs])
    train_seconds = time.perf_counter() - t0
    lines = [
        "# Tokens per shape and per vertex, raw and after BPE",
        "",
        f"Command: `python experiments/tokens_report.py` on {machine()}.",
        f"BPE: total vocabulary {bpe_all.vocab_size}, merges inside one split, trained on "
        f"{sum(map(len, training.values()))} augmented <= 800-triangle shapes in "
        f"{train_seconds:.1f} s. Tokenizing the {len(small)} small shapes (GSlim + layout): "
        f"{len(small) / tokenize_seconds:.1f} shapes/s.",
        "",
        "| mesh | vertices | triangles | raw tokens | raw / vertex | BPE tokens | BPE / vertex "
        "| compression | BPE / vertex, shape held out |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, sc in small.items():
        tokens, segments = encoded[name]
        ids = bpe_all.encode(tokens, segments)
        held_out = BPETokenizer.train([s for other, seqs in training.items() if other != name
                                       for s in seqs])
        ids_out = held_out.encode(tokens, segments)
        lines.append(f"| {name} (<= 800 tri) | {sc.n_vertices} | {sc.n_triangles} | "
                     f"{len(tokens)} | {len(tokens) / sc.n_vertices:.1f} | {len(ids)} | "
                     f"{len(ids) / sc.n_vertices:.1f} | {len(tokens) / len(ids):.2f} | "
                     f"{len(ids_out) / sc.n_vertices:.1f} |")
        print(lines[-1], flush=True)
    for name, sc in shapes.items():
        tokens, segments = encode_psc(encode(sc))
        ids = bpe_all.encode(tokens, segments)
        lines.append(f"| {name} (full) | {sc.n_vertices} | {sc.n_triangles} | {len(tokens)} | "
                     f"{len(tokens) / sc.n_vertices:.1f} | {len(ids)} | "
                     f"{len(ids) / sc.n_vertices:.1f} | {len(tokens) / len(ids):.2f} | - |")
        print(lines[-1], flush=True)

    lines += ["", "# Prefix quality: Chamfer (x1e3) of a token prefix's decoding to the full shape",
              "", "Raw tokens; '-' where the face order has no face yet.", "",
              "| mesh | " + " | ".join(f"ours {int(f * 100)}% | faces {int(f * 100)}%"
                                      for f in FRACTIONS) + " |",
              "|---|" + "---|" * (2 * len(FRACTIONS))]
    curves = {"ours": [], "faces": []}
    for name, sc in small.items():
        tokens, segments = encoded[name]
        psc = encode(sc)
        reference = sample_surface(sc.vertices, sc.edges, sc.triangles, n=20000, seed=1)
        row = []
        for f in FRACTIONS:
            budget = int(f * len(tokens))
            lod = our_prefix(psc, tokens, segments, budget)
            ours, _ = chamfer_hausdorff(sample_surface(lod.vertices, lod.isolated_edges(),
                                                       lod.triangles, n=20000), reference)
            v, faces = face_order_prefix(sc, budget)
            theirs = (chamfer_hausdorff(sample_surface(v, np.zeros((0, 2), int), faces, n=20000),
                                        reference)[0] if len(faces) else float("nan"))
            row += [f"{ours * 1e3:.2f}", "-" if np.isnan(theirs) else f"{theirs * 1e3:.2f}"]
            curves["ours"].append((name, f, ours))
            curves["faces"].append((name, f, theirs))
        lines.append(f"| {name} | " + " | ".join(row) + " |")
        print(lines[-1], flush=True)
    lines += ["", "Budgets: both orders get the same number of raw tokens, f x (our sequence "
              "length); the face order's full sequence is 9 x faces tokens."]
    (RESULTS / "tokens.md").write_text("\n".join(lines) + "\n")
    plot(curves)
    print(f"wrote {RESULTS / 'tokens.md'}")


def plot(curves):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for label, style in (("ours", "o-"), ("faces", "s--")):
        data = np.array([[f, cd] for _, f, cd in curves[label]])
        means = [np.nanmean(data[data[:, 0] == f, 1]) for f in FRACTIONS]
        ax.plot([100 * f for f in FRACTIONS], np.array(means) * 1e3, style,
                label="coarse-to-fine (PSC)" if label == "ours" else "face by face")
    ax.set_xlabel("% of the token sequence")
    ax.set_ylabel("Chamfer to full shape (x1e3), mean over meshes")
    ax.set_yscale("log")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(RESULTS / "prefix_quality.png", dpi=120)


if __name__ == "__main__":
    from _shared import run_script  # experiments/ is on sys.path when a script runs

    run_script(main)
