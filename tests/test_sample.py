import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from armesh.tokens.bpe import BPETokenizer
from armesh.data.procedural import generate
from armesh.geometry.gslim import encode
from armesh.model.network import GPT, GPTConfig
from armesh.cli.main import build_parser
from armesh.generate.sampler import SAMPLING_DEFAULTS, SampleSettings, filtered_scores, sample
from armesh.tokens.layout import encode_psc, split_segments
from armesh.tokens.decode import decode_tokens
from armesh.tokens.grammar import Grammar

from conftest import assert_valid


@pytest.fixture(scope="module")
def tokenizer():
    shapes = [generate(c, s) for c in ("chair", "table", "bench", "lamp") for s in range(2)]
    seqs = [split_segments(*encode_psc(encode(sc), category=i % 4)) for i, sc in enumerate(shapes)]
    return BPETokenizer.train(seqs, vocab_size=800, n_categories=4)


@pytest.fixture(scope="module")
def untrained(tokenizer):
    torch.manual_seed(0)
    return GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=2, n_head=2, n_embd=32,
                         max_seq_len=1024)).eval()


def experiment_script(name):
    """experiments/NAME.py as a module (the study scripts are not a package)."""
    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def check(samples, tokenizer, n_categories=4):
    for s in samples:
        base = tokenizer.decode(np.array(s.ids))
        psc = decode_tokens(base, n_categories=n_categories)  # the grammar accepts it
        assert psc.splits == s.psc.splits
        state = psc.replay()  # every split checked against its star
        assert_valid(state)


def test_thousand_untrained_samples_are_valid(tokenizer, untrained):
    settings = SampleSettings(max_tokens=160, batch_size=125, seed=1)
    samples = sample(untrained, tokenizer, 1000, settings, category=2, n_categories=4)
    assert len(samples) == 1000
    check(samples, tokenizer)
    assert {s.stop for s in samples} <= {"eos", "budget"}
    assert sum(len(s.psc.splits) for s in samples) > 1000  # they do grow shapes


def test_early_stop_gives_exact_vertex_counts(tokenizer, untrained):
    for target in (1, 4, 8):
        settings = SampleSettings(max_vertices=target, min_vertices=target, max_tokens=1024,
                                  batch_size=16, seed=3)
        samples = sample(untrained, tokenizer, 16, settings, category=0, n_categories=4)
        check(samples, tokenizer)
        by_vertices = [s for s in samples if s.stop == "vertices"]
        assert len(by_vertices) >= 12, [(s.stop, s.psc.n_vertices) for s in samples]
        assert all(s.psc.n_vertices == target for s in by_vertices)
        assert all(s.psc.n_vertices < target for s in samples if s.stop != "vertices")


def test_streaming_callback_sees_every_level(tokenizer, untrained):
    seen = {}

    def on_level(row, replay):
        seen.setdefault(row, []).append(replay.n_vertices)

    settings = SampleSettings(max_vertices=8, min_vertices=8, max_tokens=1024, batch_size=4,
                              seed=5)
    samples = sample(untrained, tokenizer, 4, settings, category=1, n_categories=4,
                     on_level=on_level)
    for row, s in enumerate(samples):
        if s.stop == "vertices":
            assert seen[row] == list(range(1, 9))


def test_seeded_and_filters(tokenizer, untrained):
    settings = SampleSettings(max_tokens=96, batch_size=8, seed=7, top_k=20, top_p=0.9,
                              temperature=0.8)
    a = sample(untrained, tokenizer, 8, settings, category=3, n_categories=4)
    b = sample(untrained, tokenizer, 8, settings, category=3, n_categories=4)
    assert [s.ids for s in a] == [s.ids for s in b]
    check(a, tokenizer)
    scores = filtered_scores(torch.tensor([[0.0, 1.0, 2.0, 3.0]]), SampleSettings(top_k=2))
    assert torch.isinf(scores[0, :2]).all() and torch.isfinite(scores[0, 2:]).all()
    scores = filtered_scores(torch.tensor([[0.0, 0.0, 10.0]]), SampleSettings(top_p=0.5))
    assert torch.isfinite(scores).sum() == 1


def test_geometry_temperature_cools_only_the_coordinate_bytes(tokenizer, untrained):
    """Near zero, an id drawn where a coordinate byte comes next is the model's argmax
    given the context: the root (nothing before it is random) agrees across seeds, while
    the labels keep `temperature` and still vary. (An id drawn at a vsid may carry offset
    bytes too, merged by BPE: it keeps `temperature`.)"""
    def run(seed, geometry_temperature):
        settings = SampleSettings(max_tokens=120, min_vertices=2, batch_size=8, seed=seed,
                                  geometry_temperature=geometry_temperature)
        samples = sample(untrained, tokenizer, 8, settings, category=1, n_categories=4)
        check(samples, tokenizer)
        return samples

    cold = run(0, 1e-6) + run(1, 1e-6)
    assert all(s.psc.splits for s in cold)
    assert len({s.psc.root for s in cold}) == 1
    assert len({tuple(s.ids) for s in cold}) > len(cold) // 2  # the labels still vary
    warm = run(0, None) + run(1, None)
    assert len({s.psc.root for s in warm}) > 1
    with pytest.raises(ValueError, match="geometry_temperature"):
        SampleSettings(geometry_temperature=0)


