"""Converters: load-dependent efficiency curves, quiescent draw, input floors."""

from __future__ import annotations

import numpy as np
import pytest

from raccoonsim.hardware import converters as conv
from raccoonsim.schema.scenario import Scenario


def _params():
    sc = Scenario()
    return conv.from_scenario(sc.converters, sc.battery)


def test_curve_points_are_met_and_interpolated_linearly():
    boost, buck = _params()
    # at the table's points the efficiency is the table's
    for p, eta in Scenario().converters.boost_curve:
        assert conv.efficiency_at(p, boost) == pytest.approx(eta)
    # half-way between (0.25 W, 0.87) and (0.5 W, 0.90): 0.885
    assert conv.efficiency_at(0.375, boost) == pytest.approx(0.885)
    # outside the table the end values hold
    assert conv.efficiency_at(0.001, buck) == pytest.approx(0.75)
    assert conv.efficiency_at(50.0, buck) == pytest.approx(0.90)


def test_drawn_power_adds_the_quiescent_draw_only_while_enabled():
    boost, buck = _params()
    # logic 0.12 W: eta = 0.89 + (0.12 - 0.1) / (0.25 - 0.1) * (0.91 - 0.89) = 0.892667
    eta = 0.89 + 0.02 / 0.15 * 0.02
    assert conv.drawn_w(0.12, buck) == pytest.approx(0.12 / eta + 0.0002)
    assert conv.dissipated_w(0.12, buck) == pytest.approx(0.12 / eta + 0.0002 - 0.12)
    assert conv.drawn_w(0.0, boost, enabled=True) == pytest.approx(0.004)  # idle but on
    assert conv.drawn_w(0.5, boost, enabled=False) == 0.0


def test_mean_efficiency_over_the_operating_range_is_about_the_papers_90_percent():
    boost, buck = _params()
    motor = np.linspace(0.2, 1.0, 81)
    logic = np.linspace(0.1, 0.3, 21)
    eta_motor = np.mean(motor / conv.drawn_w(motor, boost))
    eta_logic = np.mean(logic / conv.drawn_w(logic, buck))
    assert 0.87 < eta_motor < 0.93, eta_motor
    assert 0.87 < eta_logic < 0.93, eta_logic
    # light load is worse than the mean: the curve's whole point
    assert conv.drawn_w(0.02, buck) / 0.02 > 1.0 / 0.85


def test_constant_model_is_the_fixed_efficiency():
    sc = Scenario.model_validate({"converters": {"model": "constant", "boost_efficiency": 0.8}})
    boost, buck = conv.from_scenario(sc.converters, sc.battery)
    assert conv.drawn_w(1.0, boost) == pytest.approx(1.25)
    assert conv.drawn_w(0.0, boost) == 0.0
    assert conv.drawn_w(0.45, buck) == pytest.approx(0.5)


def test_input_floors():
    sc = Scenario()
    boost, buck = conv.from_scenario(sc.converters, sc.battery)
    assert boost.min_input_v == sc.battery.v_min  # the boost's input range ends at v_min
    assert buck.min_input_v == sc.converters.buck_boost_min_input_v


@pytest.mark.parametrize("curve", [[[0.1, 0.9]], [[0.5, 0.9], [0.2, 0.9]], [[0.1, 0.9], [0.2, 1.2]],
                                   [[0.0, 0.9], [0.2, 0.9]]])
def test_bad_curves_are_refused(curve):
    from raccoonsim.errors import ScenarioError
    from raccoonsim.config.loading import scenario_from_dict

    with pytest.raises(ScenarioError) as e:
        scenario_from_dict({"converters": {"boost_curve": curve}})
    assert e.value.key.startswith("converters.boost_curve")
