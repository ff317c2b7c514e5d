"""The face-order baselines (`face_order`, `bpt`): round trips, grammars, prefixes."""

import numpy as np
import pytest

from armesh.data.sources import procedural
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import load
from armesh.tokens.bpt import OFFSET0, SPECIAL0, BPTTokenizer, block_id, offset_id, patches
from armesh.tokens.face_order import FaceOrderTokenizer
from armesh.tokens.faces import dequantize, quantized_mesh, sort_faces
from armesh.tokens.layout import TokenError
from armesh.tokens.tokenizers import face_tokenizer_from_json, tokenizer_from_json

from conftest import SMALL_MESHES, mesh_id

TOKENIZERS = [FaceOrderTokenizer, BPTTokenizer]


def coordinate_triangles(sc):
    """The triangles of a complex as sets of rounded coordinates (index-free)."""
    v = np.round(sc.vertices, 9)
    return {frozenset(map(tuple, v[t])) for t in sc.triangles}


def grammar_faces(tokenizer, ids):
    grammar = tokenizer.grammar()
    for token in ids[tokenizer.header_length(ids):]:
        if token == tokenizer.eos_id:
            break
        assert grammar.push(token)
    return grammar.n_faces


def quantized_reference(sc):
    mesh = quantized_mesh(sc)
    return SimplicialComplex.from_simplices(dequantize(mesh.cells), triangles=mesh.faces)


@pytest.fixture(scope="module")
def furniture():
    return [s.complex for s in procedural(n_per_category=3, seed=0,
                                          categories=["chair", "table", "bench", "lamp"])]


@pytest.mark.parametrize("kind", TOKENIZERS, ids=lambda t: t.kind)
def test_round_trip_procedural(kind, furniture):
    tokenizer = kind(n_categories=4)
    for sc in furniture:
        ids = tokenizer.encode(sc, category=2)
        assert ids[0] == tokenizer.bos_id and ids[1] == tokenizer.category_id(2)
        assert ids[-1] == tokenizer.eos_id
        decoded = tokenizer.decode(ids)
        assert decoded.n_degenerate == 0 and decoded.n_duplicate == 0
        assert coordinate_triangles(decoded.complex) == coordinate_triangles(
            quantized_reference(sc))


@pytest.mark.parametrize("kind", TOKENIZERS, ids=lambda t: t.kind)
@pytest.mark.parametrize("path", SMALL_MESHES[:4], ids=mesh_id)
def test_round_trip_real_meshes(kind, path):
    sc, _ = load(path)
    tokenizer = kind()
    decoded = tokenizer.decode(tokenizer.encode(sc))
    reference = quantized_reference(sc)
    assert coordinate_triangles(decoded.complex) == coordinate_triangles(reference)
    assert decoded.complex.n_vertices == reference.n_vertices


def test_quantization_merges_and_counts():
    # two vertices 1e-4 apart share a cell: one triangle collapses, one duplicates
    v = [[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0], [1e-4, 0, 0], [0.3, 0.3, 0.3]]
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1, 2], [3, 1, 2], [0, 3, 4]])
    mesh = quantized_mesh(sc)
    assert (len(mesh.faces), mesh.dropped_degenerate, mesh.dropped_duplicate) == (1, 1, 1)
    assert len(mesh.cells) == 3  # the vertex only the dropped faces used is gone


def test_face_order_sorts_y_then_x_then_z():
    tokenizer = FaceOrderTokenizer()
    v = [[0.4, 0.4, 0.0], [-0.4, -0.4, 0.4], [0.0, -0.4, -0.4], [0.2, 0.1, 0.3]]
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1, 2], [0, 2, 3]])
    mesh = tokenizer.mesh(sc)
    keys = [tuple(c) for c in mesh.cells[:, [1, 0, 2]]]
    assert keys == sorted(keys)
    body = tokenizer.encode(sc)[1:-1]
    assert len(body) == 9 * 2
    assert list(body[:3]) == list(mesh.cells[mesh.faces[0][0]][[1, 0, 2]])


def test_sort_faces_rotates_and_orders():
    faces = sort_faces(np.array([[5, 1, 3], [2, 0, 4], [3, 4, 1]]))
    assert faces.tolist() == [[0, 4, 2], [1, 3, 4], [1, 3, 5]]


def test_bpt_ids_follow_the_research_note():
    assert block_id((37, 100, 5)) == 176
    assert offset_id((37, 100, 5)) == OFFSET0 + 1349


