"""Tests of the GPT in armesh.model.network: attention backends, packing, the KV cache, init."""

import pytest

torch = pytest.importorskip("torch")

from armesh.model.network import (  # noqa: E402
    GPT,
    GPTConfig,
    KVCache,
    attention,
    autocast_context,
    backend_unavailable,
    build_attention_mask,
    document_segments,
    maybe_compile,
    resolve_backend,
    row_segments,
)

VOCAB = 97
ATOL = 1e-5


def tiny_config(**kw):
    base = dict(vocab_size=VOCAB, n_layer=2, n_head=4, n_embd=64, max_seq_len=256)
    base.update(kw)
    return GPTConfig(**base)


def tiny_model(seed=0, **kw):
    torch.manual_seed(seed)
    return GPT(tiny_config(**kw)).eval()


def packed_batch(seed=0):
    """Row 0: documents of 5, 9 and 3 tokens plus 7 padding tokens (id -1);
    row 1: documents of 16 and 8 tokens. Returns idx, doc_ids and the documents."""
    g = torch.Generator().manual_seed(seed)
    rows = [[(0, 5), (1, 9), (2, 3), (-1, 7)], [(3, 16), (4, 8)]]
    idx, doc_ids, docs = [], [], []
    for row in rows:
        toks, ids = [], []
        for doc, n in row:
            t = torch.randint(0, VOCAB, (n,), generator=g)
            toks.append(t)
            ids.append(torch.full((n,), doc))
            docs.append((len(idx), sum(len(x) for x in toks[:-1]), t))
        idx.append(torch.cat(toks))
        doc_ids.append(torch.cat(ids))
    return torch.stack(idx), torch.stack(doc_ids), docs


# -----------------------------------------------------------------------------
# config


def test_config_round_trip_and_validation():
    cfg = tiny_config(attention="reference", dropout=0.1)
    d = cfg.to_dict()
    assert GPTConfig.from_dict(d) == cfg
    assert GPTConfig.from_dict({**d, "from_the_future": 1}) == cfg
    with pytest.raises(ValueError, match="attention"):
        tiny_config(attention="magic")
    with pytest.raises(ValueError, match="divisible"):
        tiny_config(n_head=5)
    from armesh.errors import InputError
    from armesh.model.module import check_optimizer

    for bad, key in ((dict(n_head=0), "model.n_head=0"), (dict(n_layer=0), "model.n_layer=0"),
                     (dict(dropout=1.0), "model.dropout=1.0")):
        with pytest.raises(InputError, match=key):  # a config error, reported in one line
            tiny_config(**bad)
    check_optimizer(lr=1e-3, weight_decay=0.0, warmup_steps=0, total_steps=1, min_lr_ratio=1.0,
                    grad_clip=None)
    from armesh.model.module import warmup_cosine

    check_optimizer(total_steps=-1)  # Lightning's "no step limit": a constant rate after warm-up
    assert [warmup_cosine(s, 2, -1, 0.1) for s in (0, 1, 2, 500)] == [0.5, 1.0, 1.0, 1.0]
    assert warmup_cosine(2, 2, 12, 0.1) == 1.0 and warmup_cosine(12, 2, 12, 0.1) == 0.1
    for bad in (dict(lr=0.0), dict(weight_decay=-0.1), dict(warmup_steps=-1),
                dict(total_steps=0), dict(min_lr_ratio=1.5), dict(grad_clip=-1.0)):
        (key, value), = bad.items()
        with pytest.raises(InputError, match=f"module.{key}={value}; expected"):
            check_optimizer(**bad)


def test_document_segments_positions():
    doc_ids = torch.tensor([[0, 0, 0, 1, 1, -1, -1], [7, 7, 7, 7, 7, 7, 7], [1, 2, 1, 1, 3, 3, 3]])
    starts, pos = document_segments(doc_ids)
    assert pos.tolist() == [[0, 1, 2, 0, 1, 0, 1], [0, 1, 2, 3, 4, 5, 6], [0, 0, 0, 1, 0, 1, 2]]
    assert starts[:, 0].all()


# -----------------------------------------------------------------------------
# 1. backends agree with the reference


