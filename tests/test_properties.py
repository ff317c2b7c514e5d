"""Property tests on random complexes: every split obeys the rules, every prefix is valid."""

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from armesh.geometry.complex import SimplicialComplex, canonical_rows
from armesh.geometry.gslim import GSlimSettings, NativeGSlim, ReferenceGSlim
from armesh.geometry.psc import Replay, check_labels

from conftest import assert_valid


@st.composite
def complexes(draw):
    n = draw(st.integers(1, 12))
    # coordinates on a coarse grid: duplicates, collinear and coplanar sets happen often
    flat = draw(st.booleans())
    coords = draw(st.lists(st.tuples(*[st.integers(-2, 2)] * 3), min_size=n, max_size=n))
    v = np.array(coords, float)
    if flat:
        v[:, 2] = 0.0
    triples = list(itertools.combinations(range(n), 3))
    pairs = list(itertools.combinations(range(n), 2))
    tris = draw(st.lists(st.sampled_from(triples), max_size=10)) if triples else []
    edges = draw(st.lists(st.sampled_from(pairs), max_size=6)) if pairs else []
    if draw(st.booleans()) and n >= 4:  # a non-manifold fan on edge (0, 1)
        tris += [(0, 1, k) for k in range(2, n)]
    return SimplicialComplex.from_simplices(v, edges or None, tris or None)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(complexes(), st.sampled_from(["small-star", "short-edge", "none"]),
       st.sampled_from([(0.0, 1.0, 1.0), (1.0, 10.0, 1.0), (0.0, 0.0, 0.0)]))
def test_every_prefix_is_valid_and_final_equals_input(sc, tie_break, penalties):
    settings = GSlimSettings(penalties=penalties, tie_break=tie_break)
    run = NativeGSlim(sc, settings)
    run.run(1)
    psc = run.to_psc()
    reference = ReferenceGSlim(sc, settings)
    reference.run(1)
    other = reference.to_psc()  # the Python reference gives the same bits
    assert psc.root == other.root and psc.splits == other.splits
    assert np.array_equal(run.psc_vertex_ids(), reference.psc_vertex_ids())
    assert len(psc.splits) == sc.n_vertices - 1
    state = Replay(psc.root)
    assert_valid(state)
    for split in psc.splits:
        _, _, edge_others, tri_others = state.star_others(split.vsid)
        assert check_labels(split.topo, edge_others, tri_others) is None
        state.apply(split)
        assert_valid(state)
    final = state.to_complex()
    expected = sc.relabeled(run.psc_vertex_ids())
    assert final.simplex_sets() == expected.simplex_sets()
    assert np.abs(final.vertices - expected.vertices).max(initial=0) <= 1e-9


@settings(max_examples=60, deadline=None)
@given(complexes())
def test_canonical_rows_idempotent(sc):
    assert np.array_equal(canonical_rows(sc.edges, 2), sc.edges)
    assert np.array_equal(canonical_rows(sc.triangles, 3), sc.triangles)


def _canonical_rows_by_np_unique(rows, width):
    """canonical_rows as it was written first: np.sort per row, np.unique(axis=0)."""
    rows = np.asarray(rows, dtype=np.int64).reshape(-1, width)
    if len(rows) == 0:
        return np.zeros((0, width), dtype=np.int64)
    rows = np.sort(rows, axis=1)
    return np.unique(rows[np.all(rows[:, 1:] != rows[:, :-1], axis=1)], axis=0)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 4), st.sampled_from([3, 1000, 2 ** 20, 2 ** 40]), st.data())
def test_canonical_rows_as_np_unique(width, span, data):
    values = st.integers(-span, span)
    rows = data.draw(st.lists(st.lists(values, min_size=width, max_size=width), max_size=30))
    rows = np.array(rows, dtype=np.int64).reshape(-1, width)
    got, want = canonical_rows(rows, width), _canonical_rows_by_np_unique(rows, width)
    assert got.dtype == want.dtype and got.shape == want.shape
    assert np.array_equal(got, want)
