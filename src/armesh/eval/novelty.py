"""Novelty: is a sample a new shape, or a copy of a training shape?

Each sample's Chamfer distance to its nearest training shape is compared with the same
distance for held-out shapes of the data's own distribution: a sample nearer to the
training set than the held-out median is "near the data" (as plausible as real new
shapes are), one nearer than the held-out 10th percentile is a "copy" (a model that
memorizes gives about 100% copies, one that generalizes about 10%)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armesh.eval.metrics import chamfer_matrix
from armesh.geometry.io import atomic_write

DISTANCE_FLOOR = 1e-6  # Chamfer (squared) below this is a copy up to fp16 rounding
NEAR_PERCENTILE = 50
COPY_PERCENTILE = 10


@dataclass
class Novelty:
    sample_distance: np.ndarray  # per sample: Chamfer to its nearest training shape
    sample_nearest: np.ndarray  # per sample: index of that training shape
    heldout_distance: np.ndarray  # per held-out shape: Chamfer to its nearest training shape
    near_threshold: float  # the held-out median
    copy_threshold: float  # the held-out 10th percentile

    @property
    def near_pct(self) -> float:
        return float((self.sample_distance < self.near_threshold).mean() * 100)

    @property
    def copies_pct(self) -> float:
        return float((self.sample_distance < self.copy_threshold).mean() * 100)

    def summary(self) -> dict:
        return {"near_pct": self.near_pct, "copies_pct": self.copies_pct,
                "near_threshold_x1e3": self.near_threshold * 1e3,
                "copy_threshold_x1e3": self.copy_threshold * 1e3,
                "sample_median_x1e3": float(np.median(self.sample_distance) * 1e3),
                "n_samples": len(self.sample_distance),
                "n_heldout": len(self.heldout_distance)}


def clouds_digest(*cloud_sets) -> str:
    """A hex key for lists of point clouds: it changes with any coordinate, size or order."""
    digest = hashlib.sha256(b"armesh-nearest-v1")
    for clouds in cloud_sets:
        digest.update(f"set {len(clouds)}".encode())
        for cloud in clouds:
            cloud = np.ascontiguousarray(np.asarray(cloud))
            digest.update(f"{cloud.dtype.str}{cloud.shape}".encode())
            digest.update(cloud.tobytes())
    return digest.hexdigest()[:32]


def nearest_distances(clouds, train_clouds, cache_dir=None) -> np.ndarray:
    """Per cloud, the Chamfer distance to its nearest training cloud. With `cache_dir` the
    result is kept there under a key of both cloud sets' contents: the held-out baseline
    is the same for every set of samples evaluated against one training set, and it is
    most of the work where the references outnumber the samples (a val study)."""
    key = None if cache_dir is None else clouds_digest(clouds, train_clouds)
    path = None if key is None else Path(cache_dir) / f"nearest-{key}.npy"
    if path is not None and path.exists():
        try:
            cached = np.load(path)
            if cached.shape == (len(clouds),):
                return cached
        except (OSError, ValueError):
            pass  # a damaged cache file is recomputed and replaced
    distances = chamfer_matrix(clouds, train_clouds).numpy().min(axis=1)
    if path is not None:
        with atomic_write(path, "wb") as handle:
            np.save(handle, distances)
    return distances


def novelty_of(sample_distance, sample_nearest, heldout_distance) -> Novelty:
    """A `Novelty` from the distances, with the thresholds the held-out ones set."""
    return Novelty(sample_distance, sample_nearest, heldout_distance,
                   float(np.percentile(heldout_distance, NEAR_PERCENTILE)),
                   float(np.percentile(heldout_distance, COPY_PERCENTILE)))


def novelty(sample_clouds, heldout_clouds, train_clouds, *, cache_dir=None) -> Novelty:
    """Distances to the nearest training cloud, for samples and held-out shapes (the
    held-out ones kept in `cache_dir`, if given: see `nearest_distances`)."""
    d_s = chamfer_matrix(sample_clouds, train_clouds).numpy()
    d_h = nearest_distances(heldout_clouds, train_clouds, cache_dir)
    return novelty_of(d_s.min(axis=1), d_s.argmin(axis=1), d_h)


def union_novelty(parts) -> Novelty:
    """The novelty against the union of disjoint training sets, from each set's own:
    `parts` pairs a set's `Novelty` with the union indices of its shapes. The union's
    nearest shape is the nearest of the sets' nearest ones (ties: the lower union index,
    as one pass over the union would pick), so no distance is measured twice."""
    distance = np.stack([nov.sample_distance for nov, _ in parts])  # (parts, samples)
    nearest = np.stack([np.asarray(index)[nov.sample_nearest] for nov, index in parts])
    best = np.lexsort((nearest, distance), axis=0)[0]  # (samples,) the winning part
    columns = np.arange(distance.shape[1])
    heldout = np.min([nov.heldout_distance for nov, _ in parts], axis=0)
    return novelty_of(distance[best, columns], nearest[best, columns], heldout)


def histogram_image(nov: Novelty, width: int = 640, height: int = 320, bins: int = 30):
    """(H, W, 3) uint8: histograms of log10 distance to the nearest training shape,
    samples (blue) over held-out shapes (grey), the two thresholds as lines."""
    from PIL import Image, ImageDraw, ImageFont

    # exact copies have distance 0: they go into the first bin, at DISTANCE_FLOOR
    logs_s = np.log10(np.maximum(nov.sample_distance, DISTANCE_FLOOR))
    logs_h = np.log10(np.maximum(nov.heldout_distance, DISTANCE_FLOOR))
    lo, hi = min(logs_s.min(), logs_h.min()), max(logs_s.max(), logs_h.max())
    edges = np.linspace(lo, hi + 1e-9, bins + 1)
    share_s = np.histogram(logs_s, edges)[0] / len(logs_s)
    share_h = np.histogram(logs_h, edges)[0] / len(logs_h)
    left, right, top, bottom = 50, 10, 30, 40
    plot_w, plot_h = width - left - right, height - top - bottom
    top_share = max(share_s.max(), share_h.max(), 1e-9)
    image = Image.new("RGB", (width, height), "white")
    draw = ImageDraw.Draw(image)
    font = ImageFont.load_default()

    def x_of(value):
        return left + (value - edges[0]) / (edges[-1] - edges[0]) * plot_w

    bar = plot_w / bins
    for share, colour, inset in ((share_h, (170, 170, 170), 0), (share_s, (40, 90, 200), bar / 4)):
        for i, s in enumerate(share):
            if s > 0:
                x0 = left + i * bar + inset
                draw.rectangle([x0, top + plot_h * (1 - s / top_share), x0 + bar - 2 * inset - 1,
                                top + plot_h], fill=colour)
    for row, (value, name) in enumerate(((nov.copy_threshold, "copy below (p10)"),
                                         (nov.near_threshold, "near below (p50)"))):
        x = x_of(np.log10(max(value, DISTANCE_FLOOR)))
        draw.line([x, top, x, top + plot_h], fill=(200, 40, 40), width=2)
        draw.text((x + 3, top + 2 + 14 * row), name, fill=(200, 40, 40), font=font)
    draw.line([left, top + plot_h, left + plot_w, top + plot_h], fill="black")
    for value in np.linspace(edges[0], edges[-1], 5):
        draw.text((x_of(value) - 14, top + plot_h + 4), f"{10 ** value:.1e}", fill="black",
                  font=font)
    draw.text((left, height - 16), "Chamfer distance to the nearest training shape (log)",
              fill="black", font=font)
    draw.text((left, 8), f"samples (blue): {nov.near_pct:.0f}% near, {nov.copies_pct:.0f}% "
              f"copies; held-out shapes (grey)", fill="black", font=font)
    return np.asarray(image)


def sample_category(psc) -> str | None:
    """The category `armesh generate` recorded in a sample's PSC header."""
    return (psc.meta.get("sampling") or {}).get("category")


