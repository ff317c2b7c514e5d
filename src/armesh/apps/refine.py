"""Refinement of a coarse input: its own PSC is the prompt, the model adds the detail.

The paper's "sketchy input" application. The user's coarse mesh is normalized as the
training shapes are (unit cube), simplified by GSlim with the checkpoint's penalties into
its own PSC, and tokenized; those tokens start every sequence and the sampler continues
under the grammar. By default the grammar pins the coarse vertices (they are split only
without the midpoint flag), so each stays where the user put it, up to the fp16 offsets,
in every refined level; `pin=False` lets the model move them too.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from armesh.errors import InputError
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.grid import cell_centres, grid_cells, snap_to_grid
from armesh.geometry.gslim import GSlimSettings, encode_with_ids
from armesh.geometry.psc import PSC, Split
from armesh.generate.sampler import Sample, SampleSettings, sample
from armesh.tokens.layout import encode_psc

__all__ = ["Prompt", "make_prompt", "refine", "to_frame", "refine_file", "RefineError"]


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


class RefineError(InputError):
    """A coarse input or target that cannot be refined with the given model."""


def refine_file(coarse_path, model, tokenizer, out, n: int, settings: SampleSettings, *,
                penalties, category: int | None = None, n_categories: int = 0,
                ratio: float | None = None, pin: bool = True, pictures: bool = True,
                meta: dict | None = None, device="cpu", progress=None,
                quantize: int | None = None) -> dict:
    """Refine the mesh file `coarse_path` `n` times and write the results into `out`:
    `coarse.obj`, per refinement an OBJ, a PSC and a viewer page (opening at the input's
    level), `before_after.png` and `refine.json`, whose content is returned.

    `ratio` (> 1) stops at that multiple of the input's vertex count, otherwise
    `settings.max_vertices` or the model's EOS does. `quantize`: the model's training grid
    (`CheckpointInfo.quantize`); the input is snapped to it first, as the training shapes
    were, and `refine.json` says how far that moved it ("input_snap_max_shift")."""
    from dataclasses import replace
    from pathlib import Path

    from armesh.eval.viewer import write_viewer
    from armesh.generate.sampler import token_budget
    from armesh.geometry.io import atomic_write, load, normalize_unit_cube, save

    coarse, report = load(coarse_path)
    snap_shift = 0.0
    if quantize is not None:
        snap_shift = float(np.abs(coarse.vertices - cell_centres(
            grid_cells(coarse.vertices, quantize), quantize)).max(initial=0.0) / report.scale)
        coarse = snap_to_grid(coarse, quantize)
    prompt = make_prompt(coarse, tokenizer, penalties, category)
    m = prompt.n_vertices
    if ratio is not None and ratio <= 1:
        raise RefineError(f"--ratio must be > 1 (a multiple of the input's {m} vertices)")
    target = round(ratio * m) if ratio is not None else settings.max_vertices
    if target is not None and target <= m:  # min_vertices m + 1 would overrule it
        raise RefineError(f"a target of {target} vertices (--max-vertices, or --ratio times "
                          f"the input's) adds nothing to the input's {m}")
    settings = replace(settings, min_vertices=m + 1, max_vertices=target)
    budget = token_budget(model, settings)
    if len(prompt.ids) + 3 >= budget:
        raise RefineError(f"{coarse_path}: its {m} vertices take {len(prompt.ids)} tokens, the "
                          f"model's budget is {budget}: give a coarser input (armesh simplify "
                          f"--vertices N)")
    try:
        samples = refine(model, tokenizer, prompt, n, settings, category, n_categories,
                         pin=pin, device=device, progress=progress)
    except ValueError as exc:
        raise RefineError(f"{coarse_path}: {exc}") from None
    center, scale = np.asarray(report.center), report.scale
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    user_coarse = to_frame(prompt.psc, center, scale).lod()
    save(out / "coarse.obj", user_coarse)
    frame = normalize_unit_cube(user_coarse.vertices)[1:]
    placed = coarse.vertices / scale + center  # the input's vertices (snapped, if it was)
    summary, images = [], [_render(user_coarse, frame)] if pictures else []
    for i, s in enumerate(samples):
        stem = out / f"refined_{i:03d}"
        psc = to_frame(s.psc, center, scale)
        psc.meta["refine"] = {"coarse": str(coarse_path), **(meta or {}),
                              "prompt_vertices": m, "pinned": pin, "seed": settings.seed,
                              "stop": s.stop}
        psc.save(f"{stem}.psc.jsonl")
        refined = psc.lod()
        save(f"{stem}.obj", refined)
        write_viewer(psc, f"{stem}.html", title=f"refined {i} of {Path(coarse_path).name}",
                     initial_vertices=m)
        moved = np.abs(refined.vertices[prompt.psc_ids] - placed)
        summary.append({"sample": i, "stop": s.stop, "tokens": len(s.ids),
                        "vertices": refined.n_vertices, "triangles": refined.n_triangles,
                        "viewer": f"{stem.name}.html",
                        "input_vertex_max_shift": float(moved.max() if moved.size else 0.0)})
        if pictures:
            images.append(_render(refined, frame))
    if pictures:
        from armesh.eval.render import contact_sheet, save_png

        save_png(out / "before_after.png", contact_sheet(
            images, columns=min(5, len(images)),
            labels=[f"input: {m} v"] + [f"{d['sample']}: {d['vertices']} v" for d in summary]))
    result = {"coarse": str(coarse_path), "prompt_vertices": m,
              "prompt_tokens": len(prompt.ids), "snapped_to": quantize,
              "input_snap_max_shift": snap_shift, "samples": summary}
    with atomic_write(out / "refine.json", "w") as f:
        json.dump(result, f, indent=1)
    return result


def _render(sc, frame):
    from armesh.eval.render import render

    return render(sc, size=192, frame=frame)  # one frame: before and after line up
