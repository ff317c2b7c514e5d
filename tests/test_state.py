"""The grammar state as a model input: teacher forcing and sampling see the same numbers."""

import numpy as np
import pytest
import torch

from armesh.data.datamodule import pack_rows
from armesh.data.procedural import generate
from armesh.generate.sampler import SampleSettings, sample
from armesh.geometry.gslim import encode, simplify_to
from armesh.geometry.io import load
from armesh.model.network import GPT, GPTConfig
from armesh.tokens.bpe import BPETokenizer
from armesh.tokens.grammar import EDGE, Grammar
from armesh.tokens.layout import ELABEL0, encode_psc, split_segments
from armesh.tokens.state import N_STATE, STATE_SIZES, base_states, grammar_state, id_states

from conftest import SHARED_MESHES


def real_sequences():
    """(name, base tokens, segments, category or None) of furniture and real meshes."""
    for i, category in enumerate(("chair", "table", "bench", "lamp")):
        for seed in range(2):
            yield f"{category}{seed}", *encode_psc(encode(generate(category, seed)), i), i
    for name in ("suzanne", "woody"):
        paths = list(SHARED_MESHES.glob(f"{name}*.obj"))
        if paths:
            sc = simplify_to(load(paths[0])[0], 200)
            yield name, *encode_psc(encode(sc)), None


@pytest.fixture(scope="module")
def sequences():
    return list(real_sequences())


@pytest.fixture(scope="module")
def tokenizer(sequences):
    items = [split_segments(t, s) for _, t, s, c in sequences if c is not None]
    return BPETokenizer.train(items, vocab_size=700, n_categories=4)


def test_base_states_match_the_live_grammar_at_every_token(sequences):
    for name, tokens, segments, category in sequences:
        states = base_states(tokens)
        grammar = Grammar(4 if category is not None else 0)
        assert states.shape == (len(tokens), N_STATE)
        for i, token in enumerate(tokens.tolist()):
            grammar.push(token)
            assert tuple(states[i]) == grammar_state(grammar), (name, i)
            assert (states[i] < STATE_SIZES).all()
        # a prefix that ends at a split boundary gives the prefix's states
        cut = segments[len(segments) // 2][1]
        np.testing.assert_array_equal(base_states(tokens[:cut]), states[:cut])


def test_states_say_what_the_split_needs(sequences):
    _, tokens, segments, _ = sequences[0]
    states = base_states(tokens)
    grammar = Grammar(4)
    for token in tokens[:segments[5][0] + 2].tolist():  # into the 5th split: vsid read
        grammar.push(token)
    code, tri_left, edge_left, vertices, edge_mask, *bins = states[segments[5][0] + 1]
    assert (tri_left, edge_left) == (len(grammar.star[1]), len(grammar.star[0]))
    assert vertices == 5 == grammar.n_vertices
    # the split vertex's position, 64 bins over [-0.55, 0.55] per coordinate, from 1
    position = np.array(grammar.replay.positions[grammar.vsid])
    assert np.abs(position).max() < 0.55
    np.testing.assert_array_equal(bins, np.floor((position + 0.55) / 1.1 * 64) + 1)
    assert (states[:segments[0][1], 5:] == 0).all()  # no split vertex in the root
    assert states[-1][0] == STATE_SIZES[0] - 1  # after EOS: done


def test_the_edge_mask_is_what_the_grammar_allows_next(sequences):
    """Before every edge label the fifth field names exactly the edge labels the grammar
    accepts (its own rule check, not the mask's code), and is 0 everywhere else."""
    n_restricted = 0
    for name, tokens, _, category in sequences:
        masks = base_states(tokens)[:, 4]
        grammar = Grammar(4 if category is not None else 0)
        for i, token in enumerate(tokens.tolist()):
            grammar.push(token)
            if grammar.phase == EDGE:
                accepted = {lab for lab in range(4) if grammar.accepts(ELABEL0 + lab)}
                assert accepted == {lab for lab in range(4) if masks[i] >> lab & 1}, (name, i)
                n_restricted += len(accepted) < 4
            else:
                assert masks[i] == 0, (name, i)
    assert n_restricted > 100  # the rules do bite in these sequences


def test_id_states_are_the_base_states_at_each_id_end(sequences, tokenizer):
    for name, tokens, segments, category in sequences:
        if category is None:
            continue
        ids = tokenizer.encode(tokens, segments)
        base = tokenizer.decode(ids)
        ends = tokenizer.id_ends(ids)
        assert len(ends) == len(ids) and ends[-1] == len(base) - 1
        np.testing.assert_array_equal(id_states(tokenizer, ids), base_states(base)[ends])


def test_packed_batches_carry_the_state_of_each_input_token(sequences, tokenizer):
    seqs = [tokenizer.encode(t, s) for _, t, s, c in sequences if c is not None]
    batches = list(pack_rows(seqs, 2048, 2, lambda ids: id_states(tokenizer, ids)))
    state, idx, doc = batches[0]["state"], batches[0]["idx"], batches[0]["doc_ids"]
    assert state.shape == (*idx.shape, N_STATE)
    first = doc[0] == 0
    np.testing.assert_array_equal(state[0][first].numpy(),
                                  id_states(tokenizer, seqs[0])[:-1])
    assert (state[doc == -1] == 0).all()
    assert "state" not in next(pack_rows(seqs, 2048, 2))


def small_model(tokenizer, grammar_state=True):
    torch.manual_seed(0)
    return GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=2, n_head=2, n_embd=32,
                         max_seq_len=2048, grammar_state=grammar_state)).eval()