def test_label_temperature_warms_only_the_labels(tokenizer, untrained):
    """Everything else near zero, only the labels and midpoint flags vary: the root (drawn
    before any label) is the same across seeds while the splits differ; with the labels
    cold too, every seed gives the same sample."""
    def run(seed, label_temperature):
        settings = SampleSettings(temperature=1e-6, label_temperature=label_temperature,
                                  max_tokens=120, min_vertices=2, batch_size=8, seed=seed)
        samples = sample(untrained, tokenizer, 8, settings, category=1, n_categories=4)
        check(samples, tokenizer)
        assert all(s.info["settings"]["label_temperature"] == label_temperature
                   for s in samples)
        return samples

    warm = run(0, 1.0) + run(1, 1.0)
    assert all(s.psc.splits for s in warm)
    assert len({s.psc.root for s in warm}) == 1
    assert len({tuple(s.ids) for s in warm}) > len(warm) // 2
    cold = run(0, None) + run(1, None)
    assert len({tuple(s.ids) for s in cold}) == 1
    with pytest.raises(ValueError, match="label_temperature"):
        SampleSettings(label_temperature=0)


def plain_scores(model, samples) -> list[float]:
    """Each sample's mean NLL of the drawn ids after BOS and its category, from one plain
    forward pass (no grammar state), computed apart from armesh.generate.rank."""
    scores = []
    with torch.no_grad():
        for s in samples:
            drawn = s.ids if s.stop == "eos" else s.ids[:-1]  # the sampler's EOS: not drawn
            logits = model(torch.tensor([drawn[:-1]]))[0]
            nll = torch.nn.functional.cross_entropy(logits, torch.tensor(drawn[1:]),
                                                    reduction="none")
            scores.append(float(nll[1:].mean()))
    return scores


def test_rerank_keeps_the_likeliest_candidate_of_each_group(tokenizer, untrained):
    """rerank=k draws the n * k samples plain sampling draws with the same seed and keeps,
    of each k consecutive ones, the one with the lowest mean NLL per drawn id under the
    model's raw distribution (recomputed here from one plain forward pass each)."""
    k, n = 3, 4
    plain_settings = SampleSettings(max_tokens=120, min_vertices=2, batch_size=8, seed=3)
    plain = sample(untrained, tokenizer, n * k, plain_settings, category=1, n_categories=4)
    ranked = sample(untrained, tokenizer, n, replace(plain_settings, rerank=k), category=1,
                    n_categories=4)
    check(ranked, tokenizer)
    scores = plain_scores(untrained, plain)  # the drawn ids after BOS and the category
    picks = [int(np.argmin(scores[g * k:(g + 1) * k])) for g in range(n)]
    assert [s.ids for s in ranked] == [plain[g * k + i].ids for g, i in enumerate(picks)]
    assert any(picks)  # not always the first candidate
    for g, s in enumerate(ranked):
        assert s.info["settings"]["rerank"] == k
        assert s.info["candidates"]["n"] == k
        assert np.allclose(s.info["candidates"]["mean_nll"], scores[g * k:(g + 1) * k],
                           atol=1e-3)
        assert s.info["mean_nll"] == pytest.approx(min(scores[g * k:(g + 1) * k]), abs=1e-3)
    with pytest.raises(ValueError, match="rerank"):
        SampleSettings(rerank=0)
    with pytest.raises(ValueError, match="on_level"):
        sample(untrained, tokenizer, 1, replace(plain_settings, rerank=2), category=1,
               n_categories=4, on_level=lambda row, replay: None)


def test_rerank_does_not_score_the_eos_the_sampler_appends(tokenizer, untrained):
    """A candidate stopped at its vertex cap ends in an EOS the model did not draw: its
    score leaves that id out (charging it would rank every cut candidate below one that
    stopped by itself)."""
    k, n = 3, 4
    base = SampleSettings(max_tokens=120, min_vertices=2, max_vertices=4, batch_size=8, seed=3)
    plain = sample(untrained, tokenizer, n * k, base, category=1, n_categories=4)
    assert {s.stop for s in plain} == {"eos", "vertices"}
    ranked = sample(untrained, tokenizer, n, replace(base, rerank=k), category=1,
                    n_categories=4)
    scores = plain_scores(untrained, plain)
    picks = [int(np.argmin(scores[g * k:(g + 1) * k])) for g in range(n)]
    assert [s.ids for s in ranked] == [plain[g * k + i].ids for g, i in enumerate(picks)]
    for g, s in enumerate(ranked):
        assert np.allclose(s.info["candidates"]["mean_nll"], scores[g * k:(g + 1) * k],
                           atol=1e-3)
    from armesh.generate.rank import closed_by_sampler, mean_nll
    cut = next(s for s in plain if s.stop == "vertices")
    assert closed_by_sampler(cut.stop) and not closed_by_sampler("eos")
    assert mean_nll(untrained, cut.ids, tokenizer, 2, closed=True) == pytest.approx(
        plain_scores(untrained, [cut])[0], abs=1e-4)
    assert mean_nll(untrained, cut.ids, tokenizer, 2) != pytest.approx(
        mean_nll(untrained, cut.ids, tokenizer, 2, closed=True), abs=1e-3)
    assert mean_nll(untrained, cut.ids[:3], tokenizer, 2, closed=True) == float("inf")


def test_rerank_branch_continues_one_shared_draw(tokenizer, untrained):
    """With rerank_branch N every kept shape begins with the draw plain sampling makes up
    to N vertices (same seed), and is the likeliest of its k continuations."""
    k, n, branch = 3, 4, 4
    base = SampleSettings(max_tokens=160, min_vertices=8, batch_size=8, seed=5)
    trunks = sample(untrained, tokenizer, n, replace(base, max_vertices=branch), category=2,
                    n_categories=4)
    ranked = sample(untrained, tokenizer, n, replace(base, rerank=k, rerank_branch=branch),
                    category=2, n_categories=4)
    check(ranked, tokenizer)
    with torch.no_grad():
        for trunk, s in zip(trunks, ranked):
            assert trunk.stop == "vertices" and s.psc.n_vertices > branch
            assert s.ids[:len(trunk.ids) - 1] == trunk.ids[:-1]  # the trunk, its EOS dropped
            assert s.info["candidates"]["n"] == k
            assert float(plain_scores(untrained, [s])[0]) == pytest.approx(
                min(s.info["candidates"]["mean_nll"]), abs=1e-3)
    assert len({tuple(s.ids) for s in ranked}) == n
    with pytest.raises(ValueError, match="rerank_branch"):
        sample(untrained, tokenizer, 1, replace(base, rerank=2, rerank_branch=3), category=2,
               n_categories=4, prompt=ranked[0].ids[2:len(trunks[0].ids) - 1])


