import json
import subprocess
import sys

import numpy as np
import pytest

from armesh.cli.main import main
from armesh.geometry.io import load
from armesh.geometry.psc import PSC

from conftest import SHARED_MESHES

SUZANNE = SHARED_MESHES / "suzanne.obj"


def run_cli(*args):
    """The real console entry point in a subprocess: exit code, stdout, stderr."""
    proc = subprocess.run([sys.executable, "-m", "armesh.cli", *map(str, args)],
                          capture_output=True, text=True)
    return proc.returncode, proc.stdout, proc.stderr


def test_encode_lod_info_simplify(tmp_path, capsys):
    psc_path = tmp_path / "s.psc.jsonl"
    assert main(["encode", str(SUZANNE), "-o", str(psc_path), "-q"]) == 0
    psc = PSC.load(psc_path)
    assert psc.meta["source"]["path"] == str(SUZANNE) and len(psc.splits) == 504
    out = tmp_path / "lod.obj"
    assert main(["lod", str(psc_path), "-o", str(out), "--vertices", "50"]) == 0
    assert load(out, normalize=False)[0].n_vertices == 50
    assert main(["lod", str(psc_path), "-o", str(out), "--ratio", "1"]) == 0
    full, _ = load(out, normalize=False)
    assert full.n_triangles == load(SUZANNE)[0].n_triangles
    simp = tmp_path / "simp.obj"
    assert main(["simplify", str(SUZANNE), "-o", str(simp), "--vertices", "30", "-q"]) == 0
    assert load(simp, normalize=False)[0].n_vertices == 30
    capsys.readouterr()
    assert main(["info", str(SUZANNE), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["vertices"] == 505 and info["duplicate_vertices_merged"] == 2
    assert main(["info", str(psc_path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["splits"] == 504


def test_penalties_and_no_normalize(tmp_path):
    psc_path = tmp_path / "s.psc.jsonl"
    assert main(["encode", str(SUZANNE), "-o", str(psc_path), "-q", "--no-normalize",
                 "--penalties", "0", "5", "1"]) == 0
    psc = PSC.load(psc_path)
    assert psc.meta["gslim"]["penalties"] == [0.0, 5.0, 1.0]
    raw, _ = load(SUZANNE, normalize=False)
    assert np.allclose(np.sort(psc.lod().vertices, 0), np.sort(raw.vertices, 0))


def test_quantize_snaps_the_normalized_mesh_as_a_cache_does(tmp_path):
    """`--quantize L` is `data.quantize=L` for one file: the PSC's full level lies on the
    grid (PSC files keep float64 offsets, so to float rounding), its header says so; a
    grid of one cell and --no-normalize are refused in one line."""
    from armesh.geometry.grid import cell_centres, grid_cells

    psc_path = tmp_path / "s.psc.jsonl"
    assert main(["encode", str(SUZANNE), "-o", str(psc_path), "-q", "--quantize", "64"]) == 0
    psc = PSC.load(psc_path)
    v = psc.lod().vertices
    assert np.abs(v - cell_centres(grid_cells(v, 64), 64)).max() < 1e-9
    assert psc.meta["source"]["quantize"] == 64
    assert psc.n_vertices < load(SUZANNE)[0].n_vertices  # vertices in one cell merged
    for extra in (["--quantize", "1"], ["--quantize", "64", "--no-normalize"]):
        code, _, err = run_cli("encode", SUZANNE, "-o", tmp_path / "x.psc.jsonl", *extra)
        assert code == 2 and "--quantize" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1 and not (tmp_path / "x.psc.jsonl").exists()


def test_demo(tmp_path):
    code, out, err = run_cli("demo", "-o", tmp_path, "-q")
    assert code == 0, err
    assert (tmp_path / "chair.psc.jsonl").exists()
    assert len(list(tmp_path.glob("chair_lod_*.obj"))) == 6
    from armesh.geometry.examples import chair

    assert load(tmp_path / "chair_lod_100.obj", normalize=False)[0].n_vertices == chair().n_vertices
    file = tmp_path / "chair_lod_100.obj"  # a file where the folder should be
    code, _, err = run_cli("demo", "-o", file, "-q")
    assert code == 2 and err.strip() == (f"armesh demo: error: {file}: not a folder (-o names "
                                         "the folder the demo writes)")


BAD_MESHES = {
    "empty.obj": "",
    "nan.obj": "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n",
    "inf.obj": "v 0 0 0\nv inf 0 0\nv 0 1 0\nf 1 2 3\n",
    "range.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n",
    "truncated.off": "OFF\n3 1 0\n0 0 0\n1 0 0\n",
    "mesh.xyz": "0 0 0\n",
}


@pytest.mark.parametrize("name", sorted(BAD_MESHES))
@pytest.mark.parametrize("command", ["encode", "simplify", "info"])
def test_bad_mesh_input(tmp_path, name, command):
    path = tmp_path / name
    path.write_text(BAD_MESHES[name])
    out = tmp_path / ("out.psc.jsonl" if command == "encode" else "out.obj")
    args = [command, path] + ([] if command == "info" else ["-o", out])
    if command == "simplify":
        args += ["--vertices", "1"]
    code, stdout, stderr = run_cli(*args)
    assert code != 0
    assert "Traceback" not in stderr and str(path) in stderr
    assert len(stderr.strip().splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_bad_psc_input_keeps_existing_output(tmp_path):
    good = tmp_path / "g.psc.jsonl"
    assert main(["encode", str(SUZANNE), "-o", str(good), "-q"]) == 0
    lines = good.read_text().splitlines()
    record = json.loads(lines[5])
    record["topo"] = record["topo"] + [2]
    bad = tmp_path / "b.psc.jsonl"
    bad.write_text("\n".join(lines[:5] + [json.dumps(record)] + lines[6:]) + "\n")
    out = tmp_path / "out.obj"
    out.write_text("previous result\n")
    code, _, stderr = run_cli("lod", bad, "-o", out, "--ratio", "1")
    assert code != 0 and "Traceback" not in stderr and "split 4" in stderr
    assert out.read_text() == "previous result\n"
    truncated = tmp_path / "t.psc.jsonl"
    truncated.write_text("\n".join(lines[:100]) + "\n")
    code, _, stderr = run_cli("lod", truncated, "-o", out, "--ratio", "1")
    assert code != 0 and "truncated" in stderr


def test_missing_target_and_unknown_output(tmp_path):
    psc_path = tmp_path / "s.psc.jsonl"
    assert main(["encode", str(SUZANNE), "-o", str(psc_path), "-q"]) == 0
    code, _, stderr = run_cli("lod", psc_path, "-o", tmp_path / "x.obj")
    assert code != 0 and "--vertices" in stderr
    code, _, stderr = run_cli("lod", psc_path, "-o", tmp_path / "x.stl", "--ratio", "1")
    assert code != 0 and "cannot save" in stderr
    code, _, stderr = run_cli("encode", SUZANNE, "-o", tmp_path / "x.txt")
    assert code != 0 and "unknown PSC format" in stderr
    # PSC.lod's own words named its parameter, n_vertices, not the flag
    code, _, stderr = run_cli("lod", psc_path, "-o", tmp_path / "x.obj", "--vertices", "0")
    assert code == 2 and stderr.strip() == ("armesh lod: error: --vertices must lie in "
                                            "[1, 505] (the PSC's vertex counts), got 0")
    code, out, _ = run_cli("info", psc_path)
    assert "raw tokens per vertex  23.10\n" in out


def test_tokenize_detokenize_and_bpe_train(tmp_path):
    folder = tmp_path / "shapes"
    folder.mkdir()
    from armesh.geometry.gslim import simplify_to
    from armesh.geometry.io import save

    for name in ("suzanne", "woody"):
        save(folder / f"{name}.obj", simplify_to(load(SHARED_MESHES / f"{name}.obj")[0], 120))
    bpe = tmp_path / "bpe.json"
    code, out, err = run_cli("bpe", "train", folder, "-o", bpe, "--vocab-size", "700", "-q")
    assert code == 0, err
    assert "compression" in out and bpe.exists()
    ids = tmp_path / "ids.npy"
    code, out, err = run_cli("tokenize", folder / "woody.obj", "--bpe", bpe, "-o", ids, "-q")
    assert code == 0, err
    counts = dict(line.rsplit(None, 1) for line in out.strip().splitlines())
    assert int(counts["bpe tokens"]) < int(counts["base tokens"])
    mesh = tmp_path / "back.obj"
    code, _, err = run_cli("detokenize", ids, "--bpe", bpe, "-o", mesh)
    assert code == 0, err
    back, _ = load(mesh, normalize=False)
    original, _ = load(folder / "woody.obj")
    assert back.n_vertices == original.n_vertices and back.n_triangles == original.n_triangles
    code, _, err = run_cli("detokenize", ids, "-o", mesh)  # BPE ids read as base tokens
    assert code != 0 and "Traceback" not in err
    code, _, err = run_cli("detokenize", ids, "--bpe", tmp_path / "missing.json", "-o", mesh)
    assert code != 0 and "missing.json" in err and "Traceback" not in err
    corrupt = tmp_path / "corrupt.npy"
    np.save(corrupt, np.array([0, 9999], dtype=np.int32))
    code, _, err = run_cli("bpe", "train", folder, corrupt, "-o", tmp_path / "b2.json", "-q")
    assert code == 2 and err.startswith(f"armesh bpe train: error: {corrupt}: "), err
    far = tmp_path / "far.obj"  # kept in its own frame, an offset of 2e5 is beyond fp16
    far.write_text("v 0 0 0\nv 2e5 0 0\nv 0 1 0\nf 1 2 3\n")
    code, _, err = run_cli("tokenize", far, "--no-normalize", "-o", tmp_path / "far.npy", "-q")
    assert code == 2 and err.startswith(f"armesh tokenize: error: {far}: an offset does not "
                                        "fit fp16") and not (tmp_path / "far.npy").exists()


def test_preprocess_command(tmp_path):
    cache = tmp_path / "cache"
    common = ["preprocess", "--experiment", "demo", "--cache", cache, "-q", "--workers", "1",
              "data.source.n_per_category=1", "data.vocab_size=700", "data.n_augment=0"]
    code, out, err = run_cli(*common, "--shard", "0/2")
    assert code == 0, err
    code, out, err = run_cli(*common, "--shard", "1/2")
    assert code == 0 and "train" in out and "vocabulary" in out, err
    code, _, err = run_cli("preprocess", "--experiment", "shapenet_pretrain", "--cache", cache)
    assert code != 0 and "data.source.path" in err and "Traceback" not in err
    code, _, err = run_cli("preprocess", "--experiment", "no_such_experiment")
    assert code != 0 and "Traceback" not in err


def test_generate_and_evaluate_end_to_end(tmp_path, tiny_checkpoint):
    import json as _json

    from armesh.data.procedural import generate
    from armesh.geometry.io import save

    ckpt = tiny_checkpoint
    samples = tmp_path / "samples"
    code, out, err = run_cli("generate", ckpt, "-n", "3", "--category", "chair", "-o", samples,
                             "--max-vertices", "12", "--min-vertices", "12", "-q",
                             "--top-p", "0.9", "--keep-eos")
    assert code == 0, err
    summary = _json.loads((samples / "samples.json").read_text())
    assert [d["vertices"] for d in summary] == [12, 12, 12]
    from armesh.geometry.psc import PSC

    settings = PSC.load(samples / "sample_002.psc.jsonl").meta["sampling"]["settings"]
    assert (settings["top_p"], settings["keep_eos"], settings["seed"]) == (0.9, True, 0)
    assert (samples / "contact_sheet.png").exists() and (samples / "sample_000_r050.obj").exists()
    assert [d["viewer"] for d in summary] == [f"sample_00{i}.html" for i in range(3)]
    assert all((samples / d["viewer"]).stat().st_size > 1000 for d in summary)
    index = (samples / "index.html").read_text()
    assert all(f'href="{d["viewer"]}"' in index for d in summary)
    reference = tmp_path / "reference"
    reference.mkdir()
    for k in range(4):
        save(reference / f"chair{k}.obj", generate("chair", k))
    code, out, err = run_cli("evaluate", samples, "--reference", reference, "--no-fid",
                             "--points", "512")
    assert code == 0, err
    rows = _json.loads((samples / "evaluation.json").read_text())["rows"]
    assert [r["ratio"] for r in rows] == [0.1, 0.2, 0.5, 1.0]
    assert all(0 <= r["cov_cd_pct"] <= 100 for r in rows)
    assert "[sample_001](sample_001.html)" in (samples / "evaluation.md").read_text()
    elsewhere = tmp_path / "report"  # links are relative to where the report is
    code, out, err = run_cli("evaluate", samples, "--reference", reference, "--no-fid",
                             "--points", "256", "--ratios", "1", "-o", elsewhere)
    assert code == 0, err
    viewers = _json.loads((elsewhere / "evaluation.json").read_text())["viewers"]
    assert viewers[0] == "../samples/sample_000.html"
    assert all((elsewhere / v).exists() for v in viewers)
    code, _, err = run_cli("generate", ckpt, "-n", "1", "--category", "sofa", "-o", samples)
    assert code != 0 and "chair" in err and "Traceback" not in err
    code, _, err = run_cli("generate", tmp_path / "none.ckpt", "-n", "1", "-o", samples)
    assert code != 0 and "none.ckpt" in err and "Traceback" not in err


def test_preprocess_reports_a_refused_data_setting_itself(tmp_path):
    """Hydra wraps what the datamodule raises; its first line named only the target."""
    code, _, err = run_cli("preprocess", "--experiment", "demo", "--cache", tmp_path / "cache",
                           "data.penalties=[1]")
    assert code == 2 and "Traceback" not in err
    assert err.strip() == ("armesh preprocess: error: data.penalties must be three finite "
                           "numbers >= 0, got (1,)")
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("override, line", [
    # Hydra's own line said only "Could not override 'data.source.root'."
    ("data.source.root=/meshes", "config: Could not override 'data.source.root': data.source "
                                 "has no setting 'root' (it has: _target_, n_per_category, "
                                 "seed)"),
    ("vocab_size=16", "config: Could not override 'vocab_size': the config has no setting "
                      "'vocab_size' (it has: data, model, trainer, logger, callbacks, "
                      "task_name, seed, ckpt_path, compile, sampling, module, paths)"),
    # a TypeError after the whole GSlim pass, before
    ("data.vocab_size=16k", "data.vocab_size='16k'; expected an integer"),
])
def test_preprocess_names_an_unknown_or_mistyped_setting(tmp_path, override, line):
    code, _, err = run_cli("preprocess", "--experiment", "demo", "--cache", tmp_path / "cache",
                           override)
    assert code == 2 and err.strip() == f"armesh preprocess: error: {line}", err
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize("command, problem", [
    # the ratio became a vertex target first, and the message named --vertices
    (["simplify", "c.obj", "-o", "out.obj", "--ratio", "1.5"],
     "--ratio must lie in [0, 1], got 1.5"),
    # a negative tolerance was taken as "exact duplicates only", without a word
    (["encode", "c.obj", "-o", "out.psc.jsonl", "--merge-tolerance", "-1"],
     "merge_tolerance must be a distance >= 0, got -1.0"),
])
def test_a_bad_geometry_option_is_named(tmp_path, command, problem):
    (tmp_path / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    code, _, err = run_cli(*[tmp_path / a if a.startswith(("c.", "out.")) else a
                             for a in command])
    assert code == 2 and problem in err and "Traceback" not in err, err
    assert not any(tmp_path.glob("out.*"))


def test_evaluate_names_what_is_wrong_with_the_samples_folder(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "a.obj").write_text("v 0 0 0\n")
    for samples, problem in (("none", "none: no such folder of samples"),
                             ("a.obj", "a.obj: not a folder"),
                             ("empty", "empty: no .psc.jsonl or .ids.json samples")):
        code, _, err = run_cli("evaluate", tmp_path / samples, "--reference", "procedural:0:1",
                               "--no-fid")
        assert code == 2 and problem in err and "Traceback" not in err, err


@pytest.mark.parametrize("command, problem", [
    (["generate", "m.ckpt", "-n", "0", "-o", "out"], "argument -n: must be >= 1, got 0"),
    (["generate", "m.ckpt", "-n", "two", "-o", "out"], "argument -n: expected a whole number"),
    (["generate", "m.ckpt", "--batch-size", "0", "-o", "out"], "argument --batch-size: must"),
    (["refine", "c.obj", "m.ckpt", "-n", "-2", "-o", "out"], "argument -n: must be >= 1"),
    (["evaluate", "s", "--reference", "r", "--points", "0"], "argument --points: must be >= 1"),
    (["tokenize", "c.obj", "-o", "t.npy", "--category", "-1"], "--category must be >= 0"),
])
def test_a_count_below_one_is_refused_before_anything_is_written(tmp_path, command, problem):
    """`-n 0` once wrote an empty sample folder with exit status 0, and `--batch-size 0`
    ended in Python's `range() arg 3 must not be zero`."""
    (tmp_path / "c.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    code, _, err = run_cli(*command[:1], *[tmp_path / a if a in ("c.obj", "out", "t.npy")
                                           else a for a in command[1:]])
    assert code == 2 and problem in err and "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "t.npy").exists()


@pytest.mark.parametrize("command", [["generate", "none.ckpt", "-n", "1", "-o", "out"],
                                     ["refine", "coarse.obj", "none.ckpt", "-o", "out"]])
def test_a_missing_checkpoint_stops_before_torch_is_imported(tmp_path, command):
    """A mistyped checkpoint path is reported without the 2 s of loading torch."""
    (tmp_path / "coarse.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    code = ("import sys\nfrom armesh.cli.main import main\n"
            f"status = main({command!r})\n"
            "print(status, 'torch' in sys.modules)\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.stdout.split() == ["2", "False"], proc.stdout + proc.stderr
    assert "none.ckpt: no such checkpoint" in proc.stderr


@pytest.mark.parametrize("command", ["generate", "refine"])
@pytest.mark.parametrize("device, problem", [
    ("nonsense", "--device 'nonsense': not a torch device (e.g. cpu, cuda, cuda:1, mps)"),
    ("cuda:99", "--device cuda:99: "),  # no cuda here, or fewer than 100 devices
])
def test_an_unusable_device_is_one_line(tmp_path, tiny_checkpoint, command, device, problem):
    """torch raised an AssertionError ("Torch not compiled with CUDA enabled") or a
    RuntimeError listing its device types, with a traceback."""
    first = [SUZANNE] if command == "refine" else []
    code, _, err = run_cli(command, *first, tiny_checkpoint, "-n", "1", "-o", tmp_path / "out",
                           "--device", device)
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert err.strip().startswith(f"armesh {command}: error: {problem}"), err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command, flag", [("generate", "-o"), ("refine", "-o"),
                                           ("evaluate", "-o"), ("evaluate", "--novelty-cache")])
def test_a_file_where_an_output_folder_goes_is_one_line_before_the_work(
        tmp_path, tiny_checkpoint, command, flag):
    """generate found it only when writing, after all its sampling ([Errno 17])."""
    taken = tmp_path / "taken.txt"
    taken.write_text("keep me")
    args = {"generate": [tiny_checkpoint, "-n", "1"],
            "refine": [SUZANNE, tiny_checkpoint, "-n", "1"],
            "evaluate": [tmp_path, "--reference", "procedural:0:1", "--no-fid"]}[command]
    code, _, err = run_cli(command, *args, flag, taken)
    assert code == 2 and err.startswith(f"armesh {command}: error: {taken}: not a folder "
                                        f"({flag} names the folder "), err
    assert taken.read_text() == "keep me"


def test_generate_rerank_records_each_candidate_score(tmp_path, tiny_checkpoint):
    samples = tmp_path / "samples"
    code, out, err = run_cli("generate", tiny_checkpoint, "-n", "2", "--category", "table",
                             "--rerank", "3", "--max-vertices", "8", "-q", "--no-render",
                             "-o", samples)
    assert code == 0, err
    for i in range(2):
        meta = json.loads((samples / f"sample_00{i}.ids.json").read_text())["sampling"]
        assert meta["settings"]["rerank"] == 3 and meta["candidates"]["n"] == 3
        assert meta["mean_nll"] == pytest.approx(min(meta["candidates"]["mean_nll"]),
                                                 abs=1e-4)
    code, _, err = run_cli("generate", tiny_checkpoint, "-n", "1", "--rerank", "0", "-o",
                           tmp_path / "bad")
    assert code != 0 and "rerank" in err and "Traceback" not in err
    spread = tmp_path / "spread"
    code, _, err = run_cli("generate", tiny_checkpoint, "-n", "2", "--category", "table",
                           "--rerank", "2", "--rerank-spread", "0.5", "--max-vertices", "8",
                           "-q", "--no-render", "-o", spread)
    assert code == 0, err
    metas = [json.loads((spread / f"sample_00{i}.ids.json").read_text())["sampling"]
             for i in range(2)]
    assert all(m["candidates"]["n"] == 4 and m["candidates"]["spread"] == 0.5 for m in metas)
    assert sorted(m["candidates"]["rank"] for m in metas)[0] == 0  # the likeliest is kept
    code, _, err = run_cli("generate", tiny_checkpoint, "-n", "1", "--rerank", "2",
                           "--rerank-spread", "1.5", "-o", tmp_path / "bad")
    assert code != 0 and "rerank_spread" in err and "Traceback" not in err


def test_generate_every_category_and_evaluate_novelty(tmp_path, tiny_checkpoint):
    import json as _json

    from armesh.model.checkpoint import read_checkpoint

    samples = tmp_path / "samples"
    code, out, err = run_cli("generate", tiny_checkpoint, "-n", "5", "-o", samples,
                             "--max-vertices", "10", "--min-vertices", "10", "-q")
    assert code == 0, err
    summary = _json.loads((samples / "samples.json").read_text())
    assert [d["category"] for d in summary] == ["chair", "chair", "table", "bench", "lamp"]
    cache = read_checkpoint(tiny_checkpoint)[1].cache_dir
    code, out, err = run_cli("evaluate", samples, "--reference", "procedural:5000:1",
                             "--train", cache, "--no-fid", "--points", "256", "--ratios", "1")
    assert code == 0, err
    novelty = _json.loads((samples / "evaluation.json").read_text())["novelty"]
    shares = novelty["training shapes"]
    assert shares["n_samples"] == 5 and shares["n_heldout"] == 4
    assert 0 <= shares["near_pct"] <= 100 and 0 <= shares["copies_pct"] <= 100
    assert len(shares["per_sample"]) == 5
    assert all("#" in d["nearest"] for d in shares["per_sample"])  # cache names: shape#copy
    assert "## Novelty" in (samples / "evaluation.md").read_text()
    assert (samples / "novelty.png").exists() and (samples / "nearest_training.png").exists()
    kept = tmp_path / "kept"  # the baseline kept on disk gives the same figures
    for _ in range(2):
        code, out, err = run_cli("evaluate", samples, "--reference", "procedural:5000:1",
                                 "--train", cache, "--no-fid", "--points", "256", "--ratios",
                                 "1", "--novelty-cache", kept, "-o", tmp_path / "again")
        assert code == 0, err
        again = _json.loads((tmp_path / "again" / "evaluation.json").read_text())["novelty"]
        assert again == novelty
    assert len(list(kept.glob("nearest-*.npy"))) == len(novelty)  # one per training set
    code, out, err = run_cli("evaluate", samples, "--reference", "procedural:5000:3",
                             "--reference-per-category", "1", "--train", cache, "--no-fid",
                             "--points", "256", "--ratios", "1", "-o", tmp_path / "subset")
    assert code == 0, err  # the first shape of each category: procedural:5000:1 again
    subset = _json.loads((tmp_path / "subset" / "evaluation.json").read_text())["novelty"]
    assert subset == novelty
    code, _, err = run_cli("evaluate", samples, "--reference", "procedural:5000:1",
                           "--reference-per-category", "2", "--no-fid")
    assert code != 0 and "fewer than 2 shapes" in err and "Traceback" not in err
    code, _, err = run_cli("evaluate", samples, "--reference", "procedural:x", "--no-fid")
    assert code == 2 and "procedural:SEED:N" in err and "Traceback" not in err
