import hashlib
import json
import time

import numpy as np
import pytest

from armesh.geometry import gslim
from armesh.geometry import io
from armesh.tokens import layout as tokens
from armesh.tokens.bpe import BPEError, BPETokenizer
from armesh.geometry.complex import SimplicialComplex

from conftest import SHARED_MESHES, SMALL_MESHES

FAST_MESHES = ["suzanne", "woody", "beetle"]  # the quickest to simplify


def rotated(sc, seed):
    q, _ = np.linalg.qr(np.random.RandomState(seed).randn(3, 3))
    q *= np.sign(np.linalg.det(q))  # a rotation, not a reflection
    return SimplicialComplex(sc.vertices @ q.T, sc.edges, sc.triangles)


def shapes(names, sizes, n_rotations):
    """Small GSlim shapes: each mesh at each size, unrotated then randomly rotated."""
    out = []
    for name in names:
        sc, _ = io.load(SHARED_MESHES / f"{name}.obj")
        for n in sizes:
            sc = gslim.simplify_to(sc, min(n, sc.n_vertices))  # sizes descend: reuse
            out += [sc] + [rotated(sc, seed) for seed in range(1, n_rotations)]
    return out


def encoded(scs, category=None):
    return [tokens.encode_psc(gslim.encode(sc), category=category) for sc in scs]


def segmented(data):
    return [tokens.split_segments(t, s) for t, s in data]


@pytest.fixture(scope="module")
def data():
    """(tokens, segments) of 12 shapes of 150-350 vertices (<= 800 triangles)."""
    return encoded(shapes(FAST_MESHES, [350, 150], 2))


@pytest.fixture(scope="module")
def trained(data):
    return {cross: BPETokenizer.train(segmented(data), vocab_size=4096, cross_splits=cross,
                                      n_categories=2)
            for cross in (False, True)}


def content_ratio(bpe, data):
    ids = bpe.encode_segments(segmented(data))
    return sum(b - a for _, segs in data for a, b in segs) / sum(len(i) for i in ids)


@pytest.mark.parametrize("cross", [False, True])
def test_round_trip_is_identity(trained, data, cross):
    bpe = trained[cross]
    with_category = [tokens.encode_psc(gslim.encode(sc), category=1)
                     for sc in shapes(["woody"], [200], 1)]
    items = data + with_category
    model = bpe.encode_batch(items)
    for (base, segs), ids in zip(items, model):
        assert np.array_equal(bpe.encode(base, segs), ids)
        assert ids[0] == bpe.bos_id and ids[-1] == bpe.eos_id
        assert ids.max() < bpe.vocab_size
        assert np.array_equal(bpe.decode(ids), base)
    assert model[-1][1] == bpe.category_id(1)
    decoded = bpe.decode_batch(model)
    assert all(np.array_equal(a, b) for a, (b, _) in zip(decoded, items))


def test_merges_stay_inside_segments(trained, data):
    def crossings(bpe):
        n = 0
        for (base, segs), ids in zip(data, bpe.encode_segments(segmented(data))):
            offset = segs[0][0]
            bounds = {b - offset for _, b in segs}  # content positions where a segment ends
            pos = 0
            for i in ids:
                end = pos + len(bpe.expansions[i])
                n += any(pos < b < end for b in bounds)
                pos = end
            assert pos == segs[-1][1] - offset
        return n

    assert crossings(trained[False]) == 0
    assert crossings(trained[True]) > 0  # the walk does detect crossings


def test_compression_ratio(trained, data):
    assert content_ratio(trained[False], data) > 1.5
    assert content_ratio(trained[True], data) > 1.5


def test_expansions_concatenate_to_the_sequence(trained, data):
    bpe = trained[False]
    assert bpe.expansions[:tokens.N_SPLIT_SYMBOLS] == [(b,) for b in range(tokens.N_SPLIT_SYMBOLS)]
    assert len(bpe.expansions) == bpe.n_bpe
    assert max(len(e) for e in bpe.expansions) > 2
    for segs, ids in zip(segmented(data), bpe.encode_segments(segmented(data))):
        flat = [b for i in ids for b in bpe.expansions[i]]
        assert flat == [b for s in segs for b in s]


def test_ids_and_vocab_size_as_asked(data):
    bpe = BPETokenizer.train(segmented(data), vocab_size=1000, n_categories=4)
    assert bpe.vocab_size == 1000 and bpe.n_bpe == 993
    assert (bpe.bos_id, bpe.eos_id, bpe.pad_id) == (993, 994, 995)
    assert [bpe.category_id(k) for k in range(4)] == [996, 997, 998, 999]
    with pytest.raises(BPEError, match="category 4"):
        bpe.category_id(4)


def test_little_data_gives_a_smaller_but_consistent_vocabulary():
    bpe = BPETokenizer.train([[[1, 2, 3], [1, 2]]], vocab_size=2000)
    assert bpe.n_bpe < 2000 - 3 and bpe.vocab_size == bpe.n_bpe + 3
    # the alphabet is complete: symbols never seen in training still encode
    seq = [[0, 522, 300], [1, 2, 3]]
    ids = bpe.encode_segments([seq])[0]
    assert [b for i in ids for b in bpe.expansions[i]] == [0, 522, 300, 1, 2, 3]


