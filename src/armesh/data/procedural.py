"""Procedural low-poly furniture: chairs, tables, benches and lamps.

The paper trains on ShapeNet chairs, tables, benches and lamps. These generators give a
stand-in with the same character: every shape is a union of a few low-poly parts (boxes,
n-gon prisms, tapered legs, cone frustums) that touch or interpenetrate as modelled
ShapeNet parts do, so a shape has several components and non-manifold junctions where
parts share corners. Proportions follow real furniture (a chair seat about 0.45 m high, a
table top about 0.75 m) with random variation, and the part layout (leg style, back
style, arms, stretchers, pedestal, lamp arm...) is drawn at random.

Conventions: y is up, the front of a chair or bench faces +z, the floor is y = 0 before
normalization. The result is cleaned like a loaded file (coordinates rounded to 1e-6 as
a six-decimal OBJ would hold them, coincident corners merged by `armesh.geometry.io.clean`) and
then normalized to the unit cube [-0.5, 0.5]^3 (bounding-box centre 0, longest side 1).

Each shape depends only on (category, seed): the generator owns a
`numpy.random.Generator` seeded from both, never the global RNG.
"""

from __future__ import annotations

import zlib

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.io import normalize_unit_cube
from armesh.geometry.primitives import (Y_AXIS, beam, box, column, cylinder, lathe, ngon,
                                        rect, rotate_x, union_of_parts)

__all__ = ["CATEGORIES", "MAX_TRIANGLES", "generate", "generate_set"]

CATEGORIES = ("chair", "table", "bench", "lamp")
MAX_TRIANGLES = 800

# ================================================================ shared parts
def _leg_ring(style, size, sides):
    if style == "round":
        return ngon(sides, size / 2)
    return rect(size / 2, size / 2)


def _four_legs(rng, half_x, half_z, top_y, size, inset, splay=0.0, style=None):
    """Four legs under a rectangle; returns the parts and each leg's (bottom, top) centre
    for stretchers. Tapered legs narrow toward the floor, as turned or cut legs do."""
    style = style or rng.choice(["box", "box", "tapered", "round"])
    sides = int(rng.integers(6, 9))
    taper = rng.uniform(0.5, 0.8) if style == "tapered" or rng.random() < 0.2 else 1.0
    ring_top = _leg_ring(style, size, sides)
    ring_bottom = ring_top * taper
    parts, axes = [], []
    for sx in (-1, 1):
        for sz in (-1, 1):
            top = np.array([sx * (half_x - inset - size / 2), top_y,
                            sz * (half_z - inset - size / 2)])
            bottom = top * [1, 0, 1] + [sx * splay, 0, sz * splay]
            parts.append(column(bottom, top, ring_bottom, ring_top))
            axes.append((bottom, top))
    return parts, axes


def _point_on_leg(axis, y):
    bottom, top = axis
    return bottom + (top - bottom) * (y / top[1])


def _stretchers(rng, axes, y, size, layout=None):
    """Bars between legs at height y: `sides` (front-back pairs), `H` (sides plus one
    cross bar) or `box` (all four sides). Leg order is (-x-z, -x+z, +x-z, +x+z)."""
    layout = layout or rng.choice(["sides", "H", "box"])
    p = [_point_on_leg(a, y) for a in axes]
    bars = [(p[0], p[1]), (p[2], p[3])]
    if layout == "box":
        bars += [(p[0], p[2]), (p[1], p[3])]
    elif layout == "H":
        bars.append(((p[0] + p[1]) / 2, (p[2] + p[3]) / 2))
    return [beam(a, b, size, size) for a, b in bars]


