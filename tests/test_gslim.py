import json
import subprocess
import sys

import numpy as np
import pytest

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.gslim import (GSlim, GSlimSettings, candidate_pairs, edge_penalty_weights,
                          encode, encode_with_ids, simplify_to, vertex_quadrics)
from armesh.geometry.io import load

from conftest import ALL_MESHES, SHARED_MESHES, mesh_id


def quadric_value(q, x):
    a00, a01, a02, a11, a12, a22, b0, b1, b2, c = q
    A = np.array([[a00, a01, a02], [a01, a11, a12], [a02, a12, a22]])
    return x @ A @ x + 2 * np.dot([b0, b1, b2], x) + c


def test_fundamental_quadrics_are_squared_distances():
    rng = np.random.default_rng(0)
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 3, 0], [5, 5, 5], [7, 5, 5]], float)
    x = rng.normal(size=3)
    # a triangle alone, face penalty 1: each corner holds area/3 * squared plane distance
    sc = SimplicialComplex.from_simplices(v[:3], None, [[0, 1, 2]])
    q = vertex_quadrics(sc, GSlimSettings(penalties=(0, 0, 1)))
    assert np.isclose(quadric_value(q[0], x), 3.0 / 3 * x[2] ** 2)
    # an isolated edge (edge penalty applies: no triangle), 2 = length, /2 per endpoint
    sc = SimplicialComplex.from_simplices(v[3:], [[0, 1]], None)
    q = vertex_quadrics(sc, GSlimSettings(penalties=(0, 1, 0)))
    line_d2 = (x[1] - 5) ** 2 + (x[2] - 5) ** 2
    assert np.isclose(quadric_value(q[0], x), 2.0 / 2 * line_d2)
    # points: vertex penalty times squared distance
    q = vertex_quadrics(sc, GSlimSettings(penalties=(2, 0, 0)))
    assert np.isclose(quadric_value(q[1], x), 2 * np.sum((x - v[4]) ** 2))


def test_edge_penalty_weights_boundary_sharp_flat():
    # a folded strip: edge (1,2) bends by 90 degrees, (0,1),(0,2) etc. are boundary
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], float)
    sc = SimplicialComplex.from_simplices(v, None, [[0, 1, 2], [1, 2, 4], [0, 2, 3]])
    w = dict(zip(map(tuple, sc.edges.tolist()), edge_penalty_weights(sc)))
    assert w[(1, 2)] == 0.0  # flat: the two triangles are coplanar
    cos0 = np.cos(np.radians(45))
    assert np.isclose(w[(0, 2)], (cos0 - 0.0) / (cos0 + 1))  # 90-degree fold
    assert w[(0, 1)] == 1.0 and w[(2, 4)] == 1.0  # boundary


def test_candidates_cross_components_only():
    a = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    v = np.concatenate([a, a + [3, 0, 0]])
    tris = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]
    sc = SimplicialComplex.from_simplices(v, None, tris + [[i + 4 for i in t] for t in tris])
    pairs = candidate_pairs(sc)
    labels = sc.component_labels()
    cross = pairs[labels[pairs[:, 0]] != labels[pairs[:, 1]]]
    assert len(cross) > 0 and len(pairs) == len(cross) + sc.n_edges


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
def test_round_trip_and_intermediate_lods(path, implementation):
    sc, _ = load(path)
    run = GSlim(sc)
    checkpoints = {}
    for fraction in (0.5, 0.1, 0.01):
        target = max(1, round(fraction * sc.n_vertices))
        run.run(target)
        checkpoints[target] = run.current_complex()
    run.run(1)
    assert len(run.collapses) == sc.n_vertices - 1
    psc = run.to_psc()
    psc_id = run.psc_vertex_ids()
    full = psc.lod(ratio=1.0)
    expected = sc.relabeled(psc_id)
    assert full.simplex_sets() == expected.simplex_sets()
    assert np.abs(full.vertices - expected.vertices).max() <= 1e-9
    for target, (state, ids) in checkpoints.items():
        lod = psc.lod(n_vertices=target)
        assert sorted(psc_id[ids].tolist()) == list(range(target))
        relabeled = state.relabeled(psc_id[ids])
        assert lod.simplex_sets() == relabeled.simplex_sets()
        assert np.abs(lod.vertices - relabeled.vertices).max() <= 1e-9



