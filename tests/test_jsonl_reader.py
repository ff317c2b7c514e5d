"""The compiled reader of .psc.jsonl split lines against the Python parse
(psc._python_split_list): the same arrays, bit for bit, where it reads a file; None (and
the Python parse) for any other form; the same PSCError, word for word, on corrupt files."""

import json

import numpy as np
import pytest

from armesh.geometry import core
from armesh.geometry.gslim import encode
from armesh.geometry.io import load
from armesh.geometry.psc import PSC, PSCError, _python_split_list

from conftest import SMALL_MESHES

native = core.native()
if native is None:  # CI builds the core; a missing one is a failure there, not a skip
    pytest.fail("the compiled geometric core is not built", pytrace=False)

FIELDS = ("vsid", "midpoint", "offset", "topo", "topo_offsets")


def assert_same_arrays(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert x.tobytes() == y.tobytes(), name


def core_and_python(path):
    text = path.read_text()
    columns = native.read_split_lines(text[text.index("\n") + 1:].encode())
    return columns, _python_split_list(path, text.splitlines())


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    path = tmp_path_factory.mktemp("psc") / "m.psc.jsonl"
    encode(load(SMALL_MESHES[0])[0]).save(path)
    return path


def test_saved_psc_reads_the_same(saved):
    with core.use("python"):
        reference = PSC.load(saved)
    psc = PSC.load(saved)
    assert_same_arrays(psc.splits.arrays, reference.splits.arrays)
    assert psc.root == reference.root and psc.meta == reference.meta
    assert core_and_python(saved)[0] is not None  # the fast path read it


HEADER = json.dumps({"format": "armesh-psc", "version": 1, "root": [0.0, 0.0, 0.0]})
READ = {  # forms the fast reader reads: json.loads' values
    "numbers": ['{"vsid":0,"midpoint":true,"offset":[-0,0,-0.0],"topo":[1,2]}',
                '{"vsid":1,"midpoint":false,"offset":[1e-5,2E+3,-12345678901234567890],'
                '"topo":[0,255]}',
                '{"vsid":2,"midpoint":false,"offset":[0.1000000000000000055511151231257827,'
                '4.9e-324,1.7976931348623157e308],"topo":[9]}'],
    "blank-lines": ['', '{"vsid":0,"midpoint":true,"offset":[1,2,3],"topo":[1]}', '  \t',
                    '{"vsid":0,"midpoint":false,"offset":[1,2,3],"topo":[]}', ''],
}
HANDED_BACK = {  # valid JSON the fast reader leaves to the Python parse
    "spaces": ['{"vsid": 0, "midpoint": true, "offset": [1, 2, 3], "topo": [1]}'],
    "key-order": ['{"midpoint":true,"vsid":0,"offset":[1,2,3],"topo":[1]}'],
    "extra-key": ['{"vsid":0,"midpoint":true,"offset":[1,2,3],"topo":[1],"note":1}'],
    "label-300": ['{"vsid":0,"midpoint":true,"offset":[1,2,3],"topo":[300]}'],
    "negative-vsid": ['{"vsid":-1,"midpoint":true,"offset":[1,2,3],"topo":[1]}'],
    "nan": ['{"vsid":0,"midpoint":true,"offset":[NaN,2,3],"topo":[1]}'],
    "overflow": ['{"vsid":0,"midpoint":true,"offset":[1e999,2,3],"topo":[1]}'],
    "unicode": ['{"vsid":0,"midpoint":true,"offset":[1,2,3],"topo":[1]}', '\u00a0'],
    "form-feed": ['{"vsid":0,"midpoint":true,"offset":[1,2,3],"topo":[1]}\x0c'],
}


@pytest.mark.parametrize("name", sorted(READ) + sorted(HANDED_BACK))
def test_unusual_lines(tmp_path, name):
    path = tmp_path / "m.psc.jsonl"
    path.write_text("\n".join([HEADER, *{**READ, **HANDED_BACK}[name]]) + "\n")
    try:
        python = _python_split_list(path, path.read_text().splitlines())
    except PSCError:
        python = None
    columns, _ = core_and_python(path) if python is not None else (None, None)
    if name in READ:
        assert columns is not None
        vsid, midpoint, offset, topo, topo_offsets = columns
        got = dict(vsid=vsid, midpoint=midpoint.astype(bool), offset=offset, topo=topo,
                   topo_offsets=topo_offsets)
        for field in FIELDS:
            want = getattr(python.arrays, field)
            assert got[field].dtype == want.dtype and got[field].tobytes() == want.tobytes()
    else:
        text = path.read_text()
        assert native.read_split_lines(text[text.index("\n") + 1:].encode()) is None


CORRUPT = {
    "truncated-line": lambda L: L[:2] + [L[2][: len(L[2]) // 2]] + L[3:],
    "missing-line": lambda L: L[:-1],
    "vsid-out-of-range": lambda L: L[:1] + [L[1].replace('"vsid":0', '"vsid":99999')] + L[2:],
    "extra-label": lambda L: L[:2] + [L[2].replace('"topo":[', '"topo":[2,')] + L[3:],
    "bad-label": lambda L: L[:2] + [L[2].replace('"topo":[', '"topo":[7,')] + L[3:],
    "no-topo": lambda L: L[:1] + ['{"vsid":0,"midpoint":true,"offset":[1,2,3]}'] + L[2:],
    "infinite": lambda L: L[:1] + ['{"vsid":0,"midpoint":true,"offset":[1e999,0,0],'
                                   '"topo":[1]}'] + L[2:],
}


@pytest.mark.parametrize("name", sorted(CORRUPT))
def test_corrupt_files_fail_with_the_same_error(tmp_path, saved, name):
    path = tmp_path / "bad.psc.jsonl"
    path.write_text("\n".join(CORRUPT[name](saved.read_text().splitlines())) + "\n")
    errors = []
    for implementation in ("native", "python"):
        with core.use(implementation), pytest.raises(PSCError) as info:
            PSC.load(path)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
    assert str(path) in errors[0]


def test_loaded_arrays_replay_the_same(saved):
    psc = PSC.load(saved)
    with core.use("python"):
        reference = PSC.load(saved)
    for n in (1, psc.n_vertices // 2, psc.n_vertices):
        a, b = psc.lod(n_vertices=n), reference.lod(n_vertices=n)
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.edges, b.edges)
        assert np.array_equal(a.triangles, b.triangles)


def test_mutated_files_load_or_fail_the_same(tmp_path, saved):
    import random

    from test_obj_reader import _mutated

    def outcome(path, implementation):
        with core.use(implementation):
            try:
                psc = PSC.load(path)
            except PSCError as exc:
                return str(exc)
            return psc.root, psc.meta, [(s.vsid, s.midpoint, tuple(x.hex() for x in s.offset),
                                         s.topo) for s in psc.splits]

    rng = random.Random(0)
    head, body = saved.read_text().split("\n", 1)
    body = "\n".join(body.splitlines()[:6]) + "\n"  # a short PSC: the first splits
    head = json.dumps({**json.loads(head), "n_splits": 6})
    path = tmp_path / "m.psc.jsonl"
    for _ in range(300):
        path.write_text(head + "\n" + _mutated(body, rng, '0123456789,:[]{}"-.eE \ntruefalsvidmpo'))
        assert outcome(path, "native") == outcome(path, "python")
