import struct
import time
import zlib

import numpy as np
import pytest

import armesh.eval.render as rmod
from armesh.geometry.complex import SimplicialComplex
from armesh.eval.render import (BACKGROUND, FID_VIEWS, backend_name, contact_sheet, lod_strip,
                           normalization, render, save_png)

HAVE_GL = backend_name() == "gl"
BACKENDS = ["numpy", pytest.param("gl", marks=pytest.mark.skipif(
    not HAVE_GL, reason=f"no headless GL context: {rmod._GL['error']}"))]
BG = np.array(BACKGROUND, dtype=np.uint8)


def cube():
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
             [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return SimplicialComplex.from_simplices(v, None, faces)


def not_background(img):
    return np.any(img != BG, axis=-1)


def read_png(path):
    """Decode an 8-bit, non-interlaced PNG with filter type 0 rows (what save_png writes)."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + body) & 0xFFFFFFFF
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    w, h, depth, color_type = header[:4]
    channels = {0: 1, 2: 3, 6: 4}[color_type]
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + w * channels)
    assert depth == 8 and np.all(raw[:, 0] == 0)
    return raw[:, 1:].reshape(h, w, channels)


@pytest.mark.parametrize("backend", BACKENDS)
def test_cube_background_corners_shape_in_middle(backend):
    img = render(cube(), backend=backend)
    assert img.shape == (256, 256, 3) and img.dtype == np.uint8
    for corner in (img[:8, :8], img[:8, -8:], img[-8:, :8], img[-8:, -8:]):
        assert np.all(corner == BG)
    middle = img[96:160, 96:160]
    assert np.all(not_background(middle))
    # shaded, not flat: at least three visible faces of different brightness
    assert len(np.unique(middle.reshape(-1, 3), axis=0)) >= 3
    assert middle.min() > 40  # nothing black


@pytest.mark.parametrize("backend", BACKENDS)
def test_lone_edge_and_lone_point_are_visible(backend):
    edge = SimplicialComplex.from_simplices([[0, 0, 0], [1, 0.3, 0.2]], [[0, 1]])
    point = SimplicialComplex.from_simplices([[0.2, 0.4, 0.1]])
    assert len(edge.isolated_edges()) == 1 and len(point.isolated_points()) == 1
    e_img, p_img = render(edge, backend=backend), render(point, backend=backend)
    assert not_background(e_img).sum() > 150  # a cylinder about 140 px long
    assert not_background(p_img).sum() > 15  # a sphere about 7 px across
    assert not_background(p_img)[120:136, 120:136].any()  # in the middle
    # and beside a large surface, drawn in their own colours
    v = np.concatenate([cube().vertices, [[2, 0, 0], [2, 1, 1], [-1, 1, 0]]])
    mixed = SimplicialComplex.from_simplices(v, [[8, 9]], cube().triangles)
    img = render(mixed, backend=backend).astype(int)
    orange = (img[..., 0] - img[..., 2] > 60)
    blue = (img[..., 2] - img[..., 0] > 60)
    assert orange.sum() > 50 and blue.sum() > 10


@pytest.mark.parametrize("backend", BACKENDS)
def test_views_differ_and_fid_views(backend):
    sc = SimplicialComplex.from_simplices(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], None,
        [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 4]])
    imgs = render(sc, 96, views="fid", backend=backend)
    assert imgs.shape == (len(FID_VIEWS), 96, 96, 3)
    for i in range(len(imgs)):
        for j in range(i + 1, len(imgs)):
            assert not np.array_equal(imgs[i], imgs[j])
    np.testing.assert_array_equal(imgs[0], render(sc, 96, backend=backend))
    np.testing.assert_array_equal(imgs[1], render(sc, 96, views=FID_VIEWS[1], backend=backend))
    assert render(sc, 96, views=[(10, 0), (80, 30)], backend=backend).shape == (2, 96, 96, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_two_sided_triangle_is_lit_from_both_sides(backend):
    tri = SimplicialComplex.from_simplices([[0, 0, 0], [1, 0, 0], [0, 1, 0]], None, [[0, 1, 2]])
    front, back = render(tri, 64, views=[(0, -90), (0, 90)], backend=backend)  # +z and -z
    means = []
    for img in (front, back):
        mask = not_background(img)
        assert mask.sum() > 300
        interior = img[mask]
        assert interior.min() > 60  # not black
        means.append(np.median(interior, axis=0))  # interior colour, not the anti-aliased rim
    np.testing.assert_allclose(means[0], means[1], atol=2)  # the same either side
    # oblique views, from above and below
    for view in ((40, -60), (-40, 120)):
        img = render(tri, 64, views=view, backend=backend)
        assert img[not_background(img)].min() > 60


@pytest.mark.parametrize("backend", BACKENDS)
def test_deterministic(backend, tmp_path):
    sc = cube()
    a, b = render(sc, 128, backend=backend), render(sc, 128, backend=backend)
    assert a.tobytes() == b.tobytes()
    save_png(tmp_path / "a.png", a)
    save_png(tmp_path / "b.png", b)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


@pytest.mark.skipif(not HAVE_GL, reason="no headless GL context")
def test_gl_and_numpy_agree():
    v = np.concatenate([cube().vertices, [[2, 0, 0], [2, 1, 1], [-1, 1, 0]]])
    sc = SimplicialComplex.from_simplices(v, [[8, 9]], cube().triangles)
    gl, npy = render(sc, 128, backend="gl"), render(sc, 128, backend="numpy")
    diff = np.abs(gl.astype(int) - npy.astype(int))
    assert diff.mean() < 1.0 and (diff.max(axis=-1) > 40).mean() < 0.01


def test_auto_falls_back_to_numpy(monkeypatch):
    monkeypatch.setattr(rmod, "_gl", lambda: None)
    assert backend_name() == "numpy"
    img = render(cube(), 48)
    assert img.shape == (48, 48, 3) and not_background(img).any()
    with pytest.raises(RuntimeError, match="no headless GL"):
        render(cube(), 48, backend="gl")


def test_empty_complex_and_bad_arguments():
    empty = SimplicialComplex.from_simplices(np.zeros((0, 3)))
    assert np.all(render(empty, 32) == BG)
    with pytest.raises(ValueError):
        render(cube(), 32, views="sideways")
    with pytest.raises(ValueError):
        render(cube(), 32, views=[(1, 2, 3)])
    with pytest.raises(ValueError):
        render(cube(), 32, backend="vulkan")
    with pytest.raises(TypeError):
        render("cube", 32)
    assert render(cube(), (40, 64), supersample=1).shape == (40, 64, 3)


def test_normalization_scales_the_longest_side_and_only_centres_a_speck():
    sc = SimplicialComplex.from_simplices([[0, 0, 0], [2, 1, 4]])
    center, scale = normalization(sc)
    assert np.array_equal(center, [1, 0.5, 2]) and scale == 0.25
    speck = SimplicialComplex.from_simplices([[0, 0, 0], [1e-13, 0, 0]])
    assert normalization(speck)[1] == 1.0


def test_contact_sheet_shape_and_labels():
    imgs = [np.full((32, 48, 3), i * 40, np.uint8) for i in range(5)]
    sheet = contact_sheet(imgs, columns=3)
    assert sheet.shape == (2 * (32 + 4) + 4, 3 * (48 + 4) + 4, 3) and sheet.dtype == np.uint8
    np.testing.assert_array_equal(sheet[4:36, 4:52], imgs[0])
    np.testing.assert_array_equal(sheet[40:72, 56:104], imgs[4])
    assert np.all(sheet[40:72, 108:156] == BG)  # the empty sixth cell
    gray = contact_sheet([np.zeros((10, 10), np.uint8)], columns=1, pad=0)
    assert gray.shape == (10, 10, 3)
    with pytest.raises(ValueError):
        contact_sheet(imgs, columns=2, labels=["a"])
    pytest.importorskip("PIL")
    labelled = contact_sheet(imgs, columns=3, labels=[f"img {i}" for i in range(5)])
    assert labelled.shape[1] == sheet.shape[1] and labelled.shape[0] > sheet.shape[0]
    band = labelled[36:36 + 18, 4:52]  # under the first image: some dark text
    assert (band.min(axis=-1) < 128).any()


def test_lod_strip_from_complexes_and_replay():
    from armesh.geometry.psc import Replay

    fine = cube()
    coarse = SimplicialComplex.from_simplices(fine.vertices[:3], [[0, 1]])
    root = Replay((0.5, 0.5, 0.5))
    strip = lod_strip([root, coarse, fine], 64, labels=None)
    assert strip.shape == (64 + 8, 3 * (64 + 4) + 4, 3)
    cells = [strip[4:68, 4 + i * 68: 68 + i * 68] for i in range(3)]
    assert all(not_background(c).any() for c in cells)
    assert not_background(cells[0]).sum() < not_background(cells[2]).sum()


def test_save_png_round_trip_atomic(tmp_path):
    img = render(cube(), 40)
    path = tmp_path / "sub" / "cube.png"
    save_png(path, img)
    np.testing.assert_array_equal(read_png(path), img)
    assert sorted(p.name for p in path.parent.iterdir()) == ["cube.png"]
    rgba = np.zeros((3, 5, 4), np.uint8)
    rgba[..., 3] = 255
    save_png(tmp_path / "rgba.png", rgba)
    np.testing.assert_array_equal(read_png(tmp_path / "rgba.png"), rgba)
    with pytest.raises(ValueError):
        save_png(tmp_path / "bad.png", np.zeros((4, 4, 3)))
    assert not (tmp_path / "bad.png").exists()
    pil = pytest.importorskip("PIL.Image")
    np.testing.assert_array_equal(np.asarray(pil.open(path)), img)


@pytest.mark.parametrize("backend", BACKENDS)
def test_timing_per_image(backend, capsys):
    from armesh.data.procedural import generate

    sc = generate("chair", 0)
    render(sc, backend=backend)  # warm up (GL context, sphere cache)
    t = time.perf_counter()
    render(sc, backend=backend)
    single = time.perf_counter() - t
    t = time.perf_counter()
    render(sc, views="fid", backend=backend)
    per_view = (time.perf_counter() - t) / len(FID_VIEWS)
    with capsys.disabled():
        print(f"\n[render {backend}] 256x256 chair: {single * 1e3:.1f} ms single, "
              f"{per_view * 1e3:.1f} ms per FID view")


def _render_in_child(_):
    return backend_name(), render(cube(), 64).tobytes()


@pytest.mark.skipif(not HAVE_GL, reason="no headless GL context")
def test_gl_in_forked_child_after_parent_rendered():
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        pytest.skip("no fork")
    parent = render(cube(), 64).tobytes()  # the parent holds a GL context
    pool = mp.get_context("fork").Pool(1)
    try:
        name, child = pool.map_async(_render_in_child, [0]).get(timeout=60)[0]
    finally:
        pool.terminate()
        pool.join()
    assert name == "gl" and child == parent
