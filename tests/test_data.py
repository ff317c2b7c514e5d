import numpy as np
import pytest
import torch

from armesh.data import datamodule as dm
from armesh.data.datamodule import TokenShards, pack_rows
from armesh.data.preprocess import (PreprocessSettings, ShardError, cache_dir, preprocess,
                                    read_meta, verify_shards)
from armesh.data.sources import DataError, mesh_folder, procedural, shapenet_meshgpt


def settings(**kw):
    base = dict(source={"name": "procedural", "n": 3}, penalties=(0.0, 1.0, 1.0), n_augment=1,
                val_fraction=0.3, vocab_size=700, max_tokens=4096, shard_size=4)
    return PreprocessSettings(**{**base, **kw})


def shapes(n=3):
    return list(procedural(n_per_category=n, seed=0))


def test_preprocess_resume_gives_same_shards(tmp_path):
    s = settings()
    full = preprocess(shapes(), tmp_path / "a", s, progress=False, unit_size=4)
    reference = read_meta(full)["shards"]
    # a job array of two machines, one after the other, then a resumed run
    half = preprocess(shapes(), tmp_path / "b", s, shard=(0, 2), progress=False, unit_size=4)
    assert read_meta(half) == {}  # not complete: the other half is missing
    preprocess(shapes(), tmp_path / "b", s, shard=(1, 2), progress=False, unit_size=4)
    assert read_meta(cache_dir(tmp_path / "b", s))["shards"] == reference
    # an interruption that lost a unit: only that unit is redone
    units = sorted((full / "units-4").glob("*.npz"))
    units[0].unlink()
    (full / "meta.json").unlink()
    preprocess(shapes(), tmp_path / "a", s, progress=False, unit_size=4)
    assert read_meta(full)["shards"] == reference


def test_penalties_change_the_cache(tmp_path):
    a = preprocess(shapes(1), tmp_path, settings(), progress=False)
    b = preprocess(shapes(1), tmp_path, settings(penalties=(0.0, 10.0, 1.0)), progress=False)
    assert a != b and read_meta(b)["settings"]["penalties"] == [0.0, 10.0, 1.0]


def test_corrupt_shard_is_detected_and_rebuilt(tmp_path):
    out = preprocess(shapes(1), tmp_path, settings(), progress=False)
    shard = sorted((out / "shards").glob("train-*.tar"))[0]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF
    shard.write_bytes(bytes(data))
    with pytest.raises(ShardError, match="corrupt"):
        verify_shards(out)
    preprocess(shapes(1), tmp_path, settings(), progress=False)
    verify_shards(out)


def test_too_long_sequences_are_dropped_and_counted(tmp_path):
    out = preprocess(shapes(1), tmp_path, settings(max_tokens=50), progress=False)
    meta = read_meta(out)
    assert meta["dropped_too_long"] > 0 and meta["longest_sequence"] <= 50


def test_readers_see_disjoint_data_covering_everything(tmp_path, monkeypatch):
    out = preprocess(shapes(), tmp_path, settings(), progress=False)
    everything = [tuple(x) for x in TokenShards(out, "train", shuffle=False).samples()]
    seen = []
    for reader in range(4):  # e.g. 2 ranks x 2 workers
        monkeypatch.setattr(dm, "_reader_id", lambda r=reader: (r, 4))
        seen.append([tuple(x) for x in TokenShards(out, "train", shuffle=False).samples()])
    flat = [x for part in seen for x in part]
    assert sorted(flat) == sorted(everything) and len(set(flat)) == len(flat)


def test_category_filter(tmp_path):
    out = preprocess(shapes(2), tmp_path, settings(), progress=False)
    n_all = sum(1 for _ in TokenShards(out, "train", shuffle=False))
    n_chair = sum(1 for _ in TokenShards(out, "train", categories=["chair"], shuffle=False))
    assert 0 < n_chair < n_all


def test_pack_rows_keeps_whole_sequences():
    seqs = [np.arange(10), np.arange(100, 107), np.arange(200, 215), np.arange(300, 303)]
    batches = list(pack_rows(seqs, context=20, rows=2))
    docs = torch.cat([b["doc_ids"].flatten() for b in batches])
    targets = torch.cat([b["targets"].flatten() for b in batches])
    assert (targets != -100).sum() == sum(len(s) - 1 for s in seqs)
    for d in range(len(seqs)):
        assert (docs == d).sum() == len(seqs[d]) - 1
    first = batches[0]
    assert first["idx"][0, :9].tolist() == list(range(9))
    assert first["targets"][0, :9].tolist() == list(range(1, 10))
    with pytest.raises(DataError, match="exceeds the context"):
        list(pack_rows([np.arange(50)], context=20, rows=1))


