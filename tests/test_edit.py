"""Skeleton editing: deformation (armesh.apps.deform) and mesh files (armesh.apps.edit)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from armesh.geometry.complex import SimplicialComplex
from armesh.apps.deform import (deform, displacements, skeleton_rotations, skeleton_weights,
                                target_displacements)
from armesh.apps.edit import edit_file
from armesh.geometry.io import MeshError, clean_with_map, read_arrays
from armesh.apps.skeleton import Skeleton, make_skeleton, save_skeleton, sidecar_path

from conftest import SUZANNE, write_moved


# ------------------------------------------------------------------ helpers
def cleaned(path, skeleton):
    """The cleaned fine complex and the ancestor of each of its vertices."""
    v, e, t = read_arrays(path)
    sc, raw_to_clean = clean_with_map(v, e, t)
    anc = np.empty(sc.n_vertices, dtype=np.int64)
    anc[raw_to_clean[raw_to_clean >= 0]] = skeleton.ancestor[raw_to_clean >= 0]
    return sc, anc


def run_deform(sc, anc, skeleton, moved, **options):
    bones = skeleton.complex
    return deform(sc.vertices, sc.edges, sc.triangles, bones.vertices, moved, bones.edges,
                  bones.triangles, anc, **options)


def diagonal(x):
    return float(np.linalg.norm(np.ptp(x, axis=0)))


def edge_ratios(old, new, edges):
    a = np.linalg.norm(old[edges[:, 0]] - old[edges[:, 1]], axis=1)
    b = np.linalg.norm(new[edges[:, 0]] - new[edges[:, 1]], axis=1)
    keep = a > 0
    return np.exp(np.abs(np.log(b[keep] / a[keep])))



# ------------------------------------------------------------------ input checks
def test_bad_edit_inputs(tmp_path, tube):
    sk = make_skeleton(tube, 20)
    save_skeleton(sk, tmp_path / "skel.obj")
    rest = sk.complex.vertices
    out = tmp_path / "out.obj"
    (tmp_path / "few.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in rest[:-1]))
    with pytest.raises(MeshError, match="few.obj: the moved skeleton has 19 vertices"):
        edit_file(tube, tmp_path / "skel.obj", tmp_path / "few.obj", out)
    nan = rest.copy()
    nan[3, 1] = np.nan
    write_moved(tmp_path / "nan.obj", sk, nan)
    with pytest.raises(MeshError, match="nan.obj: 1 vertices have NaN"):
        edit_file(tube, tmp_path / "skel.obj", tmp_path / "nan.obj", out)
    write_moved(tmp_path / "moved.obj", sk, rest)
    other = tmp_path / "other.obj"
    other.write_bytes(tube.read_bytes() + b"# changed\n")
    with pytest.raises(MeshError, match="other.obj: not the mesh that"):
        edit_file(other, tmp_path / "skel.obj", tmp_path / "moved.obj", out)
    broken = tmp_path / "broken.obj"
    broken.write_text("v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="broken.obj: 1 vertices have NaN"):
        edit_file(broken, tmp_path / "skel.obj", tmp_path / "moved.obj", out)
    with pytest.raises(MeshError, match="missing.obj: no such file"):
        edit_file(tube, tmp_path / "missing.obj", tmp_path / "moved.obj", out)
    sidecar_path(tmp_path / "skel.obj").unlink()
    with pytest.raises(MeshError, match="sidecar skel.armesh.json is missing"):
        edit_file(tube, tmp_path / "skel.obj", tmp_path / "moved.obj", out)
    assert not out.exists()
    with pytest.raises(ValueError, match="1 to"):
        make_skeleton(tube, 10_000)


# ------------------------------------------------------------------ deformation
@pytest.mark.parametrize("merge_tolerance", [0.0, 1e-3])
def test_identity_edit_changes_nothing(tmp_path, tube, merge_tolerance):
    sk = make_skeleton(tube, 20, merge_tolerance=merge_tolerance)
    save_skeleton(sk, tmp_path / "skel.obj")
    write_moved(tmp_path / "moved.obj", sk, sk.complex.vertices)
    new = edit_file(tube, tmp_path / "skel.obj", tmp_path / "moved.obj", tmp_path / "out.obj")
    raw = read_arrays(tube)[0]
    assert np.abs(new - raw).max() < 1e-9
    assert np.abs(read_arrays(tmp_path / "out.obj")[0] - raw).max() < 1e-9


@pytest.mark.parametrize("motion", ["translation", "rotation"])
def test_rigid_skeleton_motion_moves_the_mesh_rigidly(suzanne_skeleton, motion):
    sk = suzanne_skeleton
    sc, anc = cleaned(SUZANNE, sk)
    rot = (np.eye(3) if motion == "translation"
           else Rotation.from_euler("xyz", [35, -60, 20], degrees=True).as_matrix())
    shift = np.array([0.7, -1.3, 2.1])
    new = run_deform(sc, anc, sk, sk.complex.vertices @ rot.T + shift)
    expected = sc.vertices @ rot.T + shift
    assert np.abs(new - expected).max() < 1e-6 * diagonal(sc.vertices)


def test_rigid_motion_with_wires_points_and_unreferenced(tmp_path, tube):
    sk = make_skeleton(tube, 20)
    save_skeleton(sk, tmp_path / "skel.obj")
    rot = Rotation.from_euler("zyx", [80, 10, -30], degrees=True).as_matrix()
    write_moved(tmp_path / "moved.obj", sk, sk.complex.vertices @ rot.T + 3.0)
    new = edit_file(tube, tmp_path / "skel.obj", tmp_path / "moved.obj", tmp_path / "out.obj")
    raw = read_arrays(tube)[0]
    assert np.abs(new - (raw @ rot.T + 3.0)).max() < 1e-6 * diagonal(raw)


def local_edit(sk, sc, anc, amount=0.6):
    """Move the skeleton vertex with the most fine descendants along its offset from
    the skeleton's centre."""
    rest = sk.complex.vertices
    a = int(np.argmax(np.bincount(anc, minlength=sk.n_vertices)))
    e = sk.complex.edges
    edge = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1).mean()
    out = rest[a] - rest.mean(axis=0)
    moved = rest.copy()
    moved[a] += amount * edge * out / np.linalg.norm(out)
    return a, moved, edge


