import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from letvic.geometry import BEVGrid


def test_released_grids_derived():
    veh = BEVGrid.from_range([-51.2, -51.2, -5, 51.2, 51.2, 3], 0.2)
    assert veh.shape == (512, 512)
    assert veh.with_cell(0.512).shape == (200, 200)
    inf = BEVGrid.from_range([0, -51.2, -5, 102.4, 51.2, 3], 0.2)
    assert inf.shape == (512, 512) and inf.size_x == pytest.approx(102.4)


def test_rejects_bad_ranges():
    with pytest.raises(ValueError):
        BEVGrid.from_range([0, 0, 0, -1, 1, 1], 0.1)
    with pytest.raises(ValueError):
        BEVGrid.from_range([0, 0, 0, 1, 1, 1], 0.3)
    with pytest.raises(ValueError):
        BEVGrid.from_range([0, 0, 0, 1, 1], 0.5)


@given(st.lists(st.tuples(st.floats(-51.2, 51.1), st.floats(-51.2, 51.1)), min_size=1, max_size=20))
@settings(max_examples=50, deadline=None)
def test_metres_cells_round_trip(pts):
    g = BEVGrid.from_range([-51.2, -51.2, -5, 51.2, 51.2, 3], 0.512)
    xy = np.array(pts)
    np.testing.assert_allclose(g.cells_to_metres(g.metres_to_cells(xy)), xy, atol=1e-9)
    rows, cols, inside = g.cell_index(xy)
    assert inside.all()
    centres = g.cell_centres()[rows, cols]
    assert np.abs(centres - xy).max() <= 0.256 + 1e-9
    uv = g.normalize(xy)
    assert (uv >= 0).all() and (uv <= 1).all()


def test_cell_index_outside():
    g = BEVGrid.from_range([0, 0, -1, 10, 10, 1], 1.0)
    _, _, inside = g.cell_index(np.array([[-0.1, 5.0], [10.0, 5.0], [9.99, 0.0]]))
    np.testing.assert_array_equal(inside, [False, False, True])
    np.testing.assert_array_equal(g.contains(np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]])), [True, False])
