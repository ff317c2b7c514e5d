from pathlib import Path

import numpy as np
import pytest

from armesh.geometry import core
from armesh.geometry.complex import SimplicialComplex, triangle_edges
from armesh.geometry.libpsc import import_libpsc

ROOT = Path(__file__).resolve().parents[1]
SHARED_MESHES = ROOT / "data" / "meshes"
ALL_MESHES = sorted(SHARED_MESHES.glob("*.obj"))
SMALL_MESHES = [p for p in ALL_MESHES if p.stem != "stanford-bunny"]


def mesh_id(path):
    return path.stem


@pytest.fixture(params=core.IMPLEMENTATIONS)
def implementation(request):
    """Run the test once with the compiled core and once with the Python reference."""
    with core.use(request.param):
        yield request.param


@pytest.fixture
def two_triangles():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.2]]
    return SimplicialComplex.from_simplices(v, None, [[0, 1, 2], [1, 3, 2]])


@pytest.fixture
def mixed_complex():
    """A triangle, a fan of three triangles on one edge, a wire and two points."""
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [0.5, 0.5, -1],
         [3, 0, 0], [3, 1, 0], [5, 5, 5], [-2, 0, 1]]
    tris = [[0, 1, 2], [0, 1, 3], [0, 1, 4], [0, 1, 5]]
    edges = [[6, 7]]
    sc = SimplicialComplex.from_simplices(v, edges, tris)
    return sc


def load_libpsc():
    """The libpsc module, or skip the test where it cannot be loaded."""
    try:
        return import_libpsc()
    except (OSError, ImportError) as exc:
        pytest.skip(f"libpsc unavailable: {exc}")


def jittered(sc, std=1e-5, seed=42):
    rng = np.random.RandomState(seed)
    return SimplicialComplex(sc.vertices + rng.randn(*sc.vertices.shape) * std,
                             sc.edges, sc.triangles)


def assert_valid(state):
    """A Replay state is a valid complex: unique, non-degenerate simplices, closure."""
    edges = [tuple(sorted(e)) for e in state.edges]
    tris = [tuple(sorted(t)) for t in state.triangles]
    assert len(set(edges)) == len(edges), "duplicate edge"
    assert len(set(tris)) == len(tris), "duplicate triangle"
    assert all(a != b for a, b in edges), "degenerate edge"
    assert all(len(set(t)) == 3 for t in tris), "degenerate triangle"
    edge_set = set(edges)
    for t in tris:
        for e in triangle_edges(np.array([t])).tolist():
            assert tuple(e) in edge_set, "closure broken"


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory):
    """A 2-step tiny demo model (real preprocessing, BPE and training), shared by tests."""
    import subprocess
    import sys

    base = tmp_path_factory.mktemp("tiny_demo")
    run = base / "run"
    run.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "armesh.train", "+experiment=demo", "model=tiny", "logger=csv",
         "trainer.max_steps=2", "trainer.val_check_interval=1", "trainer.limit_val_batches=1",
         "callbacks.checkpoint.every_n_train_steps=1", "data.source.n_per_category=2",
         "data.vocab_size=700", "data.n_augment=0", f"paths.cache={base / 'cache'}",
         "callbacks.sample_at_end.n_samples=2", "callbacks.sample_at_end.max_tokens=48",
         "trainer.enable_progress_bar=false"],
        cwd=run, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return next(run.glob("outputs/demo/*/checkpoints/last.ckpt"))


# ------------------------------------------------------------ test_skeleton, test_edit
SUZANNE = SHARED_MESHES / "suzanne.obj"  # quads, vn lines, comments


def tube_text(n_around=12, n_along=12, radius=0.3, length=2.0):
    """An open tube of quads with vt/vn/groups/colours, CRLF on some lines, an exact
    duplicate vertex, an unreferenced vertex, a wire (l) and a point (p)."""
    lines = ["# tube for armesh.apps.edit tests", "mtllib tube.mtl", "o tube", "g side"]
    for j in range(n_along):
        for i in range(n_around):
            a = 2 * np.pi * i / n_around
            x, y, z = radius * np.cos(a), length * j / (n_along - 1), radius * np.sin(a)
            colour = " 0.5 0.25 1" if (i + j) % 5 == 0 else ""
            lines.append(f"v {x:.6f} {y:.6f} {z:.6f}{colour}")
            lines.append(f"vt {i / n_around:.4f} {j / (n_along - 1):.4f}")
            lines.append(f"vn {np.cos(a):.4f} 0 {np.sin(a):.4f}")
    lines += ["usemtl skin", "s 1"]
    for j in range(n_along - 1):
        for i in range(n_around):
            q = [j * n_around + i, j * n_around + (i + 1) % n_around,
                 (j + 1) * n_around + (i + 1) % n_around, (j + 1) * n_around + i]
            lines.append("f " + " ".join(f"{k + 1}/{k + 1}/{k + 1}" for k in q))
    n = n_along * n_around
    lines += ["# extras", lines[4], f"f {n + 1} {2} {n_around + 2}",  # duplicate of v 1
              "v 5 5 5",  # unreferenced
              "v 0 -0.5 0", "v 0 -1 0", "l -2 -1",  # a wire hanging below
              "v 0.5 -0.5 0", "p -1", "g end"]
    return "".join(line + ("\r\n" if k % 7 == 3 else "\n") for k, line in enumerate(lines))


@pytest.fixture
def tube(tmp_path):
    path = tmp_path / "tube.obj"
    path.write_bytes(tube_text().encode())
    return path


@pytest.fixture(scope="session")
def suzanne_skeleton():
    from armesh.apps.skeleton import make_skeleton

    return make_skeleton(SUZANNE, 40)


def write_moved(path, skeleton, moved):
    """A skeleton OBJ with the skeleton's connectivity and `moved` vertices."""
    from armesh.geometry.io import save

    save(path, SimplicialComplex(moved, skeleton.complex.edges, skeleton.complex.triangles))