@pytest.mark.parametrize("backend", ["segments", "sdpa_mask"])
def test_backend_matches_reference_forward_and_grad(backend):
    idx, doc_ids, _ = packed_batch()
    fast = tiny_model(attention=backend).train()  # dropout is 0, so train() is deterministic
    ref = tiny_model(attention="reference").train()
    ref.load_state_dict(fast.state_dict())

    out_fast = fast(idx, doc_ids)
    out_ref = ref(idx, doc_ids)
    torch.testing.assert_close(out_fast, out_ref, atol=ATOL, rtol=1e-4)

    w = torch.randn_like(out_ref)  # a random loss exercises every logit's gradient
    (out_fast * w).sum().backward()
    (out_ref * w).sum().backward()
    ref_params = dict(ref.named_parameters())
    for name, p in fast.named_parameters():
        torch.testing.assert_close(p.grad, ref_params[name].grad, atol=ATOL, rtol=1e-4, msg=name)


@pytest.mark.parametrize("backend", ["sdpa_mask", "reference"])
def test_unpacked_causal_fast_path_matches_reference(backend):
    # doc_ids None takes SDPA's is_causal path; it must equal one document per row.
    idx, _, _ = packed_batch()
    model = tiny_model(attention=backend)
    ref = tiny_model(attention="reference")
    with torch.no_grad():
        single_doc = torch.zeros_like(idx)
        torch.testing.assert_close(model(idx), ref(idx, single_doc), atol=ATOL, rtol=1e-4)


# -----------------------------------------------------------------------------
# 2. packing


@pytest.mark.parametrize("backend", ["segments", "sdpa_mask", "reference"])
def test_packed_documents_equal_documents_alone(backend):
    idx, doc_ids, docs = packed_batch()
    model = tiny_model(attention=backend)
    with torch.no_grad():
        packed = model(idx, doc_ids)
        for row, start, tokens in docs:
            alone = model(tokens[None])[0]
            torch.testing.assert_close(packed[row, start : start + len(tokens)], alone,
                                       atol=ATOL, rtol=1e-4)


def test_row_segments_are_the_runs_of_equal_doc_ids():
    _, doc_ids, _ = packed_batch()
    starts, _ = document_segments(doc_ids)
    assert row_segments(starts) == (((0, 5), (5, 14), (14, 17), (17, 24)), ((0, 16), (16, 24)))
    starts, _ = document_segments(torch.tensor([[4, 4, 4]]))
    assert row_segments(starts) == (((0, 3),),)


def test_segments_attention_matches_reference_and_applies_dropout():
    _, doc_ids, _ = packed_batch()
    q, k, v = torch.randn(3, 2, 4, doc_ids.shape[1], 16).unbind(0)  # (B, H, T, D) each
    segments = build_attention_mask("segments", doc_ids, doc_ids.shape[1], None, "cpu")
    reference = build_attention_mask("reference", doc_ids, doc_ids.shape[1], None, "cpu")
    exact = attention(q, k, v, segments)
    torch.testing.assert_close(exact, attention(q, k, v, reference), atol=ATOL, rtol=1e-4)
    assert not torch.allclose(attention(q, k, v, segments, dropout_p=0.5), exact)


def test_explicit_positions_override_document_positions():
    idx, doc_ids, _ = packed_batch()
    model = tiny_model()
    _, pos = document_segments(doc_ids)
    with torch.no_grad():
        torch.testing.assert_close(model(idx, doc_ids, positions=pos), model(idx, doc_ids))
        assert not torch.allclose(model(idx, doc_ids, positions=pos + 3), model(idx, doc_ids))


# -----------------------------------------------------------------------------
# 3. KV cache


@pytest.mark.parametrize("backend", ["sdpa_mask", "reference"])
@pytest.mark.parametrize("chunks", [[1] * 20, [7, 1, 5, 4, 3]])
def test_kv_cache_matches_full_forward(backend, chunks):
    torch.manual_seed(1)
    idx = torch.randint(0, VOCAB, (3, sum(chunks)))
    model = tiny_model(attention=backend)
    with torch.no_grad():
        full = model(idx)
        cache = model.new_cache(batch_size=3, max_len=32)
        pieces, at = [], 0
        for n in chunks:
            pieces.append(model(idx[:, at : at + n], kv_cache=cache))
            at += n
            assert cache.length == at
    torch.testing.assert_close(torch.cat(pieces, dim=1), full, atol=ATOL, rtol=1e-4)


