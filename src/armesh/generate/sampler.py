"""Constrained autoregressive sampling: every output decodes to a valid complex.

Per step, on the device and for the whole batch, the logits of entries whose kinds of
base tokens cannot follow each sequence's state are masked out (`KindMask`, cached per
state pattern), temperature (`settings.coarse_temperature` for rows whose shape is still
coarse, `settings.geometry_temperature` for rows that are at a coordinate byte,
`settings.label_temperature` for rows at a topology label or midpoint flag), top-k
and top-p are applied (EOS exempt under `settings.keep_eos`), and SHORTLIST independent
draws are made per sequence. On the host each sequence takes the first draw whose whole
base-token expansion the grammar accepts (vsid ranges and the triangle-edge rules are
the part the kind mask leaves to it). With
`settings.canonical` (the default) the draws also skip every id that BPE would have
merged with the id before it inside a split: the model was trained on canonical
encodings only, and a sampled non-canonical pair (issue 10 measured one in 20 adjacent
pairs of a model's samples) hands it a context it never saw; where only such ids fit,
the fallbacks below take one. Independent draws until the first valid one are
rejection sampling, an exact sample from the model's distribution restricted to the
valid entries; in the rare case that all draws are invalid, a Gumbel-perturbed order
over the entries whose first base token fits gives the same distribution exactly. No
full-vocabulary grammar mask is paid for (`VocabularyTrie.mask` costs ~10 ms).

A token is checked against the grammar before it enters the KV cache, and every base
symbol is itself a vocabulary entry, so a valid continuation always exists and no
committed token is ever a dead end (the paper's DFS backtracks where it checks only
after sampling). A sequence that reaches its token budget inside a split is cut back to
its last complete split, where every prefix is a valid level of detail.

Stops: EOS (not before `min_vertices`), a vertex count, a token budget;
`on_level(row, replay)` sees every level of detail as it is built. `settings.rerank` K
draws K candidates per shape this way (whole draws, or continuations of one draw up to
`settings.rerank_branch` vertices) and keeps the one the model rates likeliest
(`armesh.generate.rank`), or, with `settings.rerank_spread`, picks the n from the whole
pool, likeliest first, refusing a candidate too close to one already kept. Models of the
face-order tokenizers are sampled by `armesh.generate.face_sampler`.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import torch

from armesh.generate.face_sampler import sample_faces
from armesh.generate.rank import candidate_distances, closed_by_sampler, mean_nll, spread_pick
from armesh.generate.samples import Sample, SampleSettings, filtered_scores, token_budget
from armesh.geometry.psc import PSC
from armesh.model.checkpoint import CheckpointInfo
from armesh.tokens.faces import FaceTokenizer
from armesh.tokens.grammar import EDGE, MID, OFFSET, ROOT, TRI, VLABEL, Grammar
from armesh.tokens.kindmask import NO_LIMIT, KindMask
from armesh.tokens.layout import BOS, CATEGORY0, EOS
from armesh.tokens.state import grammar_state, id_states

__all__ = ["SampleSettings", "Sample", "sample", "resolve_category", "resolve_categories",
           "sample_categories", "settings_for", "category_counts", "token_budget",
           "filtered_scores"]

SHORTLIST = 16  # draws per sequence and step before the exact fallback
MAX_PATTERNS = 4096  # kind-mask patterns kept on the device (4096 x 16k vocab: 64 MB)


def resolve_category(name: str | None, info: CheckpointInfo) -> tuple[int | None, int]:
    """(category index or None, number of categories) for a category name of a checkpoint
    (its `CheckpointInfo`); no name: the first category of a conditional model."""
    n_categories = info.n_categories
    if name is None:
        return (0 if n_categories else None), n_categories
    names = info.categories
    if not n_categories or name not in names:
        raise ValueError(f"--category {name!r}: the model knows "
                         f"{names if n_categories else 'no categories (unconditional)'}")
    return names.index(name), n_categories


# what a checkpoint may set
SAMPLING_DEFAULTS = ("temperature", "geometry_temperature", "label_temperature",
                     "coarse_temperature", "coarse_vertices", "top_k", "top_p", "keep_eos",
                     "rerank", "rerank_branch", "rerank_spread")


def settings_for(info: CheckpointInfo, **given) -> SampleSettings:
    """Sampling settings for a checkpoint: what is `given` (None: not given), else the
    checkpoint's sampling defaults and coordinate bound, else SampleSettings' own."""
    defaults = {k: v for k, v in (info.sampling or {}).items() if k in SAMPLING_DEFAULTS}
    return SampleSettings(**{**defaults, "bound": info.bound,
                             **{k: v for k, v in given.items() if v is not None}})


def resolve_categories(name: str | None, info: CheckpointInfo) -> tuple[list, int]:
    """(category indices to sample, number of categories): every category of a
    conditional model for no name or "all", [None] for an unconditional one."""
    if name in (None, "all"):
        return (list(range(info.n_categories)) or [None]), info.n_categories
    category, n_categories = resolve_category(name, info)
    return [category], n_categories


def category_counts(n: int, n_groups: int) -> list[int]:
    """`n` split into `n_groups` near-equal blocks (the first blocks take the rest)."""
    return [n // n_groups + (g < n % n_groups) for g in range(n_groups)]


def sample_categories(model, tokenizer, n: int, settings: SampleSettings, categories,
                      n_categories: int, device="cpu", progress=None) -> list[Sample]:
    """`n` shapes shared equally among `categories`, in blocks (all of the first
    category, then the next); block g uses seed settings.seed + g."""
    out = []
    for g, (category, k) in enumerate(zip(categories, category_counts(n, len(categories)))):
        if k:
            out += sample(model, tokenizer, k, replace(settings, seed=settings.seed + g),
                          category=category, n_categories=n_categories, device=device,
                          progress=progress)
    return out


class _Row:
    """One sequence being sampled: its grammar, its tokens, its last split boundary."""

    def __init__(self, n_categories, category, tokenizer, min_vertices=0, prompt=(),
                 pin_prompt=False, bound=None):
        self.grammar = Grammar(n_categories, bound=bound)
        self.ids = [tokenizer.bos_id]
        self.grammar.push(BOS)
        if category is not None:
            self.ids.append(tokenizer.category_id(category))
            self.grammar.push(CATEGORY0 + category)
        self.boundary = None  # (number of ids, grammar handle) at the last boundary
        for i, token in enumerate(prompt):
            run = _expansion(int(token), tokenizer)
            if run is None or run == (EOS,) or not self.grammar.push_run(run):
                raise ValueError(f"prompt token {i} (id {int(token)}) does not fit the grammar")
            self.ids.append(int(token))
        if prompt:
            if not self.grammar.at_boundary:
                raise ValueError("the prompt ends inside a split (it must end at a split "
                                 "boundary)")
            self.boundary = (len(self.ids), self.grammar.snapshot())
            if pin_prompt:
                self.grammar.pinned = self.grammar.n_vertices
        self.stop = None
        self.category = category
        self.min_vertices = min_vertices  # EOS is held back until then


def _expansion(token, tokenizer):
    if token < tokenizer.n_bpe:
        return tokenizer.expansions[token]
    if token == tokenizer.eos_id:
        return (EOS,)
    return None  # BOS, PAD and category tokens never come mid-sequence


@torch.inference_mode()
def sample(model, tokenizer, n: int, settings: SampleSettings = SampleSettings(),
           category: int | None = None, n_categories: int = 0, device="cpu",
           on_level=None, progress=None, timing: dict | None = None, prompt=None,
           pin_prompt: bool = False) -> list[Sample]:
    """Sample `n` shapes (in batches of settings.batch_size).

    `prompt` (model ids after BOS [category], ending at a split boundary) starts every
    sequence, e.g. a coarse mesh to refine; with `pin_prompt` its vertices are never
    split at a midpoint, so they keep their positions.
    `timing`, a dict, accumulates seconds in the model ("model_s") and in the sampler's
    own work, grammar checks included ("grammar_s"), and the tokens made ("tokens")."""
    if category is not None and not 0 <= category < n_categories:
        raise ValueError(f"category {category} out of range (the model has {n_categories})")
    if settings.rerank > 1:
        if on_level is not None:
            raise ValueError("on_level sees levels as they are built; with rerank > 1 the "
                             "kept candidate is known only at the end")
        return _ranked(model, tokenizer, n, settings, category, n_categories, device,
                       progress, timing, prompt, pin_prompt)
    if isinstance(tokenizer, FaceTokenizer):
        if prompt is not None or on_level is not None:
            raise ValueError(f"prompts and levels of detail need a PSC model; this one "
                             f"uses the {tokenizer.kind} tokenizer")
        return _recorded(sample_faces(model, tokenizer, n, settings, category, device=device,
                                      progress=progress, timing=timing), settings)
    prompt = [] if prompt is None else [int(t) for t in prompt]
    budget = token_budget(model, settings)
    if len(prompt) + 3 >= budget:
        raise ValueError(f"the prompt has {len(prompt)} tokens: no room left in the "
                         f"{budget}-token budget")
    generator = torch.Generator(device=device).manual_seed(settings.seed)
    # shared by the batches: patterns recur
    masks = _MaskTable(tokenizer, device, canonical=settings.canonical)
    out = []
    for start in range(0, n, settings.batch_size):
        rows = [_Row(n_categories, category, tokenizer, settings.min_vertices, prompt,
                     pin_prompt, settings.bound)
                for _ in range(min(settings.batch_size, n - start))]
        out += _sample_batch(model, tokenizer, rows, settings, device, generator, on_level,
                             start, timing if timing is not None else {}, masks)
        if progress is not None:
            progress.update(len(rows))
    return _recorded(out, settings)


def _ranked(model, tokenizer, n, settings, category, n_categories, device, progress,
            timing, prompt, pin_prompt):
    """`n` shapes, each the likeliest (by the model's own mean NLL per drawn id) of
    `settings.rerank` candidates: consecutive draws of plain sampling with the same seed,
    or, with `settings.rerank_branch`, continuations of one shared draw; with
    `settings.rerank_spread`, the pool's `n` likeliest that keep their distance."""
    k, plain = settings.rerank, replace(settings, rerank=1, rerank_branch=0, rerank_spread=0.0)
    header = 1 + (category is not None)  # BOS [category]
    start = header + (0 if prompt is None else len(prompt))
    if settings.rerank_branch:
        if prompt is not None:
            raise ValueError("rerank_branch continues a shared draw as a prompt; it does "
                             "not combine with a prompt of its own")
        groups = _branched(model, tokenizer, n, plain, k, settings.rerank_branch, category,
                           n_categories, device, progress, timing, header)
    else:
        candidates = sample(model, tokenizer, n * k, plain, category, n_categories, device,
                            progress=progress, timing=timing, prompt=prompt,
                            pin_prompt=pin_prompt)
        if settings.rerank_spread:
            return _recorded(_spread(model, tokenizer, candidates, n, settings.rerank_spread,
                                     start), settings)
        groups = [candidates[g * k:(g + 1) * k] for g in range(n)]
    kept = []
    for group in groups:
        scores = [mean_nll(model, made.ids, tokenizer, start, closed_by_sampler(made.stop))
                  for made in group]
        best = int(np.argmin(scores))  # ties: the first
        made = group[best]
        made.info["mean_nll"] = scores[best]
        made.info["candidates"] = {"n": len(group), "mean_nll": [
            round(v, 4) if np.isfinite(v) else None for v in scores]}
        kept.append(made)
    return _recorded(kept, settings)


def _spread(model, tokenizer, pool, n, quantile, start) -> list[Sample]:
    """`spread_pick`'s `n` of the pool, in draw order; each records its rank by score,
    the pool's size and the distance threshold."""
    scores = [mean_nll(model, made.ids, tokenizer, start, closed_by_sampler(made.stop))
              for made in pool]
    picks, tau = spread_pick(scores, candidate_distances([made.lod() for made in pool]), n,
                             quantile)
    by_score = np.argsort(scores, kind="stable")
    rank = {int(i): r for r, i in enumerate(by_score)}
    kept = []
    for i in sorted(picks):
        made = pool[i]
        made.info["mean_nll"] = scores[i]
        made.info["candidates"] = {"n": len(pool), "rank": rank[i], "spread": quantile,
                                   "tau": tau}
        kept.append(made)
    return kept


def _branched(model, tokenizer, n, plain, k, branch, category, n_categories, device,
              progress, timing, header) -> list[list[Sample]]:
    """Per shape, one draw up to `branch` vertices (a trunk) and `k` continuations of it;
    a trunk that ended before the branch (EOS, budget, a lower vertex cap) is its own
    only candidate."""
    cap = plain.max_vertices
    trunks = sample(model, tokenizer, n, replace(plain, max_vertices=min(cap or branch, branch)),
                    category, n_categories, device, timing=timing)
    groups = []
    for i, trunk in enumerate(trunks):
        if trunk.stop != "vertices" or (cap and cap <= branch):
            groups.append([trunk])
        else:  # the trunk's ids after the header, its EOS dropped
            seed = int(np.random.SeedSequence([plain.seed, i]).generate_state(1)[0])
            groups.append(sample(model, tokenizer, k, replace(plain, seed=seed), category,
                                 n_categories, device, timing=timing,
                                 prompt=trunk.ids[header:-1]))
        if progress is not None:
            progress.update(k)
    return groups


def _recorded(samples, settings):
    """`samples`, each told the settings that drew it (its files record them)."""
    record = settings.record()
    for made in samples:
        made.info["settings"] = dict(record)
    return samples


def _sample_batch(model, tokenizer, rows, settings, device, generator, on_level, offset,
                  timing, masks):
    budget = token_budget(model, settings)
    cache = model.new_cache(len(rows), budget, device=device)
    prefix = torch.tensor([row.ids for row in rows], device=device)
    with_state = model.cfg.grammar_state
    state = (torch.tensor(np.stack([id_states(tokenizer, row.ids) for row in rows]),
                          device=device) if with_state else None)
    starts = _first_tokens(tokenizer)
    clock = time.perf_counter()
    logits = model(prefix, kv_cache=cache, state=state)[:, -1]
    while any(row.stop is None for row in rows):
        _sync(device)
        now = time.perf_counter()
        timing["model_s"] = timing.get("model_s", 0.0) + now - clock
        clock = now
        # on the device: kind mask, filters, SHORTLIST draws per row for the whole batch;
        # only the draws travel to the host
        logits = logits.float().masked_fill(~masks.rows(rows), float("-inf"))
        # per-row temperatures only where they can differ (no division by 1 otherwise)
        temperature = (torch.tensor([[_temperature(row, settings)] for row in rows],
                                    device=device) if _per_row(settings) else None)
        scores = filtered_scores(masks.canonical(logits, rows, tokenizer), settings,
                                 temperature, eos_id=tokenizer.eos_id)
        draws = torch.multinomial(torch.softmax(scores, dim=-1), SHORTLIST, replacement=True,
                                  generator=generator).cpu().tolist()
        step = []
        for r, row in enumerate(rows):
            if row.stop is not None:
                step.append(tokenizer.pad_id)
                continue
            token = _first_valid(row, dict.fromkeys(draws[r]), tokenizer)
            if token is None:  # a miss: exact Gumbel order over the entries that can fit
                candidates = _starting_with(row.grammar.allowed(), tokenizer, starts)
                noise = _gumbel(scores.shape[-1], generator, device)
                token = _first_valid(row, _ordered(candidates, (scores[r] + noise).cpu()),
                                     tokenizer)
                if token is None:  # outside top-k / top-p: the unfiltered order
                    fallback = (logits[r] / _temperature(row, settings) + noise).cpu()
                    token = _first_valid(row, _ordered(candidates, fallback), tokenizer)
            if token is None:
                raise RuntimeError("no vocabulary entry fits the grammar "
                                   "(the tokenizer's alphabet is incomplete)")
            step.append(token)
            _after_token(row, r + offset, tokenizer, settings, budget, on_level)
        timing["tokens"] = timing.get("tokens", 0) + sum(t != tokenizer.pad_id for t in step)
        if all(row.stop is not None for row in rows) or cache.length >= budget:
            for row in rows:
                if row.stop is None:
                    _cut_to_boundary(row, tokenizer, "budget")
            break
        now = time.perf_counter()
        timing["grammar_s"] = timing.get("grammar_s", 0.0) + now - clock
        clock = now
        if with_state:  # finished rows: their (ignored) token is PAD in the DONE state
            state = torch.tensor([grammar_state(row.grammar) for row in rows],
                                 device=device)[:, None]
        logits = model(torch.tensor(step, device=device)[:, None], kv_cache=cache,
                       state=state)[:, -1]
    return [Sample(row.ids, PSC(row.grammar.root, list(row.grammar.splits)), row.stop,
                   row.category, tokenizer=tokenizer) for row in rows]


def _per_row(settings: SampleSettings) -> bool:
    """Whether rows of one batch can be drawn at different temperatures."""
    return (settings.geometry_temperature is not None
            or settings.label_temperature is not None
            or (settings.coarse_temperature is not None and settings.coarse_vertices > 0))


def _temperature(row, settings: SampleSettings) -> float:
    """settings.coarse_temperature while the row's shape has fewer than
    settings.coarse_vertices vertices; else settings.geometry_temperature where the row's
    next base token is a coordinate byte, settings.label_temperature where it is a
    topology label or the midpoint flag (the kind mask lets an id start only with the
    kind the row expects, so the row's phase decides for every id it may draw); else
    settings.temperature."""
    if row.stop is not None:
        return settings.temperature
    if (settings.coarse_temperature is not None
            and row.grammar.n_vertices < settings.coarse_vertices):
        return settings.coarse_temperature
    if (settings.geometry_temperature is not None
            and row.grammar.phase in (ROOT, OFFSET)):
        return settings.geometry_temperature
    if (settings.label_temperature is not None
            and row.grammar.phase in (VLABEL, TRI, EDGE, MID)):
        return settings.label_temperature
    return settings.temperature


def _sync(device):
    if torch.device(device).type == "cuda":
        torch.cuda.synchronize(device)


class _MaskTable:
    """`KindMask` patterns -> rows of one device tensor, so a batch's masks are a gather."""

    def __init__(self, tokenizer, device, canonical=False):
        self.kinds = KindMask(tokenizer.expansions, tokenizer.vocab_size, tokenizer.eos_id)
        self.index: dict = {}
        self.table = torch.zeros((64, tokenizer.vocab_size), dtype=torch.bool, device=device)
        self.vsid_min = torch.as_tensor(self.kinds.vsid_min, device=device)
        self.first_byte = torch.as_tensor(self.kinds.first_byte, device=device)
        self.device = device
        # per id, the ids BPE merges after it, for canonical sampling
        self.followers = tokenizer.merge_followers() if canonical else None

    def rows(self, rows) -> torch.Tensor:
        """(B, V) masks; finished rows get an all-true row (their token is ignored)."""
        if len(self.index) + len(rows) > MAX_PATTERNS:  # bounded memory: start over
            self.index.clear()
        ids, limits = [], []
        for row in rows:
            if row.stop is not None:
                ids.append(self._id(None))
                limits.append((NO_LIMIT, NO_LIMIT))
                continue
            grammar = row.grammar
            ids.append(self._id(self.kinds.expected(grammar,
                                                    grammar.n_vertices >= row.min_vertices)))
            limits.append(self.kinds.vsid_limits(grammar))
        limits = torch.tensor(limits, device=self.device)
        return (self.table[torch.tensor(ids, device=self.device)]
                & (self.vsid_min < limits[:, :1]) & (self.first_byte < limits[:, 1:]))

    def canonical(self, logits, rows, tokenizer) -> torch.Tensor:
        """`logits` with -inf on every id that would make a merge pair with its row's
        last id (a copy; the logits themselves stay for the exact fallback)."""
        if self.followers is None:
            return logits
        row_index, columns = [], []
        for r, row in enumerate(rows):
            last = row.ids[-1]
            if (row.stop is None and last < tokenizer.n_bpe
                    and (tokenizer.cross_splits or not row.grammar.at_boundary)):
                columns += self.followers[last]
                row_index += [r] * len(self.followers[last])
        if not columns:
            return logits
        out = logits.clone()
        out[torch.tensor(row_index, device=self.device),
            torch.tensor(columns, device=self.device)] = float("-inf")
        stuck = ~torch.isfinite(out).any(dim=-1)  # only merge partners fit: allow them
        return torch.where(stuck[:, None], logits, out)

    def _id(self, pattern):
        found = self.index.get(pattern)
        if found is None:
            mask = (torch.ones(self.table.shape[1], dtype=torch.bool) if pattern is None
                    else torch.from_numpy(self.kinds.mask(pattern)))
            found = self.index[pattern] = len(self.index)
            if found == len(self.table):  # doubling keeps the growth linear
                self.table = torch.cat([self.table, torch.zeros_like(self.table)])
            self.table[found] = mask.to(self.device)
        return found


def _first_tokens(tokenizer):
    """Base token -> vocabulary entries whose expansion starts with it."""
    starts = {}
    for token, run in enumerate(tokenizer.expansions):
        starts.setdefault(run[0], []).append(token)
    starts[EOS] = [tokenizer.eos_id]
    return {b: torch.tensor(ids) for b, ids in starts.items()}


def _starting_with(allowed, tokenizer, starts):
    parts = [starts[b] for b in allowed if b in starts]
    return torch.cat(parts) if parts else torch.zeros(0, dtype=torch.long)


def _ordered(candidates, scores):
    """Candidates with a finite score, best first."""
    values = scores[candidates]
    keep = torch.isfinite(values)
    candidates, values = candidates[keep], values[keep]
    return candidates[torch.argsort(values, descending=True)].tolist()


def _first_valid(row, order, tokenizer):
    """Commit the first token of `order` whose expansion the grammar accepts."""
    for token in order:
        if token == tokenizer.eos_id and row.grammar.n_vertices < row.min_vertices:
            continue
        run = _expansion(token, tokenizer)
        if run is not None and row.grammar.push_run(run):
            row.ids.append(token)
            return token
    return None


def _gumbel(n, generator, device):
    uniform = torch.rand(n, generator=generator, device=device).clamp_(1e-12, 1 - 1e-12)
    return -torch.log(-torch.log(uniform))


def _after_token(row, index, tokenizer, settings, budget, on_level):
    grammar = row.grammar
    if grammar.done:
        row.stop = "eos"
        return
    if grammar.at_boundary:
        row.boundary = (len(row.ids), grammar.snapshot())
        if on_level is not None:
            on_level(index, grammar.replay)
        if settings.max_vertices and grammar.n_vertices >= settings.max_vertices:
            grammar.push(EOS)
            row.ids.append(tokenizer.eos_id)
            row.stop = "vertices"
            return
    if len(row.ids) >= budget - 1:  # room for EOS only
        _cut_to_boundary(row, tokenizer, "budget")


def _cut_to_boundary(row, tokenizer, reason):
    """End a sequence at its last complete split (the root at least)."""
    if row.boundary is None:
        raise RuntimeError("token budget too small for the root position")
    n_ids, handle = row.boundary
    row.grammar.rollback(handle)
    del row.ids[n_ids:]
    row.grammar.push(EOS)
    row.ids.append(tokenizer.eos_id)
    row.stop = reason