def test_local_edit_is_local_and_smooth(suzanne_skeleton):
    sk = suzanne_skeleton
    sc, anc = cleaned(SUZANNE, sk)
    a, moved, edge = local_edit(sk, sc, anc)
    new = run_deform(sc, anc, sk, moved)
    shift = np.linalg.norm(new - sc.vertices, axis=1)
    dist = np.linalg.norm(sc.vertices - sk.complex.vertices[a], axis=1)
    near, far = shift[dist < 0.5 * edge], shift[dist > 3 * edge]
    assert len(near) and len(far)
    assert near.mean() > 0.3 * np.linalg.norm(moved[a] - sk.complex.vertices[a])
    assert near.min() > 10 * far.max()
    # smooth: no tearing where ancestor regions meet, unlike the piecewise targets
    ratios = edge_ratios(sc.vertices, new, sc.edges)
    bones = sk.complex
    rotations = skeleton_rotations(bones.vertices, moved, bones.edges)
    ones = np.ones((sc.n_vertices, 1))
    piecewise = sc.vertices + target_displacements(sc.vertices, anc[:, None], ones,
                                                   bones.vertices, moved, rotations)
    assert ratios.max() < 1.5
    assert ratios.max() < edge_ratios(sc.vertices, piecewise, sc.edges).max()


def test_skinning_weights_are_a_partition_of_unity(suzanne_skeleton):
    sk = suzanne_skeleton
    sc, anc = cleaned(SUZANNE, sk)
    corners, weights = skeleton_weights(sc.vertices, anc, sk.complex)
    assert np.allclose(weights.sum(axis=1), 1) and (weights >= -1e-12).all()
    assert corners.min() >= 0 and corners.max() < sk.n_vertices
    # a skeleton vertex's own location is weighted (almost) only by itself
    own, w = skeleton_weights(sk.complex.vertices, np.arange(sk.n_vertices), sk.complex)
    assert np.allclose((w * (own == np.arange(sk.n_vertices)[:, None])).sum(axis=1), 1)


@pytest.mark.parametrize("k", [1, 2])
def test_tiny_skeletons(tube, k):
    sk = make_skeleton(tube, k)
    sc, anc = cleaned(tube, sk)
    shift = np.array([0.1, 0.2, -0.3])
    new = run_deform(sc, anc, sk, sk.complex.vertices + shift)
    assert np.abs(new - sc.vertices - shift).max() < 1e-9
    moved = sk.complex.vertices.copy()
    moved[0] += [0.0, 0.5, 0.0]
    assert np.isfinite(run_deform(sc, anc, sk, moved)).all()


def test_degenerate_rings_grow_and_collinear_skeletons_align():
    rng = np.random.default_rng(3)
    rot = Rotation.from_euler("xyz", [20, 30, 40], degrees=True).as_matrix()
    rest = rng.normal(size=(12, 3))
    chain = np.stack([np.arange(11), np.arange(1, 12)], axis=1)  # 1-ring ends: 2 points
    rotations = skeleton_rotations(rest, rest @ rot.T, chain[:1])  # most vertices alone
    assert np.allclose(rotations, rot, atol=1e-10)
    line = np.outer(np.arange(5.0), [1.0, 2.0, 2.0])
    rotations = skeleton_rotations(line, line @ rot.T, chain[:4])
    direction = np.array([1.0, 2.0, 2.0]) / 3
    assert np.allclose(rotations @ direction, rot @ direction, atol=1e-10)
    assert np.allclose(rotations @ np.swapaxes(rotations, 1, 2), np.eye(3), atol=1e-10)