def test_sources_report_the_config_key(tmp_path):
    with pytest.raises(DataError, match="data.source.path is not set"):
        list(shapenet_meshgpt(None))
    with pytest.raises(DataError, match="no such file"):
        list(mesh_folder(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    with pytest.raises(DataError, match="no mesh files"):
        list(mesh_folder(tmp_path / "empty"))


@pytest.mark.parametrize("vertex, face, problem", [
    ((np.nan, 1, 0), (0, 1, 2), "1 vertices have NaN or infinite coordinates"),
    ((0, 1, 0), (0, 1, -1), "face index out of range"),  # numpy would have wrapped it
    ((0, 1, 0), (0, 1, 7), "face index out of range"),
])
def test_a_broken_shapenet_shape_is_named(tmp_path, vertex, face, problem):
    """NaN coordinates once ended in a traceback from a preprocessing worker."""
    import pickle

    shape = {"names": ["03001627_0007"], "faces": [np.array([face])],
             "vertices": [np.array([(0, 0, 0), (1, 0, 0), vertex], np.float32)]}
    (tmp_path / "s.pkl").write_bytes(pickle.dumps({"train": shape}))
    with pytest.raises(DataError) as error:
        list(shapenet_meshgpt(tmp_path / "s.pkl"))
    assert str(error.value).startswith(f"data.source.path={tmp_path / 's.pkl'}: shape "
                                       f"03001627_0007: {problem}")


def test_mesh_folder_says_what_it_skipped_and_what_it_holds(tmp_path):
    """A ShapeNet-layout folder under the config's default `categories: [none]` once gave
    only "the data source yielded no shapes", and broken files were dropped unsaid."""
    triangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
    for rel, text in (("chair/a.obj", triangle), ("chair/b.obj", ""), ("lamp/c.obj", triangle)):
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_text(text)
    with pytest.raises(DataError, match=r"none of its mesh files is in the wanted categories "
                       r"\['none'\].*\['chair', 'lamp'\], e.g. data.categories=\[chair,lamp\]"):
        list(mesh_folder(tmp_path, categories=["none"]))
    with pytest.warns(UserWarning, match=r"skipped 1 of 3 mesh files .*b.obj: empty file"):
        shapes = list(mesh_folder(tmp_path))
    assert [(s.name, s.category) for s in shapes] == [("chair/a", "chair"), ("lamp/c", "lamp")]
    assert [s.name for s in mesh_folder(tmp_path, categories=["lamp"])] == ["lamp/c"]
    for k in range(6):  # the warning names five skipped files with their reasons
        (tmp_path / "chair" / f"x{k}.obj").write_text("v 0 0 nan\nf 1 1 1\n")
    with pytest.warns(UserWarning) as caught:
        list(mesh_folder(tmp_path))
    message = str(caught[0].message)
    assert "skipped 7 of 9 mesh files" in message and message.count("NaN or infinite") == 4
    assert "b.obj: empty file" in message and message.endswith("; and 2 more")
    big = tmp_path / "big"
    big.mkdir()
    (big / "a.obj").write_text(triangle)
    (big / "b.obj").write_text(triangle + "v 0 0 1\nf 1 2 4\n")
    with pytest.warns(UserWarning, match=r"skipped 1 of 2 meshes over 1 triangles"):
        assert len(list(mesh_folder(big, max_faces=1, simplify_over_budget=False))) == 1
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "d.obj").write_text("")
    with pytest.raises(DataError, match=r"none of its 1 mesh files could be read \(first: "
                       r".*d.obj: empty file\)"):
        list(mesh_folder(tmp_path / "broken"))


def test_datamodule_from_the_data_group_reads_its_source_lazily(tmp_path):
    source = {"_target_": "armesh.data.sources.procedural", "n_per_category": 2}
    module = dm.ARMeshDataModule(source, categories=["chair", "lamp"], filter_categories=["lamp"],
                                 penalties=[0.0, 10.0, 1.0], n_augment=0, val_fraction=0.3,
                                 vocab_size=700, max_tokens=4096, context=4096,
                                 rows_per_batch=1, cache_root=tmp_path / "cache", seed=3)
    assert module.settings == PreprocessSettings(
        source=source, categories=["chair", "lamp"], penalties=[0.0, 10.0, 1.0], n_augment=0,
        val_fraction=0.3, vocab_size=700, max_tokens=4096, seed=3)
    assert not (tmp_path / "cache").exists()  # nothing is read before it is needed
    assert {s.category for s in module.shapes()} == {"chair", "lamp"}  # data.categories
    module.prepare_data()
    module.setup("fit")
    assert module.directory == cache_dir(tmp_path / "cache", module.settings)
    assert module.meta["n_categories"] == 2 and module.vocab_size == module.meta["vocab_size"]
    docs = torch.cat([r["doc_ids"].flatten() for r in module.train_dataloader()]).unique()
    lamps = sum(1 for _ in TokenShards(module.directory, "train", categories=["lamp"],
                                       shuffle=False))
    assert 0 < len(docs[docs >= 0]) == lamps  # filter_categories


def test_cache_bound_rules_out_no_sequence_and_originals_are_named(tmp_path):
    """The bound in meta.json (what samplers use) accepts every sequence of the cache,
    augmented copies included; decoded_records tells the originals apart."""
    from armesh.data.datamodule import decoded_records
    from armesh.data.preprocess import coordinate_bound
    from armesh.tokens.bpe import BPETokenizer
    from armesh.tokens.grammar import Grammar

    out = preprocess(shapes(2), tmp_path, settings(n_augment=2, val_fraction=0.0),
                     progress=False)
    meta = read_meta(out)
    assert meta["bound"] == coordinate_bound(2) < 0.53
    tokenizer = BPETokenizer.load(out / "tokenizer.json")
    sequences = list(TokenShards(out, "train", shuffle=False))
    assert len(sequences) == 8 * 3
    for ids in sequences:
        grammar = Grammar(meta["n_categories"], bound=meta["bound"])
        for token in tokenizer.decode(ids).tolist():
            grammar.push(token)
        assert grammar.done
    records = decoded_records(out, "train")
    originals = decoded_records(out, "train", originals=True)
    assert len(records) == 24 and len(originals) == 8
    assert all(r.name.endswith("#0") for r in originals)
    assert {r.category for r in originals} == {"chair", "table", "bench", "lamp"}
    balanced = decoded_records(out, "train", originals=True, per_category=1)
    assert sorted(r.category for r in balanced) == ["bench", "chair", "lamp", "table"]
    assert [r.name for r in balanced] == [next(o.name for o in originals if o.category == c)
                                          for c in [r.category for r in balanced]]
    assert len(decoded_records(out, "train", per_category=4)) == 16  # 6 sequences each


def test_procedural_counts_can_differ_per_category(tmp_path, monkeypatch):
    """`data.source.n_per_category` takes one count per category from the command line
    (more of the category a model learns worst); the mapping is part of the cache key and
    must name every category."""
    from collections import Counter

    from omegaconf import open_dict

    from armesh.train import build_datamodule, compose

    monkeypatch.chdir(tmp_path)
    counts = "{chair:1,table:2,bench:0,lamp:3}"
    cfg = compose(["+experiment=demo", f"data.source.n_per_category={counts}"])
    module = build_datamodule(cfg)
    shapes = list(module.shapes())
    assert Counter(s.category for s in shapes) == {"chair": 1, "table": 2, "lamp": 3}
    assert [s.name for s in shapes if s.category == "lamp"] == [
        "lamp_00000", "lamp_00001", "lamp_00002"]
    plain = build_datamodule(compose(["+experiment=demo", "data.source.n_per_category=2"]))
    assert module.settings.key() != plain.settings.key()
    with open_dict(cfg):
        cfg.data.source.n_per_category = {"chair": 1, "table": 1, "bench": 1}
    with pytest.raises(DataError, match="a count for each of chair, table, bench, lamp; "
                                        "missing lamp"):
        list(build_datamodule(cfg).shapes())


def test_augment_scale_sets_how_far_a_copy_is_stretched():
    """`data.augment_scale` bounds the per-axis stretch of an augmented copy: [1, 1] keeps
    the shape's proportions (only the shift moves it), the default stretches them; a range
    that is not 0 < low <= high stops with one message naming the setting."""
    from armesh.data.preprocess import augment

    sc = next(iter(shapes(1))).complex
    extent = np.ptp(sc.vertices, axis=0)

    def proportions(scale):
        copy = augment(sc, np.random.default_rng(3), scale)
        return np.ptp(copy.vertices, axis=0) / extent

    same = proportions((1.0, 1.0))
    assert np.allclose(same, same[0], atol=1e-12)  # one factor on every axis
    stretched = proportions((0.75, 1.25))
    assert np.ptp(stretched / stretched.max()) > 0.05
    assert settings(augment_scale=(0.9, 1.1)).key() != settings().key()
    for bad in [(1.1, 0.9), (0.0, 1.0), (0.9,)]:
        with pytest.raises(DataError, match="data.augment_scale"):
            settings(augment_scale=bad)


def test_quantize_snaps_every_copy_to_the_grid_before_gslim(tmp_path):
    """`data.quantize=L`: every copy (augmented ones too) is snapped to L cells per axis,
    so a cache's sequences decode to cell centres, up to fp16 rounding (2.4e-4 at most,
    well under half a cell); the same shapes without it are off the grid. The setting is
    part of the cache key and is refused unless a whole number of cells >= 2."""
    from armesh.data.datamodule import decoded_records
    from armesh.geometry.grid import cell_centres, grid_cells

    def off_grid(directory):
        worst = 0.0
        for shape in decoded_records(directory, split="train"):
            v = shape.complex.vertices
            worst = max(worst, float(np.abs(v - cell_centres(grid_cells(v, 64), 64)).max()))
        return worst

    snapped = preprocess(shapes(1), tmp_path, settings(quantize=64), progress=False)
    plain = preprocess(shapes(1), tmp_path, settings(), progress=False)
    assert snapped != plain
    assert read_meta(snapped)["counts"]["train"] >= 4  # augmented copies among them
    assert off_grid(snapped) < 3e-4 < 1 / 128 / 4 < off_grid(plain)
    for bad in [1, 2.5, "64", True]:
        with pytest.raises(DataError, match="data.quantize"):
            settings(quantize=bad)