def test_spread_pick_refuses_candidates_near_a_kept_one():
    """Two tight pairs and a loner: in score order, a candidate within tau of a kept one
    is refused; a pass that ends short fills up with the refused, lowest score first."""
    from armesh.generate.rank import spread_pick
    at = np.array([0.0, 0.1, 5.0, 5.1, 9.0])
    distances = np.abs(at[:, None] - at[None, :])
    scores = [0.3, 0.1, 0.2, 0.5, np.inf]  # the loner was cut back to its prompt
    kept, tau = spread_pick(scores, distances, 3, 0.2)
    assert tau == pytest.approx(np.quantile(distances[np.triu_indices(5, 1)], 0.2))
    assert 0.1 < tau < 4 and kept == [1, 2, 4]  # 0 and 3 lie within tau of 1 and 2
    assert spread_pick(scores, distances, 4, 0.2)[0] == [1, 2, 4, 0]  # filled: 0 before 3
    assert spread_pick(scores, distances, 3, 0.0)[0] == [1, 2, 0]  # tau = the closest pair
    for bad in ({"n": 6, "quantile": 0.2}, {"n": 3, "quantile": 1.0}):
        with pytest.raises(ValueError, match="spread_pick"):
            spread_pick(scores, distances, **bad)


def test_trade_pick_gives_up_likelihood_only_for_distance_up_to_tau():
    """Weight 0 keeps the likeliest; a weight keeps a farther candidate over a likelier
    repeat; the bonus stops at tau, so a far outlier does not beat a shape tau away;
    infinite scores come last."""
    from armesh.generate.rank import trade_pick
    at = np.array([0.0, 0.1, 5.0, 5.1, 9.0])
    distances = np.abs(at[:, None] - at[None, :])
    scores = [0.15, 0.1, 0.3, 0.5, np.inf]
    kept, tau = trade_pick(scores, distances, 5, 0.0)
    assert kept == [1, 0, 2, 3, 4] and tau == pytest.approx(4.95)
    assert trade_pick(scores, distances, 3, 2.0)[0] == [1, 2, 0]  # 0 repeats 1
    assert trade_pick(scores, distances, 5, 2.0)[0] == [1, 2, 0, 3, 4]
    at = np.array([0.0, 0.1, 10.0, 11.0, 100.0])
    distances = np.abs(at[:, None] - at[None, :])
    assert trade_pick([0.1, 0.2, 0.3, 0.4, 0.5], distances, 2, 5.0)[0] == [0, 2]
    for bad in ({"n": 6, "weight": 1.0}, {"n": 3, "weight": -1.0}):
        with pytest.raises(ValueError, match="trade_pick"):
            trade_pick(scores, np.zeros((5, 5)), **bad)


def test_local_pick_ranks_only_among_look_alikes():
    """Two shapes drawn four times each, interleaved: groups of consecutive draws keep two
    of the likelier shape; neighbourhoods keep the likeliest of each shape."""
    from armesh.generate.rank import local_pick
    at = np.array([0.0, 10.0, 0.1, 10.1, 0.2, 10.2, 0.3, 50.0])
    distances = np.abs(at[:, None] - at[None, :])
    scores = [0.1, 0.5, 0.6, 0.7, 0.2, 0.9, 0.8, 0.4]
    assert [int(np.argmin(scores[g:g + 4])) + g for g in (0, 4)] == [0, 4]  # both near 0
    assert local_pick(scores, distances, 4) == [0, 7]
    assert local_pick(scores, distances, 1) == list(range(8))
    with pytest.raises(ValueError, match="local_pick"):
        local_pick(scores, distances, 3)


def test_rerank_spread_picks_the_pool_apart(tokenizer, untrained, tmp_path, monkeypatch):
    """rerank_spread q keeps, of the n * k draws plain sampling makes with the same seed,
    the n that spread_pick keeps under scores recomputed here from one plain forward pass
    each, in draw order; each records its rank, the pool's size and the threshold. The
    study script that compares pickers on one written pool keeps the same ones."""
    from armesh.generate.rank import candidate_distances, local_pick, spread_pick, trade_pick
    k, n, q = 3, 4, 0.5
    base = SampleSettings(max_tokens=120, min_vertices=2, batch_size=8, seed=3)
    plain = sample(untrained, tokenizer, n * k, base, category=1, n_categories=4)
    spread = sample(untrained, tokenizer, n, replace(base, rerank=k, rerank_spread=q),
                    category=1, n_categories=4)
    check(spread, tokenizer)
    scores = plain_scores(untrained, plain)
    distances = candidate_distances([s.lod() for s in plain])
    kept, tau = spread_pick(scores, distances, n, q)
    assert [s.ids for s in spread] == [plain[i].ids for i in sorted(kept)]
    assert sorted(kept) != sorted(np.argsort(scores)[:n].tolist())  # not the n likeliest
    for s, i in zip(spread, sorted(kept)):
        assert s.info["settings"]["rerank_spread"] == q
        assert s.info["candidates"]["n"] == n * k and s.info["candidates"]["tau"] == tau
        assert s.info["candidates"]["rank"] == int(np.argsort(scores).tolist().index(i))
        assert s.info["mean_nll"] == pytest.approx(scores[i], abs=1e-3)
    from armesh.generate.writer import write_samples
    rows = write_samples(plain, tmp_path, ratios=[1.0], category_names=["c0", "c1", "c2", "c3"],
                         pictures=False)
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "experiments"))
    study = importlib.import_module("pool_picks")
    chosen = study.picks(rows, scores, tmp_path, n, k, [q], [1.0], local=True)
    assert chosen[f"spread-{q:g}"] == sorted(kept)
    assert chosen["trade-1"] == sorted(trade_pick(scores, distances, n, 1.0)[0])
    assert chosen["local"] == sorted(local_pick(scores, distances, k))
    grouped = sample(untrained, tokenizer, n, replace(base, rerank=k), category=1,
                     n_categories=4)
    assert [plain[i].ids for i in chosen["group"]] == [s.ids for s in grouped]
    with pytest.raises(ValueError, match="rerank_spread"):
        SampleSettings(rerank_spread=1.0)
    with pytest.raises(ValueError, match="rerank_spread"):
        sample(untrained, tokenizer, 1, replace(base, rerank=2, rerank_spread=q,
                                                rerank_branch=3), category=1, n_categories=4)


