import numpy as np
import pytest

from armesh.data.procedural import generate
from armesh.geometry.complex import SimplicialComplex
from armesh.geometry.grid import cell_centres, check_levels, grid_cells, snap_to_grid
from armesh.geometry.gslim import encode
from armesh.tokens.layout import FP16_0, OFFSET_LOW_BYTES, encode_psc


def test_a_snapped_complex_has_its_vertices_on_cell_centres():
    sc = generate("lamp", 3)
    snapped = snap_to_grid(sc, 256)
    cells = grid_cells(snapped.vertices, 256)
    assert np.array_equal(snapped.vertices, cell_centres(cells, 256))
    assert len(np.unique(cells, axis=0)) == snapped.n_vertices  # one vertex per cell
    moved = np.abs(sc.vertices - cell_centres(grid_cells(sc.vertices, 256), 256))
    assert 0 < moved.max() <= 1 / 512


def test_snapping_merges_a_cell_and_drops_what_degenerates():
    # vertices 0 and 3 share a cell of 16: triangle (0, 3, 4) collapses, (3, 1, 2) repeats (0, 1, 2)
    v = [[0, 0, 0], [0.3, 0, 0], [0, 0.3, 0], [1e-3, 0, 0], [0.3, 0.3, 0.3], [-0.4, -0.4, -0.4],
         [-0.2, 0.4, 0.1], [-0.21, 0.41, 0.1]]
    sc = SimplicialComplex.from_simplices(
        v, edges=[[5, 1], [6, 7]], triangles=[[0, 1, 2], [3, 1, 2], [0, 3, 4]])
    snapped = snap_to_grid(sc, 16)
    assert snapped.n_triangles == 1
    # 0 and 3 merged; 4 only the dropped triangle used; 6 and 7 one point
    assert snapped.n_vertices == 5
    assert len(snapped.isolated_edges()) == 1  # edge (5, 1) kept as it was
    assert len(snapped.isolated_points()) == 1  # edge (6, 7) within one cell: a point


def test_snapped_offsets_have_mostly_zero_low_bytes():
    """Why `data.quantize` exists: the fp16 offsets of a snapped shape's splits carry few
    significant bits, so most low bytes are 0; unsnapped, most are not."""
    def zero_low_bytes(sc):
        tokens, segments = encode_psc(encode(sc))
        low = np.concatenate([tokens[a:b][OFFSET_LOW_BYTES] for a, b in segments[1:]]) - FP16_0
        return float(np.mean(low == 0))

    shapes = [generate(category, 0) for category in ("chair", "table", "bench", "lamp")]
    raw = np.mean([zero_low_bytes(sc) for sc in shapes])
    snapped = np.mean([zero_low_bytes(snap_to_grid(sc, 256)) for sc in shapes])
    assert raw < 0.45 and snapped > 0.6, (raw, snapped)


@pytest.mark.parametrize("bad", [1, 0, -4, 2.5, "256", True, None])
def test_levels_must_be_a_whole_number_of_cells(bad):
    with pytest.raises(ValueError, match="data.quantize"):
        check_levels(bad, "data.quantize")
