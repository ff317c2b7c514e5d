"""The compiled OBJ reader against the reference (io._read_obj_reference): the same
arrays, bit for bit, on every shared mesh and on unusual but valid files; the same
MeshError, word for word, on malformed ones (the reference words them: the compiled
reader hands every file it does not read cleanly back to it)."""

import pytest

from armesh.geometry import core, io

from conftest import ALL_MESHES, mesh_id

native = core.native()
if native is None:  # CI builds the core; a missing one is a failure there, not a skip
    pytest.fail("the compiled geometric core is not built", pytrace=False)


def read_with(implementation, path):
    with core.use(implementation):
        return io.read_arrays(path)


def assert_same_arrays(a, b):
    for x, y in zip(a, b, strict=True):
        assert x.dtype == y.dtype and x.shape == y.shape
        assert x.tobytes() == y.tobytes()


OBJ_MESHES = [p for p in ALL_MESHES if p.suffix == ".obj"]


@pytest.mark.parametrize("path", OBJ_MESHES, ids=mesh_id)
def test_shared_meshes_read_fast_and_the_same(path):
    assert native.read_obj(path.read_bytes()) is not None  # the fast path reads them all
    assert_same_arrays(read_with("native", path), read_with("python", path))


VALID = {
    "crlf": "v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n",
    "lone-cr": "v 0 0 0\rv 1 0 0\r\rv 0 1 0\rf 1 2 3",
    "blanks": "\tv  0\t0 0  \n\fv 1 0 0\x0b\nv 0 1 0\nf\t1 2 3\n\n   \n",
    "no-final-newline": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3",
    "extra-columns": "v 0 0 0 1 0 0\nv 1 0 0 0.5 0.5 0.5 junk\nv 0 1 0\nf 1 2 3\n",
    "slashes": "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3//1\nf 1/ 2 3\n",
    "relative-and-signs": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nf +1 +2 003\n",
    "polygons": "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 2 0\nf 1 2 3 4 5\nf 5 4 3 2\n",
    "lines-and-points": "v 0 0 0\nv 1 0 0\nv 2 0 0\nl 1 2 3\nl 3 1\np 1 2\np\np 3\n",
    "numbers": ("v .5 5. -0\nv 1e3 1E-3 +2.5e+2\nv 0.1000000000000000055511151231257827 "
                "4.9e-324 123456789012345678901234567890\nv -1.5E-0 2.2250738585072011e-308 "
                "1.7976931348623157e308\nf 1 2 3\nf 2 3 4\n"),
    "comments-and-other-kinds": ("# v 9 9\n#f 1 2 3\nmtllib m.mtl\no thing\ng group\n"
                                 "usemtl red\ns 1\nv 0 0 0\nv 1 0 0\nv 0 1 0\nV 5 5 5\n"
                                 "vp 1 2\nF 1 2\nf 1 2 3\n"),
    "points-only": "v 0 0 0\nv 1 0 0\n",
    # forms only the reference reads (the compiled reader hands them back): the same arrays
    "underscores": "v 1_0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "nan-and-inf": "v nan 0 0\nv inf 0 0\nv -Infinity 1 0\nf 1 2 3\n",
    "overflow": "v 1e999 1e-999 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "unicode-comment": "# caf\u00e9 \u2014 fa\u00e7ade\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "unicode-whitespace": "v\u00a00 0 0\nv 1\u20030 0\nv 0 1 0\nf 1 2 3\n",
    "bom": "\ufeffv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\n",  # line 1: kind "\\ufeffv"
    "unicode-digits": "v \u0661 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 \u0663\n",
    "separator-controls": "v 0\x1c0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "comment-after-face": "v 0 0 0\nv 1 0 0 # x\nv 0 1 0\nf 1 2 3 # a comment\nl 1 2#c\n",
    "line-continuation": "v 0 0 \\\n0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2\\\n3 \\\r\n4\n",
    "continuation-at-end": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 \\",
    "comment-lines": "## header ##\n#v 9 9 9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "backslash-inside-lines": "mtllib C:\\m\\a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0 \\x\nf 1 2 3\n",
}


@pytest.mark.parametrize("name", sorted(VALID))
def test_unusual_valid_files_read_the_same(tmp_path, name):
    path = tmp_path / "m.obj"
    path.write_bytes(VALID[name].encode("utf-8"))
    assert_same_arrays(read_with("native", path), read_with("python", path))