def test_coarse_temperature_cools_only_the_coarse_levels(tokenizer, untrained):
    """Near zero below 3 vertices, the root and the first two splits are the model's
    argmax given the category (the same across seeds) while the finer splits still vary;
    coarse_vertices=0 leaves every draw as it was."""
    def run(seed, **coarse):
        settings = SampleSettings(max_tokens=160, min_vertices=6, batch_size=8, seed=seed,
                                  **coarse)
        samples = sample(untrained, tokenizer, 8, settings, category=1, n_categories=4)
        check(samples, tokenizer)
        return samples

    cold = run(0, coarse_temperature=1e-6, coarse_vertices=3) + run(
        1, coarse_temperature=1e-6, coarse_vertices=3)
    assert all(len(s.psc.splits) >= 5 for s in cold)
    assert len({(s.psc.root, *s.psc.splits[:2]) for s in cold}) == 1
    assert len({tuple(s.psc.splits[2:5]) for s in cold}) > len(cold) // 2
    warm = run(0)
    assert len({(s.psc.root, *s.psc.splits[:2]) for s in warm}) > 1
    off = run(0, coarse_temperature=1e-6, coarse_vertices=0)
    assert [s.ids for s in off] == [s.ids for s in warm]
    with pytest.raises(ValueError, match="coarse_temperature"):
        SampleSettings(coarse_temperature=0)
    with pytest.raises(ValueError, match="coarse_vertices"):
        SampleSettings(coarse_vertices=-1)


def test_bad_arguments(tokenizer, untrained):
    with pytest.raises(ValueError, match="category"):
        sample(untrained, tokenizer, 1, category=9, n_categories=4)
    with pytest.raises(ValueError, match="temperature"):
        SampleSettings(temperature=0)
    assert SampleSettings(stop_ratio=0.25, expected_vertices=40).max_vertices == 10
    with pytest.raises(ValueError, match="expected_vertices"):
        SampleSettings(stop_ratio=0.5)
    # a 0 would otherwise read as "no limit" (the sampler's `or`), and a batch of 0 loops
    for name, value in (("top_k", 0), ("max_tokens", 1), ("max_vertices", 0),
                        ("expected_vertices", 0), ("min_vertices", -1), ("batch_size", 0)):
        with pytest.raises(ValueError, match=f"{name} must be >= "):
            SampleSettings(**{name: value})
    SampleSettings(top_k=1, max_tokens=2, max_vertices=1, min_vertices=0, batch_size=1)


def test_prompt_is_kept_and_pinned_vertices_stay(tokenizer, untrained):
    from armesh.geometry.gslim import simplify_to
    from armesh.apps.refine import make_prompt

    coarse = simplify_to(generate("table", 3), 12)
    prompt = make_prompt(coarse, tokenizer, category=1)
    for pin in (True, False):
        settings = SampleSettings(max_tokens=400, min_vertices=13, max_vertices=30, seed=4,
                                  batch_size=8)
        samples = sample(untrained, tokenizer, 8, settings, category=1, n_categories=4,
                         prompt=prompt.ids, pin_prompt=pin)
        check(samples, tokenizer)
        prompt_level = prompt.psc.lod().vertices
        moved = []
        for s in samples:
            assert s.ids[2:2 + len(prompt.ids)] == prompt.ids
            assert s.psc.n_vertices > 12
            assert s.psc.splits[:11] == decode_tokens(
                tokenizer.decode(np.array(s.ids)), 4).splits[:11]
            final = s.psc.lod().vertices[:12]
            at_prompt = s.psc.lod(n_vertices=12).vertices
            assert np.abs(at_prompt - prompt_level).max() < 1e-3  # fp16 offsets only
            moved.append(np.abs(final - at_prompt).max())
            if pin:
                assert not any(sp.midpoint for sp in s.psc.splits[11:] if sp.vsid < 12)
        assert (max(moved) == 0.0) == pin  # an untrained model moves them when allowed


def test_bad_prompt(tokenizer, untrained):
    settings = SampleSettings(max_tokens=100)
    with pytest.raises(ValueError, match="does not fit the grammar"):
        sample(untrained, tokenizer, 1, settings, category=0, n_categories=4,
               prompt=[tokenizer.eos_id])
    with pytest.raises(ValueError, match="no room"):
        sample(untrained, tokenizer, 1, settings, category=0, n_categories=4,
               prompt=[0] * 200)


