"""Where training shapes come from: the procedural set, MeshGPT's ShapeNet pickle, a folder.

Each source yields `Shape(name, category, complex)` records with complexes normalized to
the unit cube. A missing or empty data path stops with one message that names the config
key to set.
"""

from __future__ import annotations

import pickle
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armesh.errors import InputError, type_problem
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import (MESH_SUFFIXES, MeshError, check_arrays, clean, load,
                                normalize_unit_cube)

__all__ = ["Shape", "DataError", "procedural", "shapenet_meshgpt", "mesh_folder",
           "simplify_to_triangles", "first_per_category", "SHAPENET_SYNSETS"]

NAMED_SKIPS = 5  # unreadable files a mesh folder's warning names, with their reasons

# ShapeNetCore synset ids of the paper's fine-tuning categories (and a few common others)
SHAPENET_SYNSETS = {
    "03001627": "chair", "04379243": "table", "02828884": "bench", "03636649": "lamp",
    "02871439": "bookshelf", "02933112": "cabinet", "04256520": "sofa", "02818832": "bed",
}


class DataError(InputError):
    """A data source that cannot be read; the message names the config key to fix."""


@dataclass
class Shape:
    name: str
    category: str
    complex: SimplicialComplex


def first_per_category(items, n: int, category_of=lambda item: item.category) -> dict:
    """Category -> its first `n` items, in order; categories in order of first appearance."""
    groups: dict = {}
    for item in items:
        group = groups.setdefault(category_of(item), [])
        if len(group) < n:
            group.append(item)
    return groups


def _normalized(sc: SimplicialComplex) -> SimplicialComplex:
    return SimplicialComplex(normalize_unit_cube(sc.vertices)[0], sc.edges, sc.triangles)


def _counts(n_per_category, wanted) -> dict:
    """Category -> how many shapes: one count (>= 1) for all, or one per category (a
    mapping that names every wanted category, e.g. {chair: 1000, table: 1000, bench: 1000,
    lamp: 2000}, to give the category a model learns worst more of the data; 0 leaves a
    category out)."""
    if not hasattr(n_per_category, "keys"):
        problem = type_problem("data.source.n_per_category", n_per_category, int)
        if problem:
            raise DataError(f"{problem} (or a mapping category -> integer)")
        if int(n_per_category) < 1:
            raise DataError(f"data.source.n_per_category={n_per_category}; expected >= 1 "
                            "shape per category")
        return {category: int(n_per_category) for category in wanted}
    missing = [c for c in wanted if c not in n_per_category.keys()]
    extra = [c for c in n_per_category.keys() if c not in wanted]
    problems = [f"{label} {', '.join(map(str, names))}"
                for label, names in (("missing", missing), ("not wanted", extra)) if names]
    if problems:
        raise DataError("data.source.n_per_category: a mapping must give a count for each of "
                        f"{', '.join(wanted)}; {'; '.join(problems)}")
    for category in wanted:
        problem = type_problem(f"data.source.n_per_category.{category}",
                               n_per_category[category], int)
        if problem:
            raise DataError(problem)
    counts = {category: int(n_per_category[category]) for category in wanted}
    if min(counts.values()) < 0 or not sum(counts.values()):
        raise DataError(f"data.source.n_per_category: {counts}; expected >= 0 shapes per "
                        "category (0 leaves one out) and some in all")
    return counts


def procedural(n_per_category=100, seed: int = 0, categories=None):
    """The embedded default: procedural furniture (chair, table, bench, lamp).
    `n_per_category`: shapes per category, seeds seed, seed + 1, ...; one count for all
    or a mapping category -> count."""
    from armesh.data import procedural as gen

    wanted = tuple(categories or gen.CATEGORIES)
    for category in wanted:
        if category not in gen.CATEGORIES:
            raise DataError(f"data.categories: unknown procedural category {category!r} "
                            f"(known: {', '.join(gen.CATEGORIES)})")
    for category, n in _counts(n_per_category, wanted).items():
        for k in range(n):
            yield Shape(f"{category}_{seed + k:05d}", category, gen.generate(category, seed + k))


def _require_path(path, key: str) -> Path:
    if path is None or str(path) in ("", "???"):
        raise DataError(f"{key} is not set: give the path to the data (e.g. {key}=/data/...)")
    path = Path(path).expanduser()
    if not path.exists():
        raise DataError(f"{key}={path}: no such file or folder")
    return path