def test_deform_checks_its_arrays(suzanne_skeleton):
    sk = suzanne_skeleton
    sc, anc = cleaned(SUZANNE, sk)
    with pytest.raises(ValueError, match="both be"):
        run_deform(sc, anc, sk, sk.complex.vertices[:-1])
    with pytest.raises(ValueError, match="one ancestor per fine vertex"):
        run_deform(sc, anc[:-1], sk, sk.complex.vertices)
    bad = sk.complex.vertices.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="moved skeleton: NaN or infinite"):
        run_deform(sc, anc, sk, bad)


def test_points_only_complex_takes_targets():
    v = np.random.default_rng(0).normal(size=(30, 3))
    sk = make_skeleton((v, None, None), 5)
    assert isinstance(sk, Skeleton) and sk.fine_sha256 is None
    moved = sk.complex.vertices + [1.0, 0.0, 0.0]
    u = displacements(v, None, None, sk.complex.vertices, moved, sk.complex.edges,
                      sk.complex.triangles, sk.ancestor)
    assert np.allclose(u, [1.0, 0.0, 0.0], atol=1e-12)


# ------------------------------------------------------------------ output files
def edited_obj(tmp_path, fine):
    """Skeleton (20 vertices) of `fine`, a local edit of it, and the edited OBJ: (its path,
    the new vertices)."""
    sk = make_skeleton(fine, 20)
    save_skeleton(sk, tmp_path / "skel.obj")
    _, moved, _ = local_edit(sk, *cleaned(fine, sk))
    write_moved(tmp_path / "moved.obj", sk, moved)
    out = tmp_path / "out.obj"
    return out, edit_file(fine, tmp_path / "skel.obj", tmp_path / "moved.obj", out)


def test_obj_rewrite_keeps_every_other_byte(tmp_path, tube):
    out, new = edited_obj(tmp_path, tube)
    before = tube.read_bytes().splitlines(keepends=True)
    after = out.read_bytes().splitlines(keepends=True)
    assert len(before) == len(after)
    k = 0
    for old, now in zip(before, after, strict=True):
        if old.split()[:1] == [b"v"]:
            assert now.split()[0] == b"v" and now.split()[4:] == old.split()[4:]  # colours
            assert now[len(now.rstrip()):] == old[len(old.rstrip()):]  # CRLF kept
            assert np.allclose([float(x) for x in now.split()[1:4]], new[k], atol=1e-15)
            k += 1
        else:
            assert now == old
    assert k == len(new)
    assert np.abs(new - read_arrays(tube)[0]).max() > 0


def test_obj_rewrite_follows_continued_lines_and_comments(tmp_path, tube):
    """A `v` line continued with a backslash is rewritten as one line (the reader joins
    it), a comment after the coordinates stays, and a comment continued over a `v` line
    hides it from both the reader and the rewrite."""
    lines = tube.read_bytes().splitlines(keepends=True)
    v_rows = [i for i, line in enumerate(lines) if line.startswith(b"v ")]
    first, second = lines[v_rows[0]].split(), lines[v_rows[1]].rstrip(b"\r\n")
    lines[v_rows[0]] = b" ".join(first[:3]) + b" \\\n" + b" ".join(first[3:]) + b"\n"
    lines[v_rows[1]] = second + b"#kept\n"
    lines.insert(v_rows[2], b"# hides the next line \\\nv 9 9 9\n")
    fine = tmp_path / "fine.obj"
    fine.write_bytes(b"".join(lines))
    assert len(read_arrays(fine)[0]) == len(read_arrays(tube)[0])
    out, new = edited_obj(tmp_path, fine)
    assert np.array_equal(read_arrays(out)[0], new)
    text = out.read_bytes()
    assert b"#kept\n" in text and b"# hides the next line \\\nv 9 9 9\n" in text
    assert len(text.splitlines()) == len(fine.read_bytes().splitlines()) - 1  # joined


def test_suzanne_quads_and_other_formats(tmp_path, suzanne_skeleton):
    save_skeleton(suzanne_skeleton, tmp_path / "skel.obj")
    _, moved, _ = local_edit(suzanne_skeleton, *cleaned(SUZANNE, suzanne_skeleton))
    write_moved(tmp_path / "moved.obj", suzanne_skeleton, moved)
    new = edit_file(SUZANNE, tmp_path / "skel.obj", tmp_path / "moved.obj",
                    tmp_path / "out.obj")
    strip = [ln for ln in SUZANNE.read_bytes().splitlines() if not ln.startswith(b"v ")]
    out = (tmp_path / "out.obj").read_bytes().splitlines()
    assert [ln for ln in out if not ln.startswith(b"v ")] == strip  # f quads, vn, comments
    edit_file(SUZANNE, tmp_path / "skel.obj", tmp_path / "moved.obj", tmp_path / "out.ply")
    ply = read_arrays(tmp_path / "out.ply")
    canonical = SimplicialComplex.from_simplices(*read_arrays(SUZANNE))
    assert np.allclose(ply[0], new) and len(ply[2]) == canonical.n_triangles