@pytest.mark.parametrize("vocab_size, n_categories", [(525, 0), (528, 3), (100, 0)])
def test_vocab_too_small_raises(vocab_size, n_categories):
    with pytest.raises(ValueError, match="too small"):
        BPETokenizer.train([[[1, 2]]], vocab_size=vocab_size, n_categories=n_categories)


def test_save_load_round_trip(tmp_path, trained, data):
    for cross, bpe in trained.items():
        path = tmp_path / f"bpe_{cross}.json"
        bpe.save(path)
        back = BPETokenizer.load(path)
        assert (back.cross_splits, back.n_categories, back.vocab_size) == (cross, 2, bpe.vocab_size)
        assert back.sha256 == bpe.sha256
        assert hashlib.sha256(path.read_bytes()).hexdigest() == bpe.sha256
        for a, b in zip(bpe.encode_batch(data), back.encode_batch(data)):
            assert np.array_equal(a, b)
        assert back.expansions == bpe.expansions
    assert trained[False].sha256 != trained[True].sha256
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left


def test_corrupt_or_missing_file_raises(tmp_path, trained):
    good = tmp_path / "good.json"
    trained[False].save(good)
    text = good.read_text(encoding="utf-8")
    meta = json.loads(text)
    cases = {
        "missing.json": None,
        "truncated.json": text[: len(text) // 2],
        "garbage.json": "\x00not json",
        "wrong_format.json": json.dumps({**meta, "format": "other"}),
        "wrong_version.json": json.dumps({**meta, "version": 99}),
        "bad_tokenizer.json": json.dumps({**meta, "tokenizer": {"model": 3}}),
        "bad_vocab_size.json": json.dumps({**meta, "vocab_size": 7}),
    }
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_text(content, encoding="utf-8")
        with pytest.raises(BPEError, match=name):
            BPETokenizer.load(path)


def test_bad_ids_and_sequences_raise(trained, data):
    bpe = trained[False]
    base, segs = data[0]
    ids = bpe.encode(base, segs)
    padded = np.concatenate([ids, [bpe.pad_id] * 5])
    assert np.array_equal(bpe.decode(padded), base)  # PAD is dropped
    for bad in (bpe.vocab_size, -1):
        broken = ids.copy()
        broken[7] = bad
        with pytest.raises(BPEError, match="position 7"):
            bpe.decode(broken)
    with pytest.raises(BPEError, match="BOS"):
        bpe.encode(base[1:], [(a - 1, b - 1) for a, b in segs])
    with pytest.raises(BPEError, match="segment 1"):
        bpe.encode(base, [segs[0]] + segs[2:])
    with pytest.raises(BPEError, match="category 5"):
        bpe.encode(*tokens.encode_psc(gslim.encode(shapes(["woody"], [50], 1)[0]), category=5))
    with pytest.raises(BPEError, match="not a split/root symbol"):
        bpe.encode_segments([[[1, 2, tokens.BOS]]])
    assert bpe.decode([]).shape == (0,)


@pytest.mark.slow
def test_measure_compression(capsys):
    """The numbers in armesh/bpe.py's docstring (-s shows them)."""
    names = [p.stem for p in SMALL_MESHES]
    held_out = ["teapot", "woody"]
    sizes, n_rot = [400, 350, 300, 250, 200, 150], 4
    t0 = time.perf_counter()
    sets = {name: encoded(shapes([name], sizes, n_rot)) for name in names}
    t_data = time.perf_counter() - t0
    train = [x for n in names for x in sets[n]]
    seen = [x for n in names if n not in held_out for x in sets[n]]
    unseen = [x for n in held_out for x in sets[n]]
    n_base = sum(len(t) for t, _ in train)
    n_vert = sum(len(s) for _, s in train)  # root + one segment per split = vertices
    lines = [f"{len(train)} shapes, {n_base} base tokens, {n_base / n_vert:.1f} per vertex "
             f"(data {t_data:.0f} s)"]
    for cross in (False, True):
        t0 = time.perf_counter()
        bpe = BPETokenizer.train(segmented(train), 16384, cross_splits=cross)
        t_train = time.perf_counter() - t0
        t0 = time.perf_counter()
        bpe.encode_batch(train)
        rate = n_base / (time.perf_counter() - t0)
        held = BPETokenizer.train(segmented(seen), 16384, cross_splits=cross)
        r_held = content_ratio(held, unseen)
        v_held = sum(len(s) for _, s in unseen)
        n_held = sum(len(i) for i in held.encode_segments(segmented(unseen)))
        lines.append(f"cross_splits={cross}: train ratio {content_ratio(bpe, train):.2f}, "
                     f"held-out ratio {r_held:.2f}, held-out tokens/vertex "
                     f"{n_held / v_held:.1f}, train {t_train:.1f} s, encode "
                     f"{rate / 1e6:.1f} M base tokens/s, vocab {bpe.vocab_size}")
        assert r_held > 1.5
    with capsys.disabled():
        print("\n" + "\n".join(lines))