# ======================================================================= chair
def _chair(rng):
    """Seat on four legs (or a swivel base), a back, sometimes arms and stretchers."""
    h = rng.uniform(0.40, 0.50)
    w = rng.uniform(0.40, 0.56)
    d = rng.uniform(0.40, 0.52)
    swivel = rng.random() < 0.2
    t = rng.uniform(0.06, 0.10) if swivel else rng.uniform(0.03, 0.07)
    parts = [box((-w / 2, h - t, -d / 2), (w / 2, h, d / 2))]
    if swivel:
        parts += _swivel_base(rng, h - t)
    else:
        leg = rng.uniform(0.03, 0.055)
        splay = rng.uniform(0.02, 0.06) if rng.random() < 0.3 else 0.0
        inset = rng.uniform(0.0, 0.03) if rng.random() < 0.6 else 0.0
        legs, axes = _four_legs(rng, w / 2, d / 2, h - t, leg, inset, splay)
        parts += legs
        if rng.random() < 0.4:
            parts += _stretchers(rng, axes, rng.uniform(0.10, 0.22), leg * 0.6)
    parts += _chair_back(rng, w, d, h, t)
    if rng.random() < (0.6 if swivel else 0.25):
        parts += _chair_arms(rng, w, d, h)
    return parts


def _swivel_base(rng, seat_bottom):
    """Office-chair base: a gas-lift pole on a hub with five (or four) star legs and
    caster blocks, instead of four legs."""
    hub_y = rng.uniform(0.07, 0.10)
    arm_len = rng.uniform(0.24, 0.32)
    n_arms = 5 if rng.random() < 0.8 else 4
    pole_r = rng.uniform(0.02, 0.035)
    sides = int(rng.integers(6, 11))
    center = np.array([0.0, hub_y, 0.0])
    parts = [
        cylinder(center - [0, 0.03, 0], [0, seat_bottom, 0], pole_r, sides),
        cylinder(center - [0, 0.03, 0], center + [0, 0.04, 0], pole_r * 1.8, sides),
        box((-0.1, seat_bottom - 0.03, -0.1), (0.1, seat_bottom, 0.1)),  # seat plate
    ]
    drop = rng.uniform(0.0, 0.03)
    for k in range(n_arms):
        angle = 2 * np.pi * k / n_arms + np.pi / 2
        tip = np.array([arm_len * np.cos(angle), hub_y - drop, arm_len * np.sin(angle)])
        parts.append(beam(center, tip, 0.045, 0.03))
        caster_top = tip[1] - 0.015
        floor = tip * [1, 0, 1]
        parts.append(box(floor - [0.02, 0, 0.02], floor + [0.02, caster_top, 0.02]))
    return parts


def _chair_back(rng, w, d, h, t):
    """Back rest at the rear edge: a solid panel, posts with horizontal slats, or posts
    with a top rail and vertical spindles; often reclined a few degrees."""
    bh = rng.uniform(0.32, 0.55)
    style = rng.choice(["panel", "panel", "slats", "spindles"])
    post = rng.uniform(0.03, 0.05)
    z0 = -d / 2
    parts = []
    if style == "panel":
        bt = rng.uniform(0.02, 0.06)
        margin = rng.uniform(0.0, 0.03)
        gap = rng.uniform(0.04, 0.15) if rng.random() < 0.4 else 0.0
        parts.append(box((-w / 2 + margin, h + gap, z0), (w / 2 - margin, h + bh, z0 + bt)))
        if gap > 0:  # a raised panel needs posts to hold it
            for sx in (-1, 1):
                x = sx * (w / 2 - margin - post / 2)
                parts.append(box((x - post / 2, h - t, z0),
                                  (x + post / 2, h + gap + 0.05, z0 + post)))
    else:
        for sx in (-1, 1):
            x = sx * (w / 2 - post / 2)
            parts.append(box((x - post / 2, h - t, z0), (x + post / 2, h + bh, z0 + post)))
        rail_h = rng.uniform(0.04, 0.09)
        rail_t = post * 0.7
        zr = z0 + (post - rail_t) / 2
        parts.append(box((-w / 2 + post, h + bh - rail_h, zr),
                          (w / 2 - post, h + bh - 0.005, zr + rail_t)))
        if style == "slats":
            n = int(rng.integers(1, 4))
            for k in range(n):
                y = h + bh * (0.25 + 0.5 * k / max(n, 1))
                parts.append(box((-w / 2 + post, y, zr),
                                  (w / 2 - post, y + rail_h * 0.7, zr + rail_t)))
        else:
            n = int(rng.integers(3, 7))
            r = rng.uniform(0.007, 0.012)
            for k in range(n):
                x = -w / 2 + post + (w - 2 * post) * (k + 1) / (n + 1)
                zc = z0 + post / 2
                parts.append(cylinder([x, h, zc], [x, h + bh - rail_h + 0.01, zc], r, 6))
    tilt = np.radians(rng.uniform(0, 14)) if rng.random() < 0.7 else 0.0
    return rotate_x(parts, tilt, (0, h, z0))


