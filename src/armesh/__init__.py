"""armesh: autoregressive mesh generation via next-level-of-detail prediction.

The everyday API, one line each:

    sc, report = armesh.load("bunny.obj")        # a SimplicialComplex, unit cube
    psc = armesh.encode(sc, armesh.GSlimSettings(penalties=(0, 1, 1)))
    armesh.save("half.obj", psc.lod(ratio=0.5))   # any prefix is a coarser mesh
    psc = armesh.PSC.load("bunny.psc.jsonl")
    armesh.InputError                             # the base of every bad-input error

Names resolve on first use, so `import armesh` stays light (no torch).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_API = {
    "load": "armesh.geometry.io", "save": "armesh.geometry.io",
    "SimplicialComplex": "armesh.geometry.complex",
    "encode": "armesh.geometry.gslim", "GSlimSettings": "armesh.geometry.gslim",
    "PSC": "armesh.geometry.psc",
    "InputError": "armesh.errors",
}
__all__ = [*_API, "__version__"]


def __getattr__(name: str):
    if name in _API:
        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'armesh' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
