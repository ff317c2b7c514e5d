import numpy as np
import pytest

from armesh.geometry.gslim import GSlim, encode, simplify_to
from armesh.geometry.io import load
from armesh.geometry.psc import PSC, Split, V0
from armesh.tokens.layout import (BOS, CATEGORY0, ELABEL0, EOS, FLABEL0, FP16_0, MID0,
                                  OFFSET_HIGH_BYTES, OFFSET_LOW_BYTES, PAD, TokenError, VLABEL0,
                                  encode_psc, fp16_bytes, fp16_from_bytes)
from armesh.tokens.decode import decode_tokens, iter_decode

from conftest import ALL_MESHES, SHARED_MESHES, assert_valid, mesh_id


def encoded(path):
    sc, _ = load(path)
    run = GSlim(sc)
    run.run(1)
    psc = run.to_psc()
    return sc, run, psc, encode_psc(psc)


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
def test_round_trip_within_error_target(path):
    sc, run, psc, (tokens, segments) = encoded(path)
    back = decode_tokens(tokens)  # the grammar accepts every GSlim sequence
    assert [s.topo for s in back.splits] == [s.topo for s in psc.splits]
    assert [s.vsid for s in back.splits] == [s.vsid for s in psc.splits]
    lod = back.lod()
    expected = sc.relabeled(run.psc_vertex_ids())
    assert lod.simplex_sets() == expected.simplex_sets()
    error = np.linalg.norm(lod.vertices - expected.vertices, axis=1)
    assert error.max() <= 5e-4 and error.mean() <= 5e-5, (error.max(), error.mean())
    assert segments[0] == (1, 7) and segments[-1][1] == len(tokens) - 1


def test_layout_of_one_split():
    psc = PSC((0.0, 0.0, 0.0), [Split(0, True, (0.5, -0.25, 1.0), (1,))])
    tokens, segments = encode_psc(psc, category=2)
    assert tokens[0] == BOS and tokens[1] == CATEGORY0 + 2 and tokens[-1] == EOS
    split = tokens[segments[1][0]:segments[1][1]]
    assert split[:2].tolist() == [0, 0]
    assert fp16_from_bytes(split[2:8] - FP16_0).tolist() == [0.5, -0.25, 1.0]
    offset = fp16_bytes([(0.5, -0.25, 1.0)])[0]
    assert (split[OFFSET_HIGH_BYTES] - FP16_0).tolist() == offset[:3].tolist()
    assert (split[OFFSET_LOW_BYTES] - FP16_0).tolist() == offset[3:].tolist()
    assert split[8] == VLABEL0 + 1 and split[9] == MID0 + 1 and len(split) == 10
    with pytest.raises(TokenError, match="category -1"):  # CATEGORY0 - 1 is PAD
        encode_psc(psc, category=-1)


def test_triangle_labels_precede_edge_labels():
    _, _, psc, (tokens, segments) = encoded(SHARED_MESHES / "suzanne.obj")
    for a, b in segments[1:]:
        labels = tokens[a + 8:b - 1]
        kinds = ["f" if FLABEL0 <= t < ELABEL0 else "e" if ELABEL0 <= t < MID0 else "v"
                 for t in labels]
        assert kinds == ["v"] + ["f"] * kinds.count("f") + ["e"] * kinds.count("e")


def test_fp16_bytes_round_trip_and_range():
    values = np.array([[0.1, -0.2, 3.0], [65504.0, -1e-8, 0.0]])
    assert np.allclose(fp16_from_bytes(fp16_bytes(values)), values.astype(np.float16))
    with pytest.raises(TokenError, match="fp16"):
        fp16_bytes([[1e6, 0, 0]])


def test_too_many_vertices():
    splits = [Split(0, False, (0.0, 0.0, 0.0), (V0,))] * 65536
    with pytest.raises(TokenError, match="at most 65536"):
        encode_psc(PSC((0.0, 0.0, 0.0), splits))


def test_streaming_decode_yields_every_level():
    sc, _ = load(SHARED_MESHES / "woody.obj")
    psc = encode(simplify_to(sc, 60))
    tokens, _ = encode_psc(psc)
    counts = []
    for state in iter_decode(tokens):
        assert_valid(state)
        counts.append(state.n_vertices)
    assert counts == list(range(1, 61))


def test_padding_after_eos():
    psc = PSC((0.0, 0.0, 0.0), [Split(0, False, (1.0, 0.0, 0.0), (1,))])
    tokens, _ = encode_psc(psc)
    padded = np.concatenate([tokens, [PAD] * 5])
    assert decode_tokens(padded).splits == decode_tokens(tokens).splits
    with pytest.raises(TokenError, match="only PAD after EOS"):
        decode_tokens(np.concatenate([tokens, [BOS]]))


def small_tokens():
    sc, _ = load(SHARED_MESHES / "suzanne.obj")
    psc = encode(simplify_to(sc, 40))
    return encode_psc(psc)


@pytest.mark.parametrize("change,needle", [
    (lambda t, s: np.concatenate([t[:s[3][0]], [0, 200], t[s[3][0] + 2:]]), "out of range"),
    (lambda t, s: t[:s[5][1] - 3], "truncated"),
    (lambda t, s: t[:-1], "without EOS"),
    (lambda t, s: np.concatenate([t[:s[4][0] + 8], [999], t[s[4][0] + 9:]]), "unknown token"),
    (lambda t, s: np.concatenate([t[:s[4][0] + 2], [FP16_0 + 0x7C], t[s[4][0] + 3:]]),
     "inf or NaN"),
    (lambda t, s: np.concatenate([t[:s[6][1] - 1], [ELABEL0], t[s[6][1]:]]),
     "expected midpoint flag"),
    (lambda t, s: np.concatenate([t[:s[4][0] + 8], [EOS], t[s[4][0] + 9:]]), "EOS inside a split"),
])
def test_corrupt_streams_name_position_and_rule(change, needle):
    tokens, segments = small_tokens()
    with pytest.raises(TokenError, match=needle) as info:
        decode_tokens(change(tokens, segments))
    assert "token" in str(info.value)


def test_single_token_mutations_never_crash():
    tokens, _ = small_tokens()
    rng = np.random.default_rng(0)
    original = decode_tokens(tokens)
    rejected = 0
    for _ in range(400):
        i = int(rng.integers(0, len(tokens)))
        mutated = tokens.copy()
        mutated[i] = int(rng.integers(0, CATEGORY0))
        if mutated[i] == tokens[i]:
            continue
        try:
            psc = decode_tokens(mutated)
        except TokenError as exc:
            position = int(str(exc).split()[1]) if str(exc).startswith("token") else len(tokens)
            assert position >= i  # rejected at the first invalid position, never before
            rejected += 1
            continue
        assert psc.splits != original.splits or psc.root != original.root
        for state in psc.iter_lods():
            pass
        assert_valid(psc.replay())
    assert rejected > 0