def _chair_arms(rng, w, d, h):
    """Arm rests on both sides: a bar over the seat edge held by a front post."""
    arm_y = h + rng.uniform(0.17, 0.26)
    aw = rng.uniform(0.04, 0.07)
    at = rng.uniform(0.025, 0.04)
    front = d / 2 - rng.uniform(0.0, 0.08)
    parts = []
    for sx in (-1, 1):
        x = sx * (w / 2 - aw / 2 + rng.uniform(0, 0.02))
        parts.append(box((x - aw / 2, arm_y, -d / 2), (x + aw / 2, arm_y + at, front)))
        post = aw * 0.6
        zp = front - post - 0.02
        parts.append(box((x - post / 2, h - 0.01, zp), (x + post / 2, arm_y, zp + post)))
    return parts


# ======================================================================= table
def _table(rng):
    """Dining or coffee height; rectangular or round top on four legs or a pedestal."""
    coffee = rng.random() < 0.25
    height = rng.uniform(0.38, 0.48) if coffee else rng.uniform(0.70, 0.78)
    top_t = rng.uniform(0.025, 0.05)
    under = height - top_t
    round_top = rng.random() < 0.3
    if round_top:
        radius = rng.uniform(0.3, 0.6)
        sides = int(rng.integers(8, 13))
        parts = [lathe([0, under, 0], [0, height, 0], [(0, radius), (1, radius)], sides)]
        half_x = half_z = radius * rng.uniform(0.55, 0.68)  # legs inside the disc
    else:
        half_x = rng.uniform(0.4, 0.9) if not coffee else rng.uniform(0.4, 0.65)
        half_z = min(half_x, rng.uniform(0.3, 0.5))
        parts = [box((-half_x, under, -half_z), (half_x, height, half_z))]
    if rng.random() < (0.55 if round_top else 0.12):
        parts += _pedestal(rng, under, min(half_x, half_z))
        return parts
    leg = rng.uniform(0.04, 0.08)
    inset = rng.uniform(0.0, 0.06) if not round_top else 0.0
    splay = rng.uniform(0.02, 0.05) if rng.random() < 0.15 else 0.0
    legs, axes = _four_legs(rng, half_x, half_z, under, leg, inset, splay)
    parts += legs
    if rng.random() < 0.5:
        parts += _apron(rng, axes, under)
    if not round_top and rng.random() < 0.25:
        parts += _shelf(rng, axes, height, leg)
    elif rng.random() < 0.3:
        parts += _stretchers(rng, axes, rng.uniform(0.1, 0.25) * height, leg * 0.5)
    return parts


def _apron(rng, axes, under):
    """Boards just below the top between the leg tops, as on most dining tables."""
    ah = rng.uniform(0.05, 0.10)
    at = rng.uniform(0.015, 0.025)
    tops = [a[1] for a in axes]
    parts = []
    for i, j in ((0, 1), (2, 3), (0, 2), (1, 3)):
        a, b = tops[i].copy(), tops[j].copy()
        a[1] = b[1] = under - ah / 2
        parts.append(beam(a, b, at, ah))
    return parts


def _shelf(rng, axes, height, leg):
    """A lower shelf board spanning the legs, which it pierces."""
    y = rng.uniform(0.1, 0.25) * height
    p = np.array([_point_on_leg(a, y) for a in axes])
    lo, hi = p.min(0) - leg / 2, p.max(0) + leg / 2
    return [box((lo[0], y, lo[2]), (hi[0], y + rng.uniform(0.015, 0.03), hi[2]))]


