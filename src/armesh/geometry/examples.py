"""Built-in example shapes, made here so the project runs with no data at all."""

from __future__ import annotations

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.primitives import box, union_of_parts


def chair(seat_height=0.45, seat_width=0.5, seat_depth=0.5, back_height=0.5,
          leg=0.05, seat_thickness=0.06) -> SimplicialComplex:
    """A low-poly chair of eight boxes that touch or cross: seat, four legs, two back
    posts and a back rest. With the default sizes: 58 vertices, 96 triangles and two
    components (legs meet the seat at shared corners; the back is a separate part)."""
    w, d, h = seat_width, seat_depth, seat_height
    parts = [box([0, h - seat_thickness, 0], [w, h, d])]
    for x in (0, w - leg):
        for z in (0, d - leg):
            parts.append(box([x, 0, z], [x + leg, h - seat_thickness, z + leg]))
    for x in (0, w - leg):
        parts.append(box([x, h, d - leg], [x + leg, h + back_height, d]))
    parts.append(box([0, h + back_height * 0.55, d - leg * 0.8],
                     [w, h + back_height, d - leg * 0.2]))
    return union_of_parts(parts)


DEMO_RATIOS = (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)


def write_chair_demo(out, settings=None, progress: bool = False):
    """Encode `chair()` into `out/chair.psc.jsonl`, save it and its LOD series
    (`chair_lod_000.obj` ... `chair_lod_100.obj`); yields one summary line per level."""
    from pathlib import Path

    from armesh.geometry.gslim import encode
    from armesh.geometry.io import save

    out = Path(out)
    sc = chair()
    psc = encode(sc, settings, progress=progress)
    psc.meta["source"] = {"path": "armesh.geometry.examples.chair", **sc.summary()}
    psc.save(out / "chair.psc.jsonl")
    save(out / "chair.obj", sc)
    for ratio in DEMO_RATIOS:
        lod = psc.lod(ratio=ratio)
        save(out / f"chair_lod_{int(ratio * 100):03d}.obj", lod)
        yield (f"ratio {ratio:4.2f}: {lod.n_vertices:3d} vertices, {lod.n_edges:3d} edges, "
               f"{lod.n_triangles:3d} triangles")
