"""The ARMesh transformer: a decoder-only GPT over mesh tokens.

One readable file, in the manner of nanoGPT. What is particular to ARMesh:

- Training batches are *packed*: several PSC token sequences (documents) share one row,
  and `doc_ids` (B, T) says which document each token belongs to. Attention is
  block-diagonal causal, so a document never sees its neighbours, and rotary positions
  restart at 0 for every document, so a document's logits do not depend on where it was
  packed. A document is a maximal run of equal doc ids within a row (two runs with the
  same id are two documents); padding is simply one more run (say id -1) whose loss the
  trainer masks out.
- The constrained decoder backtracks, so the KV cache is a preallocated buffer with a
  length that can be rolled back (`KVCache.truncate`).
- There is one attention function, `attention()`, whose backend is picked at run time:
  "segments" (one causal SDPA call per document; works everywhere, the CPU path),
  "sdpa_mask" (one SDPA call over the row with a dense document mask), "flex"
  (FlexAttention with a document block mask, CUDA), "varlen" (flash varlen kernels over
  the flattened batch, CUDA) and "reference" (plain fp32 softmax attention, for tests).

Shape letters: B batch, T tokens, H heads, D head dim, C = n_embd, V vocab.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

from armesh.errors import InputError, field_type_problem
from armesh.tokens.state import N_STATE, STATE_SIZES

BACKENDS = ("auto", "segments", "sdpa_mask", "flex", "varlen", "reference")


# -----------------------------------------------------------------------------
# config


class ModelConfigError(InputError):
    """A model or optimizer setting that cannot be used; the message names its config key."""


@dataclass
class GPTConfig:
    vocab_size: int
    n_layer: int = 12
    n_head: int = 12
    n_embd: int = 768
    max_seq_len: int = 8192  # longest packed row, and the default KV-cache length
    dropout: float = 0.0
    bias: bool = False  # biases in the Linear layers; GPT-2 had them, they buy nothing
    rope_base: float = 10000.0
    tie_embeddings: bool = True
    attention: str = "auto"  # one of BACKENDS
    compile: bool = False  # maybe_compile() wraps the model in torch.compile
    # add embeddings of the grammar's state (armesh.tokens.state) to the token embedding;
    # forward() then needs `state`
    grammar_state: bool = False
    # how many of the state's fields the model reads (the first ones); checkpoints
    # written before this setting existed read 4
    state_fields: int = N_STATE

    def __post_init__(self):
        problem = field_type_problem(self, "model.")
        if problem:
            raise ModelConfigError(problem)
        for name in ("vocab_size", "n_layer", "n_head", "n_embd", "max_seq_len"):
            if getattr(self, name) < 1:
                raise ModelConfigError(f"model.{name}={getattr(self, name)}; expected >= 1")
        if not 0 <= self.dropout < 1:
            raise ModelConfigError(f"model.dropout={self.dropout}; expected 0 <= dropout < 1")
        if self.n_embd % self.n_head:
            raise ModelConfigError(f"model.n_embd={self.n_embd} is not divisible by "
                                   f"model.n_head={self.n_head}")
        if (self.n_embd // self.n_head) % 2:
            raise ModelConfigError("the head dimension model.n_embd // model.n_head must be "
                                   "even for RoPE")
        if self.attention not in BACKENDS:
            raise ModelConfigError(f"model.attention={self.attention!r}; expected one of "
                                   f"{BACKENDS}")
        if not 1 <= self.state_fields <= N_STATE:
            raise ModelConfigError(f"model.state_fields={self.state_fields}; expected "
                                   f"1..{N_STATE}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "GPTConfig":
        # Ignore unknown keys so that checkpoints written by a newer version still load.
        names = {f.name for f in fields(cls)}
        d = {k: v for k, v in d.items() if k in names}
        if d.get("grammar_state") and "state_fields" not in d:
            d["state_fields"] = 4  # written before the fifth field
        return cls(**d)


# -----------------------------------------------------------------------------
# attention backends


def _torch_varlen_attn():
    try:
        from torch.nn.attention.varlen import varlen_attn
    except ImportError:
        return None
    return varlen_attn


def _flash_attn_varlen_func():
    try:
        from flash_attn import flash_attn_varlen_func
    except ImportError:
        return None
    return flash_attn_varlen_func


def _flex_available() -> bool:
    try:
        import torch.nn.attention.flex_attention  # noqa: F401
    except ImportError:
        return False
    return True


_compiled_flex = None


def _flex_attention():
    # FlexAttention is only fast when compiled (eager it materialises the full score
    # matrix), so compile it once, lazily, whatever cfg.compile says.
    global _compiled_flex
    if _compiled_flex is None:
        from torch.nn.attention.flex_attention import flex_attention

        _compiled_flex = torch.compile(flex_attention)
    return _compiled_flex


def backend_unavailable(backend: str, device: torch.device, dtype: torch.dtype) -> str | None:
    """Why `backend` cannot run on this device and dtype, or None when it can."""
    device = torch.device(device)
    if backend in ("segments", "sdpa_mask", "reference"):
        return None
    if backend == "flex":
        if device.type != "cuda":
            # Compiled flex has no CPU backward, and eager flex is too slow to train with.
            return f"attention='flex' needs a CUDA device (got {device.type})"
        if not _flex_available():
            return "attention='flex' needs torch.nn.attention.flex_attention (torch >= 2.5)"
        return None
    if backend == "varlen":
        if device.type != "cuda":
            return f"attention='varlen' needs a CUDA device (got {device.type})"
        if _torch_varlen_attn() is None and _flash_attn_varlen_func() is None:
            return (
                "attention='varlen' needs torch.nn.attention.varlen.varlen_attn "
                "(a newer torch) or the flash-attn package (flash_attn_varlen_func)"
            )
        if dtype not in (torch.float16, torch.bfloat16):
            return (f"attention='varlen' needs fp16 or bf16 activations (got {dtype}); "
                    "use autocast_context()")
        return None
    raise ValueError(f"unknown attention backend {backend!r}; expected one of {BACKENDS}")


def resolve_backend(name: str, device: torch.device, dtype: torch.dtype) -> str:
    """Turn cfg.attention into a concrete backend, raising if the request cannot run."""
    if name == "auto":
        for candidate in ("varlen", "flex"):
            if backend_unavailable(candidate, device, dtype) is None:
                return candidate
        return "segments"
    why = backend_unavailable(name, device, dtype)
    if why is not None:
        raise RuntimeError(why)
    return name


@dataclass
class AttentionMask:
    """Who may attend to whom, built once per forward and shared by every layer.

    Exactly one description is used, depending on `backend`:
    - is_causal: plain causal attention over a whole row (SDPA's fast path);
    - dense: (B or 1, 1, Tq, Tk) bool, True where the query may see the key (None with
      is_causal False means "see every key": one new token against a KV cache);
    - block_mask: a FlexAttention BlockMask;
    - segments: per row, the (start, end) columns of each document;
    - cu_seqlens / max_seqlen: document boundaries in the flattened (B*T) batch.
    """

    backend: str
    is_causal: bool = False
    dense: torch.Tensor | None = None
    block_mask: Any = None
    segments: tuple[tuple[tuple[int, int], ...], ...] = ()
    cu_seqlens: torch.Tensor | None = None
    max_seqlen: int = 0


def document_segments(doc_ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Split rows into documents: maximal runs of equal doc ids.

    Returns (starts, positions), both (B, T): `starts` is True at each document's first
    token (always at column 0), `positions` is each token's index within its document.
    """
    B, T = doc_ids.shape
    starts = torch.ones_like(doc_ids, dtype=torch.bool)
    starts[:, 1:] = doc_ids[:, 1:] != doc_ids[:, :-1]
    col = torch.arange(T, device=doc_ids.device).expand(B, T)
    # column of the current document's first token, carried forward by a running max
    first = torch.where(starts, col, torch.zeros_like(col)).cummax(dim=1).values
    return starts, col - first


def build_attention_mask(
    backend: str, doc_ids: torch.Tensor | None, T: int, cache_len: int | None, device
) -> AttentionMask:
    """Describe the attention pattern of one forward call for `backend`."""
    if cache_len is not None:
        # Generation: one document per row, T new queries against cache_len + T keys.
        # The other backends gain nothing on these tiny shapes, so they fall back to SDPA.
        name = "reference" if backend == "reference" else "sdpa_mask"
        if T == 1:
            return AttentionMask(name)  # the newest token sees the whole cache
        # SDPA's is_causal aligns the diagonal top-left, which is wrong when Tq < Tk,
        # so spell out the bottom-right aligned causal mask: query i sits at cache_len + i.
        q_pos = torch.arange(T, device=device)[:, None] + cache_len
        k_pos = torch.arange(cache_len + T, device=device)[None, :]
        return AttentionMask(name, dense=(k_pos <= q_pos)[None, None])  # (1, 1, T, L+T)

    if doc_ids is None:
        name = "reference" if backend == "reference" else "sdpa_mask"
        return AttentionMask(name, is_causal=True)

    starts, _ = document_segments(doc_ids)
    if backend == "segments":
        return AttentionMask("segments", segments=row_segments(starts))

    if backend in ("sdpa_mask", "reference"):
        seg = starts.cumsum(dim=1)  # (B, T) document number within the row
        same_doc = seg[:, :, None] == seg[:, None, :]  # (B, T, T)
        causal = torch.ones(T, T, dtype=torch.bool, device=device).tril()
        return AttentionMask(backend, dense=(same_doc & causal)[:, None])  # (B, 1, T, T)

    if backend == "flex":
        from torch.nn.attention.flex_attention import create_block_mask

        # Number documents across the whole batch so that one lookup serves any row.
        seg = starts.flatten().cumsum(0).view_as(doc_ids)  # (B, T)

        def document_causal(b, h, q_idx, kv_idx):
            return (q_idx >= kv_idx) & (seg[b, q_idx] == seg[b, kv_idx])

        B = doc_ids.shape[0]
        block_mask = create_block_mask(document_causal, B, None, T, T, device=device)
        return AttentionMask("flex", block_mask=block_mask)

    if backend == "varlen":
        # The batch is flattened to one long sequence, so each row start is also a
        # document start (starts[:, 0] is always True). nonzero() syncs with the host.
        flat_starts = starts.flatten().nonzero().flatten()
        total = torch.tensor([doc_ids.numel()], device=device)
        cu_seqlens = torch.cat([flat_starts, total]).to(torch.int32)
        # max_seqlen only sizes the kernel grid, so the row length is a safe upper bound
        # that spares another host sync.
        return AttentionMask("varlen", cu_seqlens=cu_seqlens, max_seqlen=T)

    raise ValueError(f"unknown attention backend {backend!r}")


def row_segments(starts: torch.Tensor) -> tuple[tuple[tuple[int, int], ...], ...]:
    """Per row of `starts` (B, T) bool, the (start, end) columns of its documents."""
    B, T = starts.shape
    firsts = [[] for _ in range(B)]
    for b, t in starts.nonzero().tolist():  # one host sync per forward, shared by every layer
        firsts[b].append(t)
    return tuple(tuple(zip(cols, cols[1:] + [T])) for cols in firsts)


def attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: AttentionMask, dropout_p: float = 0.0
) -> torch.Tensor:
    """Scaled dot-product attention with the backend named in `mask`.

    q: (B, H, Tq, D), k and v: (B, H, Tk, D) -> (B, H, Tq, D). Attention dropout is
    applied by "segments", "sdpa_mask" and "reference" only (the varlen kernels here take
    none).
    """
    if mask.backend == "segments":
        # A dense document mask makes SDPA score every query against every key of the
        # row (a 2,048-token row of ~600-token documents: about 8x the needed work, 65%
        # of a CPU training step); per document, causal SDPA skips the masked blocks.
        rows = []
        for b, segments in enumerate(mask.segments):
            parts = [F.scaled_dot_product_attention(
                q[b:b + 1, :, s:e], k[b:b + 1, :, s:e], v[b:b + 1, :, s:e],
                is_causal=True, dropout_p=dropout_p) for s, e in segments]
            rows.append(parts[0] if len(parts) == 1 else torch.cat(parts, dim=2))
        return rows[0] if len(rows) == 1 else torch.cat(rows, dim=0)

    if mask.backend == "sdpa_mask":
        return F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask.dense, is_causal=mask.is_causal, dropout_p=dropout_p
        )

    if mask.backend == "reference":
        # fp32 throughout, so tests can compare the fast kernels against it.
        Tq, Tk, D = q.shape[-2], k.shape[-2], q.shape[-1]
        att = q.float() @ k.float().transpose(-2, -1) / math.sqrt(D)  # (B, H, Tq, Tk)
        allowed = mask.dense
        if mask.is_causal:
            allowed = torch.ones(Tq, Tk, dtype=torch.bool, device=q.device).tril()
        if allowed is not None:
            att = att.masked_fill(~allowed, float("-inf"))
        att = F.dropout(att.softmax(dim=-1), p=dropout_p)
        return (att @ v.float()).to(q.dtype)

    if mask.backend == "flex":
        return _flex_attention()(q, k, v, block_mask=mask.block_mask)

    if mask.backend == "varlen":
        B, H, T, D = q.shape
        # (B, H, T, D) -> (B*T, H, D): the kernels want tokens first, batch flattened
        q, k, v = (x.transpose(1, 2).reshape(B * T, H, D) for x in (q, k, v))
        cu, n = mask.cu_seqlens, mask.max_seqlen
        flash_varlen = _flash_attn_varlen_func()
        if flash_varlen is not None:
            y = flash_varlen(q, k, v, cu, cu, n, n, dropout_p=0.0, causal=True)
        else:
            # window (-1, 0): unlimited look-back, no look-ahead, i.e. causal
            y = _torch_varlen_attn()(q, k, v, cu, cu, n, n, window_size=(-1, 0))
        return y.view(B, T, H, D).transpose(1, 2)

    raise ValueError(f"unknown attention backend {mask.backend!r}")


