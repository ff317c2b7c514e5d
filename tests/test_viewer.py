"""The level-of-detail viewer: its timeline against a replay of every level, the page it
writes, and that page in headless Chromium (WebGL through SwiftShader, and the Canvas 2D
fallback with WebGL disabled).

The browser tests need Debian's /usr/bin/chromium and the `playwright` package (never
`playwright install`: the system browser is used). Without them they are skipped, unless
CI is set, where they fail instead.
"""

import base64
import io
import json
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED_MESHES

from armesh.geometry import gslim
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.examples import chair
from armesh.geometry.psc import PSC, V1, PSCError, Split
from armesh.eval.viewer import at_level, timeline, viewer_html, write_viewer

CHROMIUM = "/usr/bin/chromium"
BASE_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--no-first-run", "--disable-quic", "--mute-audio",
             "--disable-dev-shm-usage"]
# WebGL on SwiftShader inside the GPU process; without --disable-gpu the compositor
# uses it too, so Chromium never reads the canvas back (which logs a "GPU stall" warning)
WEBGL_ARGS = ["--enable-unsafe-swiftshader", "--use-angle=swiftshader"]
NO_WEBGL_ARGS = ["--disable-gpu", "--disable-webgl"]
VIEWPORT = {"width": 800, "height": 600}
EDGE_RGB = (217, 97, 31)  # viewer.js EDGE
POINT_RGB = (41, 92, 204)  # viewer.js POINT


# ------------------------------------------------------------------ complexes
def mixed():
    """Two triangles, a loose two-edge path and a loose point."""
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.3], [3, 0, 0], [3, 1, 0.5], [4, 2, 0],
         [-1, 2, 1]]
    return SimplicialComplex.from_simplices(v, [[4, 5], [5, 6]], [[0, 1, 2], [1, 3, 2]])


def wires_and_points():
    """Edges and points only: a zigzag, a separate segment and three points."""
    v = [[0, 0, 0], [1, 1, 0], [2, 0, 0.5], [3, 1, 0], [0, 3, 0], [2, 3, 1], [4, 3, 0],
         [1, 2, 1], [3, 2, -1]]
    return SimplicialComplex.from_simplices(v, [[0, 1], [1, 2], [2, 3], [4, 5]], None)


@pytest.fixture(scope="module")
def psc_chair():
    return gslim.encode(chair())


@pytest.fixture(scope="module")
def psc_mixed():
    return gslim.encode(mixed())


@pytest.fixture(scope="module")
def psc_wires():
    return gslim.encode(wires_and_points())


def one_segment():
    """Root and one V1 split: a point at level 0, one edge from x=-1 to x=1 at level 1."""
    return PSC((0.0, 0.0, 0.0), [Split(0, True, (1.0, 0.0, 0.0), (V1,))])


# ------------------------------------------------------------------- timeline
def rows(a):
    """Simplices (rows of vertex ids) as a set of sorted tuples."""
    return set(map(tuple, np.sort(np.asarray(a), axis=1).tolist()))


def assert_matches_every_level(psc):
    """The timeline's state at each level is psc.lod at that level (brute force)."""
    tl = timeline(psc)
    for level in range(psc.n_vertices):
        sc, got = psc.lod(n_vertices=level + 1), at_level(tl, level)
        assert rows(got["triangles"]) == rows(sc.triangles), level
        assert rows(got["edges"]) == rows(sc.edges), level
        assert rows(got["wires"]) == rows(sc.isolated_edges()), level
        assert set(got["points"].tolist()) == set(sc.isolated_points().tolist()), level
        np.testing.assert_array_equal(got["positions"], sc.vertices, err_msg=f"level {level}")
        assert tl["n_triangles"][level] == sc.n_triangles
        assert tl["n_edges"][level] == sc.n_edges


@pytest.mark.parametrize("name", ["psc_chair", "psc_mixed", "psc_wires"])
def test_timeline_matches_every_level(name, request):
    assert_matches_every_level(request.getfixturevalue(name))


