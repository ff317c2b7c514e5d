"""The authors' libpsc (a dev-only dependency, used by tests and experiments as the
reference simplifier): loading it, and the input it expects for one of our complexes.

Its extension module calls OpenMP without linking it, so the system libgomp must be
loaded with global symbols before `import libpsc`; plain imports fail with
"undefined symbol: omp_get_thread_num".
"""

from __future__ import annotations

import ctypes

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.gslim import edge_penalty_weights

__all__ = ["import_libpsc", "libpsc_input"]


def import_libpsc():
    """The libpsc module. Raises OSError when libgomp.so.1 cannot be loaded and
    ImportError when libpsc is not installed (pip install -e '.[dev]')."""
    try:
        ctypes.CDLL("libgomp.so.1", mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise OSError(f"libpsc needs the OpenMP runtime libgomp.so.1: {exc}") from exc
    try:
        import libpsc
    except ImportError as exc:
        raise ImportError(f"libpsc (a dev dependency: pip install -e '.[dev]') cannot be "
                          f"imported: {exc}") from exc
    return libpsc


def libpsc_input(sc: SimplicialComplex, penalties=(0.0, 1.0, 1.0), jitter=1e-5, seed=42):
    """libpsc's own recipe on our cleaned complex: 1e-5 jitter (seed 42), boundary and
    graded sharp edges as weighted edges. The arguments of `libpsc.PSC(...)`."""
    v = sc.vertices + np.random.RandomState(seed).randn(*sc.vertices.shape) * jitter
    w = edge_penalty_weights(sc) * penalties[1]
    keep = w > 0
    return (v, sc.edges[keep], sc.triangles, [penalties[0]] * sc.n_vertices,
            w[keep].tolist(), [penalties[2]] * sc.n_triangles, 1.0)