def _pedestal(rng, under, reach):
    """A central column on a disc foot or on three or four foot bars."""
    col_r = rng.uniform(0.035, 0.08)
    sides = int(rng.integers(6, 13))
    foot_h = rng.uniform(0.03, 0.06)
    parts = [cylinder([0, foot_h * 0.5, 0], [0, under, 0], col_r, sides)]
    foot_r = reach * rng.uniform(0.6, 0.9)
    if rng.random() < 0.5:
        parts.append(lathe([0, 0, 0], [0, foot_h, 0], [(0, foot_r), (1, foot_r * 0.6)], sides))
    else:
        n = int(rng.integers(3, 5))
        for k in range(n):
            angle = 2 * np.pi * k / n + np.pi / 4
            tip = [foot_r * np.cos(angle), foot_h / 2, foot_r * np.sin(angle)]
            parts.append(beam([0, foot_h / 2, 0], tip, col_r * 0.8, foot_h))
    if rng.random() < 0.5:  # a cross plate spreads the top's load onto the column
        plate = reach * 0.5
        parts.append(box((-plate, under - 0.02, -plate), (plate, under, plate)))
    return parts


# ======================================================================= bench
def _bench(rng):
    """A long seat on two or three leg pairs or two slab ends, maybe with a backrest."""
    length = rng.uniform(1.0, 1.8)
    depth = rng.uniform(0.30, 0.45)
    h = rng.uniform(0.40, 0.48)
    t = rng.uniform(0.04, 0.08)
    parts = _bench_seat(rng, length, depth, h, t)
    slabs = rng.random() < 0.35
    under = h - t
    if slabs:
        inset = rng.uniform(0.03, 0.15)
        st = rng.uniform(0.04, 0.07)
        sd = depth * rng.uniform(0.8, 1.0)
        ends = [-length / 2 + inset, length / 2 - inset - st]
        for x in ends:
            parts.append(box((x, 0, -sd / 2), (x + st, under, sd / 2)))
        if rng.random() < 0.5:
            y = rng.uniform(0.08, 0.2)
            parts.append(box((ends[0] + st, y, -0.03), (ends[1], y + 0.06, 0.03)))
        support_x = [x + st / 2 for x in ends]
    else:
        n_pairs = 3 if length > 1.4 and rng.random() < 0.6 else 2
        leg = rng.uniform(0.04, 0.07)
        inset = rng.uniform(0.0, 0.08)
        xs = np.linspace(-length / 2 + inset + leg / 2, length / 2 - inset - leg / 2, n_pairs)
        zf = depth / 2 - rng.uniform(0.0, 0.04) - leg / 2
        ring = rect(leg / 2, leg / 2)
        for x in xs:
            for z in (-zf, zf):
                parts.append(column([x, 0, z], [x, under, z], ring))
        if rng.random() < 0.5:
            y = rng.uniform(0.08, 0.2)
            s = leg * 0.6
            parts.append(beam([xs[0], y, 0], [xs[-1], y, 0], s, s))
            for x in xs:  # cross bars tie each leg pair to the long stretcher
                parts.append(beam([x, y, -zf], [x, y, zf], s, s))
        support_x = list(xs)
    if rng.random() < 0.4:
        parts += _bench_back(rng, support_x, length, depth, h, t)
    return parts


def _bench_seat(rng, length, depth, h, t):
    """A solid board, or three to five slats with gaps along the length."""
    if rng.random() < 0.6:
        return [box((-length / 2, h - t, -depth / 2), (length / 2, h, depth / 2))]
    n = int(rng.integers(3, 6))
    gap = rng.uniform(0.008, 0.02)
    slat = (depth - gap * (n - 1)) / n
    parts = []
    for k in range(n):
        z = -depth / 2 + k * (slat + gap)
        parts.append(box((-length / 2, h - t, z), (length / 2, h, z + slat)))
    return parts


