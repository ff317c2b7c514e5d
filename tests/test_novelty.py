"""Novelty (armesh.eval.novelty) and shape sets (armesh.eval.shapesets)."""

import numpy as np
import pytest

from armesh.data.sources import procedural
from armesh.eval.metrics import sample_point_clouds
from armesh.eval import novelty as novelty_module
from armesh.eval.novelty import (histogram_image, nearest_distances, novelty, share_rows,
                                 union_novelty)
from armesh.eval.shapesets import ShapeSetError, load_shapes, per_category


def clouds(seed, n=6):
    return sample_point_clouds([s.complex for s in procedural(n, seed)], n=256, seed=seed)


@pytest.fixture(scope="module")
def sets():
    return {"train": clouds(0), "heldout": clouds(1000), "new": clouds(2000)}


def test_copies_of_training_shapes_are_copies(sets):
    train = sets["train"]
    copies = train + np.random.default_rng(0).normal(0, 1e-4, train.shape).astype(np.float32)
    nov = novelty(copies, sets["heldout"], train)
    assert nov.copies_pct == 100 and nov.near_pct == 100
    assert (nov.sample_nearest == np.arange(len(train))).all()


def test_new_shapes_of_the_generator_are_near_but_rarely_copies(sets):
    nov = novelty(sets["new"], sets["heldout"], sets["train"])
    assert 20 <= nov.near_pct <= 80 and nov.copies_pct <= 35
    assert nov.copy_threshold < nov.near_threshold


def test_far_shapes_are_neither(sets):
    far = sets["new"] * 3.0 + 5.0  # far from every training shape
    nov = novelty(far, sets["heldout"], sets["train"])
    assert nov.near_pct == 0 and nov.copies_pct == 0


def test_nearest_distances_are_kept_by_content(sets, tmp_path, monkeypatch):
    heldout, train = sets["heldout"], sets["train"]
    fresh = nearest_distances(heldout, train)
    assert np.array_equal(nearest_distances(heldout, train, tmp_path), fresh)
    assert len(list(tmp_path.glob("nearest-*.npy"))) == 1
    computed = []
    real = novelty_module.chamfer_matrix
    monkeypatch.setattr(novelty_module, "chamfer_matrix",
                        lambda *a, **k: computed.append(len(a[0])) or real(*a, **k))
    assert np.array_equal(nearest_distances(heldout, train, tmp_path), fresh)
    assert computed == []  # read back, not recomputed
    moved = train.copy()
    moved[0, 0, 0] += 1e-3  # one coordinate of one training cloud: a new key
    nearest_distances(heldout, moved, tmp_path)
    assert computed == [len(heldout)] and len(list(tmp_path.glob("nearest-*.npy"))) == 2
    for path in tmp_path.glob("nearest-*.npy"):
        path.write_bytes(b"not an array")  # a damaged file is recomputed and replaced
    assert np.array_equal(nearest_distances(heldout, train, tmp_path), fresh)
    assert np.array_equal(nearest_distances(heldout, train, tmp_path), fresh)
    assert len(computed) == 2
    kept = novelty(sets["new"], heldout, train, cache_dir=tmp_path)
    plain = novelty(sets["new"], heldout, train)
    assert np.array_equal(kept.heldout_distance, plain.heldout_distance)
    assert kept.near_threshold == plain.near_threshold


def test_union_of_disjoint_sets_is_one_pass_over_the_union(sets):
    union = np.concatenate([sets["train"], clouds(3000)])
    union[7] = union[2]  # an exact tie across the parts: the lower union index wins
    samples = np.concatenate([sets["new"], union[2:3]])
    in_first = np.random.default_rng(0).random(len(union)) < 0.5
    in_first[[2, 7]] = [False, True]  # the tie's two shapes in different parts
    parts = [np.flatnonzero(in_first), np.flatnonzero(~in_first)]  # interleaved
    joined = union_novelty([(novelty(samples, sets["heldout"], union[i]), i) for i in parts])
    direct = novelty(samples, sets["heldout"], union)
    assert np.array_equal(joined.sample_distance, direct.sample_distance)
    assert np.array_equal(joined.sample_nearest, direct.sample_nearest)
    assert joined.sample_nearest[-1] == 2 and joined.sample_distance[-1] == 0
    assert np.array_equal(joined.heldout_distance, direct.heldout_distance)
    assert (joined.near_threshold, joined.copy_threshold) == (direct.near_threshold,
                                                              direct.copy_threshold)


