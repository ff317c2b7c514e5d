"""The OFF, STL and ASCII PLY readers: the same arrays as trimesh (or as the OBJ reader)
where a file is whole, and an error naming the file wherever it is cut short (trimesh
returns fewer elements there)."""

import re
import warnings

import numpy as np
import pytest
import trimesh

from armesh.geometry.io import MeshError, load, read_arrays

from conftest import SHARED_MESHES

PLY_HEADER = ("ply\nformat ascii 1.0\ncomment a test\nelement vertex 4\nproperty float x\n"
              "property float y\nproperty float z\nelement face 2\n"
              "property list uchar int vertex_indices\nend_header\n")
PLY_BODY = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2\n"


@pytest.fixture(scope="module")
def suzanne():
    return trimesh.load(SHARED_MESHES / "suzanne.obj", process=False, force="mesh")


def exported(mesh, **options) -> bytes:
    data = mesh.export(**options)
    return data.encode() if isinstance(data, str) else data


def assert_each_is_an_error(path, texts, match):
    """Each text, written to `path`, fails to load with a MeshError naming the file."""
    for text in texts:
        path.write_text(text)
        with pytest.raises(MeshError, match=match) as info:
            load(path)
        assert str(path) in str(info.value)


def trimesh_arrays(path):
    loaded = trimesh.load(str(path), process=False, force="mesh")
    return np.asarray(loaded.vertices, dtype=np.float64), np.asarray(loaded.faces)


@pytest.mark.parametrize("file_type", ["stl", "stl_ascii"])
def test_a_whole_stl_reads_as_trimesh_reads_it(tmp_path, suzanne, file_type):
    path = tmp_path / "suzanne.stl"
    path.write_bytes(exported(suzanne, file_type=file_type))
    vertices, edges, triangles = read_arrays(path)
    expected_vertices, expected_triangles = trimesh_arrays(path)
    assert len(triangles) == len(suzanne.faces) and len(edges) == 0
    assert np.array_equal(vertices, expected_vertices)
    assert np.array_equal(triangles, expected_triangles)


def test_a_whole_ascii_ply_reads_as_trimesh_reads_it(tmp_path, suzanne):
    path = tmp_path / "suzanne.ply"
    path.write_bytes(exported(suzanne, file_type="ply", encoding="ascii"))
    assert b"format ascii" in path.read_bytes()[:200]
    vertices, _, triangles = read_arrays(path)
    expected_vertices, expected_triangles = trimesh_arrays(path)
    # trimesh rounds the text to the declared float32; the reader keeps what it says
    assert np.allclose(vertices, expected_vertices, rtol=1e-7, atol=0)
    assert np.abs(vertices - suzanne.vertices).max() < 1e-6  # 8 decimals in the text
    assert np.array_equal(triangles, expected_triangles)


def test_ascii_ply_polygons_and_other_properties_read_as_the_obj_reader_reads_them(tmp_path):
    """Extra vertex and face properties and an element the reader drops, in either
    order, around a quad and a pentagon: the OBJ reader's fan from the first corner."""
    ply = tmp_path / "m.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 5\nproperty float nx\nproperty float x\n"
        "property float y\nproperty float z\nproperty uchar red\nelement material 1\n"
        "property list uchar float ambient\nelement face 2\nproperty uchar flags\n"
        "property list uchar uint vertex_index\nend_header\n"
        "9 0 0 0 1\n9 1 0 0 2\n9 1 1 0 3\n9 0 1 0 4\n9 0.5 2 0 5\n"
        "3 0.1 0.2 0.3\n"
        "7 4 0 1 2 3\n7 5 3 2 4 0 1\n")
    obj = tmp_path / "m.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 2 0\n"
                   "f 1 2 3 4\nf 4 3 5 1 2\n")
    for got, want in zip(read_arrays(ply), read_arrays(obj)):
        assert np.array_equal(got, want)