def test_first_token_follows_the_masked_distribution(tokenizer, untrained):
    """Rejection sampling over the kind mask is exact: compare with softmax over the
    valid entries (the trie's exact mask), by a chi-square test on the likeliest ones.
    The untrained logits are nearly flat, so a low temperature gives them a shape."""
    from scipy.stats import chisquare

    from armesh.tokens.grammar import Grammar, VocabularyTrie
    from armesh.tokens.layout import BOS, CATEGORY0

    grammar = Grammar(4)
    grammar.push(BOS)
    grammar.push(CATEGORY0 + 1)
    valid = np.zeros(tokenizer.vocab_size, dtype=bool)
    valid[:tokenizer.n_bpe] = VocabularyTrie(tokenizer.expansions).mask(grammar)
    prefix = torch.tensor([[tokenizer.bos_id, tokenizer.category_id(1)]])
    with torch.no_grad():
        logits = untrained(prefix)[0, -1].double().numpy() / 0.05
    p = np.where(valid, np.exp(logits - logits[valid].max()), 0.0)
    p /= p.sum()
    settings = SampleSettings(temperature=0.05, max_vertices=1, max_tokens=12, batch_size=1000,
                              seed=11)
    n = 4000
    firsts = np.array([s.ids[2] for s in sample(untrained, tokenizer, n, settings, category=1,
                                                n_categories=4)])
    assert valid[firsts].all()
    top = np.argsort(p)[::-1][:12]
    observed = [np.sum(firsts == t) for t in top] + [np.sum(~np.isin(firsts, top))]
    expected = [n * p[t] for t in top] + [n * (1 - p[top].sum())]
    assert chisquare(observed, expected).pvalue > 1e-3


def test_bounded_pattern_cache_gives_the_same_samples(tokenizer, untrained, monkeypatch):
    import armesh.generate.sampler as sampler

    settings = SampleSettings(max_tokens=120, batch_size=8, seed=3)
    a = sample(untrained, tokenizer, 8, settings, category=0, n_categories=4)
    monkeypatch.setattr(sampler, "MAX_PATTERNS", 12)
    b = sample(untrained, tokenizer, 8, settings, category=0, n_categories=4)
    assert [s.ids for s in a] == [s.ids for s in b]


def test_bound_keeps_every_vertex_inside(tokenizer, untrained):
    """An untrained model samples wild fp16 bytes; the bound keeps every level inside."""
    settings = SampleSettings(max_tokens=300, batch_size=32, seed=4)
    wild = sample(untrained, tokenizer, 32, settings, category=1, n_categories=4)
    assert max(np.abs(s.psc.lod().vertices).max() for s in wild) > 1.0  # the test can fail
    bounded = sample(untrained, tokenizer, 32, replace(settings, bound=0.52), category=1,
                     n_categories=4)
    check(bounded, tokenizer)
    for s in bounded:
        for state in s.psc.iter_lods():
            assert np.abs(np.asarray(state.positions)).max() <= 0.52


def test_sample_categories_in_equal_blocks(tokenizer, untrained):
    from armesh.generate.sampler import category_counts, sample_categories

    assert category_counts(10, 4) == [3, 3, 2, 2]
    settings = SampleSettings(max_tokens=64, batch_size=8, seed=0)
    samples = sample_categories(untrained, tokenizer, 10, settings, [0, 1, 2, 3], 4)
    assert [s.category for s in samples] == [0, 0, 0, 1, 1, 1, 2, 2, 3, 3]
    first = sample(untrained, tokenizer, 3, settings, category=0, n_categories=4)
    assert [s.ids for s in samples[:3]] == [s.ids for s in first]  # block 0: the given seed


def test_checkpoint_sampling_defaults_yield_to_given_options():
    from armesh.generate.sampler import settings_for
    from armesh.model.checkpoint import CheckpointInfo

    info = CheckpointInfo(model={}, tokenizer_json="", tokenizer_sha256="", penalties=(0, 1, 1),
                          categories=[], conditional=False, n_categories=0, cache_key="",
                          cache_dir="", bound=0.5, sampling={"top_p": 0.9, "temperature": 0.8,
                                                             "unknown": 1})
    settings = settings_for(info, top_p=None, temperature=0.5, seed=3)
    assert (settings.top_p, settings.temperature, settings.seed) == (0.9, 0.5, 3)
    assert settings.geometry_temperature is None
    info.sampling["geometry_temperature"] = 0.5
    assert settings_for(info).geometry_temperature == 0.5
    assert settings_for(info, geometry_temperature=0.7).geometry_temperature == 0.7
    info.sampling["label_temperature"] = 0.4
    assert settings_for(info).label_temperature == 0.4
    assert settings_for(info, label_temperature=0.6).label_temperature == 0.6
    assert settings_for(info).rerank == 1  # checkpoints from before the option
    info.sampling["rerank"] = 4
    assert settings_for(info).rerank == 4 and settings_for(info, rerank=2).rerank == 2
    assert settings_for(info).rerank_branch == 0
    assert settings_for(info).rerank_spread == 0.0
    info.sampling.update(coarse_temperature=0.5, coarse_vertices=24)
    coarse = settings_for(info, coarse_vertices=12)
    assert (coarse.coarse_temperature, coarse.coarse_vertices) == (0.5, 12)
    assert settings_for(info, top_p=0.7).top_p == 0.7
    assert settings_for(info).keep_eos is False
    info.sampling["keep_eos"] = True
    assert settings_for(info).keep_eos and not settings_for(info, keep_eos=False).keep_eos


def test_token_prefix_cuts_to_the_last_complete_split(tokenizer, untrained):
    settings = SampleSettings(max_tokens=200, batch_size=8, seed=5)
    for s in sample(untrained, tokenizer, 8, settings, category=1, n_categories=4):
        base_lengths = [6] + [9 + len(split.topo) for split in s.psc.splits]
        ends = np.cumsum(base_lengths)
        for fraction in (0.1, 0.2, 0.5, 1.0):
            n = int(np.ceil(fraction * len(s.ids)))
            covered = sum(len(tokenizer.expansions[t]) for t in s.ids[2:n]
                          if t < tokenizer.n_bpe)
            k = max(0, int((ends <= covered).sum()) - 1)
            prefix = s.token_prefix(fraction)
            assert prefix.n_vertices == s.psc.lod(n_vertices=1 + k).n_vertices
        assert s.token_prefix(1.0).n_vertices == s.psc.n_vertices
        assert s.lod(0.5).n_vertices == s.psc.lod(ratio=0.5).n_vertices


