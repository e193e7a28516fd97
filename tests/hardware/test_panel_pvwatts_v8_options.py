"""The panel's options that PVWatts v8's standard module has: its cover (SAM's De Soto cover, the
diffuse IAM at equivalent angles), the spectral (air-mass) modifier, SAM's NOCT cell temperature
and the CS1H-320MS single-diode parameters; each against a hand or an independent value."""

from __future__ import annotations

import math

import numpy as np
import pvlib
import pytest

from raccoonsim.environment.field import PowerField
from raccoonsim.hardware import optics, panel
from raccoonsim.schema.scenario import Scenario


def test_equivalent_angles_by_hand():
    assert optics.equivalent_angles_deg(0.0) == pytest.approx((59.7, 90.0), abs=1e-12)
    # 59.7 - 0.1388 * 30 + 0.001497 * 900 and 90 - 0.5788 * 30 + 0.002693 * 900
    assert optics.equivalent_angles_deg(30.0) == pytest.approx((56.8833, 75.0597), abs=1e-9)
    assert optics.equivalent_angles_deg(90.0) == pytest.approx((59.7 - 12.492 + 12.1257, 90 - 52.092 + 21.8133),
                                                               abs=1e-9)


@pytest.mark.parametrize("tilt", [0.0, 30.0, 60.0, 90.0])
def test_equivalent_angle_iam_is_close_to_marion_s_integral_for_glass(tilt):
    # Brandemuehl & Beckman fitted the angle so that one glass cover transmits at it what it
    # transmits of isotropic light: within 0.6 % of the integral over the sky (Marion 2017)
    sky_int = optics.diffuse_iam("physical", tilt)[0]
    sky_eq = optics.diffuse_iam("physical", tilt, method="equivalent_angle")[0]
    assert sky_eq == pytest.approx(sky_int, rel=6e-3)
    assert sky_eq == pytest.approx(pvlib.iam.physical(optics.equivalent_angles_deg(tilt)[0]), rel=1e-12)
    _, horizon, ground = optics.diffuse_iam("physical", tilt, method="equivalent_angle")
    assert horizon == sky_eq  # the horizon band at the sky's angle
    assert ground == pytest.approx(pvlib.iam.physical(optics.equivalent_angles_deg(tilt)[1]), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("aoi", [1.0, 30.0, 60.0, 80.0])
def test_cover_transmittance_against_pvlib_physical(aoi):
    # pvlib's physical IAM is tau(theta) / tau(0) of the same Fresnel-Bouguer cover
    tau = optics.cover_transmittance(aoi, 1.526)[0]
    tau0 = optics.cover_transmittance(1e-6, 1.526)[0]
    assert tau / tau0 == pytest.approx(float(pvlib.iam.physical(aoi, n=1.526, K=4.0, L=0.002)), rel=1e-9)
    # at normal incidence, by hand: (1 - ((n - 1) / (n + 1))^2) exp(-K L)
    assert tau0 == pytest.approx((1 - (0.526 / 2.526) ** 2) * math.exp(-0.008), rel=1e-9)


def _v8(tilt):
    pv8 = pytest.importorskip("PySAM.Pvwattsv8")
    m = pv8.new()
    m.SolarResource.solar_resource_file = str(__import__("pathlib").Path(pvlib.__file__).parent / "data" / "723170TYA.CSV")
    m.SolarResource.use_wf_albedo = 0
    m.SolarResource.albedo = (0.2,) * 12
    d = m.SystemDesign
    d.system_capacity, d.dc_ac_ratio, d.inv_eff, d.losses = 1.0, 1.0, 99.5, 0.0
    d.array_type, d.module_type, d.gcr, d.tilt, d.azimuth = 0, 0, 0.01, tilt, 180.0
    m.Lifetime.system_use_lifetime_output = 0
    m.execute()
    return {k: np.asarray(getattr(m.Outputs, k), dtype=float) for k in ("poa", "tpoa", "dn", "df", "aoi")}


def test_sam_desoto_cover_is_pvwatts_v8_s():
    # v8's transmitted light in hours without beam, on a horizontal panel: all of it sky diffuse
    v8 = _v8(0.0)
    dark = (v8["dn"] == 0) & (v8["poa"] > 5)
    assert dark.sum() > 100
    sky = optics.diffuse_iam("sam_desoto", 0.0, 1.526, 1.3)[0]
    np.testing.assert_allclose(v8["tpoa"][dark] / v8["poa"][dark], sky, rtol=1e-9)
    assert sky == pytest.approx(0.96402, abs=1e-5)
    # the coated cover's reference counts the layer's reflection, not its index matching: the
    # beam's modifier is capped at 1 up to 59 deg; bare glass is pvlib's physical IAM re 1 deg
    np.testing.assert_array_equal(optics.sam_desoto_iam(np.array([0.0, 30.0, 59.0]), 1.526, 1.3), 1.0)
    assert optics.sam_desoto_iam(70.0, 1.526, 1.3) < 0.96
    for aoi in (20.0, 60.0, 85.0):
        assert float(optics.sam_desoto_iam(aoi)) == pytest.approx(
            float(pvlib.iam.physical(aoi) / pvlib.iam.physical(1.0)), rel=1e-9)
    assert optics.circumsolar_as_diffuse("sam_desoto") and not optics.circumsolar_as_diffuse("physical")


@pytest.mark.parametrize("zenith", [0.0, 45.0, 70.0, 85.0, 89.0])
def test_absolute_air_mass_is_kasten_young_at_the_site_s_pressure(zenith):
    want = pvlib.atmosphere.get_relative_airmass(zenith, "kastenyoung1989") * math.exp(-0.0001184 * 500.0)
    assert float(panel.absolute_air_mass(zenith, 500.0)) == pytest.approx(want, rel=1e-12)
    assert np.isnan(panel.absolute_air_mass(95.0))


def test_air_mass_modifier_by_hand_and_against_pvlib_sapm():
    # at AM 1.5 (z = 48.19 deg at sea level gives ~1.5): sum a_i 1.5^i by hand
    a = panel.DESOTO_AIR_MASS_COEFFICIENTS
    assert sum(c * 1.5 ** i for i, c in enumerate(a)) == pytest.approx(1.001311875, abs=1e-12)
    z = np.array([0.0, 30.0, 60.0, 75.0, 86.0, 88.0])
    am = panel.absolute_air_mass(np.minimum(z, 86.0), 100.0)
    module = {f"A{i}": c for i, c in enumerate(a)}
    want = np.asarray(pvlib.spectrum.spectral_factor_sapm(am, module), dtype=float)
    np.testing.assert_allclose(panel.air_mass_modifier(z, 100.0), want, rtol=1e-12)
    assert panel.air_mass_modifier(88.0) == panel.air_mass_modifier(86.0)  # held at 86 deg


def test_noct_sam_by_hand_and_against_pvlib():
    # at the NOCT conditions (800 W/m2, 20 degC, wind 1/0.51 m/s at the array's height) an open
    # circuit (eta 0) reaches the NOCT
    assert float(panel.noct_sam_c(800.0, 20.0, 1 / 0.51, 45.0, 0.0)) == pytest.approx(45.0, abs=1e-12)
    e = np.array([50.0, 300.0, 800.0, 1000.0])
    eff = np.array([40.0, 280.0, 770.0, 960.0])
    t_air, wind = np.array([-5.0, 10.0, 25.0, 35.0]), np.array([0.0, 2.0, 5.0, 10.0])
    want = pvlib.temperature.noct_sam(e, t_air, wind, 45.0, 0.1913, effective_irradiance=eff)
    np.testing.assert_allclose(panel.noct_sam_c(e, t_air, wind, 45.0, 0.1913, eff), want, rtol=1e-12)
    # no light through the cover: the air's temperature
    assert float(panel.noct_sam_c(100.0, 12.0, 1.0, 45.0, 0.19, 0.0)) == 12.0


def test_pvwatts_v8_module_s_single_diode_parameters():
    _, stc = panel.cec_params("PVWatts_v8_standard_CS1H_320MS")
    # v8 scales the module's power by its datasheet Vmp Imp (35.8 V x 9.01 A): the parameters
    # give that at STC
    assert stc == pytest.approx(35.8 * 9.01, rel=1e-5)
    assert Scenario.model_validate({"panel": {"model": "cec", "cec_module": "PVWatts_v8_standard_CS1H_320MS"}})


def _field(**panel_keys):
    sc = Scenario.model_validate({
        "simulation": {"start": "2025-06-10", "duration_days": 1, "step_s": 600, "position_step_m": 5.0},
        "weather": {"model": "clearsky", "air_temperature_c": 18.0, "wind_speed_m_s": 2.0},
        "canopy": {"source": "none"},
        "panel": {"model": "pvwatts", "low_light": "none", "iam_model": "none", "gamma_per_c": -0.004,
                  **panel_keys}})
    pf = PowerField(sc, np.random.default_rng(0))
    return pf, pf.day(0)


def test_field_converts_the_light_times_the_air_mass_modifier():
    pf, flat = _field(gamma_per_c=0.0)
    _, spec = _field(gamma_per_c=0.0, spectral_modifier="airmass")
    lit = flat.pv_mpp_w[:, 0] > 0.01
    sun = pf.sky.day(pd_centres(pf), pf.step_s)
    m = panel.air_mass_modifier(sun.zenith_deg, pf.sc.site.altitude_m)
    np.testing.assert_allclose(spec.pv_mpp_w[lit] / flat.pv_mpp_w[lit], m[lit, None] * np.ones((1, flat.pv_mpp_w.shape[1])),
                               rtol=1e-9)


def pd_centres(pf):
    import pandas as pd

    k = np.arange(pf.steps_per_day)
    return pd.DatetimeIndex(pf.start + pd.to_timedelta((k + 0.5) * pf.step_s, unit="s"))


def test_field_takes_the_noct_cell_temperature():
    pf, linear = _field(gamma_per_c=0.0)
    _, hot = _field(temperature_model="noct_sam", noct_c=45.0, noct_module_efficiency=0.19)
    lit = linear.pv_mpp_w[:, 0] > 0.01
    e = linear.pv_mpp_w[lit, 0] / pf.sc.panel.peak_power_w * 1000.0  # the light [W/m2]
    t_cell = panel.noct_sam_c(e, 18.0, 2.0, 45.0, 0.19)
    want = linear.pv_mpp_w[lit, 0] * (1 - 0.004 * (t_cell - 25.0))
    np.testing.assert_allclose(hot.pv_mpp_w[lit, 0], want, rtol=1e-9)


def test_field_s_noct_temperature_takes_the_incident_light_and_the_light_through_the_cover():
    pf, incident = _field(gamma_per_c=0.0)
    _, covered = _field(gamma_per_c=0.0, iam_model="physical")
    _, hot = _field(iam_model="physical", temperature_model="noct_sam", noct_c=45.0, noct_module_efficiency=0.19)
    lit = incident.pv_mpp_w[:, 0] > 0.01
    to_w_m2 = 1000.0 / pf.sc.panel.peak_power_w
    e_inc, e_cov = incident.pv_mpp_w[lit, 0] * to_w_m2, covered.pv_mpp_w[lit, 0] * to_w_m2
    assert (e_cov < e_inc).all()
    t_cell = panel.noct_sam_c(e_inc, 18.0, 2.0, 45.0, 0.19, e_cov)
    np.testing.assert_allclose(hot.pv_mpp_w[lit, 0], covered.pv_mpp_w[lit, 0] * (1 - 0.004 * (t_cell - 25.0)),
                               rtol=1e-9)
