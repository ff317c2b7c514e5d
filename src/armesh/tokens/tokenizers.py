"""The tokenizations a cache, a model and a sampler can use, by name.

"psc" is ARMesh's own (base tokens of a PSC, then BPE: `armesh.tokens.bpe`); "face_order"
(`armesh.tokens.face_order`) and "bpt" (`armesh.tokens.bpt`) are the face-order
baselines of the paper's tokenization table, on their own ids (no BPE)."""

from __future__ import annotations

import json

from armesh.tokens.bpt import BPTTokenizer
from armesh.tokens.face_order import FaceOrderTokenizer
from armesh.tokens.faces import FaceTokenizer
from armesh.tokens.layout import TokenError

__all__ = ["TOKENIZER_KINDS", "FACE_TOKENIZERS", "face_tokenizer", "face_tokenizer_from_json",
           "tokenizer_from_json", "check_kind"]

FACE_TOKENIZERS = {"face_order": FaceOrderTokenizer, "bpt": BPTTokenizer}
TOKENIZER_KINDS = ("psc", *FACE_TOKENIZERS)


def check_kind(kind: str) -> str:
    if kind not in TOKENIZER_KINDS:
        raise ValueError(f"tokenizer {kind!r}: expected one of {', '.join(TOKENIZER_KINDS)}")
    return kind


def face_tokenizer(kind: str, n_categories: int = 0) -> FaceTokenizer:
    check_kind(kind)
    if kind == "psc":
        raise ValueError("the psc tokenizer is a trained BPE (armesh.tokens.bpe), not a "
                         "face tokenizer")
    return FACE_TOKENIZERS[kind](n_categories=n_categories)


def face_tokenizer_from_json(text: str, origin: str = "tokenizer") -> FaceTokenizer:
    try:
        data = json.loads(text)
        return FACE_TOKENIZERS[data["kind"]](n_categories=int(data["n_categories"]),
                                             levels=int(data["levels"]))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise TokenError(f"{origin}: not a face tokenizer ({type(exc).__name__}: {exc})") from None


def tokenizer_from_json(kind: str, text: str, origin: str = "tokenizer"):
    """The tokenizer of a cache or checkpoint: a BPETokenizer for "psc", else a
    FaceTokenizer."""
    check_kind(kind)
    if kind == "psc":
        from armesh.tokens.bpe import BPETokenizer

        return BPETokenizer.from_json(text, origin=origin)
    tokenizer = face_tokenizer_from_json(text, origin)
    if tokenizer.kind != kind:
        raise TokenError(f"{origin}: holds a {tokenizer.kind} tokenizer, expected {kind}")
    return tokenizer