def merge_pairs_inside_splits(id_lists, tokenizer, n_categories=4):
    """(pairs, forced): how many adjacent BPE ids inside one split have a merge rule (the
    encoder never leaves one), and how many of those came where every id the grammar
    accepted was a merge partner of the one before."""
    followers, pairs, forced = tokenizer.merge_followers(), 0, 0
    for ids in id_lists:
        grammar = Grammar(n_categories)
        previous = None
        for i in ids:
            if i >= tokenizer.n_bpe:  # BOS, category, EOS
                grammar.push_run([int(t) for t in tokenizer.decode([i])])
                previous = None
                continue
            if previous is not None and i in followers[previous]:
                pairs += 1
                forced += all(c in followers[previous] for c in accepted(grammar, tokenizer))
            assert grammar.push_run(tokenizer.expansions[i])
            previous = None if grammar.at_boundary else i
    return pairs, forced


def accepted(grammar, tokenizer):
    """The BPE ids whose whole expansion the grammar accepts next."""
    ids = []
    for c, run in enumerate(tokenizer.expansions):
        handle = grammar.snapshot()
        if grammar.push_run(run):
            ids.append(c)
            grammar.rollback(handle)
    return ids


def test_canonical_sampling_never_draws_a_pair_bpe_would_merge(tokenizer, untrained):
    """The encoder never leaves a merge pair inside a split, so the sampler draws one
    only where nothing else fits (an untrained model walks into a few such spots)."""
    shapes = [generate(c, s) for c in ("chair", "lamp") for s in range(2, 4)]
    encoded = [tokenizer.encode(*encode_psc(encode(sc), category=i)) for i, sc in
               enumerate(shapes)]
    assert sum(map(len, tokenizer.merge_followers())) > 100
    assert merge_pairs_inside_splits(encoded, tokenizer) == (0, 0)  # what training sees
    settings = SampleSettings(max_tokens=400, batch_size=16, seed=4)
    free = sample(untrained, tokenizer, 16, replace(settings, canonical=False), category=1,
                  n_categories=4)
    free_pairs, free_forced = merge_pairs_inside_splits([s.ids for s in free], tokenizer)
    canonical = sample(untrained, tokenizer, 16, settings, category=1, n_categories=4)
    check(canonical, tokenizer)
    pairs, forced = merge_pairs_inside_splits([s.ids for s in canonical], tokenizer)
    assert pairs == forced < free_pairs
    assert sum(len(s.psc.splits) for s in canonical) > 50


def test_keep_eos_lets_the_model_stop_where_top_p_would_cut_eos(tokenizer):
    """A real network whose head scores every id 0 and EOS -0.5: at a split boundary EOS
    is the least likely of the allowed ids, under 10% once a few vsids fit, so a 0.9
    nucleus drops it at every boundary and each shape runs to the budget; with keep_eos
    EOS keeps its score and the model's stop probability ends shapes."""
    torch.manual_seed(0)
    model = GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=1, n_head=2, n_embd=16,
                          max_seq_len=512, tie_embeddings=False)).eval()
    model.lm_head = torch.nn.Linear(16, tokenizer.vocab_size)
    with torch.no_grad():
        model.lm_head.weight.zero_()
        model.lm_head.bias.zero_()
        model.lm_head.bias[tokenizer.eos_id] = -0.5

    def stops(keep_eos):
        settings = SampleSettings(max_tokens=400, min_vertices=8, batch_size=32, seed=2,
                                  top_p=0.9, keep_eos=keep_eos)
        samples = sample(model, tokenizer, 32, settings, category=0, n_categories=4)
        check(samples, tokenizer)
        return [s.stop for s in samples]

    assert stops(False).count("eos") == 0
    assert stops(True).count("eos") >= 8
    scores = filtered_scores(torch.tensor([[0.0, 0.0, 10.0]]),
                             SampleSettings(top_p=0.5, keep_eos=True), eos_id=0)
    assert torch.isfinite(scores[0]).tolist() == [True, False, True]


def test_sampling_keys_agree_across_config_cli_and_study_script():
    """The checkpoint's sampling keys are listed once (SAMPLING_DEFAULTS): conf/train.yaml
    sets exactly those, and every key the sampling study varies is a generate option."""
    root = Path(__file__).resolve().parents[1]
    assert list(OmegaConf.load(root / "conf" / "train.yaml").sampling) == list(SAMPLING_DEFAULTS)
    study = experiment_script("sampling_settings")
    parser = build_parser()
    values = {"keep_eos": ("true", True), "top_k": ("5", 5), "max_vertices": ("100", 100),
              "coarse_vertices": ("24", 24), "rerank": ("4", 4), "rerank_branch": ("24", 24),
              "rerank_spread": ("0.25", 0.25)}
    for key in study.FLAGS:
        text, expected = values.get(key, ("0.5", 0.5))
        args = parser.parse_args(["generate", "model.ckpt", "-o", "out",
                                  *study.flag_args(key, text)])
        assert getattr(args, key) == expected, key
    off = parser.parse_args(["generate", "model.ckpt", "-o", "out",
                             *study.flag_args("keep_eos", "false")])
    assert off.keep_eos is False


