import numpy as np
import pytest

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import MeshError, check_arrays, clean, clean_with_map, load, save

from conftest import ALL_MESHES, mesh_id


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_obj_points_lines_polygons_and_unreferenced(tmp_path):
    p = write(tmp_path, "m.obj", """
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 5 5 5
v 7 7 7
v 9 9 9
f 1 2 3 4
l 5 6
p 7
""")
    sc, report = load(p, normalize=False)
    assert sc.n_vertices == 7
    assert sc.simplex_sets()[1] == {(0, 1, 2), (0, 2, 3)}  # fan from the first corner
    assert (4, 5) in sc.simplex_sets()[0]
    assert sc.isolated_points().tolist() == [6]
    assert report.unreferenced_vertices == 0


def test_unreferenced_vertices_dropped_and_counted(tmp_path):
    p = write(tmp_path, "m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 3 3 3\nf 1 2 3\n")
    sc, report = load(p, normalize=False)
    assert sc.n_vertices == 3 and report.unreferenced_vertices == 1


def test_point_cloud_keeps_every_vertex(tmp_path):
    p = write(tmp_path, "cloud.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    sc, _ = load(p, normalize=False)
    assert sc.n_vertices == 3 and len(sc.isolated_points()) == 3 and sc.n_edges == 0


def test_merge_exact_and_tolerance(tmp_path):
    text = ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 0 0\nv 1 1 0\nv 1.0000001 1 0\n"
            "f 1 2 3\nf 4 5 3\nf 6 5 2\n")
    p = write(tmp_path, "m.obj", text)
    sc, report = load(p, normalize=False)
    assert report.merged_vertices == 1 and sc.n_vertices == 5
    sc, report = load(p, normalize=False, merge_tolerance=1e-3)
    assert report.merged_vertices == 2 and sc.n_vertices == 4
    assert report.degenerate_triangles == 1



@pytest.mark.parametrize("tolerance", [0.0, 1e-3])
def test_clean_with_map(tolerance):
    """The vertex map of clean: merged duplicates share an index, dropped ones get -1."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [3, 3, 3], [1, 1e-4, 0],
                  [4, 4, 4], [0, 0, 1]], dtype=float)
    e = np.array([[6, 6], [0, 7], [7, 7]])
    t = np.array([[0, 1, 2], [3, 2, 0], [1, 3, 2], [5, 1, 2]])
    sc, raw_to_clean = clean_with_map(v, e, t, merge_tolerance=tolerance)
    assert clean(v, e, t, merge_tolerance=tolerance).simplex_sets() == sc.simplex_sets()
    assert raw_to_clean[3] == raw_to_clean[1] and raw_to_clean[4] == -1  # unreferenced
    assert (raw_to_clean[5] == raw_to_clean[1]) == (tolerance > 0)
    kept = raw_to_clean >= 0
    assert np.abs(sc.vertices[raw_to_clean[kept]] - v[kept]).max() <= tolerance
    assert sorted(set(raw_to_clean[kept].tolist())) == list(range(sc.n_vertices))
    cloud, cloud_map = clean_with_map(v[:4], np.zeros((0, 2), int), np.zeros((0, 3), int))
    assert cloud.n_vertices == 3 and cloud_map.tolist() == [0, 1, 2, 1]


def test_check_arrays():
    v, e, t = check_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0]], None, [[0, 1, 2]], "<arrays>")
    assert v.dtype == np.float64 and e.shape == (0, 2) and t.dtype == np.int64
    with pytest.raises(MeshError, match="<arrays>: no vertices"):
        check_arrays(np.zeros((0, 3)), None, None, "<arrays>")
    with pytest.raises(MeshError, match="x: 1 vertices have NaN or infinite .* vertex 2"):
        check_arrays([[0, 0, 0], [np.inf, 0, 0]], None, None, "x")
    with pytest.raises(MeshError, match="x: edge index out of range"):
        check_arrays([[0, 0, 0], [1, 0, 0]], [[0, 2]], None, "x")
    with pytest.raises(MeshError, match="x: face index out of range"):
        check_arrays([[0, 0, 0], [1, 0, 0]], None, [[0, 1, -1]], "x")


def test_duplicate_and_degenerate_triangles(tmp_path):
    p = write(tmp_path, "m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 3 2 1\nf 1 1 2\n")
    sc, report = load(p, normalize=False)
    assert sc.n_triangles == 1 and report.duplicate_triangles == 1
    assert report.degenerate_triangles == 1


def test_normalization_unit_cube(tmp_path):
    p = write(tmp_path, "m.obj", "v 10 0 0\nv 14 0 0\nv 10 2 1\nf 1 2 3\n")
    sc, report = load(p)
    assert np.allclose(sc.vertices.min(0), [-0.5, -0.25, -0.125])
    assert np.allclose(sc.vertices.max(0), [0.5, 0.25, 0.125])
    assert report.scale == pytest.approx(0.25)


def test_closure_and_counts(mixed_complex):
    s = mixed_complex.summary()
    assert s["triangles"] == 4 and s["edges"] == 4 * 3 - 3 + 1
    assert s["nonmanifold_edges"] == 1 and s["boundary_edges"] == 8
    assert s["isolated_points"] == 2 and s["isolated_edges"] == 1
    assert s["components"] == 4


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_save_load_round_trip(tmp_path, mixed_complex, suffix):
    path = tmp_path / f"out{suffix}"
    save(path, mixed_complex)
    sc, _ = load(path, normalize=False)
    if suffix == ".obj":
        assert sc.simplex_sets() == mixed_complex.simplex_sets()
        assert np.array_equal(sc.vertices, mixed_complex.vertices)
    else:  # PLY holds triangles only
        assert sc.n_triangles == 4


def test_off_with_quads(tmp_path):
    p = write(tmp_path, "m.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n")
    sc, _ = load(p, normalize=False)
    assert sc.n_triangles == 2


def test_stl_through_trimesh(tmp_path, two_triangles):
    import trimesh

    path = tmp_path / "m.stl"
    trimesh.Trimesh(two_triangles.vertices, two_triangles.triangles).export(path)
    sc, _ = load(path, normalize=False)
    assert sc.n_triangles == 2 and sc.n_vertices == 4


@pytest.mark.parametrize("text,needle", [
    ("", "empty file"),
    ("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
    ("v 0 0 0\nv 1 0 inf\nv 0 1 0\nf 1 2 3\n", "NaN or infinite"),
    ("v 0 0 0\nv 1 0 0\nf 1 2 9\n", "out of range"),
    ("v 0 0\nf 1 2 3\n", "malformed 'v' line"),
    ("# nothing\n", "no vertices"),
])
def test_bad_obj(tmp_path, text, needle):
    p = write(tmp_path, "bad.obj", text)
    with pytest.raises(MeshError, match=needle) as info:
        load(p)
    assert str(p) in str(info.value)


def test_unknown_format_and_missing(tmp_path):
    with pytest.raises(MeshError, match="unknown mesh format"):
        load(write(tmp_path, "m.xyz", "1 2 3"))
    with pytest.raises(MeshError, match="no such file"):
        load(tmp_path / "missing.obj")


def test_truncated_off(tmp_path):
    p = write(tmp_path, "m.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(MeshError, match="truncated"):
        load(p)


def test_corrupt_ply(tmp_path):
    p = tmp_path / "m.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 10\n"
                  b"property float x\nend_header\n\x00\x01")
    with pytest.raises(MeshError, match=str(p)):
        load(p)


@pytest.mark.parametrize("path", ALL_MESHES, ids=mesh_id)
def test_shared_meshes_load(path):
    sc, _ = load(path)
    assert sc.n_triangles > 0
    assert np.isclose(np.ptp(sc.vertices, axis=0).max(), 1.0)
    rebuilt = SimplicialComplex.from_simplices(sc.vertices, sc.edges, sc.triangles)
    assert rebuilt.n_edges == sc.n_edges


def test_glb_through_trimesh(tmp_path, two_triangles):
    import trimesh

    path = tmp_path / "m.glb"
    trimesh.Trimesh(two_triangles.vertices, two_triangles.triangles).export(path)
    sc, _ = load(path, normalize=False)
    assert sc.n_triangles == 2 and np.allclose(np.sort(sc.vertices, 0),
                                               np.sort(two_triangles.vertices, 0), atol=1e-6)


def test_atomic_write_gives_the_usual_permissions(tmp_path):
    """Not mkstemp's 0600: outputs are readable as any file the user creates."""
    import os

    from armesh.geometry.io import atomic_write

    umask = os.umask(0)
    os.umask(umask)
    with atomic_write(tmp_path / "out.txt") as f:
        f.write("x")
    assert (tmp_path / "out.txt").stat().st_mode & 0o777 == 0o666 & ~umask


