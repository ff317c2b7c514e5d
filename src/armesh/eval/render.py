"""Headless pictures of simplicial complexes: single renders, fixed FID views, contact
sheets, level-of-detail strips and PNG files.

    from armesh.eval.render import render, contact_sheet, lod_strip, save_png, FID_VIEWS
    img = render(sc)                      # (256, 256, 3) uint8, the default view
    imgs = render(sc, views=FID_VIEWS)    # (4, 256, 256, 3) uint8, the FID/KID views
    save_png("chair.png", contact_sheet(list(imgs), columns=4, labels=["a", "b", "c", "d"]))

What a picture is (fixed, so that pictures and FID/KID numbers are comparable):

* Frame: the complex is centred on its bounding-box centre and scaled so that its
  longest bounding-box side is 1 (the unit cube, y up), unless a `frame` is given
  (`lod_strip` uses the finest level's frame for every level).
* Camera: perspective, 30 degrees vertical field of view, looking at the origin from
  distance 3.4, which keeps the whole unit cube's bounding sphere (radius 0.866) in the
  picture from any direction. A view is (elevation, azimuth) in degrees with matplotlib's
  `view_init` convention in the mesh frame (the one experiments/procedural_gallery.py
  uses): the camera sits in the direction (cos e cos a, sin e, -cos e sin a), so azimuth
  -90 looks from +z, -45 from between +z and +x (front right), and elevation 25 looks
  down a little.  DEFAULT_VIEW = (25, -45).  FID_VIEWS = (25, -45), (25, 45), (25, 135),
  (25, 225): four azimuths 90 degrees apart at elevation 25; these are the views that
  FID/KID use.
* Light: fixed to the camera (so every view is lit alike): ambient 0.30, a key light
  from the upper left behind the camera (0.65) and a weak fill from the right (0.15),
  Lambert only. Shading is two-sided: every normal is turned toward the camera before
  lighting, so an unoriented triangle is shaded the same from both sides and never
  comes out black because of its winding. Triangles are flat shaded.
* Colours: white background, light blue-grey surfaces, isolated edges as dark orange
  cylinders (radius 0.008, with round joints), isolated points as blue spheres
  (radius 0.025), in units of the normalized frame (about 2 and 7 pixels at 256 px).
* Anti-aliasing: rendered at `supersample` times the size (2 by default) and averaged
  down.

Backends: "gl" renders with moderngl on a headless EGL context (Mesa llvmpipe on a
machine without a GPU; the EGL and Mesa libraries are system libraries, not part of the
wheels), "numpy" is a pure NumPy z-buffer rasterizer of the same triangles with the same
camera and lighting (slower, used where no GL context can be made). "auto" (default)
takes "gl" when a context can be created, else "numpy"; `backend_name()` says which one
"auto" resolves to. The two agree to within anti-aliasing and rounding differences, but
pictures for one FID/KID comparison should come from one backend. Both are
deterministic: the same input gives identical bytes on the same machine.

The GL context is created once per process, and again in a forked child (llvmpipe runs
single-threaded, LP_NUM_THREADS=0 unless set, so that works); this module is not
thread-safe.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
import zlib
from functools import lru_cache

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import atomic_write, unit_cube_frame

__all__ = ["render", "contact_sheet", "lod_strip", "save_png", "backend_name",
           "normalization", "scene_triangles", "DEFAULT_VIEW", "FID_VIEWS",
           "BACKGROUND", "SURFACE_COLOR", "EDGE_COLOR", "POINT_COLOR"]

DEFAULT_VIEW = (25.0, -45.0)
FID_VIEWS = ((25.0, -45.0), (25.0, 45.0), (25.0, 135.0), (25.0, 225.0))

BACKGROUND = (255, 255, 255)
SURFACE_COLOR = (0.68, 0.74, 0.84)
EDGE_COLOR = (0.85, 0.38, 0.12)
POINT_COLOR = (0.16, 0.36, 0.80)
EDGE_RADIUS = 0.008
POINT_RADIUS = 0.025

FOV_Y = 30.0  # degrees
DISTANCE = 3.4
NEAR, FAR = DISTANCE - 1.2, DISTANCE + 1.2
AMBIENT, KEY, FILL = 0.30, 0.65, 0.15
# light directions (toward the light) in camera coordinates: right, up, toward the camera
KEY_DIR = np.array([-0.60, 0.65, 0.45])
FILL_DIR = np.array([0.80, -0.15, 0.58])
CYLINDER_SIDES = 12


# ----------------------------------------------------------------------------- geometry
def normalization(sc: SimplicialComplex) -> tuple[np.ndarray, float]:
    """(center, scale) that maps the complex's bounding box into the unit cube:
    x -> (x - center) * scale, the longest side becoming 1."""
    # below 1e-12 across a complex is only centred: scaled up, its shape would be round-off
    return unit_cube_frame(np.asarray(sc.vertices, dtype=np.float64), min_extent=1e-12)


@lru_cache(maxsize=4)
def _unit_sphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
    return np.asarray(s.vertices, dtype=np.float64), np.asarray(s.faces, dtype=np.int64)


def _spheres(centers, radius, subdivisions):
    """Corner positions and normals (K*F, 3, 3) of spheres at `centers`."""
    sv, sf = _unit_sphere(subdivisions)
    corners = sv[sf]  # (F, 3, 3) unit normals
    pos = centers[:, None, None, :] + radius * corners[None]
    nrm = np.broadcast_to(corners[None], pos.shape)
    return pos.reshape(-1, 3, 3), nrm.reshape(-1, 3, 3)


def _cylinders(a, b, radius, sides=CYLINDER_SIDES):
    """Corner positions and normals (2*sides*E, 3, 3) of open cylinders from a to b."""
    d = b - a
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    # a vector not parallel to d, then an orthonormal basis (u, w) of d's normal plane
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    u = np.cross(d, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(d, u)
    theta = 2 * np.pi * np.arange(sides) / sides
    ring = (np.cos(theta)[None, :, None] * u[:, None, :]
            + np.sin(theta)[None, :, None] * w[:, None, :])  # (E, S, 3)
    ring_next = np.roll(ring, -1, axis=1)
    pa, pb = a[:, None, :], b[:, None, :]
    r = radius
    # two triangles per side: (a_i, b_i, b_i+1) and (a_i, b_i+1, a_i+1)
    pos = np.stack([
        np.stack([pa + r * ring, pb + r * ring, pb + r * ring_next], axis=2),
        np.stack([pa + r * ring, pb + r * ring_next, pa + r * ring_next], axis=2),
    ], axis=2)  # (E, S, 2, 3, 3)
    nrm = np.stack([
        np.stack([ring, ring, ring_next], axis=2),
        np.stack([ring, ring_next, ring_next], axis=2),
    ], axis=2)
    return pos.reshape(-1, 3, 3), nrm.reshape(-1, 3, 3)


def scene_triangles(sc: SimplicialComplex, frame=None, *, edge_radius=EDGE_RADIUS,
                    point_radius=POINT_RADIUS, surface_color=SURFACE_COLOR,
                    edge_color=EDGE_COLOR, point_color=POINT_COLOR):
    """The triangles that a render draws, in the normalized frame: corner positions and
    corner normals (M, 3, 3) and per-triangle colours (M, 3), all float64.

    Surface triangles carry their flat face normal (unoriented: the renderer turns
    normals toward the camera); isolated edges become cylinders with sphere joints at
    their ends, isolated points spheres, both with smooth normals."""
    center, scale = normalization(sc) if frame is None else frame
    v = (np.asarray(sc.vertices, dtype=np.float64) - np.asarray(center)) * float(scale)
    parts = []  # (positions, normals, colour)
    if sc.n_triangles:
        tri = v[sc.triangles]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
        parts.append((tri, np.repeat(n[:, None, :], 3, axis=1), surface_color))
    iso_e = sc.isolated_edges() if sc.n_edges else np.zeros((0, 2), dtype=np.int64)
    if len(iso_e):
        a, b = v[iso_e[:, 0]], v[iso_e[:, 1]]
        long = np.linalg.norm(b - a, axis=1) > 1e-9
        if long.any():
            parts.append((*_cylinders(a[long], b[long], edge_radius), edge_color))
        joints = v[np.unique(iso_e.ravel())]
        parts.append((*_spheres(joints, edge_radius, 1), edge_color))
    iso_p = sc.isolated_points()
    if len(iso_p):
        parts.append((*_spheres(v[iso_p], point_radius, 2), point_color))
    if not parts:
        z = np.zeros((0, 3, 3))
        return z, z, np.zeros((0, 3))
    pos = np.concatenate([p for p, _, _ in parts])
    nrm = np.concatenate([n for _, n, _ in parts])
    col = np.concatenate([np.tile(np.asarray(c, dtype=np.float64), (len(p), 1))
                          for p, _, c in parts])
    return pos, nrm, col


# ------------------------------------------------------------------------------- camera
def _camera(view):
    """(eye, view matrix, projection matrix, key light dir, fill light dir) in world."""
    elev, azim = (math.radians(float(x)) for x in view)
    eye = DISTANCE * np.array([math.cos(elev) * math.cos(azim), math.sin(elev),
                               -math.cos(elev) * math.sin(azim)])
    back = eye / np.linalg.norm(eye)  # camera +z (toward the camera)
    up_hint = np.array([0.0, 1.0, 0.0])
    if abs(back @ up_hint) > 0.999:  # looking straight down or up
        up_hint = np.array([0.0, 0.0, -1.0 if back[1] > 0 else 1.0])
    right = np.cross(up_hint, back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    rot = np.stack([right, up, back])  # world -> camera rows
    view_m = np.eye(4)
    view_m[:3, :3] = rot
    view_m[:3, 3] = -rot @ eye
    f = 1.0 / math.tan(math.radians(FOV_Y) / 2)
    proj = np.zeros((4, 4))
    proj[0, 0] = f
    proj[1, 1] = f
    proj[2, 2] = (FAR + NEAR) / (NEAR - FAR)
    proj[2, 3] = 2 * FAR * NEAR / (NEAR - FAR)
    proj[3, 2] = -1.0
    key = rot.T @ (KEY_DIR / np.linalg.norm(KEY_DIR))
    fill = rot.T @ (FILL_DIR / np.linalg.norm(FILL_DIR))
    return eye, view_m, proj, key, fill


def _shade(pos, nrm, col, eye, key, fill):
    """Two-sided Lambert of points (K, 3) with normals (K, 3) and colours (K, 3)."""
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    to_eye = eye - pos
    to_eye /= np.maximum(np.linalg.norm(to_eye, axis=1, keepdims=True), 1e-12)
    n = np.where(length > 1e-12, nrm / np.maximum(length, 1e-12), to_eye)
    n = np.where(np.sum(n * to_eye, axis=1, keepdims=True) < 0, -n, n)
    light = (AMBIENT + KEY * np.maximum(n @ key, 0) + FILL * np.maximum(n @ fill, 0))
    return np.clip(col * light[:, None], 0.0, 1.0)


# ------------------------------------------------------------------------ GL backend
_VERTEX_SHADER = """
#version 330
uniform mat4 mvp;
in vec3 in_pos;
in vec3 in_nrm;
in vec3 in_col;
out vec3 v_pos;
out vec3 v_nrm;
out vec3 v_col;
void main() {
    v_pos = in_pos;
    v_nrm = in_nrm;
    v_col = in_col;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330
uniform vec3 eye;
uniform vec3 key;
uniform vec3 fill;
uniform vec3 weights;  // ambient, key, fill
in vec3 v_pos;
in vec3 v_nrm;
in vec3 v_col;
out vec4 f_color;
void main() {
    vec3 to_eye = normalize(eye - v_pos);
    float len = length(v_nrm);
    vec3 n = len > 1e-12 ? v_nrm / len : to_eye;
    if (dot(n, to_eye) < 0.0) n = -n;  // two-sided
    float light = weights.x + weights.y * max(dot(n, key), 0.0)
                + weights.z * max(dot(n, fill), 0.0);
    f_color = vec4(clamp(v_col * light, 0.0, 1.0), 1.0);
}
"""

_GL = {"pid": None, "ctx": None, "prog": None, "error": None, "fbos": {}, "threads": None}


def _gl():
    """The process's moderngl EGL context and program, or None if none can be made.

    llvmpipe is asked for no rasterizer threads (LP_NUM_THREADS=0, unless the caller set
    it): it is as fast on 2 cores, gives the same bytes, and stays usable in a forked
    child (a DataLoader worker), where llvmpipe's threads from the parent are gone and a
    threaded context would hang. A child forked after a threaded context was made uses
    the NumPy backend instead."""
    if _GL["pid"] == os.getpid():
        return None if _GL["ctx"] is None else _GL
    inherited = _GL["ctx"] is not None and _GL["threads"] != "0"
    _GL.update(pid=os.getpid(), ctx=None, prog=None, error=None, fbos={})
    if inherited:
        _GL["error"] = ("forked from a process with a threaded llvmpipe context "
                        f"(LP_NUM_THREADS={_GL['threads']}); GL would hang here")
        return None
    os.environ.setdefault("LP_NUM_THREADS", "0")
    _GL["threads"] = os.environ["LP_NUM_THREADS"]
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl", require=330)
        prog = ctx.program(vertex_shader=_VERTEX_SHADER, fragment_shader=_FRAGMENT_SHADER)
    except Exception as exc:  # no moderngl, no libEGL, no usable driver
        _GL["error"] = f"{type(exc).__name__}: {exc}"
        return None
    _GL.update(ctx=ctx, prog=prog)
    return _GL


def _render_gl(pos, nrm, col, views, width, height):
    import moderngl

    gl = _gl()
    ctx, prog = gl["ctx"], gl["prog"]
    if (width, height) not in gl["fbos"]:
        if len(gl["fbos"]) > 4:
            for fbo in gl["fbos"].values():
                fbo.release()
            gl["fbos"].clear()
        gl["fbos"][(width, height)] = ctx.framebuffer(
            color_attachments=[ctx.renderbuffer((width, height), 4)],
            depth_attachment=ctx.depth_renderbuffer((width, height)))
    fbo = gl["fbos"][(width, height)]
    vbo = vao = None
    if len(pos):
        data = np.concatenate([pos.reshape(-1, 3), nrm.reshape(-1, 3),
                               np.repeat(col, 3, axis=0)], axis=1).astype("f4")
        vbo = ctx.buffer(np.ascontiguousarray(data).tobytes())
        vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f", "in_pos", "in_nrm", "in_col")])
    out = []
    try:
        fbo.use()
        ctx.viewport = (0, 0, width, height)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE | moderngl.BLEND)
        for view in views:
            eye, view_m, proj, key, fill = _camera(view)
            fbo.clear(*(c / 255 for c in BACKGROUND), 1.0, depth=1.0)
            if vao is not None:
                prog["mvp"].write((proj @ view_m).T.astype("f4").tobytes())
                prog["eye"].value = tuple(eye)
                prog["key"].value = tuple(key)
                prog["fill"].value = tuple(fill)
                prog["weights"].value = (AMBIENT, KEY, FILL)
                vao.render(moderngl.TRIANGLES)
            raw = fbo.read(components=3, alignment=1)
            out.append(np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3)[::-1])
    finally:
        if vao is not None:
            vao.release()
            vbo.release()
    return np.stack(out)


# --------------------------------------------------------------------- NumPy backend
_CHUNK = 1 << 21  # candidate (triangle, pixel) pairs per rasterization chunk


def _render_numpy_view(pos, nrm, col, view, width, height):
    eye, view_m, proj, key, fill = _camera(view)
    img = np.empty((height, width, 3), dtype=np.float64)
    img[:] = np.asarray(BACKGROUND, dtype=np.float64) / 255
    if len(pos) == 0:
        return img
    hom = np.concatenate([pos.reshape(-1, 3), np.ones((pos.size // 3, 1))], axis=1)
    clip = hom @ (proj @ view_m).T
    w = clip[:, 3]
    ndc = clip[:, :3] / w[:, None]
    sx = ((ndc[:, 0] + 1) * 0.5 * width).reshape(-1, 3)
    sy = ((1 - ndc[:, 1]) * 0.5 * height).reshape(-1, 3)  # row 0 at the top
    sz = ndc[:, 2].reshape(-1, 3)
    w = w.reshape(-1, 3)
    x0, x1, x2 = sx.T
    y0, y1, y2 = sy.T
    area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    xmin = np.clip(np.ceil(sx.min(axis=1) - 0.5), 0, width).astype(np.int64)
    xmax = np.clip(np.floor(sx.max(axis=1) - 0.5), -1, width - 1).astype(np.int64)
    ymin = np.clip(np.ceil(sy.min(axis=1) - 0.5), 0, height).astype(np.int64)
    ymax = np.clip(np.floor(sy.max(axis=1) - 0.5), -1, height - 1).astype(np.int64)
    bw, bh = xmax - xmin + 1, ymax - ymin + 1
    ok = (np.abs(area) > 1e-12) & (bw > 0) & (bh > 0) & np.all(w > 0, axis=1)
    tris = np.flatnonzero(ok)
    counts = (bw * bh)[tris]

    depth = np.full(width * height, np.inf)
    winner = np.full(width * height, -1, dtype=np.int64)
    bary = np.zeros((width * height, 3))
    # chunks of whole triangles, in triangle order; ties keep the lower triangle id
    cum = np.concatenate([[0], np.cumsum(counts)])
    start = 0
    while start < len(tris):
        stop = int(np.searchsorted(cum, cum[start] + _CHUNK, side="right")) - 1
        stop = min(max(stop, start + 1), len(tris))
        t_ids, cnt = tris[start:stop], counts[start:stop]
        start = stop
        t = np.repeat(t_ids, cnt)
        local = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        px = xmin[t] + local % bw[t]
        py = ymin[t] + local // bw[t]
        cx, cy = px + 0.5, py + 0.5
        # barycentric weights of corners 0, 1, 2 by edge functions
        l1 = ((cx - x0[t]) * (y2[t] - y0[t]) - (x2[t] - x0[t]) * (cy - y0[t])) / area[t]
        l2 = ((x1[t] - x0[t]) * (cy - y0[t]) - (cx - x0[t]) * (y1[t] - y0[t])) / area[t]
        l0 = 1 - l1 - l2
        inside = (l0 >= 0) & (l1 >= 0) & (l2 >= 0)
        t, px, py = t[inside], px[inside], py[inside]
        l0, l1, l2 = l0[inside], l1[inside], l2[inside]
        z = l0 * sz[t, 0] + l1 * sz[t, 1] + l2 * sz[t, 2]
        keep = (z >= -1) & (z <= 1)
        t, px, py, z = t[keep], px[keep], py[keep], z[keep]
        l0, l1, l2 = l0[keep], l1[keep], l2[keep]
        pix = py * width + px
        order = np.lexsort((t, z, pix))
        first = np.ones(len(order), dtype=bool)
        first[1:] = pix[order][1:] != pix[order][:-1]
        sel = order[first]
        pix, z = pix[sel], z[sel]
        better = z < depth[pix]
        pix, sel = pix[better], sel[better]
        depth[pix] = z[better]
        winner[pix] = t[sel]
        bary[pix] = np.stack([l0[sel], l1[sel], l2[sel]], axis=1)

    hit = np.flatnonzero(winner >= 0)
    t = winner[hit]
    pb = bary[hit] / w[t]  # perspective-correct weights
    pb /= pb.sum(axis=1, keepdims=True)
    p = np.einsum("ki,kij->kj", pb, pos[t])
    n = np.einsum("ki,kij->kj", pb, nrm[t])
    img.reshape(-1, 3)[hit] = _shade(p, n, col[t], eye, key, fill)
    return img


def _render_numpy(pos, nrm, col, views, width, height):
    out = [_render_numpy_view(pos, nrm, col, v, width, height) for v in views]
    # round like GL's float -> unorm8 conversion
    return np.stack([np.floor(im * 255 + 0.5).clip(0, 255).astype(np.uint8) for im in out])


# ----------------------------------------------------------------------------- public
def backend_name() -> str:
    """The backend that backend="auto" uses in this process: "gl" or "numpy"."""
    return "gl" if _gl() is not None else "numpy"


def _downsample(images, factor):
    if factor == 1:
        return images
    n, h, w, c = images.shape
    blocks = images.reshape(n, h // factor, factor, w // factor, factor, c).astype(np.uint32)
    total = blocks.sum(axis=(2, 4))
    area = factor * factor
    return ((total + area // 2) // area).astype(np.uint8)


def _as_complex(item) -> SimplicialComplex:
    if isinstance(item, SimplicialComplex):
        return item
    if hasattr(item, "to_complex"):
        return item.to_complex()
    raise TypeError(f"expected a SimplicialComplex or a Replay, got {type(item).__name__}")


def _views(views):
    if views is None:
        return [DEFAULT_VIEW], True
    if isinstance(views, str):
        names = {"default": [DEFAULT_VIEW], "fid": list(FID_VIEWS)}
        if views not in names:
            raise ValueError(f"unknown views {views!r}; use 'default', 'fid' or (elev, azim) pairs")
        return names[views], False
    arr = np.asarray(views, dtype=np.float64)
    if arr.shape == (2,):
        return [tuple(arr)], True
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) == 0:
        raise ValueError(f"views must be (elevation, azimuth) pairs in degrees, "
                         f"got shape {arr.shape}")
    return [tuple(v) for v in arr], False


def render(complex, size=256, views=None, *, backend="auto", frame=None, supersample=2,
           edge_radius=EDGE_RADIUS, point_radius=POINT_RADIUS, surface_color=SURFACE_COLOR,
           edge_color=EDGE_COLOR, point_color=POINT_COLOR) -> np.ndarray:
    """Render a SimplicialComplex (or a psc.Replay) to RGB uint8.

    size: an int (square) or (height, width).
    views: None (the default view, DEFAULT_VIEW) or one (elevation, azimuth) pair ->
        an (H, W, 3) image; "fid" (FID_VIEWS) or a sequence of pairs -> (V, H, W, 3).
    backend: "auto", "gl" or "numpy" (see the module docstring).
    frame: (center, scale) to use instead of the complex's own normalization.
    The camera, lights and colours are described in the module docstring."""
    sc = _as_complex(complex)
    height, width = (int(size), int(size)) if np.ndim(size) == 0 else map(int, size)
    if height < 1 or width < 1:
        raise ValueError(f"size must be positive, got {size}")
    ss = int(supersample)
    if ss < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    view_list, single = _views(views)
    pos, nrm, col = scene_triangles(sc, frame, edge_radius=edge_radius,
                                    point_radius=point_radius, surface_color=surface_color,
                                    edge_color=edge_color, point_color=point_color)
    if backend == "auto":
        backend = backend_name()
    if backend == "gl":
        if _gl() is None:
            raise RuntimeError(f"no headless GL context: {_GL['error']}")
        images = _render_gl(pos, nrm, col, view_list, width * ss, height * ss)
    elif backend == "numpy":
        images = _render_numpy(pos, nrm, col, view_list, width * ss, height * ss)
    else:
        raise ValueError(f"unknown backend {backend!r}; use 'auto', 'gl' or 'numpy'")
    images = _downsample(np.ascontiguousarray(images), ss)
    return images[0] if single else images


# --------------------------------------------------------------------- compositions
def _label_band(texts, width, height, font_size):
    """(len(texts), height, width, 3) uint8 bands with centred black text, or None
    if Pillow is not installed."""
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        warnings.warn("Pillow is not installed: contact sheet labels are left out", stacklevel=3)
        return None
    try:
        font = ImageFont.load_default(size=font_size)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    bands = []
    for text in texts:
        band = Image.new("RGB", (width, height), BACKGROUND)
        draw = ImageDraw.Draw(band)
        text = str(text)
        while text and draw.textlength(text, font=font) > width - 2:
            text = text[:-1]
        tw = draw.textlength(text, font=font)
        draw.text(((width - tw) / 2, (height - font_size) / 2 - 1), text, fill=(0, 0, 0),
                  font=font)
        bands.append(np.asarray(band, dtype=np.uint8))
    return np.stack(bands) if bands else None


def contact_sheet(images, columns, labels=None, *, pad=4, font_size=12,
                  background=BACKGROUND) -> np.ndarray:
    """A grid of images, `columns` wide, row by row, with `pad` pixels around each cell.

    images: a sequence (or (N, H, W, 3) array) of (H, W, 3) or (H, W) uint8 images; cells
    are as large as the largest image and smaller images are centred. labels: optional
    texts, one per image, written under each image (needs Pillow; left out with a warning
    if it is missing). Returns (rows*(cell_h+pad)+pad, columns*(cell_w+pad)+pad, 3) uint8."""
    imgs = [np.asarray(im) for im in images]
    if not imgs:
        raise ValueError("contact_sheet needs at least one image")
    columns = int(columns)
    if columns < 1:
        raise ValueError(f"columns must be >= 1, got {columns}")
    for i, im in enumerate(imgs):
        if im.ndim == 2:
            imgs[i] = im = np.repeat(im[:, :, None], 3, axis=2)
        if im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
            raise ValueError(f"image {i}: expected (H, W, 3) uint8, got {im.shape} {im.dtype}")
    if labels is not None and len(labels) != len(imgs):
        raise ValueError(f"{len(labels)} labels for {len(imgs)} images")
    ch = max(im.shape[0] for im in imgs)
    cw = max(im.shape[1] for im in imgs)
    band_h = font_size + 6 if labels is not None else 0
    bands = _label_band(labels, cw, band_h, font_size) if labels is not None else None
    if bands is None:
        band_h = 0
    rows = -(-len(imgs) // columns)
    cell_h = ch + band_h
    sheet = np.empty((rows * (cell_h + pad) + pad, columns * (cw + pad) + pad, 3), np.uint8)
    sheet[:] = np.asarray(background, dtype=np.uint8)
    for i, im in enumerate(imgs):
        r, c = divmod(i, columns)
        top, left = pad + r * (cell_h + pad), pad + c * (cw + pad)
        oy, ox = (ch - im.shape[0]) // 2, (cw - im.shape[1]) // 2
        sheet[top + oy: top + oy + im.shape[0], left + ox: left + ox + im.shape[1]] = im
        if bands is not None:
            sheet[top + ch: top + ch + band_h, left: left + cw] = bands[i]
    return sheet


def lod_strip(complexes_or_replays, size=256, *, ratios=(0.0, 0.02, 0.05, 0.1, 0.25, 0.5, 1.0),
              view=None, labels="counts", backend="auto", pad=4) -> np.ndarray:
    """One row of renders at increasing levels of detail, all in the finest level's frame
    (so the levels line up), as a uint8 image.

    complexes_or_replays: a sequence of SimplicialComplex or psc.Replay objects, coarse to
    fine, or a psc.PSC, rendered at `ratios` (fractions of its splits). labels: "counts"
    (vertices and triangles of each level), None, or a sequence of texts."""
    if hasattr(complexes_or_replays, "lod") and hasattr(complexes_or_replays, "splits"):
        psc = complexes_or_replays
        levels = [psc.lod(ratio=float(r)) for r in ratios]
    else:
        levels = [_as_complex(c) for c in complexes_or_replays]
    if not levels:
        raise ValueError("lod_strip needs at least one level")
    frame = normalization(levels[-1])
    images = [render(sc, size, view, backend=backend, frame=frame) for sc in levels]
    if isinstance(labels, str) and labels == "counts":
        labels = [f"{sc.n_vertices} v, {sc.n_triangles} t" for sc in levels]
    return contact_sheet(images, columns=len(images), labels=labels, pad=pad)


# ------------------------------------------------------------------------------- PNG
def _png_bytes(image: np.ndarray) -> bytes:
    img = np.asarray(image)
    if img.dtype == bool:
        img = img.astype(np.uint8) * 255
    if img.dtype != np.uint8:
        raise ValueError(f"save_png expects uint8 pixels, got {img.dtype}")
    if img.ndim == 2:
        img = img[:, :, None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4) or img.shape[0] < 1 or img.shape[1] < 1:
        raise ValueError(f"save_png expects (H, W), (H, W, 3) or (H, W, 4), got {img.shape}")
    h, w, c = img.shape
    color_type = {1: 0, 3: 2, 4: 6}[c]
    raw = np.concatenate([np.zeros((h, 1), np.uint8), img.reshape(h, w * c)], axis=1)

    def chunk(kind, data):
        body = kind + data
        crc = zlib.crc32(body) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + body + struct.pack(">I", crc)

    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, color_type, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(np.ascontiguousarray(raw).tobytes(), 6))
            + chunk(b"IEND", b""))


def save_png(path, image) -> None:
    """Write a uint8 image ((H, W), (H, W, 3) or (H, W, 4)) as PNG, atomically (a temporary
    file beside `path`, then a rename). Needs no imaging library."""
    data = _png_bytes(image)
    with atomic_write(path, "wb") as f:
        f.write(data)
