"""Tests of armesh.eval.metrics: sampling, Chamfer, MMD / COV / 1-NNA, EMD, FID / KID."""

import numpy as np
import pytest
import torch

from armesh.geometry.complex import SimplicialComplex
from armesh.eval.metrics import (
    InceptionFeatures,
    chamfer_matrix,
    emd_matrix,
    fid_from_features,
    fid_kid,
    kid_from_features,
    mmd_cov_1nna,
    sample_points,
)
from armesh.eval.surface import sample_surface


def chamfer_loop(x, y):
    """Plain double loop, float64: mean_x min_y |x-y|^2 + mean_y min_x |x-y|^2."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    ax = np.mean([min(((p - q) ** 2).sum() for q in y) for p in x])
    ay = np.mean([min(((p - q) ** 2).sum() for p in x) for q in y])
    return ax + ay


def loop_matrix(a, b):
    return np.array([[chamfer_loop(x, y) for y in b] for x in a])


def clouds(k, n, seed):
    return np.random.default_rng(seed).random((k, n, 3)).astype(np.float32) - 0.5


# ------------------------------------------------------------------ sampling
def test_sample_points_respects_areas():
    # two disjoint right triangles with areas 1 and 3
    v = [[0, 0, 0], [2, 0, 0], [0, 1, 0], [10, 0, 0], [13, 0, 0], [10, 2, 0]]
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1, 2], [3, 4, 5]])
    p = sample_points(sc, n=20000, seed=1, normalize=False)
    assert p.shape == (20000, 3) and p.dtype == np.float32
    frac = np.mean(p[:, 0] < 5)
    assert abs(frac - 0.25) < 0.015
    # inside the triangles
    first = p[p[:, 0] < 5]
    assert np.all(first[:, 0] / 2 + first[:, 1] <= 1 + 1e-5) and np.all(first >= -1e-6)
    # uniform inside a triangle: mean is the centroid
    assert np.allclose(first.mean(0), [2 / 3, 1 / 3, 0], atol=0.02)


def test_sample_points_normalized_and_deterministic():
    v = [[0, 0, 0], [4, 0, 0], [0, 2, 0], [0, 0, 1]]
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    p = sample_points(sc, n=4096, seed=3)
    lo, hi = p.min(0), p.max(0)
    assert np.allclose((lo + hi) / 2, 0, atol=1e-6)
    assert np.isclose((hi - lo).max(), 1, atol=1e-6)
    assert np.array_equal(p, sample_points(sc, n=4096, seed=3))
    assert not np.array_equal(p, sample_points(sc, n=4096, seed=4))


def test_sample_points_edges_only():
    # two edges of lengths 1 and 3 on the x axis (apart)
    v = [[0, 0, 0], [1, 0, 0], [5, 0, 0], [8, 0, 0]]
    sc = SimplicialComplex.from_simplices(v, edges=[[0, 1], [2, 3]])
    p = sample_points(sc, n=20000, seed=0, normalize=False)
    assert np.allclose(p[:, 1:], 0)
    assert abs(np.mean(p[:, 0] < 3) - 0.25) < 0.015
    assert np.all((p[:, 0] <= 1) | (p[:, 0] >= 5))
    pn = sample_points(sc, n=100, seed=0)
    assert np.isclose(pn[:, 0].max() - pn[:, 0].min(), 1, atol=1e-6)


def test_sample_points_points_only_and_wires_ignored_with_triangles():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 1.0]])
    sc = SimplicialComplex.from_simplices(v)
    p = sample_points(sc, n=50, seed=0, normalize=False)
    assert p.shape == (50, 3)
    assert all(any(np.allclose(q, w) for w in v) for q in p)
    assert len({tuple(q) for q in p}) == 3  # with replacement, all three drawn
    single = SimplicialComplex.from_simplices([[2, 3, 4]])
    assert np.allclose(sample_points(single, n=5), 0)  # zero extent: centred only
    # a triangle plus an isolated edge and point far away: only the triangle is sampled
    v2 = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [11, 0, 0], [20, 20, 20]]
    sc2 = SimplicialComplex.from_simplices(v2, edges=[[3, 4]], triangles=[[0, 1, 2]])
    p2 = sample_points(sc2, n=500, seed=0, normalize=False)
    assert p2.max() <= 1 + 1e-6
    # an empty complex (a face-order prefix before its first face) is the origin, n times
    empty = sample_points(SimplicialComplex.from_simplices(np.zeros((0, 3))), n=7)
    assert empty.shape == (7, 3) and not empty.any()


def test_sample_points_are_the_surface_samples_normalized():
    v = [[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]]
    sc = SimplicialComplex.from_simplices(v, triangles=[[0, 1, 2], [0, 2, 3]])
    raw = sample_surface(sc.vertices, sc.edges, sc.triangles, n=300, seed=5)
    assert raw.dtype == np.float64
    assert np.array_equal(raw.astype(np.float32), sample_points(sc, n=300, seed=5, normalize=False))


# ------------------------------------------------------------------ Chamfer
@pytest.mark.parametrize("backend", ["torch", "kdtree"])
def test_chamfer_matches_double_loop(backend):
    a, b = clouds(4, 60, 0), clouds(3, 45, 1)
    ref = loop_matrix(a, b)
    got = chamfer_matrix(a, b, backend=backend, chunk=5).numpy()
    assert got.shape == (4, 3)
    assert np.allclose(got, ref, rtol=1e-5, atol=1e-7)
    sym = chamfer_matrix(a, backend=backend, chunk=3).numpy()
    assert np.allclose(sym, loop_matrix(a, a), rtol=1e-5, atol=1e-7)
    assert np.allclose(np.diag(sym), 0) and np.allclose(sym, sym.T)


@pytest.mark.parametrize("backend", ["torch", "kdtree"])
def test_chamfer_ragged_clouds(backend):
    rng = np.random.default_rng(5)
    a = [rng.random((n, 3)) for n in (10, 37, 5)]
    b = [rng.random((n, 3)) for n in (23, 1)]
    got = chamfer_matrix(a, b, backend=backend, dtype=torch.float64).numpy()
    assert np.allclose(got, loop_matrix(a, b), rtol=1e-9)


def test_chamfer_single_points_exact():
    # {0} vs {t}: each side contributes |t|^2
    a = np.zeros((1, 1, 3))
    t = np.array([[[0.3, -0.4, 1.2]]])
    for backend in ("torch", "kdtree"):
        d = chamfer_matrix(a, t, backend=backend, dtype=torch.float64).item()
        assert d == pytest.approx(2 * (0.09 + 0.16 + 1.44), rel=1e-12)


def test_chamfer_backends_agree_at_2048():
    a, b = clouds(3, 2048, 2), clouds(2, 2048, 3)
    d_t = chamfer_matrix(a, b, backend="torch").numpy()
    d_k = chamfer_matrix(a, b, backend="kdtree").numpy()
    assert np.allclose(d_t, d_k, rtol=1e-4)


# ------------------------------------------------------------------ MMD / COV / 1-NNA
def test_identical_sets():
    s = clouds(6, 200, 7)
    m = mmd_cov_1nna(s, s.copy())
    assert m["cov_cd_pct"] == 100
    assert m["mmd_cd_x1e3"] == pytest.approx(0, abs=1e-9)
    # every cloud's nearest neighbour is its exact copy in the other set: 1-NNA = 0%
    assert m["1nna_cd_pct"] == 0


def test_shift_raises_mmd_by_expected_amount():
    s = clouds(5, 100, 8)
    t = np.array([0.01, -0.02, 0.015], np.float32)
    r = s + t
    m = mmd_cov_1nna(s, r)
    d_sr = loop_matrix(s, r)
    assert m["mmd_cd_x1e3"] == pytest.approx(d_sr.min(0).mean() * 1e3, rel=1e-5)
    # single-point clouds: exact 2 |t|^2
    p = np.zeros((3, 1, 3))
    p[:, 0, 0] = [0, 10, 20]
    m1 = mmd_cov_1nna(p, p + t)
    assert m1["mmd_cd_x1e3"] == pytest.approx(2 * float(t @ t) * 1e3, rel=1e-5)
    assert m1["cov_cd_pct"] == 100


def test_permutation_invariance():
    rng = np.random.default_rng(9)
    s, r = clouds(7, 150, 10), clouds(5, 150, 11) + 0.05
    base = mmd_cov_1nna(s, r)
    s2 = np.stack([c[rng.permutation(len(c))] for c in s])[rng.permutation(len(s))]
    r2 = np.stack([c[rng.permutation(len(c))] for c in r])[rng.permutation(len(r))]
    other = mmd_cov_1nna(s2, r2)
    for key in ("mmd_cd_x1e3", "cov_cd_pct", "1nna_cd_pct"):
        assert other[key] == pytest.approx(base[key], rel=1e-5)


def test_1nna_separated_sets_and_cov():
    s = clouds(6, 100, 12) * 0.1
    r = clouds(4, 100, 13) * 0.1 + 5.0
    m = mmd_cov_1nna(s, r)
    assert m["1nna_cd_pct"] == 100
    # all samples are far from all references; COV counts distinct nearest refs
    assert 25 <= m["cov_cd_pct"] <= 100
    # one sample only: COV = 1 / n_refs
    assert mmd_cov_1nna(s[:1], r)["cov_cd_pct"] == pytest.approx(25)


def test_emd():
    a = clouds(3, 64, 14)
    t = np.array([0.2, 0, 0])
    e = emd_matrix(a, a + t, points=64).numpy()
    # a translated copy: the identity matching costs |t|, and no matching costs less
    assert np.allclose(np.diag(e), 0.2, atol=1e-9)
    sym = emd_matrix(a, points=32).numpy()
    assert np.allclose(np.diag(sym), 0) and np.allclose(sym, sym.T)
    m = mmd_cov_1nna(a, a + t, emd=True, emd_points=64)
    assert m["mmd_emd_x1e2"] == pytest.approx(20, rel=1e-6) or m["mmd_emd_x1e2"] < 20


# ------------------------------------------------------------------ FID / KID
def test_fid_kid_math_matches_torchmetrics():
    tm = pytest.importorskip("torchmetrics.image.fid")
    from torchmetrics.image.kid import KernelInceptionDistance

    rng = np.random.default_rng(0)
    w = torch.from_numpy(rng.standard_normal((3 * 8 * 8, 6)))

    class Feat(torch.nn.Module):
        num_features = 6

        def forward(self, x):
            return (x.double().reshape(len(x), -1) / 255) @ w

    a = rng.integers(0, 256, (40, 3, 8, 8), dtype=np.uint8)
    b = np.clip(a.astype(int) + rng.integers(0, 80, a.shape), 0, 255).astype(np.uint8)
    fa, fb = Feat()(torch.from_numpy(a)).numpy(), Feat()(torch.from_numpy(b)).numpy()
    fid = tm.FrechetInceptionDistance(feature=Feat())
    fid.update(torch.from_numpy(b), real=True)
    fid.update(torch.from_numpy(a), real=False)
    assert fid_from_features(fa, fb) == pytest.approx(float(fid.compute()), rel=1e-4)
    # KID with subsets of the whole set: every subset is the full set, deterministic
    kid = KernelInceptionDistance(feature=Feat(), subsets=3, subset_size=40)
    kid.update(torch.from_numpy(b), real=True)
    kid.update(torch.from_numpy(a), real=False)
    k_mean, _ = kid.compute()
    mine, std = kid_from_features(fa, fb, subsets=3, subset_size=40)
    # every subset is the same set: the spread is rounding only (its size varies by CPU)
    assert mine == pytest.approx(float(k_mean), rel=1e-6) and std <= 1e-12 * abs(mine)
    assert fid_from_features(fa, fa) == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize("n1,n2", [(5, 7), (40, 30)])
def test_fid_auto_matches_sqrtm(n1, n2):
    rng = np.random.default_rng(n1)
    f1 = rng.standard_normal((n1, 16)) @ rng.standard_normal((16, 16))
    f2 = rng.standard_normal((n2, 16)) * 2 + 0.5
    ref = fid_from_features(f1, f2, method="sqrtm")
    assert fid_from_features(f1, f2) == pytest.approx(ref, rel=1e-6)
    assert fid_from_features(f1, f1) == pytest.approx(0, abs=1e-9)


def test_inception_unavailable_is_reported(tmp_path):
    f = InceptionFeatures(weights=tmp_path / "missing.pt")
    assert not f.available() and "does not exist" in f.reason
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torchscript file")
    g = InceptionFeatures(weights=bad)
    assert not g.available() and "cannot load" in g.reason
    with pytest.raises(RuntimeError, match="unavailable"):
        fid_kid(np.zeros((2, 8, 8, 3), np.uint8), np.zeros((2, 8, 8, 3), np.uint8), features=g)


@pytest.fixture(scope="module")
def inception():
    f = InceptionFeatures()
    if not f.available():
        pytest.skip(f"FID Inception network unavailable: {f.reason}")
    return f


def test_fid_with_inception(inception):
    rng = np.random.default_rng(1)
    smooth = np.kron(rng.integers(0, 256, (4, 8, 8, 3)), np.ones((1, 8, 8, 1))).astype(np.uint8)
    noise = rng.integers(0, 256, (4, 64, 64, 3), dtype=np.uint8)
    f = inception(smooth)
    assert f.shape == (4, 2048) and np.all(np.isfinite(f))
    assert np.allclose(inception(smooth[:1]), f[:1], atol=1e-4)  # batch independent
    diff = fid_kid(smooth, noise, features=inception, kid_subsets=5)
    assert set(diff) >= {"fid", "kid_mean", "kid_std"}
    assert diff["fid"] > 1.0 and diff["kid_mean"] > 0
    assert abs(fid_from_features(f, f)) < 1e-6 * diff["fid"]
    # the unbiased KID of a set with itself is not 0 (the cross term keeps the diagonal):
    # slightly negative, and far below that of two different sets
    assert kid_from_features(f, f, subsets=5)[0] < 0.01 * diff["kid_mean"]


def test_an_empty_complex_is_the_origin():
    from armesh.eval.metrics import sample_points
    from armesh.geometry.complex import SimplicialComplex

    points = sample_points(SimplicialComplex.from_simplices(np.zeros((0, 3))), n=16)
    assert points.shape == (16, 3) and not points.any()
