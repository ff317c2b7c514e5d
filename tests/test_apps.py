"""The application commands end to end: refine, view (skeleton and edit: test_edit.py)."""

import json

import numpy as np

from armesh.geometry.complex import SimplicialComplex
from armesh.data.procedural import generate
from armesh.geometry.gslim import simplify_to
from armesh.geometry.io import load, read_arrays, save
from armesh.geometry.psc import PSC

from test_cli import run_cli


def coarse_chair(path, n_vertices=10):
    """A coarse chair in the user's own frame (not the unit cube)."""
    sc = simplify_to(generate("chair", 5), n_vertices)
    sc.vertices[:] = sc.vertices * 40.0 + [100.0, -3.0, 7.0]
    save(path, sc)
    return sc


def test_refine_keeps_the_input_vertices(tmp_path, tiny_checkpoint):
    coarse = tmp_path / "coarse.obj"
    coarse_chair(coarse)
    placed = read_arrays(coarse)[0]
    extent = np.ptp(placed, axis=0).max()
    out = tmp_path / "refined"
    code, stdout, err = run_cli("refine", coarse, tiny_checkpoint, "-n", "3", "--ratio", "2",
                                "--category", "chair", "-o", out, "-q")
    assert code == 0, err
    report = json.loads((out / "refine.json").read_text())
    assert report["prompt_vertices"] == 10
    for d in report["samples"]:
        psc = PSC.load(out / f"refined_{d['sample']:03d}.psc.jsonl")
        assert 10 < psc.n_vertices <= 20 and d["vertices"] == psc.n_vertices
        assert d["input_vertex_max_shift"] < 1e-3 * extent  # fp16 offsets only
        refined = load(out / f"refined_{d['sample']:03d}.obj", normalize=False)[0]
        # each input vertex is still there, where the user put it
        gaps = np.linalg.norm(placed[:, None] - refined.vertices[None], axis=2).min(axis=1)
        assert gaps.max() < 1e-3 * extent
        # the prompt level is the input mesh itself
        start = psc.lod(n_vertices=10)
        assert start.n_triangles == load(coarse)[0].n_triangles
        assert (out / d["viewer"]).exists()
    assert (out / "before_after.png").stat().st_size > 1000
    assert (out / "coarse.obj").exists()


def test_refine_move_input_and_bad_input(tmp_path, tiny_checkpoint):
    coarse = tmp_path / "coarse.obj"
    coarse_chair(coarse, 8)
    code, _, err = run_cli("refine", coarse, tiny_checkpoint, "-n", "2", "--max-vertices",
                           "14", "--move-input", "--no-render", "-o", tmp_path / "a", "-q")
    assert code == 0, err
    for ratio in ("0.5", "1"):
        code, _, err = run_cli("refine", coarse, tiny_checkpoint, "--ratio", ratio,
                               "-o", tmp_path / "b")
        assert code == 2 and "--ratio" in err and "Traceback" not in err
    for option, value in (("--max-vertices", "8"), ("--ratio", "1.01")):  # 8.08 rounds to 8
        code, _, err = run_cli("refine", coarse, tiny_checkpoint, option, value,
                               "-o", tmp_path / "b")
        assert code == 2 and "a target of 8 vertices" in err and "adds nothing to the " \
            "input's 8" in err and not (tmp_path / "b").exists()
    big = tmp_path / "big.obj"
    save(big, generate("chair", 1))  # more tokens than the tiny model's context holds
    code, _, err = run_cli("refine", big, tiny_checkpoint, "--max-tokens", "64",
                           "-o", tmp_path / "c")
    assert code == 2 and "big.obj" in err and "coarser" in err and "Traceback" not in err
    code, _, err = run_cli("refine", tmp_path / "none.obj", tiny_checkpoint, "-o", tmp_path)
    assert code == 2 and "none.obj" in err and "Traceback" not in err
    code, _, err = run_cli("refine", coarse, tiny_checkpoint, "--category", "sofa",
                           "-o", tmp_path / "d")
    assert code == 2 and "chair" in err


