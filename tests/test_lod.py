"""PSC.lod from the remembered full complex (its image under the ancestor map) against
the replay of the splits: the same bits at every level, on every mesh."""

import numpy as np
import pytest

from armesh.geometry import core
from armesh.geometry.gslim import encode
from armesh.geometry.io import load
from armesh.geometry.psc import PSC, PSCError, SplitArrays, SplitList

from conftest import ALL_MESHES, mesh_id

native = core.native()
if native is None:  # CI builds the core; a missing one is a failure there, not a skip
    pytest.fail("the compiled geometric core is not built", pytrace=False)


def levels(n_splits):
    return sorted({0, 1, 2, 3, n_splits // 7, n_splits // 3, n_splits // 2, n_splits - 1,
                   n_splits} & set(range(n_splits + 1)))


def rows(a):
    return set(map(tuple, np.sort(a, axis=1).tolist()))


def assert_same(a, b):
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and np.array_equal(x, y)


def check_every_level(psc):
    arrays = psc.split_arrays()
    args = arrays.native_args(psc.root)
    full = arrays.full_complex()
    assert full is not None
    _, edges, triangles = native.replay(*args, len(arrays), True)
    assert rows(full[0]) == rows(edges) and rows(full[1]) == rows(triangles)
    for n in levels(len(arrays)):
        replayed = native.replay(*args, n, True)
        assert_same(native.lod_from_full(*args, n, *full), replayed)
        lod = psc.lod(n_vertices=n + 1)
        assert_same((lod.vertices, lod.edges, lod.triangles), replayed)


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
def test_encode_remembers_the_full_complex_and_every_level_is_its_image(path):
    check_every_level(encode(load(path)[0]))


def test_mixed_dimensions_and_components(mixed_complex):
    check_every_level(encode(mixed_complex))


def test_loaded_psc_remembers_what_its_validation_replayed(tmp_path, mixed_complex):
    encode(mixed_complex).save(tmp_path / "m.psc.jsonl")
    check_every_level(PSC.load(tmp_path / "m.psc.jsonl"))


def test_unvalidated_psc_remembers_after_its_first_full_lod(mixed_complex):
    encoded = encode(mixed_complex)
    a = encoded.split_arrays()
    psc = PSC(encoded.root, SplitList(SplitArrays(
        a.vsid.copy(), a.midpoint.copy(), a.offset.copy(), a.topo.copy(), a.topo_offsets.copy())))
    assert psc.split_arrays().full_complex() is None
    psc.lod(n_vertices=3)  # a partial replay proves nothing about the rest
    assert psc.split_arrays().full_complex() is None
    psc.lod()
    check_every_level(psc)


def test_rows_in_any_order_and_orientation(mixed_complex):
    psc = encode(mixed_complex)
    arrays = psc.split_arrays()
    args = arrays.native_args(psc.root)
    edges, triangles = arrays.full_complex()
    rng = np.random.default_rng(0)
    shuffled = (np.ascontiguousarray(edges[rng.permutation(len(edges))][:, ::-1]),
                np.ascontiguousarray(triangles[rng.permutation(len(triangles))][:, [2, 0, 1]]))
    for n in levels(len(arrays)):
        assert_same(native.lod_from_full(*args, n, *shuffled), native.replay(*args, n, True))


def test_split_arrays_are_read_only(mixed_complex):
    arrays = encode(mixed_complex).split_arrays()
    with pytest.raises(ValueError, match="read-only"):
        arrays.vsid[0] = 1


@pytest.mark.parametrize("change, needle", [
    (lambda e, t: (e + 100, t), "full complex row 0 names vertex"),
    (lambda e, t: (e, t - 100), "full complex row 0 names vertex -"),
])
def test_bad_full_complex_rows_raise(mixed_complex, change, needle):
    psc = encode(mixed_complex)
    arrays = psc.split_arrays()
    with pytest.raises(ValueError, match=needle):
        native.lod_from_full(*arrays.native_args(psc.root), 2, *change(*arrays.full_complex()))


def test_bad_vsid_and_level_raise(mixed_complex):
    psc = encode(mixed_complex)
    a = psc.split_arrays()
    vsid = a.vsid.copy()
    vsid[3] = 7
    bad = SplitArrays(vsid, a.midpoint, a.offset, a.topo, a.topo_offsets)
    with pytest.raises(ValueError, match="split 3: vsid 7 out of range"):
        native.lod_from_full(*bad.native_args(psc.root), 2, *a.full_complex())
    with pytest.raises(ValueError, match="n_splits out of range"):
        native.lod_from_full(*a.native_args(psc.root), len(a) + 1, *a.full_complex())


def test_lod_names_the_split_a_bad_record_breaks(mixed_complex):
    psc = encode(mixed_complex)
    a = psc.split_arrays()
    topo = a.topo.copy()
    topo[a.topo_offsets[4]] = 9  # not a vertex label
    broken = PSC(psc.root, SplitList(SplitArrays(a.vsid, a.midpoint, a.offset, topo,
                                                 a.topo_offsets)))
    with pytest.raises(PSCError, match="split 4"):
        broken.lod()
    assert broken.split_arrays().full_complex() is None
