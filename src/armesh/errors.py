"""The one base class of armesh's errors for a bad input.

Every error armesh raises because of what it was given (a broken mesh or token stream, a
missing checkpoint, a corrupt cache, an unusable config value or argument) derives from
`InputError`, so a caller catches them all with one name, and anything else is a bug.
`InputError` is a `ValueError`, so code that catches `ValueError` keeps working.
This module imports nothing: every layer may use it.
"""


class InputError(ValueError):
    """A bad input that armesh cannot use; the message names the input and the problem."""