def test_timeline_matches_every_level_of_a_real_mesh():
    path = SHARED_MESHES / "woody.obj"
    if not path.exists():
        pytest.skip(f"{path} not present")
    from armesh.geometry.io import load

    psc = gslim.encode(load(path)[0])
    tl = timeline(psc)
    for level, state in enumerate(psc.iter_lods()):  # one pass instead of n replays
        sc, got = state.to_complex(), at_level(tl, level)
        assert rows(got["triangles"]) == rows(sc.triangles), level
        assert rows(got["wires"]) == rows(sc.isolated_edges()), level
        assert set(got["points"].tolist()) == set(sc.isolated_points().tolist()), level
        np.testing.assert_array_equal(got["positions"], sc.vertices)


def test_timeline_layout(psc_chair):
    tl = timeline(psc_chair)
    n = psc_chair.n_vertices
    for kind in ("triangle", "edge", "wire", "point"):
        birth, death = tl[kind + "_birth"], tl[kind + "_death"]
        assert np.all(np.diff(birth) >= 0), f"{kind}s not sorted by birth"
        assert np.all((0 <= birth) & (birth < death) & (death <= n))
    assert np.all(np.diff(tl["position_level"]) >= 0)
    # the root alone is a point at level 0, and one position per new vertex at least
    assert at_level(tl, 0)["points"].tolist() == [0]
    assert len(tl["positions"]) >= n


def test_timeline_of_a_single_vertex():
    tl = timeline(PSC((1.0, 2.0, 3.0), []))
    assert tl["points"].tolist() == [0] and tl["point_death"].tolist() == [1]
    assert len(tl["triangles"]) == len(tl["wires"]) == 0
    assert at_level(tl, 0)["positions"].tolist() == [[1.0, 2.0, 3.0]]


def test_timeline_of_one_segment():
    tl = timeline(one_segment())
    assert rows(at_level(tl, 1)["wires"]) == {(0, 1)}
    assert at_level(tl, 1)["points"].tolist() == []
    assert at_level(tl, 1)["positions"].tolist() == [[-1, 0, 0], [1, 0, 0]]


def bad_psc():
    return PSC((0.0, 0.0, 0.0), [Split(0, False, (1.0, 0.0, 0.0), (V1,)),
                                 Split(5, False, (0.0, 1.0, 0.0), (V1,))])


def test_timeline_rejects_a_psc_that_does_not_replay():
    with pytest.raises(PSCError, match="split 1"):
        timeline(bad_psc())


def test_write_viewer_names_the_file_for_a_bad_psc(tmp_path):
    out = tmp_path / "bad.html"
    with pytest.raises(ValueError, match=re.escape(str(out))):
        write_viewer(bad_psc(), out)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_initial_vertices_out_of_range(psc_chair, tmp_path):
    for k in (0, psc_chair.n_vertices + 1):
        with pytest.raises(ValueError, match="initial_vertices"):
            write_viewer(psc_chair, tmp_path / "v.html", initial_vertices=k)


# ----------------------------------------------------------------------- page
DATA_BLOCK = re.compile(r'<script type="application/json" id="armesh-data">(.*?)</script>',
                        re.DOTALL)


def payload(page: str) -> dict:
    return json.loads(DATA_BLOCK.search(page).group(1))


def unpacked(packed):
    dtype, text = packed
    return np.frombuffer(base64.b64decode(text), dtype=dtype)


def test_page_is_self_contained_and_embeds_the_timeline(psc_chair, tmp_path):
    out = tmp_path / "chair.html"
    write_viewer(psc_chair, out, title="chair", initial_vertices=7)
    page = out.read_text(encoding="utf-8")
    markup = page.replace(DATA_BLOCK.search(page).group(1), "")
    assert not re.search(r"https?://|//cdn|@import|\bsrc\s*=|url\(", markup)
    assert page.count("<script") == 2  # the data block and the inline script
    data, tl = payload(page), timeline(psc_chair)
    assert (data["title"], data["nVertices"], data["initialVertices"]) == ("chair", 58, 7)
    for name in ("triangles", "triangle_birth", "triangle_death", "wires", "points",
                 "position_vertex", "position_level", "n_edges"):
        np.testing.assert_array_equal(unpacked(data["arrays"][name]), tl[name].ravel())
    np.testing.assert_allclose(unpacked(data["arrays"]["positions"]), tl["positions"].ravel(),
                               rtol=1e-6, atol=1e-7)
    final = psc_chair.lod().vertices
    np.testing.assert_allclose(data["bboxMin"], final.min(axis=0))
    np.testing.assert_allclose(data["bboxMax"], final.max(axis=0))


