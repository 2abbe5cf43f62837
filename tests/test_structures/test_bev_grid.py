# Copyright (c) HSDF-Lane contributors. Licensed under the Apache License 2.0.
import numpy as np
import pytest
import torch

from projects.HSDF_Lane.hsdf_lane.structures import BEVGrid

PAPER_GRID = dict(forward_range=(3.0, 103.0), lateral_range=(-12.0, 12.0), resolution=0.5)


def test_paper_grid_shape_and_centres():
    grid = BEVGrid.from_cfg(PAPER_GRID)
    assert grid.shape == (200, 48)
    rows, cols = grid.row_centers(), grid.col_centers()
    assert rows[0] == pytest.approx(102.75) and rows[-1] == pytest.approx(3.25)
    assert cols[0] == pytest.approx(-11.75) and cols[-1] == pytest.approx(11.75)
    x, y = grid.cell_centers()
    assert x.shape == y.shape == (200, 48)
    assert x[5, 0] == pytest.approx(-11.75) and y[5, 0] == pytest.approx(100.25)


def test_ground_grid_round_trip_numpy_and_torch():
    grid = BEVGrid.from_cfg(PAPER_GRID)
    row, col = grid.ground_to_grid(np.array([-11.75, 0.1]), np.array([102.75, 40.0]))
    np.testing.assert_allclose(row, [0.5, 126.0])
    np.testing.assert_allclose(col, [0.5, 24.2])
    x, y = grid.grid_to_ground(torch.tensor([0.5, 126.0]), torch.tensor([0.5, 24.2]))
    torch.testing.assert_close(x, torch.tensor([-11.75, 0.1]))
    torch.testing.assert_close(y, torch.tensor([102.75, 40.0]))


def test_contains_is_half_open_like_floor_indexing():
    grid = BEVGrid.from_cfg(PAPER_GRID)
    inside = grid.contains(np.array([-12.0, 11.99, 12.0, 0.0, 0.0]),
                           np.array([50.0, 50.0, 50.0, 3.0, 103.0]))
    assert inside.tolist() == [True, True, False, False, True]


@pytest.mark.parametrize('cfg, message', [
    (dict(forward_range=(3.0, 3.0)), 'forward_range'),
    (dict(resolution=0.0), 'resolution'),
    (dict(lateral_range=(-12.0, 12.1)), 'whole number'),
    (dict(rows=3), 'unknown keys'),
])
def test_bad_grid_config_names_the_field(cfg, message):
    with pytest.raises(ValueError, match=message):
        BEVGrid.from_cfg(cfg)