def test_share_rows_pool_and_split_by_category(sets):
    nov = novelty(sets["new"], sets["heldout"], sets["train"])
    categories = [s.category for s in procedural(6, 2000)]
    rows = share_rows(nov, categories)
    assert [r["group"] for r in rows] == ["all", "bench", "chair", "lamp", "table"]
    assert rows[0]["n"] == 24 and sum(r["n"] for r in rows[1:]) == 24
    pooled = np.mean([r["near_pct"] * r["n"] for r in rows[1:]]) * 4 / 24
    assert pooled == pytest.approx(rows[0]["near_pct"])
    assert "heldout_near_pct" not in rows[0]  # no held-out categories given


def test_share_rows_give_each_category_the_held_out_shapes_own_shares(sets):
    """Per category, the held-out shapes' own near / copies shares under the pooled
    thresholds; pooled, the median and 10th percentile split them 50 / 10 (of 24)."""
    nov = novelty(sets["new"], sets["heldout"], sets["train"])
    held = [s.category for s in procedural(6, 1000)]
    rows = share_rows(nov, [s.category for s in procedural(6, 2000)], held)
    assert rows[0]["heldout_near_pct"] == 50.0
    assert rows[0]["heldout_copies_pct"] == pytest.approx(100 * 3 / 24)  # p10: past the 3rd
    h = nov.heldout_distance
    for row in rows[1:]:
        mine = h[np.asarray(held) == row["group"]]
        assert row["heldout_near_pct"] == pytest.approx(100 * np.mean(mine < nov.near_threshold))
        assert row["heldout_copies_pct"] == pytest.approx(
            100 * np.mean(mine < nov.copy_threshold))
    assert sum(r["heldout_near_pct"] * 6 for r in rows[1:]) == pytest.approx(50.0 * 24)
    only = share_rows(nov, ["chair"] * 23 + ["sofa"], held)
    assert only[-1]["group"] == "sofa" and only[-1]["heldout_near_pct"] is None


def test_histogram_is_a_picture(sets):
    image = histogram_image(novelty(sets["new"], sets["heldout"], sets["train"]))
    assert image.shape == (320, 640, 3) and image.dtype == np.uint8
    assert (image != 255).any()


def test_procedural_shape_sets():
    shapes = load_shapes("procedural:100000:2")
    assert [s.category for s in shapes] == ["chair"] * 2 + ["table"] * 2 + ["bench"] * 2 + \
        ["lamp"] * 2
    assert shapes[0].name == "chair_100000"
    for bad in ("procedural:", "procedural:1", "procedural:-1:2", "procedural:0:0",
                "procedural:a:b"):
        with pytest.raises(ShapeSetError, match="procedural:SEED:N"):
            load_shapes(bad)


def test_per_category_keeps_the_first_shapes_of_each_category():
    shapes = load_shapes("procedural:100000:3")
    mixed = shapes[::-1]  # categories interleaved with their order reversed
    kept = per_category(mixed, 2)
    assert [s.name for s in kept] == ["lamp_100002", "lamp_100001", "bench_100002",
                                      "bench_100001", "table_100002", "table_100001",
                                      "chair_100002", "chair_100001"]
    assert per_category(shapes, 3) == shapes
    with pytest.raises(ShapeSetError, match=r"val: fewer than 4 shapes in categories "
                       r"bench \(3\), chair \(3\), lamp \(3\), table \(3\)"):
        per_category(shapes, 4, "val")
    with pytest.raises(ShapeSetError, match="at least 1"):
        per_category(shapes, 0)


