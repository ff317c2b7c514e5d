"""The evaluation report of `armesh evaluate`: samples at several ratios against
reference shapes (COV / MMD / 1-NNA on Chamfer, FID / KID on renders) and, given the
training shapes, novelty (near the data / copies, `armesh.eval.novelty`), as Markdown
and JSON beside links to each sample's level-of-detail viewer."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from armesh.errors import InputError
from armesh.eval.shapesets import load_shapes
from armesh.geometry.io import atomic_write
from armesh.eval.samplefiles import FaceSample, load_sample, sample_paths, sample_stem, tokens_at


class ReportError(InputError):
    """Missing or empty sample inputs."""


def sample_files(folder) -> list[Path]:
    if not Path(folder).exists():
        raise ReportError(f"{folder}: no such folder of samples")
    if not Path(folder).is_dir():
        raise ReportError(f"{folder}: not a folder (give the folder armesh generate wrote)")
    files = sample_paths(folder)
    if not files:
        raise ReportError(f"{folder}: no .psc.jsonl or .ids.json samples "
                          "(run armesh generate first)")
    return files


def evaluate(pscs, references, ratios, *, points: int = 2048, fid: bool = True):
    """One row per ratio: COV / MMD / 1-NNA, mean |V| / |F| / raw tokens, FID / KID when
    the Inception network loads; and a note saying which image metrics ran."""
    from armesh.eval.metrics import InceptionFeatures, fid_kid, mmd_cov_1nna, sample_point_clouds
    from armesh.eval.render import render

    ref_clouds = sample_point_clouds(references, n=points, seed=1)
    features = InceptionFeatures() if fid else None
    ref_images = None
    if features is not None and features.available():
        ref_images = np.concatenate([render(r, size=128, views="fid") for r in references])
    rows = []
    for r in ratios:
        lods = [p.lod(ratio=r) for p in pscs]
        row = {"ratio": r, **mmd_cov_1nna(sample_point_clouds(lods, n=points), ref_clouds),
               "vertices": float(np.mean([c.n_vertices for c in lods])),
               "triangles": float(np.mean([c.n_triangles for c in lods])),
               "raw_tokens": float(np.mean([tokens_at(p, r) for p in pscs]))}
        if ref_images is not None:
            images = np.concatenate([render(c, size=128, views="fid") for c in lods])
            row.update(fid_kid(images, ref_images, features,
                               kid_subset_size=min(len(images), len(ref_images), 1000)))
        rows.append(row)
    if ref_images is None:
        note = "FID/KID skipped: " + (features.reason if features is not None else "--no-fid")
    else:
        note = "FID/KID on 4 fixed views at 128 px (see armesh.eval.render)"
    return rows, note


def table_lines(rows, note: str, n_samples: int, n_references: int) -> list[str]:
    lines = [f"# Evaluation of {n_samples} samples against {n_references} references", "",
             note, "", "| % steps | COV % | MMD x1e3 | 1-NNA % | FID | KID x1e3 | |V| | |F| | "
             "raw tokens |", "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        fid = f"{row['fid']:.1f}" if "fid" in row else "-"
        kid = f"{row['kid_mean'] * 1e3:.2f}" if "kid_mean" in row else "-"
        lines.append(f"| {row['ratio'] * 100:g} | {row['cov_cd_pct']:.1f} | "
                     f"{row['mmd_cd_x1e3']:.2f} | {row['1nna_cd_pct']:.1f} | {fid} | {kid} | "
                     f"{row['vertices']:.0f} | {row['triangles']:.0f} | {row['raw_tokens']:.0f} |")
    return lines


def viewer_for(psc_file: Path, psc, out: Path) -> Path:
    """The sample's viewer page beside it (from generate), else one written to `out`;
    for a face-order sample (no levels to view) its full OBJ."""
    from armesh.eval.viewer import write_viewer

    if isinstance(psc, FaceSample):
        return psc_file.with_name(sample_stem(psc_file) + "_r100.obj")
    name = sample_stem(psc_file) + ".html"
    if (psc_file.parent / name).exists():
        return psc_file.parent / name
    out.mkdir(parents=True, exist_ok=True)
    write_viewer(psc, out / name, title=sample_stem(psc_file))
    return out / name


def _relative(path: Path, start: Path) -> str:
    return Path(os.path.relpath(path.resolve(), start.resolve())).as_posix()


def write_report(samples_dir, reference, out=None, *, ratios=(0.1, 0.2, 0.5, 1.0),
                 points: int = 2048, fid: bool = True, train=None,
                 novelty_cache=None, reference_per_category: int | None = None) -> list[str]:
    """Evaluate the samples in `samples_dir` against the shape set `reference` (val split
    of a cache; with `reference_per_category`, its first N unaugmented shapes of each
    category) and, with `train`, their novelty (its held-out baseline kept in
    `novelty_cache`, if given); writes `evaluation.md` /
    `evaluation.json` (and `novelty.png`, `nearest_training.png`) into `out` (default:
    `samples_dir`) and returns the Markdown lines."""
    files = sample_files(samples_dir)
    pscs = [load_sample(f) for f in files]
    # with a count per category: unaugmented shapes only, as a held-out set is
    references = load_shapes(reference, "val", originals=reference_per_category is not None,
                             n_per_category=reference_per_category)
    rows, note = evaluate(pscs, [r.complex for r in references], ratios, points=points, fid=fid)
    lines = table_lines(rows, note, len(pscs), len(references))
    out = Path(out or samples_dir)
    result = {"rows": rows, "note": note}
    if train is not None:
        from armesh.eval.novelty import novelty_section

        section, result["novelty"] = novelty_section(pscs, references, train, out,
                                                     points=points, cache_dir=novelty_cache)
        lines += [""] + section
    viewers = [_relative(viewer_for(f, psc, out), out) for f, psc in zip(files, pscs)]
    lines += ["", "Samples (level-of-detail viewers): "
              + ", ".join(f"[{sample_stem(f)}]({v})" for f, v in zip(files, viewers))]
    with atomic_write(out / "evaluation.md", "w") as f:
        f.write("\n".join(lines) + "\n")
    with atomic_write(out / "evaluation.json", "w") as f:
        json.dump({**result, "viewers": viewers}, f, indent=1, default=float)
    return lines
