"""What a sampler is given and what it returns: `SampleSettings`, `Sample`, and the
prefixes of a sample (a level of detail of a PSC, the first faces of a face sequence).

Two prefix rules. `Sample.lod(ratio)` is a sample's own natural level: the first `ratio`
of a PSC's splits, or, for the face-order tokenizations (which have no levels), the
first `ratio` of its model tokens. `Sample.token_prefix(fraction)` is the rule of the
paper's tokenization table, the same for every tokenizer: the first `fraction` of the
sample's model tokens (BOS to EOS, rounded up), cut back to the last complete split
(PSC) or face.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from armesh.errors import InputError, field_type_problem
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.psc import PSC
from armesh.tokens.faces import prefix_count

__all__ = ["SamplingError", "SampleSettings", "Sample", "token_budget", "filtered_scores"]


class SamplingError(InputError):
    """Sampling settings that cannot be used; the message names the setting."""


@dataclass
class SampleSettings:
    temperature: float = 1.0
    # PSC models: the temperature of the ids drawn where a coordinate byte (the root's,
    # an offset's) comes next, None: `temperature`; ids drawn at a vsid keep `temperature`
    # (at a label, `label_temperature`), even where BPE merged offset bytes into them
    geometry_temperature: float | None = None
    # PSC models: the temperature of the ids drawn where a topology label (vertex,
    # triangle, edge) or the midpoint flag comes next, None: `temperature`; the labels are
    # where a model's own samples leave its training sequences first (issue 10; cooling
    # them alone did not bring the samples nearer: report section 17)
    label_temperature: float | None = None
    # PSC models: the temperature of every id drawn while the shape has fewer than
    # `coarse_vertices` vertices (the coarse levels, which place the parts: a wrong early
    # split is never undone), over `temperature`, `geometry_temperature` and
    # `label_temperature`
    coarse_temperature: float | None = None
    coarse_vertices: int = 0
    top_k: int | None = None
    top_p: float | None = None
    # EOS is never cut by top-k / top-p, so the model's own stop probability decides where
    # a shape ends (a nucleus drops an EOS of a few percent wherever the next vsid is
    # confident, at every boundary)
    keep_eos: bool = False
    max_tokens: int | None = None  # model tokens per sequence, BOS included
    max_vertices: int | None = None  # stop a shape once it has this many vertices (PSC)
    min_vertices: int = 0  # EOS is not allowed before a shape has this many vertices (PSC)
    stop_ratio: float | None = None  # stop at this fraction of `expected_vertices` (PSC)
    expected_vertices: int | None = None  # e.g. the training shapes' mean vertex count
    # draw this many candidates per shape and keep the one the model rates likeliest
    # (lowest mean NLL per drawn id: `armesh.generate.rank`); 1: plain sampling
    rerank: int = 1
    # PSC models, with rerank > 1: the K candidates share one draw up to this many
    # vertices and branch there (the coarse levels, which decide what the shape is, keep
    # plain sampling's distribution; the ranking picks among the details: report section
    # 18 measured that this keeps the variety and gives up most of the gain); 0: K whole draws
    rerank_branch: int = 0
    # with rerank K > 1: pick the n shapes from all n x K candidates of a call (one
    # category) in order of the model's score, refusing a candidate whose Chamfer distance
    # to one already kept is below this quantile of the candidates' pairwise distances
    # (`armesh.generate.rank.spread_pick`); 0: each shape's likeliest of its own K
    rerank_spread: float = 0.0
    seed: int = 0
    batch_size: int = 64
    bound: float | None = None  # every coordinate within [-bound, bound] (the grammar's)
    # PSC models: never draw an id that BPE would have merged with the one before (the
    # model was trained on canonical encodings only; see `armesh.generate.sampler`)
    canonical: bool = True

    def __post_init__(self):
        problem = field_type_problem(self)
        if problem:
            raise SamplingError(problem)
        if self.temperature <= 0:
            raise SamplingError("temperature must be > 0")
        if self.geometry_temperature is not None and self.geometry_temperature <= 0:
            raise SamplingError("geometry_temperature must be > 0")
        if self.label_temperature is not None and self.label_temperature <= 0:
            raise SamplingError("label_temperature must be > 0")
        if self.coarse_temperature is not None and self.coarse_temperature <= 0:
            raise SamplingError("coarse_temperature must be > 0")
        if self.coarse_vertices < 0:
            raise SamplingError("coarse_vertices must be >= 0")
        if self.rerank < 1:
            raise SamplingError("rerank must be >= 1 (candidates per shape)")
        if self.rerank_branch < 0:
            raise SamplingError("rerank_branch must be >= 0 (vertices)")
        if not 0 <= self.rerank_spread < 1:
            raise SamplingError("rerank_spread must lie in [0, 1) (a quantile)")
        if self.rerank_spread and self.rerank_branch:
            raise SamplingError("rerank_spread picks among whole draws; it does not combine "
                                "with rerank_branch")
        if self.top_p is not None and not 0 < self.top_p <= 1:
            raise SamplingError("top_p must lie in (0, 1]")
        # a 0 here would read as "no limit" further down (`or`), so it is refused, not ignored
        for name, least in (("top_k", 1), ("max_tokens", 2), ("max_vertices", 1),
                            ("expected_vertices", 1)):
            value = getattr(self, name)
            if value is not None and value < least:
                raise SamplingError(f"{name} must be >= {least} (leave it out for none), "
                                    f"got {value}")
        if self.min_vertices < 0:
            raise SamplingError(f"min_vertices must be >= 0, got {self.min_vertices}")
        if self.batch_size < 1:
            raise SamplingError(f"batch_size must be >= 1, got {self.batch_size}")
        if self.stop_ratio is not None:
            if not self.expected_vertices or not 0 < self.stop_ratio <= 1:
                raise SamplingError("stop_ratio needs expected_vertices and must lie in "
                                    "(0, 1]")
            by_ratio = max(1, round(self.stop_ratio * self.expected_vertices))
            self.max_vertices = min(self.max_vertices or by_ratio, by_ratio)

    def record(self) -> dict:
        """What decides a sample's draws (filters, stops, seed, bound), for its files."""
        return {k: v for k, v in vars(self).items() if k not in ("batch_size", "stop_ratio",
                                                                  "expected_vertices")}