def test_every_cut_of_an_ascii_ply_is_an_error_naming_the_file(tmp_path):
    text = PLY_HEADER + PLY_BODY
    body = len(PLY_HEADER)
    cuts = [i for i in range(body, len(text)) if text[i] in " \n"]
    assert len(cuts) == 20
    path = tmp_path / "cut.ply"
    # the last cut only drops the final newline
    assert_each_is_an_error(path, [text[:cut] for cut in cuts[:-1]], "truncated")
    path.write_text(text)
    assert load(path, normalize=False)[0].n_triangles == 2


def test_ascii_ply_values_past_the_headers_counts_are_an_error(tmp_path):
    path = tmp_path / "long.ply"
    path.write_text(PLY_HEADER + PLY_BODY + "7 7 7\n")
    with pytest.raises(MeshError, match="3 values after the last element"):
        load(path)


@pytest.mark.parametrize("body,needle", [
    ("0 0 0\n1 0 0\n0 1 0\n1 1 x\n3 0 1 2\n3 1 3 2\n", "vertex value is not a number"),
    ("0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n2 1 3\n", "fewer than 3 corners"),
    ("0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 2.5\n", "is not an integer"),
    ("0 0 0\n1 0 0\n0 1 0\n1 1 0\n3 0 1 2\n3 1 3 9\n", "out of range"),
])
def test_broken_ascii_ply_values_are_named(tmp_path, body, needle):
    path = tmp_path / "bad.ply"
    path.write_text(PLY_HEADER + body)
    with pytest.raises(MeshError, match=needle):
        load(path)


def test_a_ply_header_without_coordinates_is_an_error(tmp_path):
    path = tmp_path / "m.ply"
    path.write_text(PLY_HEADER.replace("property float z\n", "") + "0 0\n" * 4)
    with pytest.raises(MeshError, match="no z property"):
        load(path)


def test_every_cut_of_a_binary_stl_is_an_error_naming_the_file(tmp_path, suzanne):
    data = exported(suzanne, file_type="stl")
    for cut in [0, 10, 83, 84, 85, 134, len(data) // 2, len(data) - 1]:
        path = tmp_path / "cut.stl"
        path.write_bytes(data[:cut])
        with pytest.raises(MeshError) as info:
            load(path)
        assert str(path) in str(info.value)
        if cut >= 84:
            assert f"declares {len(suzanne.faces)} triangles" in str(info.value)


def test_a_binary_stl_whose_header_starts_with_solid_is_read_as_binary(tmp_path, suzanne):
    data = bytearray(exported(suzanne, file_type="stl"))
    data[:20] = b"solid exported by X "
    path = tmp_path / "solid_header.stl"
    path.write_bytes(bytes(data))
    assert len(read_arrays(path)[2]) == len(suzanne.faces)
    path.write_bytes(bytes(data[:-7]))  # cut short: still binary, and said so
    with pytest.raises(MeshError, match="truncated binary STL"):
        load(path)


def test_every_cut_of_an_ascii_stl_inside_a_facet_is_an_error(tmp_path):
    box = trimesh.creation.box()
    text = exported(box, file_type="stl_ascii").decode()
    facets = [(m.start(), m.end()) for m in re.finditer(r"facet normal.*?endfacet", text, re.S)]
    cuts = [i for start, end in facets for i in range(start + 1, end) if text[i] in " \n"]
    path = tmp_path / "cut.stl"
    assert_each_is_an_error(path, [text[:cut] for cut in cuts[::5]], "truncated|malformed")
    path.write_text(text[:facets[5][1]] + "\n")  # six whole facets, no endsolid: they read
    assert load(path, normalize=False)[0].n_triangles == 6
    path.write_text(text)
    assert load(path, normalize=False)[0].n_triangles == 12


def test_an_ascii_stl_facet_with_two_vertices_is_named(tmp_path):
    path = tmp_path / "m.stl"
    path.write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                    "endloop\nendfacet\nendsolid t\n")
    with pytest.raises(MeshError, match="facet 1 does not have 3 vertices"):
        load(path)