def test_shape_sets_load_only_the_shapes_kept_per_category(tmp_path, tiny_checkpoint):
    from armesh.data.procedural import generate
    from armesh.geometry.io import MeshError, save
    from armesh.model.checkpoint import read_checkpoint

    def same(a, b):
        return [(s.name, s.category) for s in a] == [(s.name, s.category) for s in b] and all(
            np.array_equal(x.complex.vertices, y.complex.vertices) for x, y in zip(a, b))

    assert same(load_shapes("procedural:100000:3", n_per_category=2),
                per_category(load_shapes("procedural:100000:3"), 2))
    with pytest.raises(ShapeSetError, match=r"procedural:100000:3: fewer than 4 shapes in "
                       r"categories bench \(3\), chair \(3\), lamp \(3\), table \(3\)"):
        load_shapes("procedural:100000:3", n_per_category=4)
    with pytest.raises(ShapeSetError, match="at least 1"):
        load_shapes("procedural:100000:3", n_per_category=0)
    for category, name in [("chair", "a"), ("chair", "b"), ("lamp", "c")]:
        (tmp_path / category).mkdir(exist_ok=True)
        save(tmp_path / category / f"{name}.obj", generate(category, 0))
    (tmp_path / "chair" / "b.obj").write_text("v 0 0 nan\nf 1 2 3\n")  # broken: never read
    with pytest.raises(MeshError):
        load_shapes(tmp_path)
    assert [s.name for s in load_shapes(tmp_path, n_per_category=1)] == ["a", "c"]
    cache = read_checkpoint(tiny_checkpoint)[1].cache_dir
    every = load_shapes(cache, "train", originals=True)
    assert len({s.category for s in every}) == 4
    assert same(load_shapes(cache, "train", originals=True, n_per_category=1),
                per_category(every, 1))


def test_folder_shape_sets_take_categories_from_subfolders(tmp_path):
    from armesh.data.procedural import generate
    from armesh.geometry.io import save

    (tmp_path / "chair").mkdir()
    save(tmp_path / "chair" / "a.obj", generate("chair", 0))
    save(tmp_path / "loose.obj", generate("lamp", 0))
    shapes = load_shapes(tmp_path)
    assert [(s.name, s.category) for s in shapes] == [("a", "chair"), ("loose", None)]
    with pytest.raises(ShapeSetError, match="no such"):
        load_shapes(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ShapeSetError, match="no meshes"):
        load_shapes(tmp_path / "empty")


def test_exact_copies_are_copies_only_with_points_drawn_by_content():
    train = [s.complex for s in procedural(6, 0)]
    heldout = [s.complex for s in procedural(6, 1000)]
    copies = train[::-1]  # the same shapes, drawn again from other places in the list

    def by_content(shapes):
        return sample_point_clouds(shapes, n=256, by_content=True)

    nov = novelty(by_content(copies), by_content(heldout), by_content(train))
    assert nov.copies_pct == 100 and (nov.sample_distance == 0).all()
    assert (nov.sample_nearest == np.arange(len(train))[::-1]).all()
    # independent draws (seed + index) put a shape about as far from its own copy as a
    # new shape is from its nearest training shape: most copies would not count
    indep = novelty(sample_point_clouds(copies, n=256, seed=1000),
                    sample_point_clouds(heldout, n=256, seed=1),
                    sample_point_clouds(train, n=256, seed=2))
    assert indep.copies_pct < 100 and (indep.sample_distance > 0).all()


def test_content_seed_follows_the_arrays():
    from armesh.eval.metrics import content_seed

    a, b = [s.complex for s in procedural(2, 0)][:2]
    assert content_seed(a) == content_seed(type(a)(a.vertices.copy(), a.edges.copy(),
                                                     a.triangles.copy()))
    assert content_seed(a) != content_seed(b)
    moved = type(a)(a.vertices + 1e-6, a.edges, a.triangles)
    assert content_seed(moved) != content_seed(a)