def test_atomic_write_names_an_output_it_cannot_write(tmp_path):
    """Not "[Errno 21] Is a directory: '.out.x8k2.tmp' -> 'out'": the path the user gave."""
    from armesh.errors import InputError
    from armesh.geometry.io import atomic_write

    with pytest.raises(InputError, match=f"^{tmp_path}: is a folder; give the name"):
        with atomic_write(tmp_path) as f:
            f.write("x")
    blocker = tmp_path / "a_file"
    blocker.write_text("keep")
    with pytest.raises(InputError, match=r"a_file/out.obj: cannot write there \("):
        with atomic_write(blocker / "out.obj") as f:
            f.write("x")
    assert blocker.read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == [
        "a_file"]


@pytest.mark.parametrize("vertices, edges, triangles, needle", [
    # reshape(-1, 3) read this (3, 2) array as two vertices, and int() truncated 2.5 to 2
    ([[0, 0], [1, 0], [0, 1]], None, [[0, 1, 2]], r"vertices must be an \(N, 3\) array"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], None, [[0, 1, 2.5]], "not whole numbers"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], None, [0, 1, 2], r"triangles must be an \(M, 3\)"),
    ([[0, 0, 0], [1, 0, 0]], [[0, 1, 1]], None, r"edges must be an \(M, 2\)"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], None, [[0, 1, 5]], "triangle index out of range"),
    ([[0, 0, 0], [1, 0, 0]], [[True, False]], None, "integer vertex indices, got dtype bool"),
])
def test_from_simplices_refuses_what_it_would_misread(vertices, edges, triangles, needle):
    with pytest.raises(ValueError, match=needle):
        SimplicialComplex.from_simplices(vertices, edges, triangles)


def test_from_simplices_takes_whole_float_indices_and_empty_inputs():
    sc = SimplicialComplex.from_simplices([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [], [[0, 1, 2.0]])
    assert sc.triangles.tolist() == [[0, 1, 2]] and sc.n_edges == 3
    assert SimplicialComplex.from_simplices([], None, None).n_vertices == 0


@pytest.mark.parametrize("vertices, triangles, needle", [
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], r"vertices must be an \(N, 3\) array"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2.5]], "not whole numbers"),
    ([[0, 0, 0, 1], [1, 0, 0, 1], [0, 1, 0, 1]], [[0, 1, 2]], r"got shape \(3, 4\)"),
])
def test_check_arrays_names_arrays_it_would_misread(vertices, triangles, needle):
    """A pickle's (N, 4) vertices were reshaped into other vertices, 2.5 truncated to 2."""
    with pytest.raises(MeshError, match=f"^<pickle>: .*{needle}"):
        check_arrays(vertices, None, triangles, "<pickle>")