def test_fast_path_hands_back_what_only_the_reference_reads():
    assert native.read_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n") is not None
    assert native.read_obj(VALID["comment-lines"].encode()) is not None
    assert native.read_obj(b"mtllib C:\\m\\a.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n") is not None
    for text in (VALID["underscores"], VALID["nan-and-inf"], VALID["overflow"],
                 VALID["unicode-comment"], VALID["bom"], VALID["comment-after-face"],
                 VALID["line-continuation"]):
        assert native.read_obj(text.encode("utf-8")) is None


def test_continued_lines_and_trailing_comments_read_as_the_joined_line(tmp_path):
    """A backslash joins a line to the next (with a space: '2\\' + '3' is two corners),
    and '#' ends a line anywhere, as in the files exporters write."""
    path = tmp_path / "m.obj"
    path.write_text(VALID["line-continuation"])
    vertices, edges, triangles = io.read_arrays(path)
    assert vertices.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]
    assert triangles.tolist() == [[0, 1, 2], [0, 2, 3]] and edges.size == 0
    path.write_text(VALID["comment-after-face"])
    vertices, edges, triangles = io.read_arrays(path)
    assert len(vertices) == 3 and triangles.tolist() == [[0, 1, 2]]
    assert edges.tolist() == [[0, 1]]


def test_an_error_in_a_continued_line_names_its_first_line(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text(MALFORMED["continued-into-error"])
    with pytest.raises(io.MeshError, match=r"m\.obj:4: vertex index 9 out of range"):
        io.read_arrays(path)


MALFORMED = {
    "short-v": "v 0 0\nf 1 2 3\n",
    "bad-number": "v 0 0 0\nv 1 x 0\nv 0 1 0\nf 1 2 3\n",
    "index-out-of-range": "v 0 0 0\nv 1 0 0\nf 1 2 9\n",
    "index-zero": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
    "relative-too-far": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n",
    "forward-reference": "v 0 0 0\nf 1 2 3\nv 1 0 0\nv 0 1 0\n",
    "huge-index": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n",
    "two-corners": "v 0 0 0\nv 1 0 0\nf 1 2\n",
    "one-point-line": "v 0 0 0\nl 1\n",
    "bare-l": "v 0 0 0\nl\n",
    "letters-in-face": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf a b c\n",
    "empty-before-slash": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 /2 3\n",
    "continued-into-error": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 \\\n9\n",
    "comment-cuts-vertex": "v 0 0 # 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    "continued-comment": "v 0 0 0\nv 1 0 0\n# c \\\nv 0 1 0\nf 1 2 3\n",
    "crlf-error-line": "v 0 0 0\r\nv 1 0 0\r\n\r\nf 1 2 7\r\n",
    "lone-cr-error-line": "v 0 0 0\rv 1 0 0\r\rf 1 2 7\r",
    "non-ascii-error": "# \u00e9\nv 0 0 0\nf 1 2 3\n",
    "no-vertices": "# nothing\nvn 0 0 1\n",
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_files_fail_with_the_same_error(tmp_path, name):
    path = tmp_path / "bad.obj"
    path.write_bytes(MALFORMED[name].encode("utf-8"))
    errors = []
    for implementation in ("native", "python"):
        with core.use(implementation), pytest.raises(io.MeshError) as info:
            io.load(path)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
    assert str(path) in errors[0]


def _mutated(text, rng, alphabet):
    chars = list(text)
    for _ in range(rng.randint(1, 4)):
        i = rng.randrange(len(chars) + 1)
        op = rng.random()
        if op < 0.4 and chars:
            chars[min(i, len(chars) - 1)] = rng.choice(alphabet)
        elif op < 0.7:
            chars.insert(i, rng.choice(alphabet))
        elif chars:
            del chars[min(i, len(chars) - 1)]
    return "".join(chars)


def _outcome(path, implementation):
    with core.use(implementation):
        try:
            return tuple((a.dtype.str, a.shape, a.tobytes()) for a in io.read_arrays(path))
        except io.MeshError as exc:
            return str(exc)


def test_mutated_files_read_or_fail_the_same(tmp_path):
    import random

    rng = random.Random(0)
    base = ("v 0 0 0\nv 1 0 0\nv 0 1.5 0\nv 1e-3 -2 3\nf 1 2 3\nf 1/1 3/2 4//3\nl 1 2 4\n"
            "p 3\nvn 0 0 1\n# c\n")
    path = tmp_path / "m.obj"
    for _ in range(300):
        path.write_bytes(_mutated(base, rng, "0123456789 \t\n\r/-+.eEfvlpn#x_\x0b\x0c\xe9\\")
                         .encode("utf-8"))
        assert _outcome(path, "native") == _outcome(path, "python")