def _bench_back(rng, support_x, length, depth, h, t):
    """Posts over the supports at the rear edge carrying one to three long boards."""
    bh = rng.uniform(0.28, 0.45)
    post = rng.uniform(0.03, 0.05)
    z0 = -depth / 2
    parts = []
    for x in support_x:
        parts.append(box((x - post / 2, h - t, z0), (x + post / 2, h + bh, z0 + post)))
    n = int(rng.integers(1, 4))
    board_h = bh * rng.uniform(0.15, 0.6) / n
    for k in range(n):
        y = h + bh - board_h - k * (bh * 0.8 / max(n, 1))
        parts.append(box((-length / 2 + 0.02, y, z0 + post),
                          (length / 2 - 0.02, y + board_h, z0 + post + 0.02)))
    tilt = np.radians(rng.uniform(0, 12))
    return rotate_x(parts, tilt, (0, h, z0))


# ======================================================================== lamp
def _lamp(rng):
    """Floor or desk lamp: base, pole (straight or with an arm) and an open shade."""
    floor = rng.random() < 0.45
    if floor:
        height = rng.uniform(1.3, 1.8)
        base_r, base_t = rng.uniform(0.12, 0.2), rng.uniform(0.02, 0.04)
        pole_r = rng.uniform(0.012, 0.02)
    else:
        height = rng.uniform(0.35, 0.6)
        base_r, base_t = rng.uniform(0.07, 0.12), rng.uniform(0.02, 0.05)
        pole_r = rng.uniform(0.008, 0.016)
    parts = [_lamp_base(rng, base_r, base_t)]
    style = rng.choice(["straight", "straight", "arm"])
    if style == "straight":
        parts += _straight_lamp(rng, floor, height, base_t, pole_r)
    else:
        parts += _arm_lamp(rng, floor, height, base_t, pole_r)
    return parts


def _lamp_base(rng, r, t):
    if rng.random() < 0.7:
        sides = int(rng.integers(8, 13))
        return lathe([0, 0, 0], [0, t, 0], [(0, r), (1, r * rng.uniform(0.7, 1.0))], sides)
    return box((-r, 0, -r * 0.8), (r, t, r * 0.8))


def _shade(top, down, r_top, r_bottom, length, sides):
    """An open cone frustum (no caps): its two rims are boundary edges, as in scanned or
    modelled lamp shades, which are thin surfaces."""
    top = np.asarray(top, float)
    down = np.asarray(down, float) / np.linalg.norm(down)
    return lathe(top, top + length * down, [(0, r_top), (1, r_bottom)], sides, caps=(False, False))


def _bulb(center, axis, r, sides=6):
    """A small lathe-turned bulb (a capped ring of four sections)."""
    center, axis = np.asarray(center, float), np.asarray(axis, float) / np.linalg.norm(axis)
    a, b = center - axis * r, center + axis * r
    return lathe(a, b, [(0, r * 0.4), (0.3, r), (0.7, r), (1, r * 0.4)], sides)


def _straight_lamp(rng, floor, height, base_t, pole_r):
    """Pole straight up into a drum or cone shade; sometimes two pole sections."""
    sides = int(rng.integers(6, 9))
    shade_h = height * (rng.uniform(0.15, 0.2) if floor else rng.uniform(0.3, 0.45))
    r_bottom = shade_h * rng.uniform(0.6, 1.0)
    r_top = r_bottom * rng.uniform(0.45, 0.95)
    top = height
    pole_top = top - shade_h * 0.5
    parts = []
    if rng.random() < 0.4:  # a thicker lower section (vase or tube) under a thin rod
        split = base_t + (pole_top - base_t) * rng.uniform(0.25, 0.6)
        body_r = pole_r * rng.uniform(2.0, 4.0) if not floor else pole_r * 1.6
        bulge = body_r * rng.uniform(1.0, 1.5)
        parts.append(lathe([0, base_t * 0.5, 0], [0, split, 0],
                            [(0, body_r), (0.5, bulge), (1, body_r * 0.6)], sides))
        parts.append(cylinder([0, split - 0.01, 0], [0, pole_top, 0], pole_r, sides))
    else:
        parts.append(cylinder([0, base_t * 0.5, 0], [0, pole_top, 0], pole_r, sides))
    shade_sides = int(rng.integers(8, 13))
    parts.append(_shade([0, top, 0], [0, -1, 0], r_top, r_bottom, shade_h, shade_sides))
    if rng.random() < 0.6:
        parts.append(_bulb([0, pole_top + shade_h * 0.1, 0], Y_AXIS,
                           min(r_top * 0.6, shade_h * 0.25)))
    return parts


