"""Shapes -> augmented copies -> GSlim -> PSC -> base tokens -> BPE -> token shards
(or, for the face-order baselines, shapes -> copies -> their own ids -> token shards).

The cache for one setting lives in `{root}/{key}/`, `key` a hash of everything that
changes the tokens (source, penalties, augmentation, vocabulary, context, code version),
so different VEF penalties never share a cache and a stale cache is never reused:

    meta.json              settings, counts, dropped sequences, tokenizer hash, shard hashes
    units-16/unit-00042.npz  base tokens of one work unit (16 shapes), atomic
    tokenizer.json         the BPE trained on the training split (a face tokenizer's settings)
    shards/train-00000.tar webdataset shards of BPE ids (one sample per shape copy)

Stage 1 (GSlim, the expensive part) runs in worker processes, one unit at a time, and
skips units already on disk, so an interrupted run resumes where it stopped; with
`shard=(i, n)` a machine only does the units u with u % n == i (job arrays). Stage 2
(BPE + shards) runs once all units exist.
"""

from __future__ import annotations

import hashlib
import io
import json
import tarfile
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from armesh import __version__
from armesh.geometry.grid import levels_problem
from armesh.geometry.io import atomic_write
from armesh.data.sources import DataError
from armesh.errors import field_type_problem, is_number

__all__ = ["PreprocessSettings", "preprocess", "cache_dir", "read_meta", "augment",
           "check_augment_scale", "shape_encoder", "verify_shards", "ShardError",
           "code_version", "code_files"]

UNIT_SIZE = 16  # shapes per stage-1 work unit
AUGMENT_SCALE = (0.75, 1.25)  # MeshGPT's per-axis scale range of an augmented copy


class ShardError(DataError):
    """A cache whose files do not match its metadata (corrupt or stale)."""