def test_encode_with_ids_is_encode_and_psc_vertex_ids(mixed_complex, implementation):
    psc, ids = encode_with_ids(mixed_complex)
    run = GSlim(mixed_complex, GSlimSettings())
    run.run(1)
    other = encode(mixed_complex)
    assert psc.root == other.root and psc.splits == other.splits
    assert np.array_equal(ids, run.psc_vertex_ids())


def test_simplify_to_matches_lod(mixed_complex, implementation):
    for n in range(1, mixed_complex.n_vertices + 1):
        assert simplify_to(mixed_complex, n).n_vertices == n


def _encode_bytes(path, tmp):
    out = tmp / "a.psc.jsonl"
    encode(load(path)[0]).save(out)
    return out.read_bytes()


def test_deterministic_in_process_and_across_hash_seeds(tmp_path):
    path = SHARED_MESHES / "teapot.obj"  # several components
    first = _encode_bytes(path, tmp_path)
    assert first == _encode_bytes(path, tmp_path)
    code = ("import sys; from armesh.geometry.io import load; "
            "from armesh.geometry.gslim import encode;"
            "encode(load(sys.argv[1])[0]).save(sys.argv[2])")
    out = tmp_path / "b.psc.jsonl"
    subprocess.run([sys.executable, "-c", code, str(path), str(out)], check=True,
                   env={"PYTHONHASHSEED": "12345", "PATH": ""})
    assert out.read_bytes() == first


@pytest.mark.parametrize("vertices,edges,triangles", [
    ([[0, 0, 0]], None, None),
    ([[0, 0, 0], [1, 0, 0]], None, None),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], None, None),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], None, None),
    ([[0, 0, 0], [0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], None, None),
    (np.c_[np.mgrid[0:8, 0:8].reshape(2, -1).T, np.zeros(64)], None, None),
    (np.c_[np.arange(30.0), np.zeros(30), np.zeros(30)], None, None),
    ([[0, 0, 0], [1, 0, 0], [0, 3, 0]], [[0, 1]], None),
], ids=["1", "2", "3-collinear", "4-coplanar", "duplicates", "flat-grid", "collinear-30",
        "edge+point"])
def test_degenerate_inputs_reach_one_vertex(vertices, edges, triangles, implementation):
    sc = SimplicialComplex.from_simplices(vertices, edges, triangles)
    psc = encode(sc)
    assert len(psc.splits) == sc.n_vertices - 1
    assert psc.lod().n_vertices == sc.n_vertices


def test_isolated_points_and_edges(mixed_complex, implementation):
    run = GSlim(mixed_complex)
    run.run(1)
    psc = run.to_psc()
    assert psc.lod().simplex_sets() == mixed_complex.relabeled(run.psc_vertex_ids()).simplex_sets()


def test_penalties_change_the_sequence():
    sc, _ = load(SHARED_MESHES / "suzanne.obj")
    a = encode(sc, GSlimSettings(penalties=(0, 1, 1))).splits
    b = encode(sc, GSlimSettings(penalties=(0, 100, 1))).splits
    assert a != b


def test_boundary_penalty_preserves_boundary(implementation):
    """With a strong edge penalty, an open grid keeps its outline longer."""
    g = np.mgrid[0:9, 0:9].reshape(2, -1).T.astype(float)
    v = np.c_[g, np.sin(g[:, 0]) * 0.3]
    idx = np.arange(81).reshape(9, 9)
    quads = [(idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1])
             for i in range(8) for j in range(8)]
    tris = [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    sc = SimplicialComplex.from_simplices(v, None, tris)
    corners = [idx[0, 0], idx[0, 8], idx[8, 0], idx[8, 8]]
    def corner_error(penalty):
        state, ids = (lambda r: (r.run(20), r.current_complex())[1])(
            GSlim(sc, GSlimSettings(penalties=(0, penalty, 1))))
        return max(np.min(np.linalg.norm(state.vertices - v[c], axis=1)) for c in corners)
    assert corner_error(100.0) < corner_error(0.0)


def test_flip_postponement_counts(implementation):
    """The flip test postpones, it never blocks: every run still ends at one vertex."""
    sc, _ = load(SHARED_MESHES / "woody.obj")
    strict = GSlim(sc, GSlimSettings(flip_min_cos=0.99))
    strict.run(1)
    assert strict.n_alive == 1


def test_settings_validation():
    with pytest.raises(ValueError):
        GSlimSettings(penalties=(0, -1, 1))
    with pytest.raises(ValueError):
        GSlimSettings(tie_break="random")
    assert json.dumps(GSlimSettings().as_dict())