def test_view_command(tmp_path):
    psc_file = tmp_path / "chair.psc.jsonl"
    code, _, err = run_cli("encode", tmp_path / "none.obj", "-o", psc_file)
    assert code == 2
    from armesh.geometry.examples import chair
    from armesh.geometry.gslim import encode

    encode(chair()).save(psc_file)
    code, stdout, err = run_cli("view", psc_file, "--vertices", "5")
    assert code == 0, err
    page = (tmp_path / "chair.html").read_text()
    assert "http://" not in page and "https://" not in page  # nothing fetched
    assert '"initialVertices":5' in page
    code, _, err = run_cli("view", psc_file, "--vertices", "0", "-o", tmp_path / "x.html")
    assert code == 2 and "--vertices" in err and not (tmp_path / "x.html").exists()
    broken = tmp_path / "broken.psc.jsonl"
    broken.write_text(psc_file.read_text().replace('"vsid":1,', '"vsid":999,', 1))
    code, _, err = run_cli("view", broken, "-o", tmp_path / "chair.html")
    assert code == 2 and "Traceback" not in err
    assert (tmp_path / "chair.html").read_text() == page  # the earlier page is kept
    mesh = tmp_path / "chair_mesh.obj"
    save(mesh, chair())
    code, stdout, err = run_cli("view", mesh)  # a mesh is encoded first
    assert code == 0, err
    assert (tmp_path / "chair_mesh.html").stat().st_size > 1000


def test_skeleton_and_edit_commands(tmp_path):
    from conftest import SHARED_MESHES

    fine = SHARED_MESHES / "spot.obj"
    skeleton = tmp_path / "skeleton.obj"
    code, stdout, err = run_cli("skeleton", fine, "--vertices", "30", "-o", skeleton, "-q")
    assert code == 0, err
    assert (tmp_path / "skeleton.armesh.json").exists() and "30 vertices" in stdout
    rest, edges, triangles = read_arrays(skeleton)
    assert len(rest) == 30
    moved = tmp_path / "moved.obj"
    save(moved, SimplicialComplex.from_simplices(rest + [0.5, -1.0, 2.0], edges, triangles))
    out = tmp_path / "out.obj"
    code, stdout, err = run_cli("edit", fine, "--skeleton", skeleton, "--moved", moved,
                                "-o", out)
    assert code == 0, err
    before, after = fine.read_bytes().splitlines(), out.read_bytes().splitlines()
    assert len(before) == len(after)
    assert all(a == b for a, b in zip(before, after) if not a.startswith(b"v "))
    shift = read_arrays(out)[0] - read_arrays(fine)[0]
    assert np.abs(shift - [0.5, -1.0, 2.0]).max() < 1e-6  # a translation moves it rigidly
    save(moved, SimplicialComplex.from_simplices(rest[:20], None, None))
    code, _, err = run_cli("edit", fine, "--skeleton", skeleton, "--moved", moved,
                           "-o", tmp_path / "bad.obj")
    assert code == 2 and "moved.obj" in err and "Traceback" not in err
    assert not (tmp_path / "bad.obj").exists()
    code, _, err = run_cli("skeleton", fine, "--vertices", "0", "-o", skeleton)
    assert code == 2 and "Traceback" not in err


def test_refine_snaps_the_input_to_the_models_training_grid(tmp_path, tiny_checkpoint):
    """A model trained on snapped shapes (`data.quantize`) gets its prompt on the same grid:
    the refinements start from the snapped input, and refine.json says how far snapping
    moved the input (at most half a cell per axis, in the user's frame)."""
    from armesh.apps.refine import refine_file
    from armesh.generate.sampler import SampleSettings
    from armesh.geometry.grid import cell_centres, grid_cells
    from armesh.model.checkpoint import load_checkpoint

    coarse = tmp_path / "coarse.obj"
    coarse_chair(coarse)
    extent = np.ptp(read_arrays(coarse)[0], axis=0).max()
    model, tokenizer, _ = load_checkpoint(tiny_checkpoint)
    out = tmp_path / "refined"
    report = refine_file(coarse, model, tokenizer, out, 2, SampleSettings(),
                         penalties=(0.0, 1.0, 1.0), ratio=2, pictures=False, quantize=16)
    assert report["snapped_to"] == 16
    assert 0 < report["input_snap_max_shift"] <= extent / 32 + 1e-9
    frame = load(coarse)[1]  # the unit cube the input was loaded into
    user = load(out / "coarse.obj", normalize=False)[0].vertices
    start = (user - np.asarray(frame.center)) * frame.scale
    # the prompt level, back in the unit cube, lies on the 16-cell grid (fp16 rounding aside)
    assert np.abs(start - cell_centres(grid_cells(start, 16), 16)).max() < 1e-3
    assert json.loads((out / "refine.json").read_text())["snapped_to"] == 16