def test_kv_cache_truncate_and_reextend():
    torch.manual_seed(2)
    model = tiny_model()
    prefix = torch.randint(0, VOCAB, (2, 12))
    old_tail = torch.randint(0, VOCAB, (2, 6))
    new_tail = torch.randint(0, VOCAB, (2, 5))
    with torch.no_grad():
        cache = model.new_cache(2, 24)
        model(prefix, kv_cache=cache)
        model(old_tail, kv_cache=cache)
        assert cache.length == 18
        # backtrack into the prefix, then go on differently, one token then a chunk
        cache.truncate(9)
        got = torch.cat([model(new_tail[:, :1], kv_cache=cache),
                         model(new_tail[:, 1:], kv_cache=cache)], dim=1)
        expected = model(torch.cat([prefix[:, :9], new_tail], dim=1))[:, 9:]
    torch.testing.assert_close(got, expected, atol=ATOL, rtol=1e-4)
    assert cache.length == 14


def test_kv_cache_errors_and_explicit_positions():
    model = tiny_model()
    idx = torch.randint(0, VOCAB, (1, 6))
    with torch.no_grad():
        cache = model.new_cache(1, 8)
        assert isinstance(cache, KVCache) and cache.k.dtype == torch.float32
        with pytest.raises(ValueError, match="doc_ids"):
            model(idx, doc_ids=torch.zeros_like(idx), kv_cache=cache)
        with pytest.raises(ValueError, match="rows"):
            model(idx.expand(2, 6), kv_cache=cache)
        # positions given explicitly are the same as the default ones
        a = model(idx[:, :4], positions=torch.arange(4)[None], kv_cache=cache)
        b = model(idx[:, 4:], kv_cache=cache)
        torch.testing.assert_close(torch.cat([a, b], 1), model(idx), atol=ATOL, rtol=1e-4)
        with pytest.raises(ValueError, match="overflow"):
            model(idx[:, :3], kv_cache=cache)
        with pytest.raises(ValueError, match="truncate"):
            cache.truncate(7)
        cache.truncate(0)
        assert cache.length == 0


def test_bf16_model_runs_with_cache():
    model = tiny_model().to(torch.bfloat16)
    idx = torch.randint(0, VOCAB, (2, 10))
    with torch.no_grad():
        full = model(idx)
        cache = model.new_cache(2, 10)
        assert cache.k.dtype == torch.bfloat16
        stepped = torch.cat([model(idx[:, i : i + 1], kv_cache=cache) for i in range(10)], dim=1)
    assert full.dtype == torch.bfloat16
    torch.testing.assert_close(stepped.float(), full.float(), atol=0.05, rtol=0.05)


# -----------------------------------------------------------------------------
# 4. embeddings, init and size


def test_tied_embeddings_share_storage():
    model = tiny_model()
    assert model.lm_head.weight is model.transformer.wte.weight
    assert model.lm_head.weight.data_ptr() == model.transformer.wte.weight.data_ptr()
    untied = tiny_model(tie_embeddings=False)
    assert untied.lm_head.weight.data_ptr() != untied.transformer.wte.weight.data_ptr()
    assert untied.num_parameters() == model.num_parameters() + VOCAB * 64


def test_gpt2_init_scales():
    torch.manual_seed(0)
    model = GPT(GPTConfig(vocab_size=512, n_layer=8, n_head=4, n_embd=128))
    assert abs(model.transformer.wte.weight.std().item() - 0.02) < 0.002
    expected = 0.02 / (2 * 8) ** 0.5
    assert abs(model.transformer.h[0].attn.c_proj.weight.std().item() - expected) < 0.001
    assert abs(model.transformer.h[0].mlp.c_proj.weight.std().item() - expected) < 0.001
    assert abs(model.transformer.h[0].attn.c_attn.weight.std().item() - 0.02) < 0.002


