"""A synthetic stand drawn again in one process (a run's warm-up, a sweep over the weather) is the same stand."""

from __future__ import annotations

import numpy as np

from raccoonsim.environment import field
from raccoonsim.environment.canopy_raster import canopy_for_scenario
from raccoonsim.schema.scenario import Scenario


def test_the_memoised_stand_is_the_drawn_one_and_leaves_the_generator_where_drawing_does():
    sc = Scenario.model_validate({"seed": 11, "canopy": {"n_trees": 30}})
    field._STANDS.clear()
    drawn_rng = np.random.default_rng(7)
    drawn = canopy_for_scenario(sc.canopy, sc.wire, drawn_rng)
    for _ in range(2):  # drawn (and kept), then from the memo
        rng = np.random.default_rng(7)
        got = field._canopy(sc, rng)
        assert got.digest() == drawn.digest()
        for name in ("top_m", "base_m"):
            assert getattr(got, name).tobytes() == getattr(drawn, name).tobytes()
        assert rng.bit_generator.state == drawn_rng.bit_generator.state
    other = field._canopy(sc.model_copy(update={"canopy": sc.canopy.model_copy(update={"n_trees": 31})}),
                          np.random.default_rng(7))
    assert other.digest() != drawn.digest()
    assert field._canopy(sc, np.random.default_rng(8)).digest() != drawn.digest()
