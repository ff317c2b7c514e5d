"""Write generated samples: per sample a PSC, an OBJ per ratio, a viewer page and
pictures; for the batch a contact sheet, `samples.json` and an index page."""

from __future__ import annotations

import json
from pathlib import Path

from armesh.eval.viewer import write_index, write_viewer
from armesh.geometry.io import atomic_write, save

STOPS = ("eos", "vertices", "budget")
IDS_FORMAT = "armesh-sample-ids"


def write_samples(samples, out, ratios, *, category_names=(), sampling_meta: dict | None = None,
                  pictures: bool = True) -> list[dict]:
    """Write `samples` (from `armesh.generate.sampler`) into `out`; returns one summary
    row per sample (also saved as `samples.json`). `category_names` names the samples'
    category indices; the contact sheet has one row per category. Every sample gets its
    model ids (`.ids.json`) and an OBJ per ratio (splits of a PSC, tokens of a face
    sequence); a PSC sample also its `.psc.jsonl` and a viewer page."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary, images = [], []
    for i, s in enumerate(samples):
        stem = out / f"sample_{i:03d}"
        category = None if s.category is None else category_names[s.category]
        meta = {**(sampling_meta or {}), "category": category, "stop": s.stop}
        if "settings" in s.info:  # drawn by the sampler (reference shapes have none)
            meta["settings"] = s.info["settings"]
        if "candidates" in s.info:  # sample-and-rank: the kept one and its group's scores
            meta["mean_nll"] = s.info["mean_nll"]
            meta["candidates"] = s.info["candidates"]
        lod = s.psc.lod if s.psc is not None else s.lod
        if s.psc is not None:
            s.psc.meta["sampling"] = meta
            s.psc.save(f"{stem}.psc.jsonl")
            write_viewer(s.psc, f"{stem}.html", title=f"sample {i}")
            link = f"{stem.name}.html"
        else:
            link = f"{stem.name}_r100.obj"
        write_ids(s, f"{stem}.ids.json", meta)
        for r in ratios:
            save(f"{stem}_r{round(r * 100):03d}.obj", lod(ratio=r))
        full = lod(ratio=1.0)
        summary.append({"sample": i, "category": category, "stop": s.stop, "tokens": len(s.ids),
                        "vertices": full.n_vertices, "triangles": full.n_triangles,
                        "viewer": link})
        if pictures:
            images.append(_write_pictures(lod, stem, ratios))
    if images:
        write_contact_sheet(out, images, summary)
    with atomic_write(out / "samples.json", "w") as f:
        json.dump(summary, f, indent=1)
    write_index(out / "index.html", [(f"sample {d['sample']}: {d['vertices']} vertices",
                                      d["viewer"]) for d in summary], "armesh samples")
    return summary


def write_pictures(out, ratios=None) -> Path:
    """Draw the pictures and the contact sheet of a folder written with `pictures=False`
    (on a GPU host with no renderer, say), from its `samples.json` and each sample's PSC
    (or its OBJ per ratio); `ratios` default to those the folder has OBJs for. Returns
    the contact sheet's path."""
    from armesh.geometry.complex import SimplicialComplex
    from armesh.geometry.io import read_arrays
    from armesh.geometry.psc import PSC

    out = Path(out)
    summary = json.loads((out / "samples.json").read_text())
    if ratios is None and summary:
        first = f"sample_{summary[0]['sample']:03d}_r"
        ratios = sorted(int(p.stem[len(first):]) / 100 for p in out.glob(f"{first}*.obj"))
    images = []
    for row in summary:
        stem = out / f"sample_{row['sample']:03d}"
        if Path(f"{stem}.psc.jsonl").exists():
            lod = PSC.load(f"{stem}.psc.jsonl").lod
        else:
            def lod(ratio, stem=stem):  # as written: no cleaning, no normalization
                arrays = read_arrays(f"{stem}_r{round(ratio * 100):03d}.obj")
                return SimplicialComplex.from_simplices(*arrays)  # OBJ keeps no face edges
        images.append(_write_pictures(lod, stem, ratios))
    return write_contact_sheet(out, images, summary)


def write_contact_sheet(out: Path, images, summary) -> Path:
    from armesh.eval.render import contact_sheet, save_png

    path = Path(out) / "contact_sheet.png"
    save_png(path, contact_sheet(images, columns=sheet_columns(summary),
                                 labels=[sheet_label(d) for d in summary]))
    return path


def write_ids(sample, path, meta: dict) -> None:
    """A sample's model ids (what token prefixes are cut from). A face-order sample's
    file also holds its tokenizer, so that it decodes without the checkpoint; a PSC
    sample's names its BPE by hash (the checkpoint holds it)."""
    tokenizer = getattr(sample, "tokenizer", None)
    record = {"format": IDS_FORMAT, "sampling": meta, "ids": [int(t) for t in sample.ids]}
    if sample.psc is None:
        record.update(tokenizer=tokenizer.kind, tokenizer_json=tokenizer.to_json())
    else:
        record.update(tokenizer="psc", tokenizer_sha256=getattr(tokenizer, "sha256", None))
    with atomic_write(path, "w") as f:
        json.dump(record, f)


def _write_pictures(lod, stem: Path, ratios):
    from armesh.eval.render import lod_strip, render, save_png

    image = render(lod(ratio=1.0), size=192)
    save_png(f"{stem}.png", image)
    save_png(f"{stem}_lods.png", lod_strip([lod(ratio=r) for r in ratios], size=160))
    return image


def sheet_columns(summary, most: int = 8) -> int:
    """One row per category when the samples come in category blocks, else `most`."""
    per_category = {}
    for d in summary:
        per_category[d["category"]] = per_category.get(d["category"], 0) + 1
    return max(per_category.values()) if len(per_category) > 1 else min(most, len(summary))


def sheet_label(row: dict) -> str:
    name = f" {row['category']}" if row["category"] else ""
    return f"{row['sample']}{name}: {row['vertices']} v"


def stop_counts(summary) -> str:
    return ", ".join(f"{k} {sum(d['stop'] == k for d in summary)}" for k in STOPS)
