"""The compiled geometric core against the Python reference: the same bits on every
shared mesh and setting, clear Python errors for malformed input, the fallback."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from armesh.geometry import core
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.gslim import (GSlimSettings, NativeGSlim, ReferenceGSlim, edge_penalty_weights,
                                   encode, vertex_quadrics)
from armesh.geometry.io import load
from armesh.geometry.psc import E0, E1, E3, F0, PSC, V0, V1, PSCError, Split, SplitArrays, SplitList

from conftest import ALL_MESHES, SMALL_MESHES, mesh_id

native = core.native()
if native is None:  # CI builds the core; a missing one is a failure there, not a skip
    pytest.fail("the compiled geometric core is not built", pytrace=False)

SETTINGS = {
    "default": GSlimSettings(),
    "reference": GSlimSettings.reference(),
    "points-and-edges": GSlimSettings(penalties=(1.0, 10.0, 1.0)),
    "faces-only": GSlimSettings(penalties=(0.0, 0.0, 1.0), tie_break="short-edge"),
    "no-penalties": GSlimSettings(penalties=(0.0, 0.0, 0.0)),
    "topology": GSlimSettings(penalties=(0.5, 2.0, 1.0), topology_penalty=3.0,
                              flip_min_cos=0.5, cost_bins_per_octave=4),
}


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


def both(sc, settings, stop_at=1):
    runs = [cls(sc, settings) for cls in (NativeGSlim, ReferenceGSlim)]
    for run in runs:
        run.run(stop_at)
    return runs


def assert_same_psc(a, b):
    assert np.array_equal(bits(a.root), bits(b.root))
    assert len(a.splits) == len(b.splits)
    for i, (x, y) in enumerate(zip(a.splits, b.splits)):
        assert (x.vsid, x.midpoint, x.topo) == (y.vsid, y.midpoint, y.topo), f"split {i}"
        assert np.array_equal(bits(x.offset), bits(y.offset)), f"split {i} offset bits"
    assert a.meta == b.meta


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
@pytest.mark.parametrize("penalties", [(0.0, 1.0, 1.0), (1.0, 10.0, 0.5), (0.0, 0.0, 1.0)])
def test_quadrics_and_edge_weights_bit_for_bit(path, penalties):
    sc, _ = load(path)
    cos0 = np.cos(np.radians(45.0))
    args = (sc.vertices, sc.edges, sc.triangles)
    assert np.array_equal(bits(native.edge_penalty_weights(*args, cos0)),
                          bits(edge_penalty_weights(sc)))
    ours = native.vertex_quadrics(*args, penalties, cos0)
    assert np.array_equal(bits(ours), bits(vertex_quadrics(sc, GSlimSettings(penalties=penalties))))


@pytest.mark.parametrize("path", SMALL_MESHES, ids=mesh_id)
@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_same_splits_as_the_reference(path, name):
    sc, _ = load(path)
    ours, reference = both(sc, SETTINGS[name])
    assert_same_psc(ours.to_psc(), reference.to_psc())
    assert np.array_equal(ours.psc_vertex_ids(), reference.psc_vertex_ids())


@pytest.mark.parametrize("name", ["default", "reference"])
def test_same_splits_on_the_bunny(name):
    sc, _ = load(ALL_MESHES[[p.stem for p in ALL_MESHES].index("stanford-bunny")])
    ours, reference = both(sc, SETTINGS[name])
    assert_same_psc(ours.to_psc(), reference.to_psc())


@pytest.mark.parametrize("stop_at", [1, 2, 7, 40])
def test_same_collapses_and_intermediate_complex(stop_at):
    sc, _ = load(SMALL_MESHES[0])
    ours, reference = both(sc, GSlimSettings(), stop_at)
    for x, y in zip(ours.collapses, reference.collapses, strict=True):
        assert (x.s, x.t, x.midpoint, x.vertex_label) == (y.s, y.t, y.midpoint, y.vertex_label)
        assert x.edge_labels == y.edge_labels and x.triangle_labels == y.triangle_labels
        assert np.array_equal(bits(x.position), bits(y.position)) and x.cost == y.cost
    (a, ids_a), (b, ids_b) = ours.current_complex(), reference.current_complex()
    assert np.array_equal(ids_a, ids_b) and np.array_equal(bits(a.vertices), bits(b.vertices))
    assert np.array_equal(a.edges, b.edges) and np.array_equal(a.triangles, b.triangles)


def test_reconnect_joins_far_points_the_same_way():
    """Points in a line and a far cluster: Delaunay pairs, then fresh ones as needed."""
    rng = np.random.default_rng(3)
    v = np.concatenate([np.c_[np.arange(12.0), np.zeros(12), np.zeros(12)],
                        rng.normal(size=(9, 3)) * 0.01 + 50])
    sc = SimplicialComplex.from_simplices(v, [[0, 1], [12, 13]], [[14, 15, 16]])
    ours, reference = both(sc, GSlimSettings(topology_penalty=5.0))
    assert_same_psc(ours.to_psc(), reference.to_psc())


# ------------------------------------------------------------------ replay
@pytest.mark.parametrize("path", SMALL_MESHES, ids=mesh_id)
def test_lod_and_level_sizes_as_the_reference(path):
    psc = encode(load(path)[0])
    for ratio in (0.0, 0.05, 0.3, 0.77, 1.0):
        ours = psc.lod(ratio=ratio)
        with core.use("python"):
            reference = psc.lod(ratio=ratio)
        assert np.array_equal(bits(ours.vertices), bits(reference.vertices))
        assert np.array_equal(ours.edges, reference.edges)
        assert np.array_equal(ours.triangles, reference.triangles)
    sizes = psc.level_sizes()
    with core.use("python"):
        expected = psc.level_sizes()
    assert all(np.array_equal(a, b) for a, b in zip(sizes, expected, strict=True))


def test_split_list_reads_as_a_list_of_splits(mixed_complex):
    psc = encode(mixed_complex)
    assert isinstance(psc.splits, SplitList)
    records = list(psc.splits)
    assert psc.splits == records and records == psc.splits and psc.splits[-1] == records[-1]
    assert psc.splits[2:5] == records[2:5] and psc.splits[::2] == records[::2]
    with pytest.raises(IndexError):
        psc.splits[len(records)]
    assert SplitList(SplitArrays.from_splits(records)) == records
    assert np.array_equal(psc.vsids(), [s.vsid for s in records])


def test_jsonl_from_arrays_is_byte_identical(tmp_path):
    psc = encode(load(SMALL_MESHES[0])[0])
    psc.save(tmp_path / "arrays.psc.jsonl")
    PSC(psc.root, list(psc.splits), psc.meta).save(tmp_path / "records.psc.jsonl")
    data = (tmp_path / "arrays.psc.jsonl").read_bytes()
    assert data == (tmp_path / "records.psc.jsonl").read_bytes()
    back = PSC.load(tmp_path / "arrays.psc.jsonl")
    assert isinstance(back.splits, SplitList) and back.splits == psc.splits


def test_jsonl_lines_from_the_core_write_floats_as_python_repr():
    from armesh.geometry.psc import _jsonl_lines

    rng = np.random.default_rng(3)
    patterns = rng.integers(-2 ** 63, 2 ** 63 - 1, 30000, dtype=np.int64).view(np.float64)
    x = np.concatenate([
        [0.0, -0.0, 1.0, -2.5, 0.1, 1e-4, 1e-5, 9.999e-5, 1e15, 1e16, 123456789012345678.0,
         5e-324, 1.7976931348623157e308, 2.2250738585072014e-308, 1e22, 1e23, 12345.678],
        patterns[np.isfinite(patterns)], rng.normal(size=3000), rng.normal(size=3000) * 1e-6,
        np.round(rng.normal(size=3000) * 1000)])
    x = x[:len(x) // 3 * 3].reshape(-1, 3)
    k = len(x)
    lengths = rng.integers(1, 12, k)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    arrays = SplitArrays(rng.integers(0, 10 ** 6, k), rng.random(k) < 0.5, np.ascontiguousarray(x),
                         rng.integers(0, 9, int(offsets[-1])).astype(np.uint8), offsets)
    assert native.jsonl_lines(*arrays.native_args((0.0, 0.0, 0.0))) == "".join(_jsonl_lines(arrays))


def _scipy_labels(n, edges):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1].astype(np.int64)


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
def test_component_labels_as_scipy_on_the_meshes(path):
    sc = load(path)[0]
    labels = native.component_labels(sc.n_vertices, sc.edges)
    assert labels.dtype == np.int64
    assert np.array_equal(labels, _scipy_labels(sc.n_vertices, sc.edges))
    with core.use("python"):
        assert np.array_equal(sc.component_labels(), labels)


def test_component_labels_as_scipy_on_random_graphs():
    rng = np.random.default_rng(5)
    for n, m in [(1, 0), (5, 0), (10, 3), (50, 20), (200, 150), (1000, 900), (300, 2000)]:
        edges = rng.integers(0, n, (m, 2)).astype(np.int64)
        assert np.array_equal(native.component_labels(n, edges), _scipy_labels(n, edges))
    with pytest.raises(ValueError, match="out of range"):
        native.component_labels(3, np.array([[0, 3]], dtype=np.int64))
    with pytest.raises(TypeError):
        native.component_labels(3, np.array([[0, 1]], dtype=np.int32))


def test_labels_outside_a_byte_take_the_python_path():
    psc = PSC((0.0, 0.0, 0.0), [Split(0, False, (1.0, 0.0, 0.0), (300,))])
    with pytest.raises(PSCError, match="vertex label 300"):
        psc.lod()


@pytest.mark.parametrize("splits,needle", [
    ([Split(0, False, (1.0, 0, 0), (V1,)), Split(2, False, (1.0, 0, 0), (V1,))], "vsid 2 out"),
    ([Split(0, False, (1.0, 0, 0), (V0, 2))], "topo has 2 labels but the star"),
    ([Split(0, False, (1.0, 0, 0), (V1,)), Split(1, False, (1.0, 0, 0), ())],
     "split 1: split of vertex 1: topo has 0 labels but the star"),
    ([Split(0, False, (1.0, 0, 0), (V1,)), Split(0, False, (0, 1.0, 0), (V0, E3))],
     "rule 1: star edge 0 is E3 but the vertex is V0"),
    ([Split(0, False, (1.0, 0, 0), (V1,)), Split(0, False, (0, 1.0, 0), (V1, E3)),
      Split(0, True, (0.1, 0.1, 0), (V1, E1, E0, F0))], "rule 2: star triangle 0 is F0"),
])
def test_replay_errors_read_as_the_reference(splits, needle):
    psc = PSC((0.0, 0.0, 0.0), splits)
    messages = []
    for name in core.IMPLEMENTATIONS:
        with core.use(name), pytest.raises(PSCError, match=needle) as info:
            psc.lod()
        messages.append(str(info.value))
    assert len(set(messages)) == 1


# ----------------------------------------------------------- malformed input
V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
E = np.array([[0, 1], [0, 2], [1, 2]], dtype=np.int64)
T = np.array([[0, 1, 2]], dtype=np.int64)
ARGS = ((0.0, 1.0, 1.0), 0.7, 0.2, 1.0, 0, 0.0, 8)


@pytest.mark.parametrize("vertices,edges,triangles,error,needle", [
    (V.astype(np.float32), E, T, TypeError, "incompatible"),
    (V, E.astype(np.int32), T, TypeError, "incompatible"),
    (V[:, :2].copy(), E, T, TypeError, "incompatible"),
    (V.T, E, T, TypeError, "incompatible"),  # not C-contiguous
    (V.tolist(), E, T, TypeError, "incompatible"),
    (np.where(np.eye(3, dtype=bool), np.nan, V), E, T, ValueError, "NaN"),
    (V, np.array([[0, 1], [0, 2], [1, 5]]), T, ValueError, "out of range"),
    (V, np.array([[0, 1], [0, 2], [-1, 2]]), T, ValueError, "out of range"),
    (V, E, np.array([[0, 1, 7]]), ValueError, "out of range"),
    (V, np.array([[1, 0], [0, 2], [1, 2]]), T, ValueError, "not sorted"),
    (V, np.array([[0, 2], [0, 1], [1, 2]]), T, ValueError, "not unique and sorted"),
    (V, E[:2].copy(), T, ValueError, "closure"),
    (np.zeros((0, 3)), np.zeros((0, 2), np.int64), np.zeros((0, 3), np.int64), ValueError,
     "empty"),
])
def test_malformed_arrays_raise_python_errors(vertices, edges, triangles, error, needle):
    with pytest.raises(error, match=needle):
        native.GSlimRun(vertices, edges, triangles, *ARGS)


def test_malformed_arguments_raise_python_errors():
    with pytest.raises(ValueError, match="tie_break"):
        native.GSlimRun(V, E, T, (0.0, 1.0, 1.0), 0.7, 0.2, 1.0, 7, 0.0, 8)
    with pytest.raises(TypeError):
        native.GSlimRun(V, E, T, (0.0, 1.0), 0.7, 0.2, 1.0, 0, 0.0, 8)
    with pytest.raises(ValueError, match="out of range"):
        native.vertex_quadrics(V, np.array([[0, 9]]), np.zeros((0, 3), np.int64),
                               (0.0, 1.0, 1.0), 0.7)
    run = native.GSlimRun(V, E, T, *ARGS)
    with pytest.raises(ValueError, match="distinct vertex ids"):
        run.add_pairs(np.array([[0, 0]], dtype=np.int64))
    with pytest.raises(ValueError, match="distinct vertex ids"):
        run.add_pairs(np.array([[0, 3]], dtype=np.int64))
    with pytest.raises(ValueError, match="not reached one vertex"):
        run.to_splits()
    with pytest.raises(ValueError, match="out of range"):
        run.roots(np.array([5], dtype=np.int64))


def test_malformed_split_arrays_raise_python_errors():
    args = SplitArrays.from_splits([Split(0, False, (1.0, 0.0, 0.0), (V1,))]).native_args((0, 0, 0))
    root, vsid, midpoint, offset, topo, offsets = args
    with pytest.raises(ValueError, match="disagree in length"):
        native.replay(root, vsid, midpoint, offset, topo, np.array([0], np.int64), 1, True)
    with pytest.raises(ValueError, match="outside topo"):
        native.replay(root, vsid, midpoint, offset, topo, np.array([0, 9], np.int64), 1, True)
    with pytest.raises(ValueError, match="n_splits out of range"):
        native.replay(*args, 5, True)
    with pytest.raises(TypeError):
        native.replay(root, vsid.astype(np.int32), midpoint, offset, topo, offsets, 1, True)
    with pytest.raises(ValueError, match="not finite"):
        native.replay(root, vsid, midpoint, np.array([[np.nan, 0, 0]]), topo, offsets, 1, True)
    with pytest.raises(ValueError, match="vsid -3 out of range"):
        native.replay(root, np.array([-3]), midpoint, offset, topo, offsets, 1, True)


def test_front_end_rejects_nan_in_both(implementation):
    sc = SimplicialComplex.from_simplices([[0, 0, 0], [np.nan, 0, 0]], [[0, 1]])
    with pytest.raises(ValueError, match="NaN"):
        encode(sc)


# ---------------------------------------------------------------- fallback
BLOCK_CORE = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == "armesh.geometry._gslim_core":
            raise ImportError("blocked by the test")
sys.meta_path.insert(0, Block())
"""