def test_loss_by_kind_counts_vertices_and_ids_of_real_sequences(tokenizer):
    """The vocabulary study compares runs by NLL per VERTEX (a BPE id's size depends on the
    vocabulary); its vertex count, read from the ids' vsid bytes, must be the shape's."""
    from armesh.generate.rank import token_nll
    torch.manual_seed(0)
    untrained = GPT(GPTConfig(vocab_size=tokenizer.vocab_size, n_layer=1, n_head=2, n_embd=16,
                              max_seq_len=4096)).eval()
    study = experiment_script("loss_by_kind")
    pscs = [encode(generate(c, 7)) for c in ("bench", "lamp")]
    sequences = [tokenizer.encode(*encode_psc(psc, category=i)) for i, psc in enumerate(pscs)]
    summary = study.summarize(untrained, tokenizer, sequences)
    vertices = [1 + len(psc.splits) for psc in pscs]
    assert min(vertices) > 20
    nll = [token_nll(untrained, [int(t) for t in ids], tokenizer) for ids in sequences]
    assert summary["nll_per_vertex"] == pytest.approx(
        np.mean([float(x.sum()) / v for x, v in zip(nll, vertices)]), rel=1e-6)
    assert summary["ids_per_vertex"] == pytest.approx(
        np.mean([(len(ids) - 1) / v for ids, v in zip(sequences, vertices)]))
    # every predicted id is charged to a kind but the category token after BOS
    assert sum(k["tokens"] for k in summary["by_kind"].values()) == sum(map(len, nll)) - 2


def test_loss_by_kind_spreads_real_sequences_over_categories_and_drops_the_samplers_eos(
        tiny_checkpoint):
    """The study compares real sequences with the model's own samples (an equal share per
    category), so its real ones must not be the split's head (one category), and a
    sample's NLL must not count the EOS the sampler adds to a cut sequence."""
    import json

    from armesh.data.datamodule import TokenShards
    from armesh.model.checkpoint import load_checkpoint
    study = experiment_script("loss_by_kind")
    _, tokenizer, info = load_checkpoint(tiny_checkpoint)
    records = list(TokenShards(info.cache_dir, "train", shuffle=False).samples(with_info=True))
    present = {meta["category"] for _, meta in records}
    assert records[0][1]["category"] == records[1][1]["category"]  # the head is one category
    picked = [ids for group in study.per_category(info.cache_dir, "train", 4,
                                                  info.n_categories).values() for ids in group]
    first = tokenizer.category_id(0)
    assert len(picked) == len(present) > 1
    assert len({int(ids[1]) - first for ids in picked}) == len(present)
    files = sorted((tiny_checkpoint.parents[1] / "samples").glob("sample_*.ids.json"))
    assert files
    for path in files:
        record = json.loads(path.read_text())
        ids = [int(t) for t in record["ids"]]
        assert ids[-1] == tokenizer.eos_id  # the written sequence is always closed
        drawn = study.drawn_ids(record, tokenizer.eos_id)
        assert drawn == (ids if record["sampling"]["stop"] == "eos" else ids[:-1])
    assert any(json.loads(p.read_text())["sampling"]["stop"] != "eos" for p in files)


def test_loss_by_kind_rows_per_category_pool_back_to_the_split(tiny_checkpoint):
    """`--by-category` adds a row per category; each is its sequences' own summary, and
    together they hold the pooled row's sequences and per-kind totals."""
    from armesh.model.checkpoint import load_checkpoint
    study = experiment_script("loss_by_kind")
    model, tokenizer, info = load_checkpoint(tiny_checkpoint)
    model.eval()
    groups = study.per_category(info.cache_dir, "train", 4, info.n_categories)
    seqs = [ids for group in groups.values() for ids in group]
    categories = [c for c, group in groups.items() for _ in group]
    rows = study.summaries(model, tokenizer, "train", seqs, categories, by_category=True)
    assert list(rows) == ["train"] + [f"train, {c}" for c in groups]
    for category, group in groups.items():
        alone = study.summarize(model, tokenizer, group)
        assert rows[f"train, {category}"]["nll_per_vertex"] == pytest.approx(
            alone["nll_per_vertex"])
    for kind in study.KINDS:
        parts = [rows[f"train, {c}"]["by_kind"][kind] for c in groups]
        assert sum(p["tokens"] for p in parts) == rows["train"]["by_kind"][kind]["tokens"]
        assert sum(p["share_of_loss"] for p in parts) == pytest.approx(
            rows["train"]["by_kind"][kind]["share_of_loss"])
    assert list(study.summaries(model, tokenizer, "val", seqs, categories, False)) == ["val"]


def test_eos_peak_cuts_each_sample_at_its_likeliest_stop(tiny_checkpoint, tmp_path,
                                                         monkeypatch):
    """The EOS-peak study cuts a drawn sample back to the boundary of highest P(EOS) (ties:
    the earliest; at least `floor` vertices where any boundary has them): the cut file is
    the drawn PSC's prefix of that many vertices, and the vertex counts it reads from a
    cache's ids are the decoded shapes'."""
    import json

    from armesh.data.datamodule import decoded_records
    from armesh.geometry.psc import PSC
    from armesh.model.checkpoint import load_checkpoint
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[1] / "experiments"))
    study = experiment_script("eos_peak")
    p, v = np.array([0.1, 0.4, 0.2, 0.4, 0.3]), np.array([1, 2, 3, 4, 5])
    assert study.peak_vertices(p, v, 0) == 2  # the earlier of two equal peaks
    assert study.peak_vertices(p, v, 3) == 4 and study.peak_vertices(p, v, 5) == 5
    assert study.peak_vertices(p, v, 9) == 5  # no boundary reaches the floor: the last
    model, tokenizer, info = load_checkpoint(tiny_checkpoint)
    counts = study.train_vertex_counts(info.cache_dir, tokenizer)
    assert counts.tolist() == [s.complex.n_vertices
                               for s in decoded_records(info.cache_dir, "train")]
    samples = tiny_checkpoint.parents[1] / "samples"
    rows = json.loads((samples / "samples.json").read_text())
    probes = [study.boundary_eos(model.eval(), tokenizer, json.loads(
        (samples / f"sample_{r['sample']:03d}.ids.json").read_text())["ids"]) for r in rows]
    cuts = [study.peak_vertices(p, v, 0) for p, v in probes]
    study.write_cut(samples, rows, cuts, tmp_path)
    written = json.loads((tmp_path / "samples.json").read_text())
    assert any(r["stop"] == "eos-peak" for r in written)  # some are cut back
    for row, n, (p, v) in zip(written, cuts, probes):
        assert n == v[np.argmax(p)] and row["vertices"] == n
        drawn = PSC.load(samples / f"sample_{row['sample']:03d}.psc.jsonl")
        cut = PSC.load(tmp_path / f"sample_{row['sample']:03d}.psc.jsonl")
        assert cut.n_vertices == n and row["drawn_vertices"] == drawn.n_vertices
        assert np.array_equal(cut.lod().vertices, drawn.lod(n_vertices=n).vertices)
        assert row["stop"] == ("eos-peak" if n < drawn.n_vertices else
                               next(r for r in rows if r["sample"] == row["sample"])["stop"])
        assert cut.meta["sampling"]["stop"] == row["stop"]  # the header agrees


