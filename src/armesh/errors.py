"""The one base class of armesh's errors for a bad input, and how to find one that a
framework (Hydra) has wrapped.

Every error armesh raises because of what it was given (a broken mesh or token stream, a
missing checkpoint, a corrupt cache, an unusable config value or argument) derives from
`InputError`, so a caller catches them all with one name, and anything else is a bug.
`InputError` is a `ValueError`, so code that catches `ValueError` keeps working.
This module imports nothing of armesh's: every layer may use it.
"""

from __future__ import annotations

import dataclasses
import functools
import numbers
import types
import typing
from collections.abc import Mapping, Sequence


class InputError(ValueError):
    """A bad input that armesh cannot use; the message names the input and the problem."""


def input_error_of(exc: BaseException) -> InputError | None:
    """`exc` if it is an InputError, or the InputError it was raised from (Hydra's
    instantiate wraps what a `_target_` raises in its own InstantiationException);
    None for anything else, which is a bug."""
    cause = exc if isinstance(exc, InputError) else exc.__cause__
    return cause if isinstance(cause, InputError) else None


def type_problem(name: str, value, hint) -> str | None:
    """None where `value` fits the annotation `hint` (bool, int, float, str, list, tuple,
    dict, their unions with None, anything else unchecked), else "name=value; expected
    ...". Hydra reads `data.vocab_size=16k` as the string '16k', and the first arithmetic
    on it, possibly after hours of preprocessing, would raise a TypeError without the key."""
    if _fits(value, hint):
        return None
    return f"{name}={value!r}; expected {_describe(hint)}"


def setting_problem(name: str, value, hint, rule=None, words: str = "") -> str | None:
    """`type_problem`, then, for a value of the right type (and not None), `rule`: None
    where both hold, else "name=value; expected `words`"."""
    problem = type_problem(name, value, hint)
    if problem is None and rule is not None and value is not None and not rule(value):
        problem = f"{name}={value!r}; expected {words}"
    return problem


def is_number(value) -> bool:
    """A real number, and not a bool (as `type_problem` reads `float`)."""
    return _fits(value, float)


def field_type_problem(instance, prefix: str = "") -> str | None:
    """The first field of a dataclass instance whose value does not fit its annotation."""
    hints = _hints(type(instance))
    for field in dataclasses.fields(instance):
        problem = type_problem(prefix + field.name, getattr(instance, field.name),
                               hints[field.name])
        if problem:
            return problem
    return None


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)  # resolving the annotations' strings is the slow part


def _alternatives(hint) -> tuple:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _fits(value, hint) -> bool:
    for option in _alternatives(hint):
        base = typing.get_origin(option) or option
        if option is type(None) and value is None:
            return True
        if base is bool and isinstance(value, bool):
            return True
        # numbers.*, so that NumPy's scalars pass too
        if base is int and isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return True
        if base is float and isinstance(value, numbers.Real) and not isinstance(value, bool):
            return True
        if base is str and isinstance(value, str):
            return True
        if base in (list, tuple) and isinstance(value, Sequence) and not isinstance(value, str):
            return True
        if base is dict and isinstance(value, Mapping):
            return True
        if base not in (type(None), bool, int, float, str, list, tuple, dict):
            return True  # a type this check does not know: the caller's own checks apply
    return False


WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
         list: "a list", tuple: "a list", dict: "a mapping", type(None): "null"}


def _describe(hint) -> str:
    words = [WORDS.get(typing.get_origin(o) or o, str(o)) for o in _alternatives(hint)]
    return " or ".join(dict.fromkeys(words))
