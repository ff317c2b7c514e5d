"""Which implementation of GSlim and PSC replay runs: the compiled core or the Python
reference.

The compiled core (`armesh.geometry._gslim_core`, C++17 built by `pip install`) is the
default; where it is not built the Python reference runs, and one warning line says so.
Both give the same output bit for bit (the tests hold them to it), so the choice is no
part of any setting, PSC header or cache key. `ARMESH_CORE=python` in the environment,
or `use("python")` in code, selects the reference.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os

__all__ = ["native", "selected", "use", "IMPLEMENTATIONS"]

IMPLEMENTATIONS = ("native", "python")

try:
    _module = importlib.import_module("armesh.geometry._gslim_core")
except ImportError as exc:  # not built (a plain source checkout, or a failed build)
    _module = None
    logging.getLogger("armesh").warning(
        "armesh: the compiled geometric core is not built (%s); GSlim and PSC replay run "
        "in the Python reference, about 100x slower (pip install -e . builds it)", exc)

_choice = "python" if os.environ.get("ARMESH_CORE") == "python" or _module is None else "native"


def selected() -> str:
    """"native" or "python": the implementation that runs now."""
    return _choice


def native():
    """The compiled module while it is selected, else None."""
    return _module if _choice == "native" else None


@contextlib.contextmanager
def use(name: str):
    """Run the block with the given implementation ("native" needs the built core)."""
    global _choice
    if name not in IMPLEMENTATIONS:
        raise ValueError(f"implementation must be one of {IMPLEMENTATIONS}, got {name!r}")
    if name == "native" and _module is None:
        raise RuntimeError("the compiled geometric core is not built")
    previous, _choice = _choice, name
    try:
        yield
    finally:
        _choice = previous