def test_bpt_fan_is_one_patch():
    # a closed hexagonal fan in one token block: centre + 7 chain vertices (the ring
    # repeats its start), one block id: 9 tokens for 6 faces
    angles = np.linspace(0, 2 * np.pi, 7)[:-1]
    centre = 72.5 / 128 - 0.5  # cell 72 on every axis: block 4 (cells 64-79)
    ring = np.stack([0.02 * np.cos(angles), 0.02 * np.sin(angles), np.zeros(6)], axis=1)
    v = centre + np.concatenate([[[0.0, 0.0, 0.0]], ring])
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1 + k, 1 + (k + 1) % 6]
                                                         for k in range(6)])
    tokenizer = BPTTokenizer()
    mesh = tokenizer.mesh(sc)
    (patch,) = patches(mesh.faces, len(mesh.cells))
    assert len(patch) == 8 and patch[1] == patch[-1]
    body = tokenizer.encode(sc)[1:-1].tolist()
    assert len(body) == 9 and body[0] < OFFSET0 and all(OFFSET0 <= t < SPECIAL0 for t in body[1:])


def test_bpt_second_patch_starts_with_a_special_block(furniture):
    tokenizer = BPTTokenizer()
    body = tokenizer.encode(furniture[0])[1:-1].tolist()
    specials = [i for i, t in enumerate(body) if t >= SPECIAL0]
    assert specials and body[0] < OFFSET0
    for i in specials:  # centre offset, then the next vertex always repeats a block id
        assert OFFSET0 <= body[i + 1] < SPECIAL0 and body[i + 2] < OFFSET0


@pytest.mark.parametrize("kind", TOKENIZERS, ids=lambda t: t.kind)
def test_random_walks_through_the_grammar_always_decode(kind):
    tokenizer = kind(n_categories=2)
    rng = np.random.default_rng(0)
    for trial in range(30):
        grammar, ids = tokenizer.grammar(), [tokenizer.bos_id, tokenizer.category_id(1)]
        for _ in range(int(rng.integers(5, 200))):
            mask = tokenizer.allowed_mask(grammar)
            token = int(rng.choice(np.flatnonzero(mask)))
            ids.append(token)
            if token == tokenizer.eos_id:
                break
            assert grammar.push(token)
        prefix = ids[:tokenizer.prefix_length(ids, len(ids))]
        decoded = tokenizer.decode(prefix, complete=False)
        assert decoded.n_faces == grammar_faces(tokenizer, prefix)
        if ids[-1] == tokenizer.eos_id:
            assert tokenizer.decode(ids).n_faces == decoded.n_faces


def test_prefix_length_cuts_to_the_last_face(furniture):
    tokenizer = FaceOrderTokenizer()
    ids = tokenizer.encode(furniture[0])
    assert tokenizer.prefix_length(ids, 1 + 20) == 1 + 18
    assert tokenizer.decode(ids[:1 + 18], complete=False).n_faces == 2
    assert tokenizer.prefix_length(ids, len(ids)) == len(ids) - 1  # all faces, not EOS


def test_degenerate_faces_are_dropped_and_counted():
    tokenizer = FaceOrderTokenizer()
    face = [1, 2, 3, 10, 20, 30, 50, 60, 70]
    flat = [1, 2, 3, 1, 2, 3, 50, 60, 70]
    decoded = tokenizer.decode([tokenizer.bos_id, *face, *flat, *face, tokenizer.eos_id])
    assert (decoded.n_faces, decoded.n_degenerate, decoded.n_duplicate) == (3, 1, 1)
    assert decoded.complex.n_triangles == 1 and decoded.complex.n_vertices == 3


@pytest.mark.parametrize("ids, message", [
    ([1, 2, 3], "starts with BOS"),
    ([128, 1, 2, 129], "EOS inside a face"),
    ([128, 1, 2, 3, 4, 5, 6, 7, 8, 9], "without EOS"),
    ([128, *range(9), 129, 5], "only PAD after EOS"),
    ([128, 200], "breaks the grammar"),
])
def test_corrupt_face_order_streams(ids, message):
    with pytest.raises(TokenError, match=message):
        FaceOrderTokenizer().decode(ids)


def test_corrupt_bpt_streams():
    tokenizer = BPTTokenizer()
    with pytest.raises(TokenError, match="token 1 .* breaks the grammar"):
        tokenizer.decode([tokenizer.bos_id, OFFSET0, tokenizer.eos_id])  # no block first
    with pytest.raises(TokenError, match="EOS"):  # a patch of two vertices has no face
        tokenizer.decode([tokenizer.bos_id, 0, OFFSET0, OFFSET0 + 1, tokenizer.eos_id])


