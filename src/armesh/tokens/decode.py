"""Base tokens -> PSC: every token goes through the grammar, so a decoded sequence is a
valid complex at every split boundary, and a broken one fails at its first bad token."""

from __future__ import annotations

import numpy as np

from armesh.geometry.psc import PSC
from armesh.tokens.grammar import Grammar
from armesh.tokens.layout import BOS, CATEGORY0, EOS, PAD, TokenError

__all__ = ["walk", "iter_decode", "decode_tokens", "segments_of"]


def walk(tokens, n_categories: int):
    """Push every token through a fresh grammar; yield (position, grammar) after each.

    PAD is accepted only after EOS; a sequence without EOS is truncated: TokenError."""
    grammar = Grammar(n_categories)
    for position, token in enumerate(np.asarray(tokens).tolist()):
        if grammar.done:
            if token != PAD:
                raise TokenError(f"token {position} (id {token}): only PAD after EOS")
            continue
        grammar.push(int(token))
        yield position, grammar
    if not grammar.done:
        where = "inside a split" if not grammar.at_boundary else "without EOS"
        raise TokenError(f"sequence ends at token {grammar.n_tokens} {where} (truncated)")


def iter_decode(tokens, n_categories: int = 0):
    """Yield the decoded complex (a `Replay`) after the root and after every split.

    The same object is yielded each time, refined in place: copy what you keep.
    Raises TokenError naming the token position and the broken rule."""
    for _, grammar in walk(tokens, n_categories):
        if grammar.at_boundary:
            yield grammar.replay


def decode_tokens(tokens, n_categories: int = 0) -> PSC:
    """Base tokens -> PSC (root and splits), validated by the grammar."""
    grammar = None
    for _, grammar in walk(tokens, n_categories):
        pass
    return PSC(grammar.root, list(grammar.splits))


def segments_of(tokens, n_categories: int = 0) -> list:
    """(start, stop) of the root and of each split in a base sequence, by parsing it."""
    bounds, start = [], None
    for position, grammar in walk(tokens, n_categories):
        token = int(tokens[position])
        if start is None and token not in (BOS, EOS) and token < CATEGORY0:
            start = position
        if grammar.at_boundary and start is not None:
            bounds.append((start, position + 1))
            start = None
    return bounds
