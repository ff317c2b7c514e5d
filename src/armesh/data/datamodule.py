"""Token shards -> shuffled, packed batches for next-token training.

Shards are webdataset tars (see `preprocess`). Every (rank, worker) reader walks the
shards in the same seeded order and keeps the samples whose running index falls to it
(index % readers == reader), so readers see disjoint data and together all of it, for
any number of shards, ranks and workers. Samples go through a shuffle buffer and are
packed greedily into rows of `context` tokens: each row holds whole sequences (never a
cut one) and a document id per token, so attention never crosses sequences; the rest
of a row is padding (document id -1, target -100).
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

try:
    import lightning as L
except ImportError:  # the data code itself does not need Lightning
    L = None

from armesh.data.preprocess import (ORIGINAL_SUFFIX, PreprocessSettings, ShardError, cache_dir,
                                    preprocess, read_meta, verify_shards)
from armesh.data.sources import DataError
from armesh.errors import type_problem
from armesh.tokens.state import N_STATE, id_states

__all__ = ["TokenShards", "pack_rows", "decoded_records", "decoded_shapes", "cache_tokenizer",
           "sequence_decoder", "grammar_states_of", "ARMeshDataModule", "ARGUMENT_TYPES",
           "argument_problem"]

IGNORE = -100


def _reader_id():
    rank, world = 0, 1
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        rank, world = torch.distributed.get_rank(), torch.distributed.get_world_size()
    info = get_worker_info()
    worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
    return rank * workers + worker, world * workers


class TokenShards(IterableDataset):
    """BPE id sequences of one split, optionally of some categories only."""

    def __init__(self, directory, split="train", categories=None, shuffle=True, seed=0,
                 shuffle_buffer=512):
        self.directory = Path(directory)
        self.split, self.shuffle, self.seed = split, shuffle, seed
        self.categories = set(categories) if categories else None
        self.shuffle_buffer = shuffle_buffer
        self.epoch = 0
        meta = verify_shards(self.directory)
        self.urls = sorted(str(self.directory / "shards" / name) for name in meta["shards"]
                           if name.startswith(f"{split}-"))

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def samples(self, with_info: bool = False):
        """The id sequences of this reader's part, or (ids, info) pairs with the sample's
        json (name `shape#copy`, copy 0 the original; category)."""
        import webdataset as wds

        reader, readers = _reader_id()
        urls = list(self.urls)
        rng = random.Random(self.seed + self.epoch)
        if self.shuffle:
            rng.shuffle(urls)
        stream = wds.WebDataset(urls, shardshuffle=False, nodesplitter=None,
                                workersplitter=None, empty_check=False).decode()
        for index, sample in enumerate(stream):
            if index % readers != reader:
                continue
            info = sample["json"]
            if self.categories is not None and info["category"] not in self.categories:
                continue
            yield (sample["ids.npy"], info) if with_info else sample["ids.npy"]

    def __iter__(self):
        if not self.shuffle:
            yield from self.samples()
            return
        reader, _ = _reader_id()
        rng = random.Random(self.seed * 1000 + self.epoch * 100 + reader)
        buffer = []
        for ids in self.samples():
            buffer.append(ids)
            if len(buffer) >= self.shuffle_buffer:
                yield buffer.pop(rng.randrange(len(buffer)))
        rng.shuffle(buffer)
        yield from buffer


def decoded_records(directory, split="val", limit: int | None = None,
                    originals: bool = False, per_category: int | None = None) -> list:
    """`Shape`s (name, category, complex) that a cache's sequences decode to, in shard
    order; `originals` keeps the unaugmented copies only (names ending in `#0`);
    `per_category`, the first N of each category (grouped by category: shards are
    written category by category, so the first 64 val shapes of a cache can be 52 chairs
    and 12 tables). Only the kept sequences are decoded."""
    from itertools import islice

    from armesh.data.sources import Shape, first_per_category

    directory = Path(directory)
    records = TokenShards(directory, split, shuffle=False).samples(with_info=True)
    if originals:
        records = (r for r in records if r[1]["name"].endswith(ORIGINAL_SUFFIX))
    if per_category is not None:
        groups = first_per_category(records, per_category, lambda r: r[1]["category"])
        records = [r for group in groups.values() for r in group]
    decode = sequence_decoder(directory)
    return [Shape(info["name"], info["category"], decode(ids))
            for ids, info in islice(records, limit)]


def cache_tokenizer(directory):
    """The tokenizer of a cache (a BPETokenizer for psc caches, else a FaceTokenizer)."""
    from armesh.tokens.tokenizers import tokenizer_from_json

    directory = Path(directory)
    meta = verify_shards(directory)
    path = directory / "tokenizer.json"
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ShardError(f"{path}: cannot read the tokenizer ({exc})") from None
    return tokenizer_from_json(meta.get("tokenizer", "psc"), text, origin=str(path))


def sequence_decoder(directory):
    """ids -> SimplicialComplex for a cache's sequences, whatever its tokenizer."""
    from armesh.tokens.decode import decode_tokens
    from armesh.tokens.faces import FaceTokenizer

    tokenizer = cache_tokenizer(directory)
    if isinstance(tokenizer, FaceTokenizer):
        return lambda ids: tokenizer.decode(ids).complex
    n_categories = read_meta(directory)["n_categories"]
    return lambda ids: decode_tokens(tokenizer.decode(ids), n_categories).lod()


