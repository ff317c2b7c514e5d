import numpy as np
import pytest

from armesh.geometry.gslim import encode, simplify_to
from armesh.tokens.grammar import Grammar, VocabularyTrie
from armesh.geometry.io import load
from armesh.tokens.layout import BOS, CATEGORY0, EOS, TokenError, encode_psc
from armesh.tokens.decode import decode_tokens

from conftest import SHARED_MESHES, assert_valid


def random_walk(rng, n_splits, n_categories=0, bound=None):
    """Uniform over allowed tokens; EOS only once n_splits splits are done."""
    grammar = Grammar(n_categories, bound=bound)
    tokens, boundaries = [], []
    while not grammar.done:
        allowed = grammar.allowed()
        if grammar.at_boundary:
            boundaries.append(len(tokens))
            allowed = [EOS] if len(grammar.splits) >= n_splits else allowed[:-1]
        token = allowed[int(rng.integers(len(allowed)))]
        grammar.push(token)
        tokens.append(token)
    return np.array(tokens), boundaries, grammar


def test_thousand_random_walks_decode_to_valid_complexes():
    rng = np.random.default_rng(1234)
    for walk in range(1000):
        tokens, boundaries, grammar = random_walk(rng, int(rng.integers(0, 25)))
        psc = decode_tokens(tokens)
        assert len(psc.splits) == len(grammar.splits)
        for state in psc.iter_lods():  # every prefix at a split boundary
            assert_valid(state)
        if walk % 100 == 0:  # a prefix cut at a boundary, closed with EOS, decodes too
            cut = boundaries[len(boundaries) // 2]
            decode_tokens(np.concatenate([tokens[:cut], [EOS]]))


def test_allowed_matches_accepts():
    rng = np.random.default_rng(7)
    grammar = Grammar(n_categories=3)
    while not grammar.done:
        allowed = set(grammar.allowed())
        assert allowed == {t for t in range(grammar.vocab_size) if grammar.accepts(t)}
        options = sorted(allowed - {EOS}) if len(grammar.splits) < 12 else sorted(allowed)
        if grammar.at_boundary and len(grammar.splits) >= 12:
            options = [EOS]
        grammar.push(options[int(rng.integers(len(options)))])


def test_category_required_when_conditioned():
    grammar = Grammar(n_categories=2)
    grammar.push(BOS)
    assert grammar.allowed() == [CATEGORY0, CATEGORY0 + 1]
    with pytest.raises(TokenError, match="expected category"):
        grammar.push(300)


def test_rollback_restores_state_exactly():
    sc, _ = load(SHARED_MESHES / "suzanne.obj")
    tokens, _ = encode_psc(encode(simplify_to(sc, 80)))
    grammar = Grammar()
    marks = {}
    for i, token in enumerate(tokens.tolist()):
        if i % 37 == 0:
            marks[i] = (grammar.snapshot(), grammar.allowed(), len(grammar.splits),
                        None if grammar.replay is None else
                        (list(map(list, grammar.replay.edges)),
                         list(map(list, grammar.replay.triangles)),
                         [list(p) for p in grammar.replay.positions]))
        grammar.push(token)
    for i in sorted(marks, reverse=True):
        handle, allowed, n_splits, replay = marks[i]
        grammar.rollback(handle)
        assert grammar.allowed() == allowed and len(grammar.splits) == n_splits
        if replay is not None:
            assert [list(e) for e in grammar.replay.edges] == replay[0]
            assert [list(t) for t in grammar.replay.triangles] == replay[1]
            assert [list(p) for p in grammar.replay.positions] == replay[2]
    for token in tokens.tolist():  # and it can go forward again
        grammar.push(token)
    assert grammar.done


def test_vertex_limit():
    grammar = Grammar(max_vertices=2)
    tokens, _ = encode_psc(encode(simplify_to(load(SHARED_MESHES / "woody.obj")[0], 2)))
    for token in tokens[:-1].tolist():
        grammar.push(token)
    assert grammar.allowed() == [EOS]


def test_trie_mask_matches_stepping_each_entry():
    rng = np.random.default_rng(3)
    # a toy vocabulary: single base tokens plus random runs cut from real sequences
    sc, _ = load(SHARED_MESHES / "suzanne.obj")
    tokens, segments = encode_psc(encode(simplify_to(sc, 60)))
    expansions = [(t,) for t in range(CATEGORY0)]
    for _ in range(400):
        a, b = segments[int(rng.integers(len(segments)))]
        i = int(rng.integers(a, b))
        j = int(rng.integers(i + 1, min(b, i + 6) + 1))
        expansions.append(tuple(tokens[i:j].tolist()))
    trie = VocabularyTrie(expansions)
    grammar = Grammar()
    for position, token in enumerate(tokens.tolist()):
        if position % 5 == 0:
            mask = trie.mask(grammar)
            handle = grammar.snapshot()
            for vocab_id, run in enumerate(expansions):
                assert mask[vocab_id] == grammar.push_run(run), (position, run)
                grammar.rollback(handle)
        grammar.push(token)


def test_bpe_level_mask_agrees_with_stepping_base_grammar():
    from armesh.tokens.bpe import BPETokenizer
    from armesh.tokens.layout import split_segments

    sc, _ = load(SHARED_MESHES / "beetle.obj")
    seqs = [split_segments(*encode_psc(encode(simplify_to(sc, n)))) for n in (60, 90, 120)]
    bpe = BPETokenizer.train(seqs, vocab_size=1200)
    trie = VocabularyTrie(bpe.expansions)
    tokens, segments = encode_psc(encode(simplify_to(sc, 75)))
    ids = bpe.encode(tokens, segments).tolist()
    grammar = Grammar()
    grammar.push(BOS)
    for step, vocab_id in enumerate(ids[1:-1]):
        if step % 7 == 0:
            mask = trie.mask(grammar)
            handle = grammar.snapshot()
            for entry, run in enumerate(bpe.expansions):
                assert mask[entry] == grammar.push_run(run)
                grammar.rollback(handle)
            assert mask[vocab_id]
        assert grammar.first_valid([vocab_id], bpe.expansions) == vocab_id
    grammar.push(EOS)
    assert grammar.done


def test_kind_mask_never_rules_out_a_valid_entry():
    from armesh.tokens.kindmask import KindMask

    rng = np.random.default_rng(5)
    sc, _ = load(SHARED_MESHES / "suzanne.obj")
    real, segments = encode_psc(encode(simplify_to(sc, 40)))
    walks = [random_walk(rng, 12)[0] for _ in range(3)]
    expansions = [(t,) for t in range(CATEGORY0)]
    for tokens in [real, *walks]:  # runs cut from sequences, rule-breaking ones included
        for _ in range(300):
            i = int(rng.integers(1, len(tokens) - 1))
            j = int(rng.integers(i + 1, min(len(tokens) - 1, i + 12) + 1))
            expansions.append(tuple(tokens[i:j].tolist()))
    kinds = KindMask(expansions, len(expansions), eos_id=EOS)
    ruled_out = invalid = 0
    for tokens in [real, *walks]:
        grammar = Grammar()
        grammar.push(BOS)
        for token in tokens[1:].tolist():
            for eos_ok in (True, False):
                mask = kinds.mask(kinds.expected(grammar, eos_ok))
                handle = grammar.snapshot()
                for vocab_id, run in enumerate(expansions):
                    valid = grammar.push_run(run) and (vocab_id != EOS or eos_ok)
                    grammar.rollback(handle)
                    assert mask[vocab_id] or not valid, (grammar.phase, run)
                    invalid += not valid
                    ruled_out += not valid and not mask[vocab_id]
            grammar.push(token)
    assert ruled_out > 0.95 * invalid, ruled_out / invalid  # it does the bulk of the work


def test_kind_mask_vsid_limits_are_exact_for_vsid_entries():
    from armesh.tokens.grammar import VSID_HI, VSID_LO
    from armesh.tokens.kindmask import KindMask

    expansions = [(t,) for t in range(CATEGORY0)] + [(0, b) for b in range(0, 256, 7)] + [
        (1, 3), (1, 3, 256), (0, 9, 300, 301)]
    kinds = KindMask(expansions, len(expansions), eos_id=EOS)
    rng = np.random.default_rng(9)
    for n_splits in (3, 30, 400):
        _, _, grammar = random_walk(rng, n_splits)
        grammar.rollback(grammar.n_tokens - 1)  # back before EOS: at a boundary
        for _ in range(2):  # at VSID_HI, then after a high byte at VSID_LO
            assert grammar.phase in (VSID_HI, VSID_LO)
            a, b = kinds.vsid_limits(grammar)
            fits = ((kinds.vsid_min < a) & (kinds.first_byte < b)
                    & kinds.mask(kinds.expected(grammar)))
            handle = grammar.snapshot()
            for vocab_id, run in enumerate(expansions):
                if run[0] < 256:  # a vsid byte first: kinds and limits decide exactly
                    assert fits[vocab_id] == grammar.push_run(run), (n_splits, run)
                    grammar.rollback(handle)
            grammar.push(grammar.allowed()[-2])  # the largest high byte


# ------------------------------------------------------------ coordinate bound
def test_bounded_random_walks_stay_inside():
    rng = np.random.default_rng(99)
    for _ in range(200):
        tokens, _, grammar = random_walk(rng, int(rng.integers(1, 30)), bound=0.25)
        for state in decode_tokens(tokens).iter_lods():
            assert np.abs(np.asarray(state.positions)).max() <= 0.25


def test_bounded_allowed_matches_accepts():
    rng = np.random.default_rng(5)
    grammar = Grammar(n_categories=1, bound=0.5)
    while len(grammar.splits) < 10:
        allowed = set(grammar.allowed())
        assert allowed == {t for t in range(grammar.vocab_size) if grammar.accepts(t)}
        options = sorted(allowed - {EOS})
        grammar.push(options[int(rng.integers(len(options)))])


def bounded_sequences():
    """Real sequences: the shared meshes and augmented procedural furniture."""
    from armesh.data.preprocess import augment
    from armesh.data.procedural import generate

    rng = np.random.default_rng(0)
    for path in SHARED_MESHES.glob("*.obj"):
        if path.stem != "stanford-bunny":
            yield path.stem, simplify_to(load(path)[0], 150)
    for category in ("chair", "table", "bench", "lamp"):
        for seed in range(3):
            sc = generate(category, seed)
            yield f"{category}{seed}", sc
            yield f"{category}{seed}+aug", augment(sc, rng)


def test_bound_rules_out_no_real_sequence():
    """With the training data's bound, every real sequence still decodes, all of it."""
    from armesh.data.preprocess import coordinate_bound

    bound = coordinate_bound(n_augment=1)
    for name, sc in bounded_sequences():
        tokens, _ = encode_psc(encode(sc))
        grammar = Grammar(bound=bound)
        for token in tokens.tolist():
            grammar.push(token)  # a TokenError names the position and the bound
        assert grammar.done, name


def test_bound_rejects_a_far_offset_and_a_far_midpoint():
    sc = simplify_to(load(SHARED_MESHES / "suzanne.obj")[0], 30)
    tokens, segments = encode_psc(encode(sc))
    start = segments[3][0]  # the third split: vsid (2), then offset bytes
    far = tokens.copy()
    far[start + 2] = 256 + 0x70  # high byte of x: exponent 28 -> |dx| >= 8192
    decode_tokens(far[:segments[3][1]].tolist() + [EOS])  # fine without a bound
    grammar = Grammar(bound=0.6)
    for token in far[:start + 2].tolist():
        grammar.push(token)
    with pytest.raises(TokenError, match="outside the bound"):
        grammar.push(int(far[start + 2]))
    # root x = 0.2, offset x = -0.15: the new vertex lands at 0.05 either way, but a
    # midpoint split moves the root to 0.35, inside 0.4 and outside 0.3
    from armesh.tokens.layout import FP16_0, MID0, VLABEL0, fp16_bytes

    offset = (FP16_0 + fp16_bytes([[-0.15, 0.0, 0.0]])[0]).tolist()
    for bound, ok in ((0.4, True), (0.3, False)):
        grammar = Grammar(bound=bound)
        for token in [BOS] + (FP16_0 + fp16_bytes([[0.2, 0.0, 0.0]])[0]).tolist():
            grammar.push(token)
        for token in [0, 0] + offset + [VLABEL0 + 1]:
            grammar.push(token)
        assert grammar.accepts(MID0 + 1) == ok and grammar.accepts(MID0)
