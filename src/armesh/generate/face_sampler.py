"""Constrained sampling for the face-order tokenizations (`face_order`, `bpt`).

Their grammars are small state machines whose allowed ids are known exactly at every
step (`FaceTokenizer.allowed_mask`), so each step masks the logits of every row with
its own mask and draws once: every sequence decodes (well-formed coordinate triples,
whole patches). A sequence that reaches its token budget is cut back to its last
complete face. Vertex-count stops and `min_vertices` belong to PSC sampling and are
refused here.
"""

from __future__ import annotations

import numpy as np
import torch

from armesh.generate.samples import Sample, SampleSettings, filtered_scores, token_budget

__all__ = ["sample_faces"]


class _Row:
    def __init__(self, tokenizer, category):
        self.grammar = tokenizer.grammar()
        self.ids = [tokenizer.bos_id]
        if category is not None:
            self.ids.append(tokenizer.category_id(category))
        self.header = len(self.ids)
        self.last_face = len(self.ids)
        self.stop = None
        self.category = category


def _check_settings(settings: SampleSettings) -> None:
    for name in ("max_vertices", "stop_ratio"):
        if getattr(settings, name) is not None:
            raise ValueError(f"{name} stops a PSC at a vertex count; a face-order model "
                             "stops at EOS or its token budget (use max_tokens)")
    if settings.min_vertices:
        raise ValueError("min_vertices applies to PSC models only")


@torch.inference_mode()
def sample_faces(model, tokenizer, n: int, settings: SampleSettings, category=None,
                 device="cpu", progress=None, timing: dict | None = None) -> list[Sample]:
    """`n` sequences of a face-order model, in batches of settings.batch_size."""
    _check_settings(settings)
    generator = torch.Generator(device=device).manual_seed(settings.seed)
    out = []
    for start in range(0, n, settings.batch_size):
        rows = [_Row(tokenizer, category) for _ in range(min(settings.batch_size, n - start))]
        out += _sample_batch(model, tokenizer, rows, settings, device, generator,
                             timing if timing is not None else {})
        if progress is not None:
            progress.update(len(rows))
    return out


def _sample_batch(model, tokenizer, rows, settings, device, generator, timing):
    budget = token_budget(model, settings)
    if rows[0].header + 16 >= budget:
        raise ValueError(f"a {budget}-token budget leaves no room for a face")
    cache = model.new_cache(len(rows), budget, device=device)
    logits = model(torch.tensor([row.ids for row in rows], device=device), kv_cache=cache)[:, -1]
    while True:
        masks = np.stack([tokenizer.allowed_mask(row.grammar) if row.stop is None
                          else np.ones(tokenizer.vocab_size, dtype=bool) for row in rows])
        allowed = logits.float().masked_fill(~torch.from_numpy(masks).to(device), float("-inf"))
        scores = filtered_scores(allowed, settings, eos_id=tokenizer.eos_id)
        # top-k / top-p may drop every allowed id: fall back to the allowed ones
        empty = ~torch.isfinite(scores).any(dim=-1)
        if empty.any():
            scores[empty] = allowed[empty]
        draws = torch.multinomial(torch.softmax(scores, dim=-1), 1,
                                  generator=generator)[:, 0].cpu().tolist()
        step = []
        for row, token in zip(rows, draws):
            if row.stop is not None:
                step.append(tokenizer.pad_id)
                continue
            step.append(token)
            _push(row, token, tokenizer, budget)
        timing["tokens"] = timing.get("tokens", 0) + sum(t != tokenizer.pad_id for t in step)
        if all(row.stop is not None for row in rows):
            break
        logits = model(torch.tensor(step, device=device)[:, None], kv_cache=cache)[:, -1]
    return [Sample(row.ids, None, row.stop, row.category, tokenizer=tokenizer) for row in rows]


def _push(row, token, tokenizer, budget):
    row.ids.append(token)
    if token == tokenizer.eos_id:
        row.stop = "eos"
        return
    if not row.grammar.push(token):  # the mask allows only what the grammar accepts
        raise RuntimeError(f"{tokenizer.kind}: id {token} passed the mask but not the grammar")
    if row.grammar.at_face:
        row.last_face = len(row.ids)
    if len(row.ids) >= budget - 1:  # room for EOS only: end at the last complete face
        del row.ids[row.last_face:]
        row.ids.append(tokenizer.eos_id)
        row.stop = "budget"
