"""The one base class of armesh's errors for a bad input, and how to find one that a
framework (Hydra) has wrapped.

Every error armesh raises because of what it was given (a broken mesh or token stream, a
missing checkpoint, a corrupt cache, an unusable config value or argument) derives from
`InputError`, so a caller catches them all with one name, and anything else is a bug.
`InputError` is a `ValueError`, so code that catches `ValueError` keeps working.
This module imports nothing: every layer may use it.
"""

from __future__ import annotations


class InputError(ValueError):
    """A bad input that armesh cannot use; the message names the input and the problem."""


def input_error_of(exc: BaseException) -> InputError | None:
    """`exc` if it is an InputError, or the InputError it was raised from (Hydra's
    instantiate wraps what a `_target_` raises in its own InstantiationException);
    None for anything else, which is a bug."""
    cause = exc if isinstance(exc, InputError) else exc.__cause__
    return cause if isinstance(cause, InputError) else None
