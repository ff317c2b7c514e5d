"""The procedural furniture data set (armesh.data.procedural)."""

import numpy as np
import pytest

from armesh.geometry.complex import SimplicialComplex
from armesh.data.procedural import CATEGORIES, MAX_TRIANGLES, generate, generate_set
from armesh.geometry.gslim import GSlim
from armesh.geometry.primitives import box, union_of_parts

N_SEEDS = 50


@pytest.fixture(scope="module")
def shapes():
    return {cat: [generate(cat, seed) for seed in range(N_SEEDS)] for cat in CATEGORIES}


def test_categories():
    assert CATEGORIES == ("chair", "table", "bench", "lamp")


def test_unknown_category_names_the_valid_ones():
    with pytest.raises(ValueError, match="chair, table, bench, lamp"):
        generate("sofa", 0)


def test_negative_seed_rejected():
    with pytest.raises(ValueError):
        generate("chair", -1)


@pytest.mark.parametrize("category", CATEGORIES)
def test_deterministic(category):
    a, b = generate(category, 7), generate(category, 7)
    for name in ("vertices", "edges", "triangles"):
        assert np.array_equal(getattr(a, name), getattr(b, name))


def test_different_seeds_and_categories_differ(shapes):
    for cat, scs in shapes.items():
        keys = {(sc.n_vertices, sc.n_triangles, sc.vertices.round(6).tobytes()) for sc in scs}
        assert len(keys) == len(scs), cat
    # the category enters the seed: chair 0 and table 0 are not the same draw
    assert shapes["chair"][0].n_vertices != shapes["table"][0].n_vertices or not np.array_equal(
        shapes["chair"][0].vertices, shapes["table"][0].vertices)


def test_no_global_rng_use():
    np.random.seed(1)
    before = np.random.random()
    np.random.seed(1)
    generate("lamp", 3)
    assert np.random.random() == before


def test_triangle_budget(shapes):
    for cat, scs in shapes.items():
        worst = max(sc.n_triangles for sc in scs)
        assert 0 < worst <= MAX_TRIANGLES, (cat, worst)


def test_unit_cube(shapes):
    for cat, scs in shapes.items():
        for sc in scs:
            lo, hi = sc.vertices.min(0), sc.vertices.max(0)
            assert np.all(lo >= -0.5 - 1e-12) and np.all(hi <= 0.5 + 1e-12), cat
            assert np.isclose((hi - lo).max(), 1.0)
            assert np.allclose((hi + lo) / 2, 0.0, atol=1e-12)


def test_y_up(shapes):
    """Lamps and chairs are taller than wide or deep; benches are longer (x) than tall
    and taller than deep; tables are wider than tall."""
    def mean_extent(cat):
        return np.mean([np.ptp(sc.vertices, axis=0) for sc in shapes[cat]], axis=0)
    lamp = mean_extent("lamp")
    assert lamp[1] > 0.95 and lamp[1] > 1.5 * lamp[[0, 2]].max()
    assert mean_extent("chair")[1] > mean_extent("chair")[[0, 2]].max()
    bench = mean_extent("bench")
    assert bench[0] > bench[1] > bench[2]
    table = mean_extent("table")
    assert table[0] > table[1]


def test_valid_canonical_complexes(shapes):
    for cat, scs in shapes.items():
        for sc in scs:
            again = SimplicialComplex.from_simplices(sc.vertices, sc.edges, sc.triangles)
            assert np.array_equal(again.edges, sc.edges)
            assert np.array_equal(again.triangles, sc.triangles)
            assert len(sc.isolated_points()) == 0 and len(sc.isolated_edges()) == 0
            assert np.isfinite(sc.vertices).all()
            assert len(np.unique(sc.vertices, axis=0)) == sc.n_vertices  # duplicates merged


def test_no_degenerate_triangles(shapes):
    for cat, scs in shapes.items():
        for sc in scs:
            t = sc.vertices[sc.triangles]
            area = 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
            assert area.min() > 1e-8, cat


def test_several_components(shapes):
    for cat in ("chair", "table", "bench"):
        counts = [sc.n_components() for sc in shapes[cat]]
        assert min(counts) >= 2, cat
        assert np.mean(counts) >= 4, cat


def test_boundary_edges_only_on_lamps(shapes):
    """Closed boxes and prisms have none; a lamp shade is an open frustum whose two rims
    are boundary loops (at least 2 x 8 edges)."""
    for cat in ("chair", "table", "bench"):
        assert all(len(sc.boundary_edges()) == 0 for sc in shapes[cat]), cat
    assert all(len(sc.boundary_edges()) >= 16 for sc in shapes["lamp"])


def test_parts_share_corners_somewhere(shapes):
    """Coincident corners are merged: some shapes have fewer vertices than their parts'
    corners would give, visible as non-manifold edges or joined components."""
    assert any(len(sc.nonmanifold_edges()) > 0 for scs in shapes.values() for sc in scs)


def test_box_spans_its_corners_and_touching_boxes_share_them():
    v, t = box((0, 1, 2), (1, 3, 5))
    assert v.shape == (8, 3) and t.shape == (12, 3)
    assert np.array_equal(v.min(axis=0), [0, 1, 2]) and np.array_equal(v.max(axis=0), [1, 3, 5])
    stacked = union_of_parts([box((0, 0, 0), (1, 1, 1)), box((0, 1, 0), (1, 2, 1))])
    assert stacked.n_vertices == 12 and stacked.n_triangles == 22  # the shared face once


def test_generate_set():
    items = generate_set(2, seed=5)
    assert [(name, cat) for name, cat, _ in items] == [
        (f"{cat}_{s:04d}", cat) for cat in CATEGORIES for s in (5, 6)]
    name, cat, sc = items[0]
    assert np.array_equal(sc.vertices, generate("chair", 5).vertices)
    assert generate_set(0) == []


@pytest.mark.parametrize("category,seed", [(c, s) for c in CATEGORIES for s in (0, 1)])
def test_gslim_round_trip(category, seed):
    sc = generate(category, seed)
    run = GSlim(sc)
    run.run(1)
    psc = run.to_psc()
    assert psc.lod().simplex_sets() == sc.relabeled(run.psc_vertex_ids()).simplex_sets()
