"""Byte-pair encoding of base-token sequences (the paper's BPE on top of `armesh.tokens.layout`).

Each base id b in 0..522 (split content and the root) becomes the character
chr(0x4E00 + b), a contiguous CJK block without whitespace or control characters, and a
HuggingFace `tokenizers` BPE is trained on those strings. The 523 base symbols are always
the whole alphabet, so every sequence can be encoded and no unknown token exists.

By default merges stay inside one segment (the root or one vertex split): segments are
joined with a separator that the pre-tokenizer removes, so every BPE token is a piece of
one split and a decoder can still tell where a split ends. `cross_splits=True` trains on
and encodes the plain concatenation instead.

Model vocabulary: BPE entries 0..n_bpe-1 (with the trainer used here the first 523 are the
base symbols in order, so BPE id b < 523 is base id b), then BOS, EOS, PAD, then the
category tokens. `vocab_size` always counts all of them.

Measured on a 2-core x86_64 machine (tokenizers 0.23.3) by
`python -m pytest -q -s -m slow tests/test_bpe.py -k measure`: GSlim sequences of the 7
shared meshes other than the bunny, each simplified to 400, 350, ..., 150 vertices and
rotated 4 ways (168 shapes, 1.02 M base tokens, 22.1 per vertex), vocab_size 16384.
Compression = base tokens / BPE tokens of the content; "held out" trains a second
tokenizer without teapot and woody and encodes only those two:

| merges        | train ratio | held-out ratio | held-out tokens/vertex | train time | encode      |
|---------------|-------------|----------------|------------------------|------------|-------------|
| inside splits | 3.38        | 2.69           | 7.9                    | 4.3 s      | 2.9 M tok/s |
| across splits | 3.40        | 2.67           | 7.9                    | 8.2 s      | 3.8 M tok/s |

(encode: base tokens per second through `encode_batch`.)

Crossing split boundaries gains under 1% on the training set and nothing on unseen
meshes, so keeping merges inside splits (which the constrained decoder needs) is free.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

from armesh.errors import InputError
from armesh.tokens import layout as T
from armesh.geometry.io import atomic_write

__all__ = ["BPEError", "BPETokenizer", "BASE_OFFSET", "FORMAT", "FORMAT_VERSION"]

BASE_OFFSET = 0x4E00
SEPARATOR = " "  # outside the alphabet; only used between segments, never merged
FORMAT, FORMAT_VERSION = "armesh-bpe", 1
N_SPECIAL = 3  # BOS, EOS, PAD
ALPHABET = [chr(BASE_OFFSET + b) for b in range(T.N_SPLIT_SYMBOLS)]


class BPEError(InputError):
    """Bad input to the tokenizer, or a tokenizer file that cannot be used."""


def _text(content, ends, cross_splits: bool) -> str:
    """Base ids (segments ending at `ends`) -> one string, converted in a single pass."""
    ids = np.asarray(content, dtype=np.int64)
    bad = np.flatnonzero((ids < 0) | (ids >= T.N_SPLIT_SYMBOLS))
    if bad.size:
        raise BPEError(f"base token {ids[bad[0]]} at content position {bad[0]} is not a "
                       f"split/root symbol (0..{T.N_SPLIT_SYMBOLS - 1})")
    codes = ids + BASE_OFFSET
    if not cross_splits:
        codes = np.insert(codes, np.asarray(ends[:-1], dtype=np.int64), ord(SEPARATOR))
    return codes.astype("<u4").tobytes().decode("utf-32-le")


class BPETokenizer:
    """A trained BPE over the 523 base symbols plus BOS, EOS, PAD and category ids.

    `expansions[i]` is the tuple of base ids that BPE id i stands for.
    """

    def __init__(self, tokenizer: Tokenizer, cross_splits: bool = False,
                 n_categories: int = 0):
        self.tokenizer = tokenizer
        self.cross_splits = bool(cross_splits)
        self.n_categories = int(n_categories)
        vocab = tokenizer.get_vocab()
        self._n_bpe = len(vocab)
        self.expansions: list[tuple[int, ...]] = [()] * self._n_bpe
        for piece, i in vocab.items():
            base = tuple(ord(c) - BASE_OFFSET for c in piece)
            if not 0 <= i < self._n_bpe or not all(0 <= b < T.N_SPLIT_SYMBOLS for b in base):
                raise BPEError(f"BPE entry {i} ({piece!r}) is not made of base symbols")
            self.expansions[i] = base
        if any(not e for e in self.expansions):
            raise BPEError("BPE vocabulary ids are not contiguous")
        if set(ALPHABET) - vocab.keys():
            raise BPEError("BPE vocabulary lacks some of the 523 base symbols")
        # flat table for vectorized decoding: expansion i is _flat[_start[i]:_start[i]+_len[i]]
        self._len = np.array([len(e) for e in self.expansions], dtype=np.int64)
        self._start = np.concatenate([[0], np.cumsum(self._len)[:-1]])
        self._flat = np.fromiter((b for e in self.expansions for b in e), dtype=np.int32)

    # ------------------------------------------------------------ training
    @classmethod
    def train(cls, sequences: Iterable[Sequence[Sequence[int]]], vocab_size: int = 16384,
              cross_splits: bool = False, n_categories: int = 0) -> "BPETokenizer":
        """Train on segmented sequences (each a list of segments of base ids 0..522).

        `vocab_size` is the whole model vocabulary; the BPE gets what the specials and
        categories leave. With too few distinct pairs in the data it ends up smaller.
        """
        n_bpe = vocab_size - N_SPECIAL - n_categories
        if n_categories < 0 or n_bpe < T.N_SPLIT_SYMBOLS:
            raise BPEError(f"vocab_size {vocab_size} is too small: the {T.N_SPLIT_SYMBOLS} "
                           f"base symbols, {N_SPECIAL} specials and {n_categories} categories "
                           f"need at least {T.N_SPLIT_SYMBOLS + N_SPECIAL + n_categories}")
        tok = cls._empty(cross_splits)
        trainer = trainers.BpeTrainer(vocab_size=n_bpe, initial_alphabet=ALPHABET,
                                      limit_alphabet=T.N_SPLIT_SYMBOLS,
                                      show_progress=False, special_tokens=[])
        texts = (cls._text_of(segs, cross_splits) for segs in sequences)
        tok.train_from_iterator(texts, trainer)
        return cls(tok, cross_splits, n_categories)

    @staticmethod
    def _empty(cross_splits: bool) -> Tokenizer:
        tok = Tokenizer(models.BPE())
        if not cross_splits:
            tok.pre_tokenizer = pre_tokenizers.Split(SEPARATOR, behavior="removed")
        tok.decoder = decoders.Fuse()
        return tok

    @staticmethod
    def _text_of(segments: Sequence[Sequence[int]], cross_splits: bool) -> str:
        ends = np.cumsum([len(seg) for seg in segments], dtype=np.int64)
        flat = [b for seg in segments for b in seg]
        return _text(flat, ends, cross_splits)

    # ------------------------------------------------------------ ids
    @property
    def n_bpe(self) -> int:
        return self._n_bpe

    @property
    def vocab_size(self) -> int:
        return self._n_bpe + N_SPECIAL + self.n_categories

    @property
    def bos_id(self) -> int:
        return self._n_bpe

    @property
    def eos_id(self) -> int:
        return self._n_bpe + 1

    @property
    def pad_id(self) -> int:
        return self._n_bpe + 2

    def category_id(self, k: int) -> int:
        if not 0 <= k < self.n_categories:
            raise BPEError(f"category {k} out of range: the tokenizer has "
                           f"{self.n_categories} categories")
        return self._n_bpe + N_SPECIAL + k

    # ------------------------------------------------------------ encoding
    def _split_full(self, base_tokens, segments) -> tuple[list[int], str]:
        """(model-id prefix: BOS [category], content text) of one encode_psc output."""
        t = np.asarray(base_tokens)
        if t.ndim != 1 or len(t) < 2 or t[0] != T.BOS or t[-1] != T.EOS:
            raise BPEError("a base sequence must be BOS [category] root splits EOS")
        seg = np.asarray(segments, dtype=np.int64).reshape(-1, 2)
        if not len(seg):
            raise BPEError("a base sequence needs at least its root segment")
        first = int(seg[0, 0])
        if first == 2:
            if not T.CATEGORY0 <= t[1]:
                raise BPEError(f"token {t[1]} at position 1 is not a category token")
            prefix = [self.bos_id, self.category_id(int(t[1]) - T.CATEGORY0)]
        elif first == 1:
            prefix = [self.bos_id]
        else:
            raise BPEError(f"the first segment starts at {first}, not right after BOS "
                           f"[category]")
        broken = np.flatnonzero(np.r_[False, seg[1:, 0] != seg[:-1, 1]] | (seg[:, 1] <= seg[:, 0]))
        if broken.size:
            i = broken[0]
            raise BPEError(f"segment {i} {tuple(seg[i])} does not follow the previous one")
        if seg[-1, 1] != len(t) - 1:
            raise BPEError(f"segments end at {seg[-1, 1]}, but EOS is at {len(t) - 1}")
        return prefix, _text(t[first:-1], seg[:, 1] - first, self.cross_splits)

    def _encode_texts(self, texts: list[str]) -> list[np.ndarray]:
        encs = self.tokenizer.encode_batch(texts, add_special_tokens=False)
        return [np.asarray(e.ids, dtype=np.int32) for e in encs]

    def encode(self, base_tokens, segments) -> np.ndarray:
        """One encode_psc output (tokens, segments) -> model ids."""
        return self.encode_batch([(base_tokens, segments)])[0]

    def encode_batch(self, items: Sequence[tuple]) -> list[np.ndarray]:
        """Many (tokens, segments) pairs -> model ids each; the BPE runs in parallel."""
        parts = [self._split_full(t, s) for t, s in items]
        contents = self._encode_texts([text for _, text in parts])
        return [np.concatenate([np.asarray(prefix, np.int32), ids,
                                np.asarray([self.eos_id], np.int32)])
                for (prefix, _), ids in zip(parts, contents)]

    def encode_segments(self, segments_lists: Sequence[Sequence[Sequence[int]]]
                        ) -> list[np.ndarray]:
        """Content only: each item a list of segments -> BPE ids (no BOS/EOS/category)."""
        return self._encode_texts([self._text_of(s, self.cross_splits)
                                   for s in segments_lists])

    # ------------------------------------------------------------ decoding
    def decode(self, model_ids) -> np.ndarray:
        """Model ids -> base tokens (int32); specials map to base ids, PAD is dropped."""
        ids = np.asarray(model_ids, dtype=np.int64).reshape(-1)
        bad = np.flatnonzero((ids < 0) | (ids >= self.vocab_size))
        if bad.size:
            raise BPEError(f"model id {ids[bad[0]]} at position {bad[0]} is out of range "
                           f"(vocabulary size {self.vocab_size})")
        ids = ids[ids != self.pad_id]
        # specials and categories become pseudo-expansions of length 1 with their base id
        special = ids >= self._n_bpe
        base_special = np.where(ids == self.bos_id, T.BOS,
                                np.where(ids == self.eos_id, T.EOS,
                                         T.CATEGORY0 + ids - self._n_bpe - N_SPECIAL))
        safe = np.where(special, 0, ids)
        lens = np.where(special, 1, self._len[safe])
        ends = np.cumsum(lens)
        # position j of the output reads _flat[start of its id + offset inside the id]
        owner = np.repeat(np.arange(len(ids)), lens)
        inside = np.arange(ends[-1] if len(ids) else 0) - np.repeat(ends - lens, lens)
        out = self._flat[self._start[safe][owner] + inside]
        out = np.where(special[owner], base_special[owner], out)
        return out.astype(np.int32)

    def id_ends(self, model_ids) -> np.ndarray:
        """Per model id (PAD dropped, as in `decode`), the index in `decode`'s output of
        the last base token it expands to."""
        ids = np.asarray(model_ids, dtype=np.int64).reshape(-1)
        ids = ids[ids != self.pad_id]
        lens = np.where(ids >= self._n_bpe, 1, self._len[np.minimum(ids, self._n_bpe - 1)])
        return np.cumsum(lens) - 1

    def decode_batch(self, batch) -> list[np.ndarray]:
        return [self.decode(ids) for ids in batch]

    def merge_followers(self) -> list[list[int]]:
        """Per BPE id a, the ids b that BPE merges when b follows a. The encoder merges
        until no adjacent pair inside a segment has a merge rule, so an encoded sequence
        never holds such a pair (across segments it may, unless `cross_splits`); a
        sampler that emits one gives the model a segmentation it never saw in training."""
        vocab = self.tokenizer.get_vocab()
        followers: list[list[int]] = [[] for _ in range(self._n_bpe)]
        for merge in json.loads(self.tokenizer.to_str())["model"]["merges"]:
            a, b = merge.split(" ") if isinstance(merge, str) else merge
            followers[vocab[a]].append(vocab[b])
        return followers

    # ------------------------------------------------------------ files
    def to_json(self) -> str:
        """The file content: metadata plus the tokenizers JSON, deterministic."""
        return json.dumps({
            "format": FORMAT, "version": FORMAT_VERSION,
            "cross_splits": self.cross_splits, "n_categories": self.n_categories,
            "vocab_size": self.vocab_size, "n_bpe": self.n_bpe,
            "base_offset": BASE_OFFSET, "separator": SEPARATOR,
            "tokenizer": json.loads(self.tokenizer.to_str()),
        }, ensure_ascii=False)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()

    def save(self, path) -> None:
        with atomic_write(path, "w") as f:
            f.write(self.to_json())

    @classmethod
    def load(cls, path) -> "BPETokenizer":
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise BPEError(f"{path}: no such tokenizer file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise BPEError(f"{path}: not a readable tokenizer file ({exc})") from None
        return cls.from_json(text, origin=str(path))

    @classmethod
    def from_json(cls, text: str, origin: str = "tokenizer JSON") -> "BPETokenizer":
        """The tokenizer of a `to_json` text (a file's or one embedded in a checkpoint);
        errors start with `origin`."""
        try:
            meta = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BPEError(f"{origin}: not a readable tokenizer file ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise BPEError(f"{origin}: not an {FORMAT} file")
        if meta.get("version") != FORMAT_VERSION:
            raise BPEError(f"{origin}: version {meta.get('version')} is not supported "
                           f"(expected {FORMAT_VERSION})")
        if meta.get("base_offset") != BASE_OFFSET or meta.get("separator") != SEPARATOR:
            raise BPEError(f"{origin}: base offset or separator differ from this version's")
        try:
            tok = Tokenizer.from_str(json.dumps(meta["tokenizer"]))
            out = cls(tok, bool(meta["cross_splits"]), int(meta["n_categories"]))
        except BPEError as exc:
            raise BPEError(f"{origin}: {exc}") from None
        except Exception as exc:  # tokenizers raises plain Exception on bad JSON
            raise BPEError(f"{origin}: corrupt tokenizer ({exc})") from None
        if out.vocab_size != meta.get("vocab_size"):
            raise BPEError(f"{origin}: vocab_size {meta.get('vocab_size')} does not match "
                           f"the tokenizer ({out.vocab_size})")
        return out
