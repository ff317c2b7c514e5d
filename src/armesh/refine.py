"""Refinement of a coarse input: its own PSC is the prompt, the model adds the detail.

The paper's "sketchy input" application. The user's coarse mesh is normalized as the
training shapes are (unit cube), simplified by GSlim with the checkpoint's penalties into
its own PSC, and tokenized; those tokens start every sequence and the sampler continues
under the grammar. By default the grammar pins the coarse vertices (they are split only
without the midpoint flag), so each stays where the user put it, up to the fp16 offsets,
in every refined level; `pin=False` lets the model move them too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .complex import SimplicialComplex
from .gslim import GSlimSettings, encode_with_ids
from .psc import PSC, Split
from .sample import Sample, SampleSettings, sample
from .tokens import encode_psc

__all__ = ["Prompt", "make_prompt", "refine", "to_frame"]


@dataclass
class Prompt:
    ids: list  # model ids after BOS [category], ending at a split boundary
    psc: PSC  # the coarse mesh's own PSC (unit-cube coordinates)
    psc_ids: np.ndarray  # PSC id of every coarse vertex

    @property
    def n_vertices(self) -> int:
        return self.psc.n_vertices


def make_prompt(coarse: SimplicialComplex, tokenizer, penalties=(1.0, 1.0, 1.0),
                category: int | None = None) -> Prompt:
    """GSlim the coarse complex (unit-cube coordinates) and tokenize it as a prompt."""
    psc, psc_ids = encode_with_ids(coarse, GSlimSettings(penalties=tuple(penalties)))
    tokens, segments = encode_psc(psc, category=category)
    ids = tokenizer.encode(tokens, segments).tolist()
    start = 2 if category is not None else 1
    return Prompt(ids[start:-1], psc, psc_ids)


def refine(model, tokenizer, prompt: Prompt, n: int, settings: SampleSettings,
           category: int | None = None, n_categories: int = 0, pin: bool = True,
           device="cpu", progress=None) -> list[Sample]:
    """`n` refinements of the prompt's coarse mesh (PSCs in unit-cube coordinates)."""
    return sample(model, tokenizer, n, settings, category=category, n_categories=n_categories,
                  device=device, progress=progress, prompt=prompt.ids, pin_prompt=pin)


def to_frame(psc: PSC, center, scale: float) -> PSC:
    """The PSC in the user's frame: unit-cube coordinates / scale + center.

    Positions are affine in the root and the offsets, so scaling both maps every level."""
    center = np.asarray(center, dtype=np.float64)
    root = tuple((np.asarray(psc.root) / scale + center).tolist())
    splits = [Split(s.vsid, s.midpoint, tuple((np.asarray(s.offset) / scale).tolist()), s.topo)
              for s in psc.splits]
    return PSC(root, splits, dict(psc.meta))