def _below(distances, threshold) -> float | None:
    return float((distances < threshold).mean() * 100) if len(distances) else None


def share_rows(nov: Novelty, categories, heldout_categories=None) -> list[dict]:
    """Near / copies shares pooled and per sample category (thresholds always pooled).
    With `heldout_categories`, each row also has the same shares for the held-out shapes
    of its group (None where it has none): what a model drawing exactly the data's
    distribution would score there. Pooled, they are about 50% and 10% by construction;
    per category they can be far from it, because one pooled threshold serves
    categories whose new shapes lie at different distances from the training set."""
    categories = np.asarray([c or "-" for c in categories], dtype=object)
    groups = [("all", np.ones(len(categories), bool))]
    if len(set(categories)) > 1:
        groups += [(c, categories == c) for c in sorted(set(categories))]
    held = None if heldout_categories is None else np.asarray(
        [c or "-" for c in heldout_categories], dtype=object)
    d, h = nov.sample_distance, nov.heldout_distance
    rows = []
    for name, keep in groups:
        row = {"group": name, "n": int(keep.sum()),
               "near_pct": _below(d[keep], nov.near_threshold),
               "copies_pct": _below(d[keep], nov.copy_threshold),
               "median_x1e3": float(np.median(d[keep]) * 1e3)}
        if held is not None:
            mine = h if name == "all" else h[held == name]
            row.update(heldout_near_pct=_below(mine, nov.near_threshold),
                       heldout_copies_pct=_below(mine, nov.copy_threshold))
        rows.append(row)
    return rows