def test_without_the_core_the_reference_runs_with_one_warning_line():
    code = BLOCK_CORE + (
        "from armesh.geometry import core, gslim; from armesh.geometry.io import load\n"
        "assert core.selected() == 'python' and core.native() is None\n"
        "sc, _ = load(sys.argv[1]); run = gslim.GSlim(sc); run.run(1)\n"
        "print(type(run).__name__, len(run.to_psc().splits))\n")
    proc = subprocess.run([sys.executable, "-c", code, str(SMALL_MESHES[0])],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split()[0] == "ReferenceGSlim"
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "not built" in lines[0] and "Python reference" in lines[0]


def test_use_switches_implementation():
    with core.use("python"):
        assert core.native() is None and core.selected() == "python"
    assert core.native() is native
    with pytest.raises(ValueError):
        with core.use("fortran"):
            pass


def test_cache_key_hashes_the_core_sources():
    from armesh.data.preprocess import code_files

    names = {path.name for path in code_files()}
    csrc = Path(core.__file__).parent / "csrc"
    sources = {p.name for p in csrc.iterdir() if p.suffix in (".cpp", ".hpp")}
    assert {"gslim.cpp", "quadrics.cpp", "replay.cpp", "module.cpp"} <= sources <= names


@pytest.mark.parametrize("path", SMALL_MESHES[:4], ids=mesh_id)
def test_viewer_timeline_as_the_reference(path):
    from armesh.eval.viewer import timeline

    psc = encode(load(path)[0])
    ours = timeline(psc)
    with core.use("python"):
        reference = timeline(psc)
    assert ours.keys() == reference.keys()
    for key in ours:
        assert ours[key].dtype == reference[key].dtype, key
        assert np.array_equal(ours[key], reference[key]), key