@pytest.mark.parametrize("kind", TOKENIZERS, ids=lambda t: t.kind)
def test_json_round_trip(kind):
    tokenizer = kind(n_categories=3)
    again = face_tokenizer_from_json(tokenizer.to_json())
    assert type(again) is kind and again.vocab_size == tokenizer.vocab_size
    assert again.sha256 == tokenizer.sha256
    with pytest.raises(TokenError, match="expected psc|holds a"):
        tokenizer_from_json("bpt" if kind is FaceOrderTokenizer else "face_order",
                            tokenizer.to_json())
    with pytest.raises(TokenError, match="not a face tokenizer"):
        face_tokenizer_from_json("{}")


def test_vocabularies():
    assert (FaceOrderTokenizer().vocab_size, FaceOrderTokenizer(4).vocab_size) == (131, 135)
    bpt = BPTTokenizer(4)
    assert (bpt.eos_id, bpt.bos_id, bpt.pad_id, bpt.category_id(0), bpt.vocab_size) == \
        (5120, 5121, 5122, 5123, 5127)


@pytest.mark.parametrize("kind", TOKENIZERS, ids=lambda t: t.kind)
def test_untrained_face_samples_always_decode(kind):
    import torch

    from armesh.generate.sampler import SampleSettings, sample
    from armesh.model.network import GPT, GPTConfig

    tokenizer = kind(n_categories=2)
    torch.manual_seed(0)
    model = GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=1, n_head=2, n_embd=32,
                          max_seq_len=256)).eval()
    settings = SampleSettings(max_tokens=120, batch_size=16, seed=2, top_k=50)
    samples = sample(model, tokenizer, 32, settings, category=1, n_categories=2)
    assert {s.stop for s in samples} <= {"eos", "budget"} and len(samples) == 32
    for s in samples:
        assert s.ids[:2] == [tokenizer.bos_id, tokenizer.category_id(1)]
        assert s.ids[-1] == tokenizer.eos_id and len(s.ids) <= 120
        decoded = tokenizer.decode(s.ids)  # the grammar accepts the whole sequence
        assert decoded.n_faces >= 1
        assert s.lod(1.0).n_triangles == decoded.complex.n_triangles
        # a prefix is cut back to its last complete face and is a sub-complex
        half = s.token_prefix(0.5)
        assert half.n_triangles <= decoded.complex.n_triangles
        assert coordinate_triangles(half) <= coordinate_triangles(decoded.complex)
    with pytest.raises(ValueError, match="max_vertices"):
        sample(model, tokenizer, 1, SampleSettings(max_vertices=4), category=0, n_categories=2)
    with pytest.raises(ValueError, match="need a PSC model"):
        sample(model, tokenizer, 1, settings, category=0, n_categories=2, prompt=[1, 2])


def test_face_samples_are_written_read_and_evaluated(tmp_path, furniture):
    from armesh.eval.report import write_report
    from armesh.eval.samplefiles import FaceSample, load_sample, sample_paths, tokens_at
    from armesh.generate.samples import Sample
    from armesh.generate.writer import write_samples

    tokenizer = BPTTokenizer(n_categories=4)
    samples = [Sample(tokenizer.encode(sc, category=k).tolist(), None, "eos", k,
                      tokenizer=tokenizer) for k, sc in enumerate(furniture[:4])]
    rows = write_samples(samples, tmp_path, (0.5, 1.0), pictures=False,
                         category_names=["chair", "table", "bench", "lamp"])
    assert [r["triangles"] for r in rows] == [quantized_reference(sc).n_triangles
                                              for sc in furniture[:4]]
    paths = sample_paths(tmp_path)
    assert [p.name for p in paths] == [f"sample_{i:03d}.ids.json" for i in range(4)]
    loaded = load_sample(paths[1])
    assert isinstance(loaded, FaceSample) and loaded.meta["sampling"]["category"] == "table"
    assert tokens_at(loaded, 1.0) == len(samples[1].ids) - 1  # all ids but EOS
    assert coordinate_triangles(loaded.lod(ratio=0.5)) <= coordinate_triangles(loaded.lod())
    lines = write_report(tmp_path, "procedural:100000:1", points=64, fid=False,
                         ratios=(0.5, 1.0))
    assert any(line.startswith("| 100 |") for line in lines)
    (tmp_path / "broken.ids.json").write_text("{}")
    with pytest.raises(ValueError, match="broken.ids.json: not a face-order sample"):
        load_sample(tmp_path / "broken.ids.json")
