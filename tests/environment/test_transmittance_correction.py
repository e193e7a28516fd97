"""The per-segment transmittance correction and the cloudy day's sky, against hand-computed values.

``canopy.transmittance_correction`` multiplies what the canopy lets through at each position of a
wire segment (beam transmittance, sky and horizon views; a band's by c^p): with black leaves the
light under the canopy scales by c exactly, with scattering leaves the unscattered beam by c^Omega.
``weather.daily_clear_sky_index`` mixes the clear sky and overcast by the day's index.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from raccoonsim.config.loading import load_scenario
from raccoonsim.environment import field as fld
from raccoonsim.environment import transmittance_correction as tc
from raccoonsim.environment import weather
from raccoonsim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "crystal-cove-28d.yaml"
SMALL = ["simulation.position_step_m=1.0", "simulation.duration_days=1", "simulation.step_s=600"]
BLACK = ["canopy.leaf_absorptivity_par=1", "canopy.leaf_absorptivity_nir=1", "panel.iam_model=none"]


def test_segments_and_factors_along_the_wire():
    assert tc.n_segments(30.0, 2.0) == 15 and tc.n_segments(30.0, 4.0) == 8 and tc.n_segments(30.0, 30.0) == 1
    # 0-2 m segment 0, 2-4 m segment 1, ..., the wire's end (30 m) in the last (28-30 m) one
    assert tc.segment_index(np.array([0.0, 1.99, 2.0, 29.0, 30.0]), 2.0, 15).tolist() == [0, 0, 1, 14, 14]
    factors = np.arange(1, 9) / 10.0  # 8 segments of 4 m: the last 28-30 m
    assert tc.factors_at(factors, 4.0, np.array([0.0, 5.0, 29.5])).tolist() == [0.1, 0.2, 0.8]
    # min(1, c^p T): 0.5 * 0.6 = 0.3; 2 * 0.6 = 1.2 -> 1; 0.25^0.5 * 0.6 = 0.3
    assert tc.corrected(np.array([0.6, 0.6]), np.array([0.5, 2.0])).tolist() == [0.3, 1.0]
    assert tc.corrected(np.array([0.6]), np.array([0.25]), 0.5)[0] == pytest.approx(0.3)


def _light(sets, factors=None):
    sc = load_scenario(SCENARIO, SMALL + sets)
    if factors is not None:
        sc = load_scenario(sc, {"canopy.transmittance_correction": factors})
    pf = fld.power_field(sc)
    return pf, pf.light(0), pf.day(0)


def test_black_leaves_the_light_under_the_canopy_scales_by_the_factor():
    factors = [1.0] * 15
    factors[5] = 0.5  # 10-12 m
    _, (total0, direct0, open0, _), day0 = _light(BLACK)
    pf, (total, direct, open_sky, _), day = _light(BLACK, factors)
    x = pf.positions_m
    seg = (x >= 10.0) & (x < 12.0)
    assert seg.sum() == 2  # the positions 10 and 11 m
    # E = (beam + circ) c T + iso c SVF + hor c H (a flat panel: no ground term) = c E exactly
    np.testing.assert_allclose(total[:, seg], 0.5 * total0[:, seg], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(direct[:, seg], 0.5 * direct0[:, seg], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(total[:, ~seg], total0[:, ~seg])
    np.testing.assert_array_equal(open_sky, open0)
    assert (day.pv_mpp_w[:, seg].sum() < 0.6 * day0.pv_mpp_w[:, seg].sum())
    np.testing.assert_array_equal(day.pv_mpp_w[:, ~seg], day0.pv_mpp_w[:, ~seg])


def test_scattering_leaves_the_unscattered_beam_scales_by_c_and_factors_of_one_change_nothing():
    factors = [0.5] * 15
    _, (total0, direct0, _, _), day0 = _light([])
    _, (total, direct, _, _), _ = _light([], factors)
    # clumping 1: the unscattered beam's T^Omega = T, so it scales by c; the scattered light
    # (T^p_b with p_b = sqrt(a_b) < 1) by c^p_b > c: the total by more than c
    np.testing.assert_allclose(direct, 0.5 * direct0, rtol=1e-12, atol=1e-12)
    lit = total0 > 1.0
    assert np.all(total[lit] > 0.5 * total0[lit]) and np.all(total[lit] < total0[lit])
    _, _, same = _light([], [1.0] * 15)
    np.testing.assert_array_equal(same.pv_mpp_w, day0.pv_mpp_w)


def test_a_correction_of_the_wrong_length_or_without_trees_is_refused():
    with pytest.raises(ScenarioError, match="canopy.transmittance_correction: 3 factors for 15 segments"):
        load_scenario(SCENARIO, {"canopy.transmittance_correction": [1.0, 1.0, 0.5]})
    with pytest.raises(ScenarioError, match="canopy.transmittance_correction: no trees"):
        load_scenario(SCENARIO, {"canopy.source": "none", "canopy.transmittance_correction": [1.0] * 15})
    with pytest.raises(ScenarioError, match="transmittance_correction"):
        load_scenario(SCENARIO, {"canopy.transmittance_correction": [1.0] * 14 + [-0.5]})
    sc = load_scenario(SCENARIO, {"canopy.transmittance_correction_segment_m": 10.0,
                                  "canopy.transmittance_correction": [1.0, 0.5, 1.0]})
    assert sc.canopy.transmittance_correction == [1.0, 0.5, 1.0]


def test_a_cloudy_day_mixes_the_clear_sky_and_overcast():
    ghi_cs, dni_cs, zenith = np.array([800.0]), np.array([900.0]), np.array([60.0])  # cos 60 = 0.5
    # k = 1: the clear sky; k = k_o = 0.3: no beam, GHI 240 all diffuse;
    # k = 0.65: phi = (0.65 - 0.3) / 0.7 = 0.5, GHI 520, DNI 450, DHI 520 - 225 = 295
    for k, want in ((1.0, (800.0, 900.0, 350.0)), (0.3, (240.0, 0.0, 240.0)), (0.65, (520.0, 450.0, 295.0)),
                    (0.1, (80.0, 0.0, 80.0))):
        got = weather.cloudy_day_sky(np.array([k]), ghi_cs, dni_cs, zenith, 0.3)
        assert [float(g[0]) for g in got] == pytest.approx(want)


def test_the_daily_index_applies_on_its_local_date_only():
    sets = SMALL[:1] + ["simulation.duration_days=2", "simulation.step_s=600", "weather.marine_layer.probability=0"]
    clear = load_scenario(SCENARIO, sets)
    cloudy = load_scenario(clear, {"weather.daily_clear_sky_index": {"2025-06-02": 0.65}})
    assert cloudy.weather.daily_clear_sky_index == {"2025-06-02": 0.65}
    a, b = fld.power_field(clear), fld.power_field(cloudy)
    np.testing.assert_array_equal(a.day(0).pv_mpp_w, b.day(0).pv_mpp_w)  # 1 June: clear in both
    centres = a.day(1).times + np.timedelta64(300, "s")
    sky_a, sky_b = a.sky.day(centres, 600.0), b.sky.day(centres, 600.0)
    np.testing.assert_allclose(sky_b.ghi_w_m2, 0.65 * sky_a.ghi_w_m2, rtol=1e-12)
    np.testing.assert_allclose(sky_b.dni_w_m2, 0.5 * sky_a.dni_w_m2, rtol=1e-12)
    with pytest.raises(ScenarioError, match="weather.daily_clear_sky_index: .*clearsky only"):
        load_scenario(ROOT / "scenarios" / "crystal-cove-clouds-28d.yaml",
                      {"weather.daily_clear_sky_index": {"2025-06-02": 0.5}})
    with pytest.raises(ScenarioError, match="daily_clear_sky_index"):
        load_scenario(SCENARIO, {"weather.daily_clear_sky_index": {"June 2": 0.5}})
    with pytest.raises(ScenarioError, match="daily_clear_sky_index"):
        load_scenario(SCENARIO, {"weather.daily_clear_sky_index": {"2025-06-02": 1.5}})