def shapenet_meshgpt(path, split: str = "train", categories=None, key="data.source.path"):
    """MeshGPT's preprocessed ShapeNet: a pickle of a dict (or a list of dicts) holding
    the lists 'names', 'vertices' and 'faces' (a dict per split, or one file per split).
    The category comes from the ShapeNet synset id at the start of each name."""
    path = _require_path(path, key)
    if path.is_dir():
        candidates = sorted(path.glob(f"*{split}*.pkl")) or sorted(path.glob("*.pkl"))
        if not candidates:
            raise DataError(f"{key}={path}: no .pkl file in the folder")
        path = candidates[0]
    try:
        with open(path, "rb") as f:
            data = pickle.load(f)
    except (pickle.UnpicklingError, EOFError, OSError, AttributeError) as exc:
        raise DataError(f"{key}={path}: not a readable pickle ({exc})") from None
    if isinstance(data, dict) and split in data:
        data = data[split]
    names, vertices, faces = _meshgpt_columns(data, path, key)
    wanted = set(categories) if categories else None
    count = 0
    for name, v, f in zip(names, vertices, faces):
        category = SHAPENET_SYNSETS.get(str(name)[:8], str(name).split("_")[0])
        if wanted is not None and category not in wanted:
            continue
        f = np.asarray(f, dtype=np.int64)
        triangles = np.concatenate([f[:, [0, k, k + 1]] for k in range(1, f.shape[1] - 1)]) \
            if f.ndim == 2 and f.shape[1] >= 3 else np.zeros((0, 3), np.int64)
        where = f"{key}={path}: shape {name}"
        try:  # NaN would first fail in a preprocessing worker, a negative index wrap
            v, edges, triangles = check_arrays(v, None, triangles, where)  # float64 (N, 3)
            sc = clean(v, edges, triangles)
        except MeshError as exc:
            raise DataError(str(exc)) from None
        except (ValueError, IndexError) as exc:
            raise DataError(f"{where}: {exc}") from None
        count += 1
        yield Shape(str(name), category, _normalized(sc))
    if count == 0:
        raise DataError(f"{key}={path}: no shapes of split {split!r}"
                        + (f" in categories {sorted(wanted)}" if wanted else ""))


def _meshgpt_columns(data, path, key):
    if isinstance(data, dict):
        cols = {k.rstrip("s"): v for k, v in data.items()}
        try:
            return cols["name"], cols["vertice"], cols["face"]
        except KeyError:
            raise DataError(f"{key}={path}: expected keys names/vertices/faces, got "
                            f"{sorted(data)[:8]}") from None
    if isinstance(data, list) and data and isinstance(data[0], dict):
        return ([d.get("name", str(i)) for i, d in enumerate(data)],
                [d["vertices"] for d in data], [d["faces"] for d in data])
    raise DataError(f"{key}={path}: unrecognized pickle layout ({type(data).__name__})")


def mesh_folder(path, max_faces: int = 800, simplify_over_budget: bool = True,
                categories=None, key="data.source.path"):
    """Any folder of OBJ/PLY/OFF/STL/GLB files; the category is the first subfolder name
    (ShapeNetCore and Thingi10K layouts), "none" for a file at the top. Meshes over
    `max_faces` triangles are simplified with GSlim to the budget, or skipped when
    `simplify_over_budget` is false. A file that cannot be read is skipped (a big
    collection has some); one warning at the end counts them and names the first
    `NAMED_SKIPS` with their reasons, another counts the meshes skipped as over budget. A
    folder with nothing in `categories`, or nothing readable, is a DataError that says
    what it holds."""
    root = _require_path(path, key)
    files = sorted(p for p in root.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise DataError(f"{key}={root}: no mesh files ({', '.join(MESH_SUFFIXES)}) found")
    category_of = {file: _folder_category(file, root) for file in files}
    wanted = set(categories) if categories else set(category_of.values())
    files = [file for file in files if category_of[file] in wanted]
    if not files:
        found = sorted(set(category_of.values()))
        raise DataError(f"{key}={root}: none of its mesh files is in the wanted categories "
                        f"{sorted(wanted)} (data.categories); its categories, from the first "
                        f"subfolder: {found}, e.g. data.categories=[{','.join(found)}]")
    unreadable, over_budget = [], 0
    for file in files:
        rel = file.relative_to(root)
        try:
            sc, _ = load(file)
        except MeshError as exc:
            unreadable.append(str(exc))
            continue
        if sc.n_triangles > max_faces:
            if not simplify_over_budget:
                over_budget += 1
                continue
            sc = simplify_to_triangles(sc, max_faces)
        yield Shape(str(rel.with_suffix("")), category_of[file], sc)
    if len(unreadable) == len(files):
        raise DataError(f"{key}={root}: none of its {len(files)} mesh files could be read "
                        f"(first: {unreadable[0]})")
    if unreadable:
        more = len(unreadable) - NAMED_SKIPS
        warnings.warn(f"{key}={root}: skipped {len(unreadable)} of {len(files)} mesh files "
                      f"that could not be read: {'; '.join(unreadable[:NAMED_SKIPS])}"
                      + (f"; and {more} more" if more > 0 else ""), stacklevel=2)
    if over_budget:
        warnings.warn(f"{key}={root}: skipped {over_budget} of {len(files)} meshes over "
                      f"{max_faces} triangles (simplify_over_budget is false)", stacklevel=2)


def _folder_category(file: Path, root: Path) -> str:
    rel = file.relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else "none"


def simplify_to_triangles(sc: SimplicialComplex, max_faces: int) -> SimplicialComplex:
    """The finest GSlim level of detail with at most `max_faces` triangles (one GSlim run,
    one replay: the triangle count of every level is read off the PSC)."""
    from armesh.geometry.gslim import encode

    psc = encode(sc)
    _, n_triangles = psc.level_sizes()
    best = int(np.flatnonzero(n_triangles <= max_faces).max(initial=0)) + 1
    return _normalized(psc.lod(n_vertices=best))