def test_title_cannot_break_out_of_the_page(psc_mixed):
    page = viewer_html(psc_mixed, title="a </script><b>x</b> & y")
    assert "</script><b>" not in page
    assert payload(page)["title"] == "a </script><b>x</b> & y"
    assert "<title>a &lt;/script&gt;&lt;b&gt;x&lt;/b&gt; &amp; y</title>" in page


def test_default_title_and_level(psc_chair, tmp_path):
    out = tmp_path / "chair.psc.html"
    write_viewer(psc_chair, out)
    data = payload(out.read_text(encoding="utf-8"))
    assert data["title"] == "chair" and data["initialVertices"] == psc_chair.n_vertices


@pytest.mark.slow
def test_large_mesh_builds_fast_and_small(tmp_path):
    path = SHARED_MESHES / "stanford-bunny.obj"
    if not path.exists():
        pytest.skip(f"{path} not present")
    from armesh.geometry.io import load

    psc = gslim.encode(load(path)[0])
    start = time.perf_counter()
    write_viewer(psc, tmp_path / "bunny.html")
    assert time.perf_counter() - start < 15
    assert (tmp_path / "bunny.html").stat().st_size < 6e6


# -------------------------------------------------------------------- browser
def _ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


@pytest.fixture(scope="module")
def playwright():
    missing = []
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        missing.append("the playwright package (pip install playwright)")
    if not Path(CHROMIUM).exists():
        missing.append(CHROMIUM + " (apt-get install chromium)")
    if missing:
        reason = "browser tests need " + " and ".join(missing)
        if _ci():
            pytest.fail(reason + "; CI is set, so this fails instead of skipping")
        pytest.skip(reason)
    with sync_playwright() as p:
        yield p


def _launch(playwright, extra):
    return playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                      args=BASE_ARGS + extra)


@pytest.fixture(scope="module")
def browser(playwright):
    b = _launch(playwright, WEBGL_ARGS)
    yield b
    b.close()


@pytest.fixture(scope="module")
def browser_2d(playwright):
    b = _launch(playwright, NO_WEBGL_ARGS)
    yield b
    b.close()


@pytest.fixture(scope="module")
def pages(tmp_path_factory, psc_chair, psc_mixed, psc_wires):
    """The viewer pages the browser tests open, written once."""
    folder = tmp_path_factory.mktemp("viewer")
    paths = {}
    for name, psc in (("chair", psc_chair), ("mixed", psc_mixed), ("wires", psc_wires),
                      ("segment", one_segment())):
        paths[name] = folder / f"{name}.html"
        write_viewer(psc, paths[name], title=name)
    return paths


class Viewer:
    """One open page plus every console message, page error and non-file request."""

    def __init__(self, browser, path, fragment=""):
        self.page = browser.new_page(viewport=VIEWPORT)
        self.problems, self.requests = [], []
        self.page.on("console", lambda m: self.problems.append(f"console {m.type}: {m.text}"))
        self.page.on("pageerror", lambda e: self.problems.append(f"page error: {e}"))
        self.page.route("**/*", self._route)
        self.page.goto(path.as_uri() + fragment)
        self.page.wait_for_function("window.armeshViewer && window.armeshViewer.ready",
                                    timeout=20000)

    def _route(self, route):
        if route.request.url.startswith("file://"):
            route.continue_()
        else:
            self.requests.append(route.request.url)
            route.abort()

    def level(self) -> int:
        return self.page.evaluate("armeshViewer.level")

    def slide(self, k: int) -> None:
        self.page.locator("#slider").fill(str(k))  # sets the value, fires input
        assert self.level() == k

    def pixels(self) -> np.ndarray:
        """The canvas as (H, W, 3) uint8, with the panels hidden."""
        from PIL import Image

        self.page.evaluate("new Promise(r => requestAnimationFrame(() => r()))")
        self.page.add_style_tag(content=".panel { visibility: hidden !important; }")
        png = self.page.screenshot()
        self.page.evaluate("document.head.lastElementChild.remove()")
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def close(self):
        self.page.close()
        assert self.problems == [], self.problems
        assert self.requests == [], self.requests