def _pct(value) -> str:
    return "-" if value is None else f"{value:.1f}"


def novelty_section(pscs, references, train_spec, out, *, points: int = 2048,
                    cache_dir=None):
    """Markdown lines and JSON of the samples' novelty against the training shapes of
    `train_spec` (a shape set, see `armesh.eval.shapesets`), with the references as the
    held-out baseline (kept in `cache_dir`, if given); writes `novelty.png` and
    `nearest_training.png` into `out`."""
    from armesh.eval.metrics import sample_point_clouds
    from armesh.eval.render import save_png
    from armesh.data.preprocess import ORIGINAL_SUFFIX
    from armesh.eval.shapesets import is_cache, load_shapes

    # points drawn by content: an exact copy of a training shape lies at distance 0
    def clouds_of(complexes):
        return sample_point_clouds(complexes, n=points, by_content=True)

    sample_clouds = clouds_of([p.lod() for p in pscs])
    heldout_clouds = clouds_of([r.complex for r in references])
    everything = load_shapes(train_spec, "train")  # a cache's augmented copies too
    train_clouds = clouds_of([s.complex for s in everything])
    copies_named = is_cache(train_spec)  # a cache names its augmented copies; a folder has none
    original = np.array([not copies_named or s.name.endswith(ORIGINAL_SUFFIX)
                         for s in everything])
    parts = []  # the originals, then the copies: each distance is measured once
    for index in (np.flatnonzero(original), np.flatnonzero(~original)):
        if len(index):
            parts.append((novelty(sample_clouds, heldout_clouds, train_clouds[index],
                                  cache_dir=cache_dir), index))
    originals = [everything[i] for i in parts[0][1]]
    sets = {"training shapes": (originals, parts[0][0])}
    if len(parts) > 1:  # a copy of a copy is a copy
        sets["every training sequence"] = (everything, union_novelty(parts))
    categories = [sample_category(p) for p in pscs]
    lines = ["## Novelty (full samples, Chamfer to the nearest training shape)", "",
             f"Held-out baseline: the {len(references)} references. A sample is near the data "
             "below the held-out median distance to the training set, a copy below its 10th "
             "percentile (thresholds pooled over all categories). Held-out near / copies: "
             "the same shares for the held-out shapes of the row's category, what a model "
             "that draws exactly the data's distribution would score in that row.", "",
             "| against | samples | near % | copies % | median x1e3 | held-out near % "
             "| held-out copies % | held-out median x1e3 | held-out p10 x1e3 |",
             "|---|---|---|---|---|---|---|---|---|"]
    heldout_categories = [r.category for r in references]
    result = {}
    for name, (shapes, nov) in sets.items():
        rows = share_rows(nov, categories, heldout_categories)
        for row in rows:
            lines.append(f"| {name} ({len(shapes)}), {row['group']} | {row['n']} | "
                         f"{row['near_pct']:.1f} | {row['copies_pct']:.1f} | "
                         f"{row['median_x1e3']:.2f} | {_pct(row['heldout_near_pct'])} | "
                         f"{_pct(row['heldout_copies_pct'])} | "
                         f"{nov.near_threshold * 1e3:.2f} | {nov.copy_threshold * 1e3:.2f} |")
        result[name] = {**nov.summary(), "rows": rows, "per_sample": [
            {"distance": float(d), "nearest": shapes[j].name}
            for d, j in zip(nov.sample_distance, nov.sample_nearest)]}
    shapes, nov = sets["training shapes"]
    save_png(Path(out) / "novelty.png", histogram_image(nov))
    save_png(Path(out) / "nearest_training.png", pairs_image(pscs, shapes, nov, categories))
    lines += ["", "![novelty](novelty.png)", "",
              "Each sample beside its nearest training shape: "
              "[nearest_training.png](nearest_training.png)"]
    return lines, result


def pairs_image(pscs, shapes, nov: Novelty, categories, size: int = 128, pairs_per_row: int = 4):
    """A sheet of (sample, nearest training shape) pairs, labelled with the distance."""
    from armesh.eval.render import contact_sheet, render

    images, labels = [], []
    for i, (psc, j, d) in enumerate(zip(pscs, nov.sample_nearest, nov.sample_distance)):
        images += [render(psc.lod(), size=size), render(shapes[j].complex, size=size)]
        labels += [f"{i} {categories[i] or ''} {d * 1e3:.2f}", f"nearest: {shapes[j].name}"]
    return contact_sheet(images, columns=2 * pairs_per_row, labels=labels)
