"""Agreement with libpsc, the paper authors' GSlim/PSC (a dev-extra test oracle).

libpsc stores positions and quadrics in float32 and breaks equal costs by memory
address, so its order is reproducible only where costs are well separated: we compare
on jittered (1e-3) coarse versions of the shared meshes, where every split must agree.
"""

import numpy as np
import pytest

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.gslim import GSlimSettings, edge_penalty_weights, encode, simplify_to
from armesh.geometry.io import load
from armesh.geometry.psc import LIBPSC_LABELS

from conftest import SHARED_MESHES, jittered, load_libpsc

REFERENCE = GSlimSettings.reference()  # penalties (0, 1, 1), exact cost order


def libpsc_splits(libpsc, sc, settings):
    wv, we, wf = settings.penalties
    weights = edge_penalty_weights(sc, settings.sharp_angle_deg) * we
    keep = weights > 0
    reference = libpsc.PSC(sc.vertices, sc.edges[keep], sc.triangles, [wv] * sc.n_vertices,
                           weights[keep].tolist(), [wf] * sc.n_triangles,
                           settings.topology_penalty)
    ops, _ = reference.simplify()
    return [(o["vsid"], o["position_bit"] == 0, tuple(o["delta_p"]),
             tuple(LIBPSC_LABELS[o["code"][k:k + 2]] for k in range(0, len(o["code"]), 2)))
            for o in ops]


def coarse_jittered(name, n_vertices):
    sc, _ = load(SHARED_MESHES / f"{name}.obj")
    sc = jittered(simplify_to(sc, n_vertices, REFERENCE), std=1e-3)
    return SimplicialComplex(sc.vertices.astype(np.float32).astype(np.float64),
                             sc.edges, sc.triangles)


def assert_same_sequence(ours, theirs):
    assert len(ours.splits) == len(theirs)
    for i, (split, (vsid, midpoint, offset, topo)) in enumerate(zip(ours.splits, theirs)):
        assert (split.vsid, split.midpoint, split.topo) == (vsid, midpoint, topo), f"split {i}"
        assert np.allclose(split.offset, offset, atol=1e-5), f"split {i} offset"


# woody is left out: its coarse version has near-equal costs that float32 decides
@pytest.mark.parametrize("name", ["suzanne", "beetle", "cow", "spot", "teapot", "fandisk"])
@pytest.mark.parametrize("penalties", [(0.0, 1.0, 1.0), (1.0, 1.0, 1.0)])
def test_split_for_split_agreement(name, penalties, implementation):
    libpsc = load_libpsc()
    sc = coarse_jittered(name, 100)
    settings = GSlimSettings.reference(penalties=penalties)
    assert_same_sequence(encode(sc, settings), libpsc_splits(libpsc, sc, settings))


def test_agreement_across_components(implementation):
    """Two coarse meshes side by side: Delaunay virtual edges join them."""
    libpsc = load_libpsc()
    a, b = coarse_jittered("suzanne", 40), coarse_jittered("spot", 40)
    v = np.concatenate([a.vertices, b.vertices + [1.3, 0.2, 0.1]])
    sc = SimplicialComplex.from_simplices(v, None, np.concatenate([a.triangles, b.triangles + 40]))
    assert sc.n_components() == 2
    assert_same_sequence(encode(sc, REFERENCE), libpsc_splits(libpsc, sc, REFERENCE))