@pytest.fixture
def open_viewer():
    opened = []

    def open_(browser, path, fragment=""):
        opened.append(Viewer(browser, path, fragment))
        return opened[-1]

    yield open_
    for viewer in opened:
        viewer.close()  # asserts no console messages, page errors or requests


def non_background(img) -> np.ndarray:
    return np.any(img < 245, axis=2)


def near(img, rgb, tolerance=40) -> np.ndarray:
    return np.abs(img.astype(int) - np.array(rgb)).max(axis=2) <= tolerance


def test_page_loads_with_webgl(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"])
    page = v.page
    assert page.evaluate("[armeshViewer.renderer, armeshViewer.nVertices, armeshViewer.level]"
                         ) == ["webgl", 58, 58]
    assert "WebGL" in page.inner_text("#renderer")
    assert page.inner_text("#label") == "58 / 58 vertices, 96 triangles, 144 edges"
    img = v.pixels()
    assert non_background(img).mean() > 0.05  # the chair fills a good part of the window


def test_slider_changes_the_picture(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"])
    full = v.pixels()
    v.slide(6)
    coarse = v.pixels()
    assert v.page.inner_text("#label").startswith("6 / 58 vertices, ")
    changed = np.abs(full.astype(int) - coarse.astype(int)).max(axis=2) > 40
    assert changed.mean() > 0.03, changed.mean()
    v.slide(58)
    np.testing.assert_array_equal(v.pixels(), full)  # deterministic redraw


def test_lost_webgl_context_comes_back(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"])
    before = v.pixels()
    v.page.evaluate("""() => new Promise((done, fail) => {
        setTimeout(() => fail(new Error("the context was not restored")), 5000);
        const canvas = document.getElementById("view");
        const ext = canvas.getContext("webgl").getExtension("WEBGL_lose_context");
        canvas.addEventListener("webglcontextrestored", () => setTimeout(done, 50));
        ext.loseContext();
        setTimeout(() => ext.restoreContext(), 50);
    })""")
    v.slide(6)  # works while and after the context is gone
    v.slide(58)
    np.testing.assert_array_equal(v.pixels(), before)


def test_hash_sets_the_level_and_keys_step(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"], "#v=5")
    assert v.level() == 5
    assert v.page.inner_text("#label").startswith("5 / 58 vertices")
    v.page.keyboard.press("ArrowRight")
    v.page.keyboard.press("ArrowRight")
    assert v.level() == 7
    v.page.keyboard.press("ArrowLeft")
    assert v.level() == 6
    assert v.page.evaluate("armeshViewer.setLevel(1000)") == 58


def test_play_advances_and_pauses(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"], "#v=2")
    v.page.click("#play")
    assert v.page.inner_text("#play") == "Pause"
    v.page.wait_for_function("armeshViewer.level >= 10", timeout=10000)
    v.page.click("#play")
    assert v.page.inner_text("#play") == "Play"
    stopped = v.level()
    v.page.wait_for_timeout(300)
    assert v.level() == stopped
    v.page.evaluate("armeshViewer.setLevel(58)")  # at the end, play starts again at 1
    v.page.click("#play")
    v.page.wait_for_function("armeshViewer.level < 58", timeout=5000)
    v.page.click("#play")


def test_drag_rotates_and_double_click_reframes(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"])
    before = v.pixels()
    mouse = v.page.mouse
    mouse.move(400, 300)
    mouse.down()
    mouse.move(520, 260, steps=5)
    mouse.up()
    turned = v.pixels()
    assert (np.abs(before.astype(int) - turned.astype(int)).max(axis=2) > 40).mean() > 0.02
    mouse.wheel(0, 400)
    assert non_background(v.pixels()).mean() < non_background(turned).mean()
    mouse.dblclick(400, 300)
    np.testing.assert_array_equal(v.pixels(), before)


def test_wires_and_points_are_drawn(browser, pages, open_viewer):
    v = open_viewer(browser, pages["wires"])
    img = v.pixels()
    assert near(img, EDGE_RGB).sum() > 500  # four wires, about 3 px wide
    assert near(img, POINT_RGB, 60).sum() > 3 * 30  # three round points
    v.slide(1)
    img = v.pixels()  # the root alone: one point and nothing else
    blue = near(img, POINT_RGB, 60)
    assert 30 < blue.sum() < 400 and not near(img, EDGE_RGB).any()


def test_wire_width_and_point_size(browser, pages, open_viewer):
    v = open_viewer(browser, pages["segment"])
    drawn = non_background(v.pixels())  # nothing else on the canvas
    ys, xs = np.nonzero(drawn)
    length = np.hypot(xs.max() - xs.min(), ys.max() - ys.min())
    assert length > 300  # the segment spans the window
    assert drawn.sum() / length >= 2.5  # area / length: the width in pixels
    v.slide(1)
    ys, xs = np.nonzero(non_background(v.pixels()))
    assert xs.max() - xs.min() + 1 >= 6 and ys.max() - ys.min() + 1 >= 6


def test_mixed_complex_shows_faces_wires_and_points(browser, pages, open_viewer):
    v = open_viewer(browser, pages["mixed"])
    img = v.pixels()
    assert near(img, EDGE_RGB).sum() > 100 and near(img, POINT_RGB, 60).sum() > 30
    surface = non_background(img) & ~near(img, EDGE_RGB) & ~near(img, POINT_RGB, 60)
    assert surface.mean() > 0.004


def test_wireframe_toggle(browser, pages, open_viewer):
    v = open_viewer(browser, pages["chair"])
    plain = v.pixels()
    v.page.check("#wireframe")
    lined = v.pixels()
    assert (np.abs(plain.astype(int) - lined.astype(int)).max(axis=2) > 40).mean() > 0.002


def test_canvas_2d_fallback(browser_2d, pages, open_viewer):
    v = open_viewer(browser_2d, pages["chair"])
    assert v.page.evaluate("armeshViewer.renderer") == "2d"
    assert "Canvas 2D" in v.page.inner_text("#renderer")
    full = v.pixels()
    assert non_background(full).mean() > 0.05
    v.slide(6)
    coarse = v.pixels()
    assert (np.abs(full.astype(int) - coarse.astype(int)).max(axis=2) > 40).mean() > 0.03
    w = open_viewer(browser_2d, pages["wires"])
    img = w.pixels()
    assert near(img, EDGE_RGB).sum() > 500 and near(img, POINT_RGB, 60).sum() > 90


def test_sorted_events_group_as_lexsort():
    """The packed sort orders events by (item, level) as np.lexsort does; within a group
    only the multiset of deltas counts (the sweep sums them)."""
    from armesh.eval.viewer import _sorted_events

    rng = np.random.default_rng(0)
    for size, items, levels in [(0, 1, 1), (1, 1, 1), (40, 5, 3), (500, 60, 90), (300, 2, 2 ** 20)]:
        item, level = rng.integers(0, items, size), rng.integers(0, levels, size)
        delta = rng.integers(-1, 2, size)
        got = _sorted_events(item, level, delta)
        order = np.lexsort((level, item))
        assert np.array_equal(got[0], item[order]) and np.array_equal(got[1], level[order])
        assert sorted(zip(*(a.tolist() for a in got))) == sorted(
            zip(item.tolist(), level.tolist(), delta.tolist()))