def test_model_reads_the_state_and_insists_on_it(sequences, tokenizer):
    model = small_model(tokenizer)
    _, tokens, segments, _ = sequences[0]
    ids = tokenizer.encode(tokens, segments)
    x = torch.tensor(ids[None, :-1].astype(np.int64))
    state = torch.from_numpy(id_states(tokenizer, ids)[None, :-1])
    with torch.no_grad():
        full = model(x, state=state)
        other = model(x, state=torch.zeros_like(state))
        assert not torch.allclose(full, other)  # the state changes the prediction
        cache = model.new_cache(1, x.shape[1])  # incremental decoding gives the same
        head = model(x[:, :10], kv_cache=cache, state=state[:, :10])
        tail = [model(x[:, t:t + 1], kv_cache=cache, state=state[:, t:t + 1])
                for t in range(10, 40)]
    torch.testing.assert_close(torch.cat([head, *tail], 1), full[:, :40], atol=1e-4, rtol=1e-4)
    with pytest.raises(ValueError, match="needs the grammar state"):
        model(x)
    with pytest.raises(ValueError, match="no grammar-state input"):
        small_model(tokenizer, False)(x, state=state)
    with pytest.raises(ValueError, match="state has shape"):
        model(x, state=state[..., :2])


def test_a_model_reads_only_its_state_fields(sequences, tokenizer):
    """A checkpoint written before the later fields (no `state_fields` in its config)
    builds four tables and ignores the fields after them; a five-field model reads the
    allowed edge labels but not the position."""
    written_before = {k: v for k, v in small_model(tokenizer).cfg.to_dict().items()
                      if k != "state_fields"}
    model = GPT(GPTConfig.from_dict(written_before)).eval()
    assert len(model.transformer.wse) == 4
    five = GPT(GPTConfig.from_dict({**written_before, "state_fields": 5})).eval()
    full = small_model(tokenizer)
    assert len(full.transformer.wse) == N_STATE == 8
    _, tokens, segments, _ = sequences[0]
    ids = tokenizer.encode(tokens, segments)
    x = torch.tensor(ids[None, :-1].astype(np.int64))
    state = torch.from_numpy(id_states(tokenizer, ids)[None, :-1])
    assert (state[..., 4] > 0).any() and (state[..., 5:] > 0).any()
    no_mask, no_position = state.clone(), state.clone()
    no_mask[..., 4:] = 0
    no_position[..., 5:] = 0
    with torch.no_grad():
        torch.testing.assert_close(model(x, state=state), model(x, state=no_mask))
        torch.testing.assert_close(five(x, state=state), five(x, state=no_position))
        assert not torch.allclose(five(x, state=state), five(x, state=no_mask))
        assert not torch.allclose(full(x, state=state), full(x, state=no_position))
    with pytest.raises(ValueError, match="state_fields=9"):
        GPTConfig(vocab_size=10, n_layer=1, n_head=1, n_embd=8, state_fields=9)


class RecordingModel(torch.nn.Module):
    """A real GPT whose every state input is kept, to compare with teacher forcing."""

    def __init__(self, model):
        super().__init__()
        self.model, self.cfg, self.states = model, model.cfg, []

    def new_cache(self, *args, **kwargs):
        return self.model.new_cache(*args, **kwargs)

    def forward(self, idx, kv_cache=None, state=None):
        self.states.append(state.clone())
        return self.model(idx, kv_cache=kv_cache, state=state)


def test_sampler_feeds_the_states_teacher_forcing_sees(tokenizer):
    model = RecordingModel(small_model(tokenizer))
    samples = sample(model, tokenizer, 3, SampleSettings(max_tokens=200, batch_size=3, seed=2),
                     category=1, n_categories=4)
    fed = torch.cat(model.states, dim=1)  # (3, steps, N_STATE)
    assert any(len(s.psc.splits) > 3 for s in samples)
    for row, s in enumerate(samples):
        # the state after each input id (a budget cut keeps a prefix: those still match)
        expected = id_states(tokenizer, s.ids)[:-1]
        np.testing.assert_array_equal(fed[row, :len(expected)].numpy(), expected)