@dataclass
class PreprocessSettings:
    source: dict  # the source config (name and arguments), part of the cache key
    categories: list = field(default_factory=lambda: ["chair", "table", "bench", "lamp"])
    penalties: tuple = (0.0, 1.0, 1.0)
    n_augment: int = 4  # augmented copies per training shape, besides the original
    augment_scale: tuple = AUGMENT_SCALE  # per-axis scale range of an augmented copy
    quantize: int | None = None  # grid cells per axis every copy is snapped to; None: as given
    val_fraction: float = 0.05
    vocab_size: int = 16384
    max_tokens: int = 8192  # longer BPE sequences are dropped (and counted)
    conditional: bool = True  # a category token after BOS
    tokenizer: str = "psc"  # psc (GSlim + BPE), face_order or bpt (armesh.tokens.tokenizers)
    seed: int = 0
    shard_size: int = 256  # samples per tar shard

    def __post_init__(self):
        from armesh.geometry.gslim import check_penalties
        from armesh.tokens.tokenizers import check_kind

        problem = field_type_problem(self, "data.")
        if problem:
            raise DataError(problem)
        try:  # their messages start with the key's name
            check_kind(self.tokenizer)
            check_penalties(self.penalties)
        except ValueError as exc:
            raise DataError(f"data.{exc}") from None
        check_augment_scale(self.augment_scale)
        problem = None if self.quantize is None else levels_problem(self.quantize, "data.quantize")
        if problem:
            raise DataError(problem)
        if self.n_augment < 0:
            raise DataError(f"data.n_augment={self.n_augment}; expected >= 0 copies")
        if not 0 <= self.val_fraction < 1:
            raise DataError(f"data.val_fraction={self.val_fraction}; expected 0 <= it < 1")

    def key(self) -> str:
        blob = json.dumps({**asdict(self), "penalties": list(self.penalties),
                           "code_version": code_version()}, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


def code_files() -> list[Path]:
    """The sources that make tokens: geometry (the compiled core's C++ too), tokens and
    the data pipeline."""
    root = Path(__file__).resolve().parents[1]
    geometry = [p for p in (root / "geometry").rglob("*") if p.suffix in (".py", ".cpp", ".hpp")]
    return [*sorted(geometry), *sorted((root / "tokens").rglob("*.py")),
            *(root / "data" / name for name in ("procedural.py", "sources.py", "preprocess.py"))]


def code_version() -> str:
    """Package version plus a hash of the modules that make tokens: editing GSlim (in
    Python or C++), the layout or the BPE changes every cache key, so no stale cache is
    ever reused."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in code_files():
        digest.update(path.relative_to(root).as_posix().encode() + path.read_bytes())
    return f"{__version__}+{digest.hexdigest()[:12]}"


def cache_dir(root, settings: PreprocessSettings) -> Path:
    return Path(root) / settings.key()


COPY_SEPARATOR = "#"  # sample names are shape#copy; copy 0 is the unaugmented shape
ORIGINAL_SUFFIX = f"{COPY_SEPARATOR}0"
AUGMENT_SHIFT = 0.02  # the largest per-axis shift of an augmented copy
FP16_MARGIN = 1e-3  # above the fp16 decoding error of any vertex (2.6e-4 measured)


def coordinate_bound(n_augment: int) -> float:
    """The largest |coordinate| of a training shape, decoded: the unit cube's 0.5, plus
    the augmentation shift when copies are made, plus a margin for fp16 rounding.
    Samplers give it to the grammar so no generated vertex can fly off."""
    return 0.5 + (AUGMENT_SHIFT if n_augment > 0 else 0.0) + FP16_MARGIN


def check_augment_scale(scale, name: str = "data.augment_scale") -> None:
    """A DataError naming `name` unless `scale` is a range [low, high], 0 < low <= high."""
    scale = list(scale)
    if len(scale) != 2 or not all(map(is_number, scale)) or not 0 < scale[0] <= scale[1]:
        raise DataError(f"{name}: {scale} is not a range [low, high] with 0 < low <= high")


def augment(sc, rng, scale=AUGMENT_SCALE):
    """MeshGPT's recipe: per-axis scale in `scale`, back to the unit cube, a small shift."""
    from armesh.geometry.complex import SimplicialComplex
    from armesh.geometry.io import normalize_unit_cube

    v = normalize_unit_cube(sc.vertices * rng.uniform(*scale, size=3))[0]
    v = v + rng.uniform(-AUGMENT_SHIFT, AUGMENT_SHIFT, size=3)
    return SimplicialComplex(v, sc.edges, sc.triangles)


def _n_categories(settings) -> int:
    return len(settings.categories) if settings.conditional else 0


def _is_val(name: str, fraction: float) -> bool:
    return (zlib.crc32(name.encode()) % 10_000) < fraction * 10_000


# ----------------------------------------------------------------- stage 1
def shape_encoder(settings: PreprocessSettings):
    """`encode(complex, category_index or None) -> (base tokens, BPE segments)`: one shape
    as the cache's stage 1 encodes it (snapped to the grid when `settings.quantize` is
    set; then GSlim with the cache's penalties and the PSC layout, or the face tokenizer,
    whose one segment no BPE merges). Reused by whatever must put new shapes in a cache's
    own format."""
    encode = _unsnapped_encoder(settings)
    if settings.quantize is None:
        return encode
    from armesh.geometry.grid import snap_to_grid

    return lambda sc, category: encode(snap_to_grid(sc, settings.quantize), category)


def _unsnapped_encoder(settings: PreprocessSettings):
    if settings.tokenizer == "psc":
        from armesh.geometry.gslim import GSlimSettings, encode
        from armesh.tokens.layout import encode_psc

        gslim = GSlimSettings(penalties=tuple(settings.penalties))
        return lambda sc, category: encode_psc(encode(sc, gslim), category=category)
    from armesh.tokens.tokenizers import face_tokenizer

    faces = face_tokenizer(settings.tokenizer, _n_categories(settings))
    no_segments = np.zeros((0, 2), dtype=np.int64)
    return lambda sc, category: (faces.encode(sc, category=category), no_segments)


def _encode_unit(job):
    """Worker: base tokens of every copy of every shape in one unit."""
    unit, shapes, settings = job
    encode_shape = shape_encoder(settings)
    tokens, bounds, names, categories, splits = [], [], [], [], []
    for name, category, sc in shapes:
        split = "val" if _is_val(name, settings.val_fraction) else "train"
        copies = [sc]
        if split == "train":
            rng = np.random.default_rng([settings.seed, zlib.crc32(name.encode())])
            copies += [augment(sc, rng, settings.augment_scale) for _ in range(settings.n_augment)]
        cat = settings.categories.index(category) if settings.conditional else None
        for k, copy in enumerate(copies):
            seq, segments = encode_shape(copy, cat)
            tokens.append(seq)
            bounds.append(np.asarray(segments, dtype=np.int64))
            names.append(f"{name}{COPY_SEPARATOR}{k}")
            categories.append(category)
            splits.append(split)
    return unit, dict(tokens=tokens, bounds=bounds, names=names, categories=categories,
                      splits=splits)


def _write_unit(path: Path, unit_data: dict) -> None:
    lengths = np.array([len(t) for t in unit_data["tokens"]], dtype=np.int64)
    n_bounds = np.array([len(b) for b in unit_data["bounds"]], dtype=np.int64)
    with atomic_write(path, "wb") as f:
        np.savez(f, tokens=np.concatenate(unit_data["tokens"]) if len(lengths) else
                 np.zeros(0, np.int32), lengths=lengths,
                 bounds=np.concatenate(unit_data["bounds"]) if len(lengths) else
                 np.zeros((0, 2), np.int64), n_bounds=n_bounds,
                 names=np.array(unit_data["names"]), categories=np.array(unit_data["categories"]),
                 splits=np.array(unit_data["splits"]))


def _unflatten(flat: np.ndarray, lengths: np.ndarray) -> list:
    """The arrays of `lengths` rows each that `flat` concatenates."""
    return np.split(flat, np.cumsum(lengths)[:-1]) if len(lengths) else []


def _read_unit(path: Path):
    try:
        with np.load(path) as z:
            tokens = _unflatten(z["tokens"], z["lengths"])
            bounds = _unflatten(z["bounds"], z["n_bounds"])
            return list(zip(tokens, bounds, z["names"].tolist(), z["categories"].tolist(),
                            z["splits"].tolist()))
    except (OSError, ValueError, KeyError, zlib.error) as exc:
        raise ShardError(f"{path}: corrupt work unit ({exc}); delete it to rebuild") from None


# ----------------------------------------------------------------- stage 2
def _write_shard(path: Path, samples) -> str:
    """A webdataset tar: per sample `KEY.ids.npy` and `KEY.json`; returns its sha256."""
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w") as tar:
        for key, ids, info in samples:
            for suffix, payload in (("ids.npy", _npy_bytes(ids)),
                                    ("json", json.dumps(info).encode())):
                member = tarfile.TarInfo(f"{key}.{suffix}")
                member.size = len(payload)
                tar.addfile(member, io.BytesIO(payload))
    data = buffer.getvalue()
    with atomic_write(path, "wb") as f:
        f.write(data)
    return hashlib.sha256(data).hexdigest()


def _npy_bytes(array) -> bytes:
    out = io.BytesIO()
    np.save(out, np.asarray(array, dtype=np.int32))
    return out.getvalue()


def read_meta(directory) -> dict:
    path = Path(directory) / "meta.json"
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def verify_shards(directory) -> dict:
    """Check every shard against the hashes in meta.json; raises ShardError."""
    directory = Path(directory)
    meta = read_meta(directory)
    if meta.get("status") != "complete":
        raise ShardError(f"{directory}: preprocessing did not finish (no complete meta.json)")
    for name, digest in meta["shards"].items():
        path = directory / "shards" / name
        if not path.exists():
            raise ShardError(f"{path}: shard missing")
        if hashlib.sha256(path.read_bytes()).hexdigest() != digest:
            raise ShardError(f"{path}: shard corrupt (hash differs from meta.json)")
    return meta


def preprocess(shapes, root, settings: PreprocessSettings, workers: int = 1,
               shard: tuple = (0, 1), progress: bool = True, unit_size: int = UNIT_SIZE) -> Path:
    """Build (or reuse) the cache for `settings`; returns its folder."""
    from armesh.tokens.bpe import BPETokenizer
    from armesh.tokens.layout import split_segments
    from armesh.tokens.tokenizers import face_tokenizer

    out = cache_dir(root, settings)
    meta = read_meta(out)
    if meta.get("status") == "complete":
        try:
            verify_shards(out)
            return out
        except ShardError:
            pass  # rebuild stage 2 below; stage-1 units are reused when valid
    # read before anything is written, so a source that fails leaves no folder behind
    shapes = [(s.name, s.category, s.complex) for s in shapes]
    if not shapes:
        raise DataError("the data source yielded no shapes: check data.source settings")
    unit_dir = out / f"units-{unit_size}"  # unit files depend on how shapes were chunked
    unit_dir.mkdir(parents=True, exist_ok=True)
    units = [shapes[i:i + unit_size] for i in range(0, len(shapes), unit_size)]
    index, count = shard
    todo = [(u, units[u], settings) for u in range(len(units))
            if u % count == index and not (unit_dir / f"unit-{u:05d}.npz").exists()]
    _run_stage1(todo, unit_dir, workers, progress)
    missing = [u for u in range(len(units)) if not (unit_dir / f"unit-{u:05d}.npz").exists()]
    if missing:  # another machine's part of a job array is still running
        return out
    records = [r for u in range(len(units)) for r in _read_unit(unit_dir / f"unit-{u:05d}.npz")]
    if settings.tokenizer == "psc":
        train = [split_segments(t, b.tolist()) for t, b, _, _, split in records
                 if split == "train"]
        tokenizer = BPETokenizer.train(train, vocab_size=settings.vocab_size,
                                       n_categories=_n_categories(settings))
        encoded = tokenizer.encode_batch([(t, b.tolist()) for t, b, _, _, _ in records])
    else:
        tokenizer = face_tokenizer(settings.tokenizer, _n_categories(settings))
        encoded = [t for t, *_ in records]
    with atomic_write(out / "tokenizer.json", "w") as f:
        f.write(tokenizer.to_json())
    shards, dropped, counts, longest = {}, 0, {"train": 0, "val": 0}, 0
    for split in ("train", "val"):
        kept = []
        for (t, _, name, category, s), ids in zip(records, encoded):
            if s != split:
                continue
            if len(ids) > settings.max_tokens:
                dropped += 1
                continue
            longest = max(longest, len(ids))
            kept.append((f"{len(kept):07d}", ids, {"name": name, "category": category,
                                                   "base_tokens": len(t)}))
        counts[split] = len(kept)
        for i in range(0, max(len(kept), 1), settings.shard_size):
            shard_name = f"{split}-{i // settings.shard_size:05d}.tar"
            shards[shard_name] = _write_shard(out / "shards" / shard_name,
                                              kept[i:i + settings.shard_size])
    meta = {"status": "complete", "settings": {**asdict(settings),
                                               "penalties": list(settings.penalties)},
            "key": settings.key(), "code_version": code_version(),
            "tokenizer": settings.tokenizer, "tokenizer_sha256": tokenizer.sha256,
            "vocab_size": tokenizer.vocab_size, "n_categories": _n_categories(settings),
            "counts": counts, "dropped_too_long": dropped,
            "longest_sequence": longest, "bound": coordinate_bound(settings.n_augment),
            "shards": shards}
    with atomic_write(out / "meta.json", "w") as f:
        json.dump(meta, f, indent=1)
    return out


def _run_stage1(todo, unit_dir, workers, progress):
    if not todo:
        return
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc="GSlim units", unit="unit")
    if workers > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for unit, data in pool.imap_unordered(_encode_unit, todo):
                _write_unit(unit_dir / f"unit-{unit:05d}.npz", data)
                if bar:
                    bar.update(1)
    else:
        for job in todo:
            unit, data = _encode_unit(job)
            _write_unit(unit_dir / f"unit-{unit:05d}.npz", data)
            if bar:
                bar.update(1)
    if bar:
        bar.close()