def test_an_ascii_stl_of_two_solids_in_any_case_reads_every_facet(tmp_path):
    """Off the common layout (two solids, upper-case keywords, a facet on few lines):
    the general reader gives what the fast one gives for each solid alone."""
    box = exported(trimesh.creation.box(), file_type="stl_ascii").decode()
    other = ("SOLID b\nFACET NORMAL 0 0 1 OUTER LOOP VERTEX 0 0 0 VERTEX 1 0 0\n"
             "VERTEX 0 1 0 ENDLOOP ENDFACET\nENDSOLID b\n")
    for name, text in [("box.stl", box), ("other.stl", other), ("both.stl", box + other)]:
        (tmp_path / name).write_text(text)
    both = read_arrays(tmp_path / "both.stl")[0]
    parts = [read_arrays(tmp_path / name)[0] for name in ("box.stl", "other.stl")]
    assert len(both) == 3 * 13 and np.array_equal(both, np.concatenate(parts))


OFF_VERTICES = ["0 0 0", "1 0 0", "0 1 0", "1 1 0", "0.5 2 0"]
OFF_FACES = ["4 0 1 3 2", "3 2 3 4"]
OBJ_TWIN = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 0.5 2 0\nf 1 2 4 3\nf 3 4 5\n"


def off_text(keyword="OFF", extra="", face_extra=("", ""), counts_line=True):
    head = f"{keyword}\n5 2 0\n" if counts_line else f"{keyword} 5 2 0\n"
    vertices = "".join(f"{v}{extra}\n" for v in OFF_VERTICES)
    faces = "".join(f"{f}{c}\n" for f, c in zip(OFF_FACES, face_extra))
    return head + vertices + faces


@pytest.mark.parametrize("text", [
    off_text(),
    off_text("NOFF", " 0 0 1"),
    off_text("COFF", " 255 0 0 255"),
    off_text("COFF", " 1.0 0.5 0.0"),
    off_text("STOFF", " 0.25 0.75"),
    off_text("CNOFF", " 0 0 1 0.1 0.2 0.3 1.0"),
    off_text(face_extra=(" 255 0 0", " 0.1 0.2 0.3 0.4")),
    off_text(face_extra=(" 7", "")),
    off_text(counts_line=False),
    off_text().replace("OFF\n5", "OFF5"),  # ModelNet's glued header
    off_text().replace("OFF\n", ""),  # the keyword is optional
    off_text().replace("0 0 0\n1 0 0\n0 1 0\n", "0 0 0 1 0 0\n0 1 0\n"),  # a stream
    off_text().replace("5 2 0\n0 0 0\n", "5 2 0 0 0 0\n"),  # from the counts' line on
    "\ufeff" + off_text(),  # a byte-order mark
    "# a comment\n" + off_text().replace("\n3 2", "\n\n# faces\n3 2").replace(
        "1 1 0\n", "1 1 0  # the fourth\n"),
], ids=["plain", "normals", "rgba255", "rgb01", "texture", "all", "face-rgb", "face-index",
        "one-line-header", "modelnet", "no-keyword", "stream", "stream-from-counts", "bom",
        "comments"])
def test_off_variants_read_as_the_obj_reader_reads_their_twin(tmp_path, text):
    (tmp_path / "m.off").write_text(text)
    (tmp_path / "m.obj").write_text(OBJ_TWIN)
    for got, want in zip(read_arrays(tmp_path / "m.off"), read_arrays(tmp_path / "m.obj")):
        assert np.array_equal(got, want)


def test_every_cut_of_an_off_file_at_a_line_end_is_an_error(tmp_path):
    lines = off_text("COFF", " 255 0 0 255").splitlines(keepends=True)
    assert_each_is_an_error(tmp_path / "cut.off",
                            ["".join(lines[:cut]) for cut in range(1, len(lines))], "truncated")