@dataclass
class Sample:
    ids: list  # model token ids, BOS ... EOS
    psc: PSC | None  # the sampled PSC; None for a face-order tokenizer
    stop: str  # "eos", "vertices" or "budget"
    category: int | None = None
    info: dict = field(default_factory=dict)
    tokenizer: object = None  # the tokenizer that made `ids` (prefixes need it)

    @property
    def is_psc(self) -> bool:
        return self.psc is not None

    def lod(self, ratio: float = 1.0) -> SimplicialComplex:
        """The first `ratio` of the splits (PSC) or of the model tokens (face order)."""
        if self.psc is not None:
            return self.psc.lod(ratio=ratio)
        return self.token_prefix(ratio)

    def token_prefix(self, fraction: float) -> SimplicialComplex:
        """The first `fraction` of the model tokens, cut back to a complete split/face."""
        n_tokens = prefix_count(len(self.ids), fraction)
        if self.psc is not None:
            return self.psc.lod(n_vertices=1 + _complete_splits(self, n_tokens))
        return self.tokenizer.decode(self.ids[:n_tokens], complete=False).complex

    @property
    def n_elements(self) -> int:
        """Vertices of a PSC sample, triangles (degenerate ones dropped) of a face one."""
        if self.psc is not None:
            return self.psc.n_vertices
        return self.lod().n_triangles


def _split_base_lengths(psc: PSC) -> np.ndarray:
    """Base tokens of the root and of each split (tokens.layout): 6 for the root; vsid 2,
    offset 6, one label per star simplex plus the vertex label, the midpoint flag 1."""
    return np.array([6] + [9 + len(s.topo) for s in psc.splits], dtype=np.int64)


def _complete_splits(sample: Sample, n_tokens: int) -> int:
    """Splits complete within the first `n_tokens` model ids of a PSC sample."""
    tokenizer = sample.tokenizer
    header = 1 + (sample.category is not None)
    base = sum(len(tokenizer.expansions[t]) for t in sample.ids[header:n_tokens]
               if t < tokenizer.n_bpe)
    ends = np.cumsum(_split_base_lengths(sample.psc))
    return max(0, int(np.searchsorted(ends, base, side="right")) - 1)


def token_budget(model, settings: SampleSettings) -> int:
    """Model tokens per sequence, BOS included: settings.max_tokens within the context."""
    return min(settings.max_tokens or model.cfg.max_seq_len, model.cfg.max_seq_len)


def filtered_scores(logits: torch.Tensor, settings: SampleSettings,
                    temperature: torch.Tensor | None = None,
                    eos_id: int | None = None) -> torch.Tensor:
    """(B, V) scores with temperature, top-k and top-p applied (-inf outside);
    `temperature`, a (B, 1) tensor, replaces settings.temperature row by row; under
    settings.keep_eos, `eos_id` keeps its tempered score through both filters."""
    scores = logits.float()
    if temperature is not None:
        scores = scores / temperature
    elif settings.temperature != 1.0:
        scores = scores / settings.temperature
    keep = eos_id if settings.keep_eos else None
    kept = None if keep is None else scores[:, keep].clone()
    if settings.top_k:
        kth = torch.topk(scores, min(settings.top_k, scores.shape[-1]), dim=-1).values[:, -1:]
        scores = scores.masked_fill(scores < kth, float("-inf"))
    if settings.top_p is not None and settings.top_p < 1:
        sorted_scores, order = torch.sort(scores, descending=True, dim=-1)
        cumulative = torch.softmax(sorted_scores, dim=-1).cumsum(dim=-1)
        drop = cumulative - torch.softmax(sorted_scores, dim=-1) >= settings.top_p
        scores = scores.scatter(-1, order, sorted_scores.masked_fill(drop, float("-inf")))
    if kept is not None:
        scores[:, keep] = kept
    return scores
