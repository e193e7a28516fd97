"""The day's field along the wire: the available MPP power at a position, interpolated linearly
between the field's evenly spaced positions (clamped at the wire's ends, as ``np.interp``).

Three forms of the same interpolation, each kept for its caller's arithmetic (merging them
would change the last digit of some results, so each is pinned to the others by
``tests/power/test_wire_field.py``):

- :meth:`FieldAlongWire.at`: one row, one position, written out (the readings; ~10x cheaper
  than ``np.interp`` on a scalar);
- :meth:`FieldAlongWire.interp`: one row, one position, ``np.interp`` (the step-by-step path);
- :meth:`FieldAlongWire.weights` with :meth:`FieldAlongWire.rows_at`: many rows or pieces at
  once (the look-ahead and the deferred paths).
"""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np


class FieldAlongWire:
    """Linear interpolation along the field's positions [m], evenly spaced from 0."""

    def __init__(self, positions_m: np.ndarray):
        pos = positions_m
        self.positions_m = pos
        self.spacing_m = float(pos[-1] - pos[0]) / (pos.size - 1) if pos.size > 1 else 1.0
        if pos.size < 2 or pos[0] != 0.0 or np.abs(np.diff(pos) - self.spacing_m).max() > 1e-9 * max(self.spacing_m,
                                                                                                        1.0):
            raise ValueError("internal: the field's positions must be evenly spaced from 0")
        self._pos_list = [float(v) for v in pos]
        self._weights_last: tuple = (math.nan, 0, 0.0)  # the last float position and its (j, w)

    def at(self, row: np.ndarray, x_m: float) -> float:
        """The row's power [W] at ``x_m``: row[j] + (row[j+1] - row[j]) (u - j), u = x / spacing."""
        pos = self.positions_m
        n = pos.size - 1
        u = x_m / self.spacing_m
        j = int(u)
        if j >= n:
            return float(row[n]) if x_m >= pos[n] else float(row[n - 1] + (row[n] - row[n - 1]) * (u - (n - 1)))
        if j < 0 or x_m <= 0.0:
            return float(row[0])
        return float(row[j] + (row[j + 1] - row[j]) * (u - j))

    def interp(self, row: np.ndarray, x_m: float) -> float:
        """The row's power [W] at ``x_m`` by ``np.interp``."""
        return float(np.interp(x_m, self.positions_m, row))

    def weights(self, x_m):
        """The left position's index j and the weight w of the right one at ``x_m`` (float or array).

        A float gets the same searches and arithmetic on floats (memoised: the robot holds still).
        """
        if type(x_m) is float:
            last = self._weights_last
            if x_m == last[0]:
                return last[1], last[2]
            pl = self._pos_list
            j = bisect_right(pl, x_m) - 1
            j = 0 if j < 0 else (len(pl) - 2 if j > len(pl) - 2 else j)
            w = (x_m - pl[j]) / (pl[j + 1] - pl[j])
            w = 0.0 if w < 0.0 else (1.0 if w > 1.0 else w)
            self._weights_last = (x_m, j, w)
            return j, w
        pos = self.positions_m
        j = np.clip(np.searchsorted(pos, x_m, side="right") - 1, 0, len(pos) - 2)
        w = np.clip((x_m - pos[j]) / (pos[j + 1] - pos[j]), 0.0, 1.0)
        return j, w

    @staticmethod
    def rows_at(pv_w: np.ndarray, rows, j, w):
        """``pv_w[rows]`` at the positions of :meth:`weights`: pv[rows, j] (1 - w) + pv[rows, j+1] w."""
        return pv_w[rows, j] * (1.0 - w) + pv_w[rows, j + 1] * w
