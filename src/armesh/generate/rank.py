"""Sample-and-rank: draw several candidates per shape, keep the one the model itself
rates likeliest.

Why: issue 10 measured that a model rates its own constrained samples far less likely
than real sequences (4.2 against 2.4 nats per id), the gap sitting in the topology
labels the grammar forced on it, and that a sample's mean NLL per id ranks its distance
to the training shapes (Spearman 0.45 within a category, 384 val samples; report section
18 of experiments/results/procedural_generalize.md). The score is the model's raw
distribution (temperature 1, no filter, no grammar mask), teacher-forced over the ids a
sampler drew; it uses no reference shape. Measured there: 4 candidates bring samples
nearer the data and cleaner, but favour the model's commonest shapes (less variety). `spread_pick`,
`trade_pick` and `local_pick` choose n of a whole pool of candidates instead (sections 19
and 20: each trades variety for nearness; only `spread_pick` is a sampler option).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from armesh.eval.metrics import chamfer_matrix, sample_point_clouds
from armesh.tokens.state import id_states

__all__ = ["teacher_forced_logits", "token_nll", "mean_nll", "closed_by_sampler",
           "candidate_distances", "spread_pick", "trade_pick", "local_pick"]


@torch.no_grad()
def teacher_forced_logits(model, ids, tokenizer) -> torch.Tensor:
    """(len(ids) - 1, V) fp32 logits of ids[1:] given the prefix, one forward pass; a
    grammar-state model also gets the state after each input id."""
    ids = [int(t) for t in ids]
    device = next(model.parameters()).device
    state = (torch.from_numpy(id_states(tokenizer, ids)[None, :-1]).to(device)
             if model.cfg.grammar_state else None)
    return model(torch.tensor([ids[:-1]], device=device), state=state)[0].float()


def token_nll(model, ids, tokenizer) -> np.ndarray:
    """NLL (nats) of each of ids[1:] given the ids before it."""
    logits = teacher_forced_logits(model, ids, tokenizer)
    target = torch.tensor([int(t) for t in ids[1:]], device=logits.device)
    return F.cross_entropy(logits, target, reduction="none").cpu().numpy()


def mean_nll(model, ids, tokenizer, start: int, closed: bool = False) -> float:
    """Mean NLL per id of the drawn ids: ids[start:] (after BOS, category and prompt),
    less the last one if `closed`, the EOS the sampler appends to a sequence it cut at a
    token or vertex budget (see `closed_by_sampler`). Why: the model did not choose that
    EOS, and its NLL (about 6 nats) would count against every cut candidate. inf where
    nothing was drawn (a candidate cut back to its prompt ranks last)."""
    if start < 1:
        raise ValueError(f"start {start}: ids[0] (BOS) has no prediction")
    end = len(ids) - 1 if closed else len(ids)
    if start >= end:
        return float("inf")
    return float(token_nll(model, ids[:end], tokenizer)[start - 1:].mean())


def closed_by_sampler(stop: str) -> bool:
    """Whether a sample with this stop ends in an EOS the sampler appended: every stop
    but "eos" (the model's own), that is "vertices" and "budget"."""
    return stop != "eos"


def candidate_distances(complexes, points: int = 2048) -> np.ndarray:
    """(m, m) Chamfer distances between the complexes, sampled as `armesh evaluate`'s
    novelty samples them (normalized, seeds by content: equal shapes lie at 0)."""
    clouds = sample_point_clouds(complexes, n=points, by_content=True)
    return chamfer_matrix(clouds).numpy()


def _pool(name: str, scores, distances, n: int) -> tuple[np.ndarray, np.ndarray]:
    """scores and distances as float arrays, checked: n of m candidates, an (m, m) matrix."""
    scores, distances = np.asarray(scores, dtype=float), np.asarray(distances, dtype=float)
    m = len(scores)
    if not 0 < n <= m or distances.shape != (m, m):
        raise ValueError(f"{name}: {n} of {m} candidates with a {distances.shape} "
                         "distance matrix")
    return scores, distances


def _pair_quantile(distances: np.ndarray, quantile: float) -> float:
    """The quantile of the pairwise distances (each pair once); 0 for a single candidate."""
    pairs = distances[np.triu_indices(len(distances), 1)]
    return float(np.quantile(pairs, quantile)) if len(pairs) else 0.0


def spread_pick(scores, distances, n: int, quantile: float) -> tuple[list[int], float]:
    """(indices of `n` candidates, tau): the candidates in order of `scores` (lowest
    first, ties in index order), each kept unless its distance to one already kept is
    below tau, the `quantile` of the pool's pairwise distances; a pass that ends with
    fewer than `n` fills up with the refused ones, again lowest score first."""
    scores, distances = _pool("spread_pick", scores, distances, n)
    if not 0 <= quantile < 1:
        raise ValueError(f"spread_pick: quantile {quantile} outside [0, 1)")
    tau = _pair_quantile(distances, quantile)
    kept, refused = [], []
    for i in np.argsort(scores, kind="stable"):
        if len(kept) == n:
            break
        (refused if kept and distances[i, kept].min() < tau else kept).append(int(i))
    return kept + refused[:n - len(kept)], tau


def trade_pick(scores, distances, n: int, weight: float) -> tuple[list[int], float]:
    """(indices of `n` candidates in the order kept, tau): greedily the candidate of
    highest gain = -z + weight * min(1, d / tau), z its score standardized over the
    finite scores, d its distance to the nearest kept one (infinite before the first),
    tau the median pairwise distance. Why the cap: a far outlier (a tangle) earns no more
    than a typical shape, so distance only buys "not a repeat". Infinite scores come
    last."""
    scores, distances = _pool("trade_pick", scores, distances, n)
    m = len(scores)
    if not weight >= 0:
        raise ValueError(f"trade_pick: weight {weight} is not >= 0")
    finite = np.isfinite(scores)
    z = np.full(m, np.inf)
    if finite.any():
        spread = scores[finite].std()
        z[finite] = (scores[finite] - scores[finite].mean()) / (spread if spread > 0 else 1.0)
    tau = _pair_quantile(distances, 0.5)
    # weight * min(1, distance to the nearest kept / tau): nothing kept is infinitely far
    bonus = np.full(m, float(weight))
    open_ = np.ones(m, dtype=bool)
    kept = []
    for _ in range(n):
        gain = np.where(open_ & np.isfinite(z), bonus - z, -np.inf)
        best = int(np.argmax(gain)) if np.isfinite(gain.max()) else int(np.flatnonzero(open_)[0])
        kept.append(best)
        open_[best] = False
        apart = distances[best] / tau if tau > 0 else np.ones(m)
        bonus = np.minimum(bonus, weight * np.minimum(1.0, apart))
    return kept, tau


def local_pick(scores, distances, k: int) -> list[int]:
    """The lowest-score candidate of each of len(scores) / k neighbourhoods, in the order
    formed: repeatedly, the unassigned candidate whose k - 1 nearest unassigned ones lie
    nearest (least summed distance) takes them as its neighbourhood. Why equal sizes:
    each pick then stands for a k-th of the pool, so the picks keep the pool's variety
    and ranking only chooses among look-alikes (random groups move picks to the commonest
    shapes). A tie in forming goes to the lower index."""
    if k < 1 or len(scores) % k:
        raise ValueError(f"local_pick: {len(scores)} candidates do not split into "
                         f"neighbourhoods of {k}")
    scores, distances = _pool("local_pick", scores, distances, len(scores) // k)
    open_ = np.ones(len(scores), dtype=bool)
    kept = []
    while open_.any():
        members = np.flatnonzero(open_)
        inner = distances[np.ix_(members, members)] + np.diag(np.full(len(members), np.inf))
        nearest = np.argsort(inner, axis=1, kind="stable")[:, :k - 1]
        seed = int(np.argmin(np.take_along_axis(inner, nearest, axis=1).sum(axis=1)))
        group = members[np.r_[seed, nearest[seed]].astype(int)]
        kept.append(int(group[np.argmin(scores[group])]))
        open_[group] = False
    return kept