def test_default_config_parameter_count():
    with torch.device("meta"):
        model = GPT(GPTConfig(vocab_size=16384))
    n = model.num_parameters()
    C, L = 768, 12
    per_layer = 3 * C * C + C * C + 8 * C * C + 2 * C  # qkv, proj, MLP, two norm weights
    assert n == 16384 * C + L * per_layer + C
    assert 85e6 <= n <= 100e6
    assert model.num_parameters(exclude_embedding=True) == n - 16384 * C


# -----------------------------------------------------------------------------
# 5. it learns


def test_tiny_model_overfits_a_sequence():
    torch.manual_seed(0)
    model = GPT(tiny_config()).train()
    seq = torch.randint(0, VOCAB, (2, 33))
    x, y = seq[:, :-1], seq[:, 1:]
    doc_ids = torch.tensor([0] * 20 + [1] * 12).expand(2, 32)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3, weight_decay=0.0)
    losses = []
    for _ in range(100):
        logits = model(x, doc_ids)
        loss = torch.nn.functional.cross_entropy(logits.flatten(0, 1), y.flatten())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[0] > 4.0  # about ln(97) = 4.57 at init
    assert losses[-1] < 0.2 * losses[0]


# -----------------------------------------------------------------------------
# 6. backends that cannot run here say why


@pytest.mark.parametrize("backend, needs", [("flex", "CUDA"), ("varlen", "CUDA")])
def test_unavailable_backends_raise_clear_error(backend, needs):
    if not torch.cuda.is_available():
        model = tiny_model(attention=backend)
        idx, doc_ids, _ = packed_batch()
        with pytest.raises(RuntimeError, match=f"attention='{backend}'.*{needs}"):
            model(idx, doc_ids)
        with pytest.raises(RuntimeError, match=needs):
            model(idx)  # even when the call would take the is_causal path
    assert backend_unavailable(backend, torch.device("cpu"), torch.float32) is not None


def test_auto_is_segments_on_cpu_and_helpers():
    assert resolve_backend("auto", torch.device("cpu"), torch.float32) == "segments"
    model = tiny_model(attention="auto")
    ref = tiny_model(attention="reference")
    idx, doc_ids, _ = packed_batch()
    with torch.no_grad(), autocast_context("cpu"):
        torch.testing.assert_close(model(idx, doc_ids), ref(idx, doc_ids), atol=ATOL, rtol=1e-4)
    assert maybe_compile(model, model.cfg) is model


# -----------------------------------------------------------------------------
# the CUDA backends' mask and layout code, exercised on CPU with stand-in kernels


def _varlen_emulator(q, k, v, cu_q, cu_k, max_q, max_k, window_size=(-1, -1), **kw):
    """torch varlen_attn semantics in plain PyTorch: q, k, v (N, H, D), causal per segment."""
    assert window_size == (-1, 0) and torch.equal(cu_q, cu_k) and cu_q.dtype == torch.int32
    out = torch.empty_like(q)
    bounds = cu_q.tolist()
    assert max(b - a for a, b in zip(bounds, bounds[1:])) <= max_q
    for a, b in zip(bounds, bounds[1:]):
        qs, ks, vs = (x[a:b].transpose(0, 1) for x in (q, k, v))  # (H, n, D)
        attended = torch.nn.functional.scaled_dot_product_attention(qs, ks, vs, is_causal=True)
        out[a:b] = attended.transpose(0, 1)
    return out


@pytest.mark.parametrize("backend", ["flex", "varlen"])
def test_cuda_backend_paths_with_cpu_stand_ins(backend, monkeypatch):
    import warnings

    import armesh.model.network as model_module
    from torch.nn.attention.flex_attention import flex_attention

    monkeypatch.setattr(model_module, "backend_unavailable", lambda *a: None)
    # eager flex attention works on the CPU
    monkeypatch.setattr(model_module, "_flex_attention", lambda: flex_attention)
    monkeypatch.setattr(model_module, "_flash_attn_varlen_func", lambda: None)
    monkeypatch.setattr(model_module, "_torch_varlen_attn", lambda: _varlen_emulator)

    idx, doc_ids, _ = packed_batch()
    model = tiny_model(attention=backend)
    ref = tiny_model(attention="reference")
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # eager flex warns that it is unfused
        torch.testing.assert_close(model(idx, doc_ids), ref(idx, doc_ids), atol=ATOL, rtol=1e-4)