def grammar_states_of(directory):
    """ids -> (len(ids), N_STATE) grammar states for a PSC cache's sequences."""
    from functools import partial

    from armesh.tokens.bpe import BPETokenizer

    tokenizer = cache_tokenizer(directory)
    if not isinstance(tokenizer, BPETokenizer):
        raise DataError(f"{directory}: model.grammar_state needs a psc cache (this one "
                        f"holds {read_meta(directory).get('tokenizer')} sequences)")
    return partial(id_states, tokenizer)


def decoded_shapes(directory, split="val", limit: int | None = None,
                   per_category: int | None = None) -> list:
    """The complexes a cache's sequences decode to (references for the metrics)."""
    return [shape.complex for shape in decoded_records(directory, split, limit,
                                                       per_category=per_category)]


def pack_rows(sequences, context: int, rows: int, states_of=None):
    """Greedy packing of whole sequences into `rows` x `context` token batches.

    Yields dicts of LongTensors: idx (input), targets (next token, -100 where none),
    doc_ids (document per position, -1 on padding) and, with `states_of` (ids ->
    (len(ids), N_STATE) grammar states, `armesh.tokens.state.id_states`), state
    (rows, context, N_STATE): the state after each input token, zeros on padding."""
    idx = np.zeros((rows, context), dtype=np.int64)
    tgt = np.full((rows, context), IGNORE, dtype=np.int64)
    doc = np.full((rows, context), -1, dtype=np.int64)
    state = np.zeros((rows, context, N_STATE), dtype=np.int64) if states_of else None
    row, col, n_docs = 0, 0, 0

    def batch():
        out = {"idx": torch.from_numpy(idx.copy()), "targets": torch.from_numpy(tgt.copy()),
               "doc_ids": torch.from_numpy(doc.copy())}
        if state is not None:
            out["state"] = torch.from_numpy(state.copy())
        return out

    for seq in sequences:
        n = len(seq) - 1  # a sequence of n + 1 tokens gives n predictions
        if n < 1:
            continue
        if n > context:
            raise DataError(f"a sequence of {n + 1} tokens exceeds the context {context}: "
                            "raise model.max_seq_len / data.context or lower data.max_tokens")
        if col + n > context:
            row, col = row + 1, 0
            if row == rows:
                yield batch()
                idx[:], tgt[:], doc[:] = 0, IGNORE, -1
                if state is not None:
                    state[:] = 0
                row = 0
        idx[row, col:col + n] = seq[:-1]
        tgt[row, col:col + n] = seq[1:]
        doc[row, col:col + n] = n_docs
        if state is not None:
            state[row, col:col + n] = states_of(seq)[:-1]
        n_docs += 1
        col += n
    if col > 0 or row > 0:
        yield batch()


class _Packed(IterableDataset):
    def __init__(self, shards: TokenShards, context: int, rows: int, states_of=None):
        self.shards, self.context, self.rows = shards, context, rows
        self.states_of = states_of

    def __iter__(self):
        yield from pack_rows(self.shards, self.context, self.rows, self.states_of)


