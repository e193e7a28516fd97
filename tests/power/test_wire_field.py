"""The three forms of the field's interpolation along the wire agree (they are twins, each kept for
its caller's arithmetic: see raccoonsim.power.wire_field)."""

from __future__ import annotations

import numpy as np
import pytest

from raccoonsim.environment.field import wire_positions_m
from raccoonsim.power.wire_field import FieldAlongWire


@pytest.fixture
def field():
    pos = wire_positions_m(31.3, 0.25)
    rows = np.random.default_rng(3).uniform(0.0, 2.0, (5, pos.size))
    return FieldAlongWire(pos), rows


def test_the_three_forms_agree_inside_and_at_the_ends(field):
    f, rows = field
    pos = f.positions_m
    xs = np.concatenate([np.random.default_rng(4).uniform(0.0, pos[-1], 300), pos, [0.0, pos[-1]]])
    j, w = f.weights(xs)
    for r in range(rows.shape[0]):
        many = f.rows_at(rows, np.full(xs.size, r), j, w)
        for x, v in zip(xs, many):
            assert f.at(rows[r], x) == pytest.approx(f.interp(rows[r], x), rel=1e-12, abs=1e-12)
            assert v == pytest.approx(f.interp(rows[r], x), rel=1e-12, abs=1e-12)


def test_at_the_positions_themselves_each_form_gives_the_row(field):
    f, rows = field
    j, w = f.weights(f.positions_m)
    np.testing.assert_array_equal(f.rows_at(rows, np.zeros(f.positions_m.size, int), j, w), rows[0])
    np.testing.assert_allclose([f.at(rows[0], x) for x in f.positions_m], rows[0], rtol=1e-12)


def test_uneven_positions_are_refused():
    with pytest.raises(ValueError, match="evenly spaced"):
        FieldAlongWire(np.array([0.0, 1.0, 3.0]))


def test_a_float_position_gets_the_weights_of_the_array_form_to_the_bit(field):
    f, rows = field
    pos = f.positions_m
    xs = np.concatenate([np.random.default_rng(5).uniform(-1.0, pos[-1] + 1.0, 500), pos, pos + 1e-12,
                         pos - 1e-12, [0.0, pos[-1]]])
    j_arr, w_arr = f.weights(xs)
    for x, ja, wa in zip(xs, j_arr, w_arr):
        for _ in range(2):  # computed, then memoised
            j, w = f.weights(float(x))
            assert j == ja and np.float64(w).tobytes() == wa.tobytes()
            assert f.rows_at(rows, 2, j, w).tobytes() == f.rows_at(rows, 2, ja, wa).tobytes()
