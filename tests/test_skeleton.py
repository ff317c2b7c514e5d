"""Skeletons (armesh.apps.skeleton): ancestors, the PSC state, the raw vertex map, files."""

import json

import numpy as np
import pytest

from armesh.geometry.examples import chair
from armesh.geometry.gslim import encode, encode_with_ids
from armesh.geometry.io import MeshError, clean_with_map, load, read_arrays
from armesh.apps.skeleton import (ancestors, load_skeleton, make_skeleton, save_skeleton,
                                  sidecar_path)

from conftest import SUZANNE, write_moved


# ------------------------------------------------------------------ ancestors
def test_ancestors_match_recursive_definition():
    psc = encode(chair())

    def ancestor(t, k):
        return t if t < k else ancestor(psc.splits[t - 1].vsid, k)

    for k in (1, 2, 5, 20, psc.n_vertices):
        expected = [ancestor(t, k) for t in range(psc.n_vertices)]
        assert ancestors(psc, k).tolist() == expected
    with pytest.raises(ValueError, match="n_vertices"):
        ancestors(psc, 0)
    with pytest.raises(ValueError, match="n_vertices"):
        ancestors(psc, psc.n_vertices + 1)


def test_skeleton_is_the_psc_state_in_fine_coordinates(suzanne_skeleton):
    k = 40
    sk = suzanne_skeleton
    sc, report = load(SUZANNE)  # normalized, as make_skeleton encodes
    psc, psc_ids = encode_with_ids(sc)
    lod = psc.lod(n_vertices=k)
    expected = lod.vertices / report.scale + np.asarray(report.center)
    assert sk.n_vertices == k
    assert np.allclose(sk.complex.vertices, expected, rtol=0, atol=1e-12)
    assert np.array_equal(sk.complex.edges, lod.edges)
    assert np.array_equal(sk.complex.triangles, lod.triangles)
    # every fine vertex as read has its ancestor in range; PSC vertices below K are their own
    raw = read_arrays(SUZANNE)[0]
    assert sk.ancestor.shape == (len(raw),)
    assert sk.ancestor.min() >= 0 and sk.ancestor.max() < k
    _, raw_to_clean = clean_with_map(*read_arrays(SUZANNE))
    psc_id = psc_ids[raw_to_clean]
    assert np.array_equal(sk.ancestor[psc_id < k], psc_id[psc_id < k])
    assert sk.fine_sha256 and sk.fine_name == "suzanne.obj"


def test_raw_vertex_map_duplicates_and_unreferenced(tube):
    sk = make_skeleton(tube, 20)
    v, e, t = read_arrays(tube)
    sc, raw_to_clean = clean_with_map(v, e, t)
    kept = raw_to_clean >= 0
    assert np.array_equal(sc.vertices[raw_to_clean[kept]], v[kept])
    n_tube = 144
    assert raw_to_clean[n_tube] == raw_to_clean[0]  # the exact duplicate merges
    assert sk.ancestor[n_tube] == sk.ancestor[0]
    assert raw_to_clean[n_tube + 1] == -1 and sk.ancestor[n_tube + 1] == -1  # unreferenced
    assert (sk.ancestor[kept] >= 0).all()


# ------------------------------------------------------------------ files
def test_save_and_load_skeleton(tmp_path, suzanne_skeleton):
    path = tmp_path / "skel.obj"
    save_skeleton(suzanne_skeleton, path)
    side = sidecar_path(path)
    assert side.name == "skel.armesh.json"
    record = json.loads(side.read_text())
    assert record["n_vertices"] == 40 and record["fine_vertices"] == 507
    back = load_skeleton(path)
    assert np.array_equal(back.complex.vertices, suzanne_skeleton.complex.vertices)
    assert back.complex.simplex_sets() == suzanne_skeleton.complex.simplex_sets()
    assert np.array_equal(back.ancestor, suzanne_skeleton.ancestor)
    assert back.fine_sha256 == suzanne_skeleton.fine_sha256

def test_bad_skeleton_files(tmp_path, suzanne_skeleton):
    path = tmp_path / "skel.obj"
    save_skeleton(suzanne_skeleton, path)
    side = sidecar_path(path)
    text = side.read_text()
    side.write_text(text[: len(text) // 2])
    with pytest.raises(MeshError, match="corrupt sidecar"):
        load_skeleton(path)
    side.write_text(json.dumps({**json.loads(text), "ancestor": [0, 1]}))
    with pytest.raises(MeshError, match="corrupt sidecar"):
        load_skeleton(path)
    side.unlink()
    with pytest.raises(MeshError, match="sidecar skel.armesh.json is missing"):
        load_skeleton(path)
    # the OBJ edited in place no longer matches its sidecar
    save_skeleton(suzanne_skeleton, path)
    write_moved(path, suzanne_skeleton, suzanne_skeleton.complex.vertices + 0.1)
    with pytest.raises(MeshError, match="differ from the rest positions"):
        load_skeleton(path)
    # a sidecar of another skeleton
    save_skeleton(make_skeleton(SUZANNE, 30), tmp_path / "other.obj")
    sidecar_path(tmp_path / "other.obj").replace(side)
    with pytest.raises(MeshError, match="has 40 vertices but its sidecar"):
        load_skeleton(path)