def test_generator_reference_is_new_shapes_in_the_models_own_format(tiny_checkpoint, tmp_path):
    """The "generator" reference row: new procedural shapes, encoded with the cache's
    penalties and tokenizer and decoded back. Each is its source shape up to the fp16
    rounding of the tokens, with the ids the cache would hold for it, and `armesh
    evaluate` reads the folder it writes."""
    import json
    import subprocess
    import sys

    from armesh.data.datamodule import cache_tokenizer
    from armesh.eval.shapesets import load_shapes
    from armesh.model.checkpoint import load_checkpoint
    from armesh.tokens.decode import decode_tokens

    study = experiment_script("reference_samples")
    cache = Path(load_checkpoint(tiny_checkpoint)[2].cache_dir)
    spec = "procedural:200000:2"
    samples, names = study.generator_samples(cache, spec)
    sources = load_shapes(spec)
    assert len(samples) == len(sources) == 8 and names == ["chair", "table", "bench", "lamp"]
    tokenizer = cache_tokenizer(cache)
    for drawn, source in zip(samples, sources):
        assert names[drawn.category] == source.category
        assert drawn.ids[-1] == tokenizer.eos_id
        assert drawn.ids[1] == tokenizer.category_id(drawn.category)
        shape = drawn.psc.lod()
        assert (shape.n_vertices, shape.n_triangles) == (source.complex.n_vertices,
                                                         source.complex.n_triangles)
        gap = np.linalg.norm(shape.vertices[:, None] - source.complex.vertices[None], axis=-1)
        assert gap.min(axis=1).max() < 1e-3 and gap.min(axis=0).max() < 1e-3  # fp16 only
        again = decode_tokens(tokenizer.decode(np.array(drawn.ids)), 4).lod()
        assert np.array_equal(again.vertices, shape.vertices)
    out = tmp_path / "generator"
    study.main(["generator", str(cache), "--shapes", spec, "-o", str(out)])
    rows = json.loads((out / "samples.json").read_text())
    assert [r["category"] for r in rows] == [s.category for s in sources]
    proc = subprocess.run([sys.executable, "-m", "armesh.cli.main", "evaluate", str(out),
                           "--reference", "procedural:100000:2", "--train", str(cache),
                           "--no-fid", "--points", "64", "-o", str(tmp_path / "eval")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    novelty = json.loads((tmp_path / "eval" / "evaluation.json").read_text())["novelty"]
    assert novelty["training shapes"]["n_samples"] == 8


def test_generator_reference_can_be_augmented_copies(tiny_checkpoint, tmp_path):
    """`--augment-scale`: each new shape becomes an augmented copy before it is encoded. At
    scale [1, 1] a copy is its source moved by one small shift (the proportions kept);
    at [0.75, 1.25] its proportions change."""
    from armesh.eval.shapesets import load_shapes
    from armesh.model.checkpoint import load_checkpoint

    study = experiment_script("reference_samples")
    cache = Path(load_checkpoint(tiny_checkpoint)[2].cache_dir)
    spec = "procedural:200000:1"
    sources = [s.complex.vertices for s in load_shapes(spec)]
    shifted = study.generator_samples(cache, spec, (1.0, 1.0))[0]
    stretched = study.generator_samples(cache, spec, (0.75, 1.25))[0]
    for source, moved, scaled in zip(sources, shifted, stretched):
        moved = moved.psc.lod().vertices
        shift = moved.mean(axis=0) - source.mean(axis=0)
        assert 1e-4 < np.abs(shift).max() <= 0.02 + 1e-3
        gap = np.linalg.norm((moved - shift)[:, None] - source[None], axis=-1)
        assert gap.min(axis=1).max() < 1e-3 and gap.min(axis=0).max() < 1e-3  # fp16 only
        ratio = np.ptp(scaled.psc.lod().vertices, axis=0) / np.ptp(source, axis=0)
        assert np.ptp(ratio / ratio.max()) > 0.02
    with pytest.raises(SystemExit):  # the parser's one line: not 0 < LO <= HI
        study.main(["generator", str(cache), "--augment-scale", "1.2", "0.9",
                    "-o", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()


def test_reference_samples_need_a_finished_psc_cache(tmp_path):
    """A folder that is not a finished cache stops in the shard check (a ShardError, one
    line from `run_script`); a face-order cache stops with one line naming it (the
    references decode PSC splits)."""
    import json

    from armesh.data.preprocess import ShardError

    study = experiment_script("reference_samples")
    with pytest.raises(ShardError, match="preprocessing did not finish"):
        study.main(["generator", str(tmp_path), "-o", str(tmp_path / "out")])
    (tmp_path / "meta.json").write_text(json.dumps({"status": "complete",
                                                    "tokenizer": "face_order"}))
    for kind in ("generator", "training"):
        with pytest.raises(SystemExit, match="a face_order cache; .* need a psc cache"):
            study.main([kind, str(tmp_path), "-o", str(tmp_path / "out")])
    assert not (tmp_path / "out").exists()