@pytest.mark.parametrize("text,needle", [
    (off_text() + "3 0 1 2\n", "1 line after the last face the header declares"),
    (off_text().replace("4 0 1 3 2", "2 0 1"), "a face with 2 corners"),
    (off_text().replace("4 0 1 3 2", "4 0 1 3"), "a face of 4 corners lists 3"),
    (off_text().replace("4 0 1 3 2", "4 0 1 3 2 1 1 1 1 1"), "5 values after a face's 4"),
    (off_text().replace("4 0 1 3 2", "4 0 1 3 x"), "must be integers"),
    (off_text().replace("1 1 0", "1 x 0"), "vertex value is not a number"),
    (off_text("COFF"), "a colored vertex needs 6 or more values"),
    (off_text().replace("0 0 0\n", "0 0 0 7\n"), "the vertices end inside the line"),
    (off_text("4OFF"), "4OFF files"),
    (off_text("MOFF"), "not an OFF header"),
    (off_text().replace("5 2 0", "5 two 0"), "expected the counts"),
], ids=["extra-line", "two-corners", "short-face", "long-face", "face-word", "vertex-word",
        "colorless-coff", "stream-misfit", "4d", "keyword", "counts"])
def test_broken_off_files_are_named(tmp_path, text, needle):
    path = tmp_path / "bad.off"
    path.write_text(text)
    with pytest.raises(MeshError, match=needle) as info:
        load(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("suffix,options", [
    (".off", {"file_type": "off"}), (".ply", {"file_type": "ply", "encoding": "ascii"}),
    (".stl", {"file_type": "stl"}), (".stl", {"file_type": "stl_ascii"}),
], ids=["off", "ply", "stl", "stl-ascii"])
def test_a_mangled_file_gives_a_mesh_or_a_mesh_error_and_nothing_else(tmp_path, suzanne,
                                                                        suffix, options):
    """Bytes cut, inserted and overwritten at random (a fixed seed): never another
    exception, and never a warning (a NaN is `check_arrays`' to name)."""
    rng = np.random.default_rng(0)
    original = exported(suzanne, **options)
    alphabet = np.frombuffer(b" \n0123456789-.eEnaNfoOsSlLidvx#\x00\xff", dtype=np.uint8)
    path = tmp_path / f"mangled{suffix}"
    for _ in range(150):
        data = bytearray(original)
        for _ in range(int(rng.integers(1, 4))):
            at = int(rng.integers(len(data) if rng.random() < 0.7 else min(len(data), 300)))
            kind = rng.random()
            if kind < 0.3:
                del data[at:at + int(rng.integers(1, 40))]
            elif kind < 0.7:
                data[at:at] = rng.choice(alphabet, int(rng.integers(1, 5))).tobytes()
            else:
                data = data[:at] or bytearray(b"x")
        path.write_bytes(bytes(data))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                load(path)
            except MeshError:
                pass


def _binary_stl_of_snans():
    records = np.zeros(1, dtype=[("normal", "<f4", 3), ("corners", "<u4", (3, 3)),
                                 ("attribute", "<u2")])
    records["corners"] = 0x7F800001  # float32 signalling NaN: its cast to float64 warns
    return bytes(80) + np.uint32(1).tobytes() + records.tobytes()


def _binary_ply_of_snans():
    header = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
              b"property float y\nproperty float z\nelement face 1\n"
              b"property list uchar int vertex_indices\nend_header\n")
    vertices = np.full((3, 3), 0x7F800001, dtype="<u4")  # read by trimesh, cast to float64
    face = np.uint8(3).tobytes() + np.arange(3, dtype="<i4").tobytes()
    return header + vertices.tobytes() + face


@pytest.mark.parametrize("suffix,make", [(".stl", _binary_stl_of_snans),
                                         (".ply", _binary_ply_of_snans)], ids=["stl", "ply"])
def test_a_signalling_nan_in_a_binary_file_is_named_without_a_warning(tmp_path, suffix, make):
    path = tmp_path / f"snan{suffix}"
    path.write_bytes(make())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(MeshError, match="NaN or infinite"):
            load(path)
