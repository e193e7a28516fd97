"""The low-light table is cached on disk with the values it is computed with, to the bit."""

from __future__ import annotations

import numpy as np

from raccoonsim.hardware import panel
from raccoonsim.schema.scenario import Scenario


def test_the_cached_low_light_table_is_the_computed_one_to_the_bit(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    module = Scenario().panel.cec_module
    want = panel.relative_efficiency(panel.LOW_LIGHT_GRID_W_M2, panel.cec_params(module)[0])
    first = panel._low_light_table.__wrapped__(module)  # computed, then written
    assert len(list(tmp_path.glob("lowlight-*.npz"))) == 1
    monkeypatch.setattr(panel, "cec_params", lambda name: (_ for _ in ()).throw(AssertionError("computed again")))
    again = panel._low_light_table.__wrapped__(module)  # read back: no CEC database
    for got in (first, again):
        assert got.dtype == np.float64 and got.tobytes() == np.asarray(want, dtype=float).tobytes()
