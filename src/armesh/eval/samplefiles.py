"""Sample folders as `armesh generate` writes them: PSC samples (`.psc.jsonl`) and the
face-order baselines' samples (`.ids.json` holding their ids and tokenizer), read into
objects the evaluation treats alike: `lod(ratio=r)` (the first r of a PSC's splits, or
of a face sequence's tokens) and `tokens_at(sample, r)`."""

from __future__ import annotations

import json
from pathlib import Path

from armesh.geometry.psc import PSC, psc_stem
from armesh.tokens.faces import prefix_count
from armesh.tokens.tokenizers import face_tokenizer_from_json

__all__ = ["FaceSample", "sample_paths", "load_sample", "tokens_at", "sample_stem"]

IDS_SUFFIX = ".ids.json"


class FaceSample:
    """A face-order sample: its model ids, its tokenizer, its sampling record."""

    def __init__(self, ids, tokenizer, meta: dict):
        self.ids, self.tokenizer, self.meta = list(ids), tokenizer, meta

    def n_tokens(self, ratio: float) -> int:
        """Ids in the first `ratio` of the sequence, cut back to the last complete face."""
        return self.tokenizer.prefix_length(self.ids, prefix_count(len(self.ids), ratio))

    def lod(self, n_vertices=None, ratio: float = 1.0):
        if n_vertices is not None:
            raise ValueError("a face-order sample has no vertex levels; give a ratio")
        n = prefix_count(len(self.ids), ratio)  # decode cuts back to the last face itself
        return self.tokenizer.decode(self.ids[:n], complete=False).complex


def sample_stem(path) -> str:
    name = Path(path).name
    return name[:-len(IDS_SUFFIX)] if name.endswith(IDS_SUFFIX) else psc_stem(path)


def sample_paths(folder) -> list[Path]:
    """The samples of a folder: its PSC files, and the `.ids.json` files of samples with
    no PSC beside them (face-order samples), in name order."""
    folder = Path(folder)
    pscs = sorted(folder.glob("*.psc.jsonl"))
    stems = {psc_stem(p) for p in pscs}
    faces = [p for p in sorted(folder.glob(f"*{IDS_SUFFIX}")) if sample_stem(p) not in stems]
    return sorted(pscs + faces, key=lambda p: p.name)


def load_sample(path):
    """A PSC, or a FaceSample for an `.ids.json` of a face-order tokenizer."""
    path = Path(path)
    if not path.name.endswith(IDS_SUFFIX):
        return PSC.load(path)
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
        tokenizer = face_tokenizer_from_json(record["tokenizer_json"], origin=str(path))
        return FaceSample(record["ids"], tokenizer, {"sampling": record.get("sampling", {})})
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a face-order sample ({type(exc).__name__}: {exc})") \
            from None


def tokens_at(sample, ratio: float) -> int:
    """Tokens of a sample's level at `ratio`: raw PSC tokens, or model ids of a face one."""
    if isinstance(sample, FaceSample):
        return sample.n_tokens(ratio)
    return sample.raw_tokens(sample.n_splits_for(ratio=ratio))