def _arm_lamp(rng, floor, height, base_t, pole_r):
    """A pole with one or two angled arm segments carrying a downward cone shade: an
    arc floor lamp or an architect's desk lamp."""
    sides = int(rng.integers(6, 9))
    lean = rng.uniform(-0.25, 0.25)
    joint = np.array([height * lean * 0.3,
                      height * rng.uniform(0.5, 0.9 if floor else 0.75), 0.0])
    start = np.array([0.0, base_t * 0.5, 0.0])
    parts = [cylinder(start, joint, pole_r, sides)]
    reach = height * rng.uniform(0.35, 0.6) if not floor else rng.uniform(0.3, 0.5)
    rise = height - joint[1]
    tip = joint + [reach, rise, 0.0]
    if not floor and rng.random() < 0.6:  # elbow: the second segment folds forward
        elbow = joint + [reach * 0.2, rise * 1.1, 0.0]
        tip = elbow + [reach * 0.8, -rise * rng.uniform(0.1, 0.4), 0.0]
        parts.append(cylinder(joint, elbow, pole_r, sides))
        hinge = np.array([0, 0, pole_r * 2])  # the knuckle of the elbow, across the arm
        parts.append(cylinder(joint - hinge, joint + hinge, pole_r * 1.5, 6))
        parts.append(cylinder(elbow, tip, pole_r, sides))
    else:
        parts.append(cylinder(joint, tip, pole_r, sides))
    shade_len = rng.uniform(0.1, 0.16) if not floor else rng.uniform(0.18, 0.28)
    r_top = shade_len * rng.uniform(0.2, 0.4)
    r_bottom = shade_len * rng.uniform(0.6, 0.9)
    down = np.array([rng.uniform(0.0, 0.8), -1.0, 0.0])
    shade_top = tip - 0.01 * down
    shade_sides = int(rng.integers(8, 13))
    parts.append(_shade(shade_top, down, r_top, r_bottom, shade_len, shade_sides))
    if rng.random() < 0.6:
        d = down / np.linalg.norm(down)
        parts.append(_bulb(shade_top + d * shade_len * 0.55, d, r_top * 0.9))
    return parts


# ===================================================================== front end
_BUILDERS = {"chair": _chair, "table": _table, "bench": _bench, "lamp": _lamp}


def _rng(category: str, seed: int) -> np.random.Generator:
    """A generator of its own per (category, seed): the category enters through a
    stable CRC, not Python's salted hash, so results are the same in every process."""
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.default_rng(np.random.SeedSequence([zlib.crc32(category.encode()), int(seed)]))


def _assemble(parts) -> SimplicialComplex:
    sc = union_of_parts(parts, decimals=6)
    unit, _, _ = normalize_unit_cube(sc.vertices)
    return SimplicialComplex(unit, sc.edges, sc.triangles)


def generate(category: str, seed: int) -> SimplicialComplex:
    """One shape of `category` (one of CATEGORIES), fully determined by (category, seed),
    normalized to the unit cube with y up; at most MAX_TRIANGLES triangles."""
    if category not in _BUILDERS:
        raise ValueError(f"unknown category {category!r}; "
                         f"valid categories: {', '.join(CATEGORIES)}")
    sc = _assemble(_BUILDERS[category](_rng(category, seed)))
    if sc.n_triangles > MAX_TRIANGLES:
        raise RuntimeError(f"{category} seed {seed}: {sc.n_triangles} triangles exceed the "
                           f"budget of {MAX_TRIANGLES}")
    return sc


def generate_set(n_per_category: int, seed: int = 0) -> list[tuple[str, str, SimplicialComplex]]:
    """`n_per_category` shapes of every category, seeds seed .. seed + n - 1, as
    (name, category, complex) with names like 'chair_0003'."""
    if n_per_category < 0:
        raise ValueError(f"n_per_category must be >= 0, got {n_per_category}")
    return [(f"{cat}_{s:04d}", cat, generate(cat, s))
            for cat in CATEGORIES for s in range(seed, seed + n_per_category)]