# -----------------------------------------------------------------------------
# the checkpoint contract (armesh.model.checkpoint)


def tiny_info():
    from armesh.model.checkpoint import CheckpointInfo
    from armesh.tokens.bpe import BPETokenizer

    bpe = BPETokenizer.train([[[1, 2, 3], [4, 5]]] * 4, vocab_size=600)
    return CheckpointInfo(model=tiny_config().to_dict(),
                          tokenizer_json=bpe.to_json(), tokenizer_sha256=bpe.sha256,
                          penalties=[0.0, 10.0, 1.0], categories=["chair", "lamp"],
                          conditional=True, n_categories=2, cache_key="k", cache_dir="/c/k")


def write_checkpoint(path, model, info=None, **extra):
    from armesh.model.checkpoint import save_info

    checkpoint = {"state_dict": {f"model.{k}": v for k, v in model.state_dict().items()},
                  "hyper_parameters": {"lr": 1e-4}, **extra}
    if info is not None:
        save_info(checkpoint, info)
    torch.save(checkpoint, path)
    return path


def test_checkpoint_round_trip_without_a_tokenizer_file(tmp_path):
    from armesh.model.checkpoint import load_checkpoint, load_weights

    model = tiny_model()
    info = tiny_info()
    path = write_checkpoint(tmp_path / "a.ckpt", model, info)
    back, tokenizer, read = load_checkpoint(path)
    assert read == info and read.penalties == (0.0, 10.0, 1.0)
    assert tokenizer.sha256 == info.tokenizer_sha256 and list(tmp_path.iterdir()) == [path]
    assert not back.training
    for a, b in zip(back.state_dict().values(), model.state_dict().values()):
        assert torch.equal(a, b)
    fresh = tiny_model(seed=1)
    load_weights(fresh, path)
    assert torch.equal(fresh.transformer.wte.weight, model.transformer.wte.weight)


def test_checkpoint_before_the_contract_still_loads(tmp_path):
    from dataclasses import asdict

    from armesh.model.checkpoint import load_checkpoint

    model = tiny_model()
    info = tiny_info()
    hparams = {"model": info.model, "tokenizer": "/gone/tokenizer.json",
               "data_info": {"cache": info.cache_dir, "key": info.cache_key,
                             "tokenizer_sha256": info.tokenizer_sha256,
                             "penalties": list(info.penalties), "categories": info.categories,
                             "conditional": True, "n_categories": 2}}
    path = write_checkpoint(tmp_path / "old.ckpt", model, armesh_tokenizer_json=info.tokenizer_json)
    checkpoint = torch.load(path, weights_only=False)
    checkpoint["hyper_parameters"] = hparams
    torch.save(checkpoint, path)
    _, tokenizer, read = load_checkpoint(path)
    assert asdict(read) == asdict(info) and tokenizer.sha256 == info.tokenizer_sha256


def test_bad_checkpoints_raise_one_line_errors(tmp_path):
    from dataclasses import replace

    from armesh.model.checkpoint import CheckpointError, load_checkpoint, load_weights

    model = tiny_model()
    info = tiny_info()
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"\x00not a checkpoint")
    cases = {
        "none.ckpt": (tmp_path / "none.ckpt", "no such checkpoint"),
        "garbage.ckpt": (garbage, "not an armesh checkpoint"),
        "no_info.ckpt": (write_checkpoint(tmp_path / "no_info.ckpt", model), "not an armesh"),
        "hash.ckpt": (write_checkpoint(tmp_path / "hash.ckpt", model,
                                       replace(info, tokenizer_sha256="0" * 64)), "sha256"),
        "other.ckpt": (write_checkpoint(tmp_path / "other.ckpt", tiny_model(n_embd=32), info),
                       "does not fit"),
    }
    for name, (path, needle) in cases.items():
        with pytest.raises(CheckpointError, match=needle) as caught:
            load_checkpoint(path)
        message = str(caught.value)
        assert name in message and "\n" not in message
    with pytest.raises(CheckpointError, match="does not fit"):
        load_weights(tiny_model(), cases["other.ckpt"][0])
