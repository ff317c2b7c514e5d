"""Sets of shapes to compare samples with, named by one string (`armesh evaluate
--reference` / `--train`):

- a folder of meshes or PSC files (category: the first subfolder, if any);
- a token cache (a folder with `meta.json`): its val split as references, its train
  split as training shapes (unaugmented copies, or every sequence);
- `procedural:SEED:N`: N procedural shapes per category, seeds SEED .. SEED + N - 1,
  generated on the fly (held-out shapes need no files: pick seeds above the training
  set's, e.g. `procedural:100000:16`).
"""

from __future__ import annotations

from pathlib import Path

from armesh.data.sources import Shape, first_per_category
from armesh.errors import InputError
from armesh.geometry.io import MESH_SUFFIXES, load
from armesh.geometry.psc import PSC, is_psc_path, psc_stem

PROCEDURAL = "procedural:"


class ShapeSetError(InputError):
    """A shape set that names nothing readable."""


def is_cache(path) -> bool:
    return (Path(path) / "meta.json").exists()


def load_shapes(spec, split: str = "val", originals: bool = False,
                n_per_category: int | None = None) -> list[Shape]:
    """The shapes `spec` names; `split` and `originals` apply to token caches. With
    `n_per_category`, the first N shapes of each category (see `per_category`), and
    only those are decoded, read or generated."""
    spec = str(spec)
    if n_per_category is not None:  # before anything is loaded
        _check_count(n_per_category, spec)
    shapes = _loaded(spec, split, originals, n_per_category)
    return shapes if n_per_category is None else per_category(shapes, n_per_category, spec)


def _loaded(spec: str, split: str, originals: bool, n: int | None) -> list[Shape]:
    if spec.startswith(PROCEDURAL):
        return _procedural(spec, n)
    path = Path(spec)
    if not path.exists():
        raise ShapeSetError(f"{path}: no such file or folder")
    if is_cache(path):
        from armesh.data.datamodule import decoded_records

        shapes = decoded_records(path, split, originals=originals, per_category=n)
        if not shapes:
            raise ShapeSetError(f"{path}: the cache's {split} split is empty")
        return shapes
    files = sorted(p for p in path.rglob("*") if p.suffix.lower() in MESH_SUFFIXES
                   or is_psc_path(p)) if path.is_dir() else [path]
    if not files:
        raise ShapeSetError(f"{path}: no meshes or PSC files")
    categories = {f: _category(f, path) for f in files}
    if n is not None:
        files = [f for group in first_per_category(files, n, categories.get).values()
                 for f in group]
    return [Shape(psc_stem(f) if is_psc_path(f) else f.stem, categories[f],
                  PSC.load(f).lod() if is_psc_path(f) else load(f)[0]) for f in files]


def per_category(shapes: list[Shape], n: int, origin: str = "the shape set") -> list[Shape]:
    """The first `n` shapes of each category, in order: a set balanced like
    `procedural:SEED:N`, so that `n` samples per category can be told from it by 1-NNA.
    A category with fewer than `n` shapes is an error naming it."""
    _check_count(n, origin)
    kept = first_per_category(shapes, n)
    short = {c: len(group) for c, group in kept.items() if len(group) < n}
    if short:
        raise ShapeSetError(f"{origin}: fewer than {n} shapes in categories "
                            + ", ".join(f"{c} ({k})" for c, k in sorted(short.items(), key=str)))
    return [shape for group in kept.values() for shape in group]


def _check_count(n: int, origin: str) -> None:
    if n < 1:
        raise ShapeSetError(f"{origin}: {n} shapes per category: expected at least 1")


def _category(file: Path, root: Path) -> str | None:
    parts = file.relative_to(root).parts if file != root else ()
    return parts[0] if len(parts) > 1 else None


def _procedural(spec: str, limit: int | None = None) -> list[Shape]:
    from armesh.data.sources import procedural

    try:
        seed, n = (int(x) for x in spec[len(PROCEDURAL):].split(":"))
        if seed < 0 or n < 1:
            raise ValueError
    except ValueError:
        raise ShapeSetError(f"{spec!r}: expected procedural:SEED:N with SEED >= 0 and N >= 1 "
                            "(N shapes per category)") from None
    return list(procedural(n_per_category=n if limit is None else min(n, limit), seed=seed))
