import json

import numpy as np
import pytest

from armesh.geometry.gslim import encode
from armesh.geometry.psc import (E0, E1, E2, E3, F0, F1, F2, PSC, PSCError, Replay, Split, V0, V1,
                                 check_labels)


def test_labels_rules():
    # star: edges to a, b; triangle (a, b)
    others, tris = [10, 11], [(10, 11)]
    assert check_labels((V1, E3, E3, F2), others, tris) is None
    assert "rule 1" in check_labels((V0, E3, E2, F2), others, tris)
    assert "rule 2" in check_labels((V1, E1, E0, F0), others, tris)
    assert "rule 3" in check_labels((V1, E0, E1, F1), others, tris)
    assert "rule 4" in check_labels((V1, E1, E2, F2), others, tris)
    assert "labels but the star" in check_labels((V1, E2), others, tris)
    assert "not in E0..E3" in check_labels((V1, 7, E2, F0), others, tris)
    assert "not V0" in check_labels((4, E2, E2, F0), others, tris)


def test_e2_always_allowed():
    """Whatever the vertex and triangle labels, all-E2 edges are valid (the grammar's fallback)."""
    others, tris = [1, 2, 3], [(1, 2), (2, 3)]
    for v in (V0, V1):
        for f1 in (F0, F1, F2):
            for f2 in (F0, F1, F2):
                assert check_labels((v, E2, E2, E2, f1, f2), others, tris) is None


def test_replay_builds_tetrahedron_surface():
    state = Replay((0.0, 0.0, 0.0))
    state.apply(Split(0, False, (1.0, 0.0, 0.0), (V1,)))
    state.apply(Split(1, False, (-1.0, 1.0, 0.0), (V1, E3)))
    state.apply(Split(0, False, (0.0, 0.0, 1.0), (V1, E3, E3, F2)))
    sc = state.to_complex()
    assert sc.n_vertices == 4 and sc.n_triangles == 4 and sc.n_edges == 6
    assert [sorted(e) for e in state.edges[:3]] == [[0, 1], [1, 2], [0, 2]]  # creation order


def test_e1_and_f1_keep_ids():
    state = Replay((0.0, 0.0, 0.0))
    state.apply(Split(0, False, (1.0, 0.0, 0.0), (V1,)))
    state.apply(Split(0, False, (0.0, 1.0, 0.0), (V1, E3)))  # triangle 0 = (0, 2, 1)
    state.apply(Split(0, True, (0.1, 0.1, 0.0), (V1, E1, E3, F1)))
    assert sorted(state.triangles[0]) == [1, 2, 3]  # moved in place to the new vertex 3
    assert sorted(state.edges[0]) == [1, 3]


def test_vsid_out_of_range(implementation):
    with pytest.raises(PSCError, match="vsid 3 out of range"):
        PSC((0, 0, 0), [Split(3, False, (1, 0, 0), (V1,))]).lod()


def test_lod_arguments(two_triangles, implementation):
    psc = encode(two_triangles)
    assert psc.lod(n_vertices=1).n_vertices == 1
    assert psc.lod(ratio=0.5).n_vertices == 1 + round(0.5 * 3)
    with pytest.raises(ValueError):
        psc.lod(n_vertices=9)
    with pytest.raises(ValueError):
        psc.lod(ratio=1.5)
    with pytest.raises(ValueError):
        psc.lod(n_vertices=2, ratio=0.5)


def test_iter_lods_counts(mixed_complex):
    psc = encode(mixed_complex)
    counts = [state.n_vertices for state in psc.iter_lods()]
    assert counts == list(range(1, mixed_complex.n_vertices + 1))


@pytest.mark.parametrize("suffix", [".psc.jsonl", ".psc"])
def test_file_round_trip(tmp_path, mixed_complex, suffix, implementation):
    psc = encode(mixed_complex)
    path = tmp_path / f"x{suffix}"
    psc.save(path)
    back = PSC.load(path)
    assert back.splits == psc.splits and tuple(back.root) == tuple(psc.root)
    assert back.lod().simplex_sets() == psc.lod().simplex_sets()


def test_jsonl_layout(tmp_path, two_triangles):
    psc = encode(two_triangles)
    psc.meta["source"] = {"path": "x"}
    path = tmp_path / "x.psc.jsonl"
    psc.save(path)
    lines = path.read_text().splitlines()
    header = json.loads(lines[0])
    assert header["format"] == "armesh-psc" and header["version"] == 1
    assert header["n_splits"] == 3 and header["gslim"]["penalties"] == [0.0, 1.0, 1.0]
    first = json.loads(lines[1])
    assert set(first) == {"vsid", "midpoint", "offset", "topo"}


def _write_lines(tmp_path, lines):
    path = tmp_path / "bad.psc.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path


def _good_lines(tmp_path, sc):
    path = tmp_path / "good.psc.jsonl"
    encode(sc).save(path)
    return path.read_text().splitlines()


@pytest.mark.parametrize("mutate,needle", [
    (lambda L: L[:-1], "promises"),  # truncated
    (lambda L: L[:2] + [L[2][: len(L[2]) // 2]] + L[3:], "not JSON"),
    (lambda L: [L[0]] + [json.dumps({**json.loads(L[1]), "vsid": 5})] + L[2:],
     "vsid 5 out of range"),
    (lambda L: L[:2] + [json.dumps({**(r := json.loads(L[2])), "topo": r["topo"] + [2]})]
     + L[3:], "labels but the star"),
    (lambda L: ['{"format": "other"}'] + L[1:], "not an armesh-psc file"),
    (lambda L: L[:1] + ['{"vsid": 0}'] + L[2:], "needs vsid"),
])
def test_corrupt_jsonl(tmp_path, mixed_complex, mutate, needle, implementation):
    path = _write_lines(tmp_path, mutate(_good_lines(tmp_path, mixed_complex)))
    with pytest.raises(PSCError, match=needle) as info:
        PSC.load(path)
    assert str(path) in str(info.value)


def test_empty_and_unknown(tmp_path):
    empty = tmp_path / "e.psc.jsonl"
    empty.write_text("")
    with pytest.raises(PSCError, match="empty file"):
        PSC.load(empty)
    with pytest.raises(PSCError, match="unknown PSC format"):
        PSC.load(__file__)


def test_raw_tokens(two_triangles):
    psc = encode(two_triangles)
    assert psc.raw_tokens() == sum(9 + len(s.topo) for s in psc.splits)
    assert np.isclose(psc.raw_tokens_per_vertex(), psc.raw_tokens() / 4)