# -----------------------------------------------------------------------------
# rotary position embeddings


def rope_cos_sin(positions: torch.Tensor,
                 inv_freq: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """cos and sin of position x frequency, (B, 1, T, D/2) each, in fp32.

    Computed per call from explicit positions (rather than sliced from a table) because
    packed documents and the KV cache give every row its own positions.
    """
    angles = positions[:, None, :, None].float() * inv_freq  # (B, 1, T, D/2)
    return angles.cos(), angles.sin()


def apply_rope(x: torch.Tensor, cos: torch.Tensor, sin: torch.Tensor) -> torch.Tensor:
    """Rotate pairs (x[i], x[i + D/2]) of x (B, H, T, D) by the given angles."""
    x1, x2 = x.float().chunk(2, dim=-1)  # (B, H, T, D/2) each
    out = torch.cat([x1 * cos - x2 * sin, x1 * sin + x2 * cos], dim=-1)
    return out.to(x.dtype)  # rotate in fp32: bf16 angles lose precision at large positions


# -----------------------------------------------------------------------------
# KV cache


class KVCache:
    """Keys and values of every layer, preallocated to `max_len` tokens.

    All rows of the batch share one `length`: the sampler keeps its sequences aligned
    (same number of tokens each step), which is what lets the cache be a plain tensor
    slice instead of per-row lengths and masks. `truncate(n)` rolls back to any earlier
    length, so the constrained decoder can backtrack without recomputing the prefix;
    stale entries past `length` are never read and are overwritten by the next append.
    Inference only: run it under torch.no_grad() / inference_mode().
    """

    def __init__(self, n_layer, batch_size, n_head, max_len, head_dim, device=None, dtype=None):
        shape = (n_layer, batch_size, n_head, max_len, head_dim)
        # empty, not zeros: entries past `length` are never read, and zeroing a large
        # batch's cache (GBs) costs seconds before the first token
        self.k = torch.empty(shape, device=device, dtype=dtype)
        self.v = torch.empty(shape, device=device, dtype=dtype)
        self.length = 0

    @property
    def batch_size(self) -> int:
        return self.k.shape[1]

    @property
    def max_len(self) -> int:
        return self.k.shape[3]

    def update(self, layer: int, k: torch.Tensor,
               v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Write the new tokens' k, v (B, H, T, D) for `layer` at the current length and
        return all keys and values so far, (B, H, length + T, D). The length itself moves
        on only in `advance`, once every layer has written."""
        start, end = self.length, self.length + k.shape[2]
        self.k[layer, :, :, start:end] = k
        self.v[layer, :, :, start:end] = v
        return self.k[layer, :, :, :end], self.v[layer, :, :, :end]

    def advance(self, n: int) -> None:
        self.length += n

    def truncate(self, length: int) -> None:
        if not 0 <= length <= self.length:
            raise ValueError(f"cannot truncate a cache of length {self.length} to {length}")
        self.length = length


# -----------------------------------------------------------------------------
# the transformer


class RMSNorm(nn.Module):
    """RMSNorm rather than LayerNorm: no mean to subtract and no bias, the same quality in
    pre-norm transformers (LLaMA and most RoPE models use it) and a little cheaper.
    Normalises in fp32 so that bf16 activations keep their precision."""

    def __init__(self, dim: int, eps: float = 1e-6):
        super().__init__()
        self.eps = eps
        self.weight = nn.Parameter(torch.ones(dim))

    def forward(self, x):
        return F.rms_norm(x.float(), (x.shape[-1],), self.weight.float(), self.eps).to(x.dtype)


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: GPTConfig, layer: int):
        super().__init__()
        self.layer = layer  # index into the KV cache
        self.n_head = cfg.n_head
        self.c_attn = nn.Linear(cfg.n_embd, 3 * cfg.n_embd, bias=cfg.bias)  # q, k, v at once
        self.c_proj = nn.Linear(cfg.n_embd, cfg.n_embd, bias=cfg.bias)
        self.dropout = cfg.dropout
        self.resid_dropout = nn.Dropout(cfg.dropout)

    def forward(self, x, cos, sin, mask: AttentionMask, kv_cache: KVCache | None = None):
        B, T, C = x.shape
        q, k, v = self.c_attn(x).split(C, dim=2)  # (B, T, C) each
        # (B, T, C) -> (B, H, T, D)
        q, k, v = (t.view(B, T, self.n_head, C // self.n_head).transpose(1, 2) for t in (q, k, v))
        q, k = apply_rope(q, cos, sin), apply_rope(k, cos, sin)
        if kv_cache is not None:
            k, v = kv_cache.update(self.layer, k, v)  # (B, H, L + T, D)
            # a cache allocated in another dtype than autocast's must not break SDPA
            k, v = k.to(q.dtype), v.to(q.dtype)
        y = attention(q, k, v, mask, dropout_p=self.dropout if self.training else 0.0)
        y = y.transpose(1, 2).contiguous().view(B, T, C)  # re-assemble heads side by side
        return self.resid_dropout(self.c_proj(y))


class MLP(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.c_fc = nn.Linear(cfg.n_embd, 4 * cfg.n_embd, bias=cfg.bias)
        self.gelu = nn.GELU()
        self.c_proj = nn.Linear(4 * cfg.n_embd, cfg.n_embd, bias=cfg.bias)
        self.dropout = nn.Dropout(cfg.dropout)

    def forward(self, x):
        return self.dropout(self.c_proj(self.gelu(self.c_fc(x))))


class Block(nn.Module):
    def __init__(self, cfg: GPTConfig, layer: int):
        super().__init__()
        self.ln_1 = RMSNorm(cfg.n_embd)
        self.attn = CausalSelfAttention(cfg, layer)
        self.ln_2 = RMSNorm(cfg.n_embd)
        self.mlp = MLP(cfg)

    def forward(self, x, cos, sin, mask, kv_cache=None):
        x = x + self.attn(self.ln_1(x), cos, sin, mask, kv_cache)
        x = x + self.mlp(self.ln_2(x))
        return x


class GPT(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.cfg = cfg
        self.transformer = nn.ModuleDict(
            dict(
                wte=nn.Embedding(cfg.vocab_size, cfg.n_embd),
                drop=nn.Dropout(cfg.dropout),
                h=nn.ModuleList([Block(cfg, i) for i in range(cfg.n_layer)]),
                ln_f=RMSNorm(cfg.n_embd),
            )
        )
        if cfg.grammar_state:
            # one table per state field (phase, labels left, vertices, allowed edge
            # labels, position bins) it reads, summed
            self.transformer["wse"] = nn.ModuleList(
                [nn.Embedding(size, cfg.n_embd) for size in STATE_SIZES[:cfg.state_fields]])
        self.lm_head = nn.Linear(cfg.n_embd, cfg.vocab_size, bias=False)
        if cfg.tie_embeddings:
            # One matrix both reads and writes tokens: fewer parameters, and it helps
            # the rarely seen BPE tokens learn from both ends.
            self.lm_head.weight = self.transformer.wte.weight

        head_dim = cfg.n_embd // cfg.n_head
        exponents = torch.arange(0, head_dim, 2, dtype=torch.float32) / head_dim
        inv_freq = 1.0 / (cfg.rope_base ** exponents)
        self.register_buffer("inv_freq", inv_freq, persistent=False)  # (D/2,), rebuilt from cfg

        self.apply(self._init_weights)
        # GPT-2: scale the projections that write into the residual stream so that its
        # variance does not grow with depth (two such writes per layer).
        for name, p in self.named_parameters():
            if name.endswith("c_proj.weight"):
                nn.init.normal_(p, mean=0.0, std=0.02 / math.sqrt(2 * cfg.n_layer))

    def _init_weights(self, module):
        if isinstance(module, nn.Linear):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)
            if module.bias is not None:
                nn.init.zeros_(module.bias)
        elif isinstance(module, nn.Embedding):
            nn.init.normal_(module.weight, mean=0.0, std=0.02)

    def num_parameters(self, exclude_embedding: bool = False) -> int:
        """Parameter count; a tied embedding counts once (parameters() de-duplicates)."""
        n = sum(p.numel() for p in self.parameters())
        if exclude_embedding:
            n -= self.transformer.wte.weight.numel()
        return n

    def new_cache(self, batch_size: int, max_len: int | None = None, device=None,
                  dtype=None) -> KVCache:
        """An empty KV cache for `batch_size` aligned sequences of up to `max_len` tokens.
        dtype defaults to the autocast dtype when autocast is on, else the weights' dtype,
        i.e. the dtype the keys and values will be computed in."""
        w = self.transformer.wte.weight
        device = torch.device(device) if device is not None else w.device
        if dtype is None:
            dtype = _compute_dtype(device, w.dtype)
        cfg = self.cfg
        max_len = cfg.max_seq_len if max_len is None else max_len
        return KVCache(cfg.n_layer, batch_size, cfg.n_head, max_len, cfg.n_embd // cfg.n_head,
                       device, dtype)

    def forward(
        self,
        idx: torch.Tensor,
        doc_ids: torch.Tensor | None = None,
        positions: torch.Tensor | None = None,
        kv_cache: KVCache | None = None,
        state: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """idx (B, T) token ids -> logits (B, T, V).

        doc_ids (B, T): packed documents, attention stays within each run of equal ids and
        positions restart at 0 for each. positions (B, T): explicit RoPE positions; the
        default is the index within the document, or cache length + index with a cache.
        kv_cache: append this call's keys and values and attend over everything cached;
        no doc_ids then (one document per row).
        state (B, T, N_STATE): the grammar's state after each token, for a model with
        cfg.grammar_state (armesh.tokens.state: `base_states`, `grammar_state`)."""
        B, T = idx.shape
        if self.cfg.grammar_state != (state is not None):
            raise ValueError("this model needs the grammar state (state=...)"
                             if self.cfg.grammar_state else
                             "state=... given, but this model has no grammar-state input")
        if state is not None and state.shape != (B, T, N_STATE):
            raise ValueError(f"state has shape {tuple(state.shape)}, expected {(B, T, N_STATE)}")
        device = idx.device
        cache_len = None
        if kv_cache is not None:
            if doc_ids is not None:
                raise ValueError("doc_ids cannot be combined with a KV cache "
                                 "(one document per row)")
            if kv_cache.batch_size != B:
                raise ValueError(f"KV cache holds {kv_cache.batch_size} rows, input has {B}")
            if kv_cache.length + T > kv_cache.max_len:
                raise ValueError(f"KV cache overflow: {kv_cache.length} + {T} > {kv_cache.max_len}")
            cache_len = kv_cache.length
        elif T > self.cfg.max_seq_len:
            raise ValueError(f"sequence of {T} tokens exceeds max_seq_len={self.cfg.max_seq_len}")

        dtype = _compute_dtype(device, self.transformer.wte.weight.dtype)
        backend = resolve_backend(self.cfg.attention, device, dtype)
        mask = build_attention_mask(backend, doc_ids, T, cache_len, device)

        if positions is None:
            if cache_len is not None:
                positions = torch.arange(cache_len, cache_len + T, device=device).expand(B, T)
            elif doc_ids is not None:
                positions = document_segments(doc_ids)[1]
            else:
                positions = torch.arange(T, device=device).expand(B, T)
        cos, sin = rope_cos_sin(positions, self.inv_freq)  # (B, 1, T, D/2) each

        x = self.transformer.wte(idx)  # (B, T, C)
        if state is not None:
            for field, table in enumerate(self.transformer.wse):
                x = x + table(state[..., field])
        x = self.transformer.drop(x)
        for block in self.transformer.h:
            x = block(x, cos, sin, mask, kv_cache)
        x = self.transformer.ln_f(x)
        if kv_cache is not None:
            kv_cache.advance(T)
        return self.lm_head(x)  # (B, T, V)


def _compute_dtype(device: torch.device, param_dtype: torch.dtype) -> torch.dtype:
    """The dtype attention will see: autocast's when it is on, else the weights'."""
    device = torch.device(device)
    if torch.is_autocast_enabled(device.type):
        return torch.get_autocast_dtype(device.type)
    return param_dtype


# -----------------------------------------------------------------------------
# precision and compilation helpers


def autocast_context(device) -> contextlib.AbstractContextManager:
    """bf16 autocast on CUDA; on CPU a no-op, since CPU bf16 matmuls are rarely faster
    and the model runs fine in fp32 (or cast the model itself to bf16)."""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def maybe_compile(model: nn.Module, cfg: GPTConfig) -> nn.Module:
    """torch.compile(model) when cfg.compile, else the model unchanged."""
    return torch.compile(model) if cfg.compile else model