_Base = L.LightningDataModule if L is not None else object


# the data module's own arguments (the rest are PreprocessSettings fields, checked there)
ARGUMENT_TYPES = {"context": int, "rows_per_batch": int, "num_workers": int,
                  "preprocess_workers": int, "filter_categories": list | None}


def argument_problem(arguments: dict) -> str | None:
    """The first of the data module's own `arguments` (name -> value) whose value does
    not fit its type, as "data.name=value; expected ..."; `armesh.train` checks them
    before the model's settings, some of which interpolate them (model.max_seq_len is
    ${data.context})."""
    for name, hint in ARGUMENT_TYPES.items():
        if name in arguments:
            problem = type_problem(f"data.{name}", arguments[name], hint)
            if problem:
                return problem
    return None


class ARMeshDataModule(_Base):
    """Builds (or reuses) the token cache, then streams packed batches.

    `source` is a Hydra config of a data source (`_target_` and arguments): it is part
    of the cache key and is instantiated, with `categories`, only when the shapes are
    needed, since reading a big collection is slow and a valid cache makes it needless.
    `categories` lists every category (the category tokens follow its order);
    `filter_categories` keeps only some of them for training. `settings` are the other
    `PreprocessSettings` fields (penalties, n_augment, vocab_size, ...)."""

    def __init__(self, source: dict, categories=("chair", "table", "bench", "lamp"),
                 filter_categories=None, context=4096, rows_per_batch=4, num_workers=0,
                 preprocess_workers=1, cache_root="data/cache", seed=0, grammar_state=False,
                 **settings):
        super().__init__()
        problem = argument_problem(dict(
            context=context, rows_per_batch=rows_per_batch, num_workers=num_workers,
            preprocess_workers=preprocess_workers, filter_categories=filter_categories))
        if problem:
            raise DataError(problem)
        self.settings = PreprocessSettings(source=dict(source), categories=list(categories),
                                           seed=seed, **settings)
        self.cache_root, self.context, self.rows = cache_root, context, rows_per_batch
        self.num_workers, self.filter_categories = num_workers, filter_categories
        self.preprocess_workers, self.seed = preprocess_workers, seed
        self.grammar_state = grammar_state  # batches carry the grammar state per token
        self.directory = None
        self.meta = None
        self._states_of = None

    def shapes(self):
        """The source's shapes, a generator: nothing is read before it is iterated."""
        from hydra.utils import instantiate

        return instantiate(self.settings.source, categories=list(self.settings.categories))

    def build_cache(self, workers: int | None = None, shard: tuple = (0, 1),
                    progress: bool = True) -> Path:
        """Build (or reuse) the token cache; returns its folder. With `shard=(i, n)` only
        part i of n of the GSlim work is done (job arrays)."""
        return preprocess(self.shapes(), self.cache_root, self.settings,
                          workers=workers or self.preprocess_workers, shard=shard,
                          progress=progress)

    def prepare_data(self):
        self.directory = self.build_cache()

    def setup(self, stage=None):
        self.directory = cache_dir(self.cache_root, self.settings)
        try:
            self.meta = verify_shards(self.directory)
        except ShardError as exc:
            raise DataError(f"{exc} (run prepare_data first)") from None
        if self.meta["longest_sequence"] - 1 > self.context:
            raise DataError(f"data.context={self.context} is shorter than the longest "
                            f"sequence ({self.meta['longest_sequence']} tokens)")
        if self.grammar_state:
            self._states_of = grammar_states_of(self.directory)

    @property
    def vocab_size(self) -> int:
        return self.meta["vocab_size"]

    def _loader(self, split, shuffle):
        shards = TokenShards(self.directory, split, self.filter_categories, shuffle=shuffle,
                             seed=self.seed)
        if self.trainer is not None:
            shards.set_epoch(self.trainer.current_epoch)
        return DataLoader(_Packed(shards, self.context, self.rows, self._states_of),
                          batch_size=None,
                          num_workers=self.num_workers)

    def train_dataloader(self):
        return self._loader("train", True)

    def val_dataloader(self):
        return self._loader("val", False)
