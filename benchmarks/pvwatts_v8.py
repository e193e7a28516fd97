"""The unshaded panel's annual DC energy against NREL's PVWatts v8 (PySAM), on pvlib's bundled weather files.

Both read the same hourly weather file (pvlib's TMY3 ``723170TYA.CSV``, Greensboro NC, and
``703165TY.csv``, Sand Point AK, and its TMY2 ``12839.tm2``, Miami FL), with the same albedo
(0.2), zero losses, a fixed open-rack panel facing south (horizontal and tilted 30 deg; ground
coverage ratio 0.01, so that v8's row-to-row self-shading is nil), v8's "standard" module.

Ours: the project's power field (:class:`raccoonsim.environment.field.PowerField`, open sky,
one-hour steps, Perez) with the panel set as v8's standard module is (``V8_PANEL``; SAM
Simulation Core, ``ssc/cmod_pvwattsv8.cpp`` and ``shared/lib_cec6par.cpp``):

- the CEC single-diode model at the cell temperature with the parameters of the Canadian Solar
  CS1H-320MS that v8 hard-codes (``cec_module: PVWatts_v8_standard_CS1H_320MS``);
- De Soto's air-mass modifier (``spectral_modifier: airmass``);
- SAM's NOCT cell temperature, NOCT 45 degC (open rack), efficiency Vmp Imp / (1000 W/m2 area)
  = 0.1913 (``temperature_model: noct_sam``);
- SAM's De Soto cover with v8's anti-reflective glass (n 1.526 under a layer of n 1.3;
  ``iam_model: sam_desoto``): diffuse light at Brandemuehl & Beckman's equivalent angles.

What still differs is the plane of array (v8's own sun position and Perez against pvlib's, and
how each reads the hourly file around sunrise and sunset, and which two of its three components
each keeps): printed per case as ``poa ours/v8``, with ``chain`` the rest (ours over v8 once our
plane-of-array irradiation is scaled to v8's), then split by :func:`poa_split`.
``before`` is ours with the panel as it was configured before these options (PVWatts' gamma
-0.0037 /degC times the CS1H-325MS's 25 degC low-light efficiency, pvlib's physical IAM with the
same coating, Marion's diffuse integral, Faiman's cell temperature); ``linear`` the panel
without cover and low-light models.

    python benchmarks/pvwatts_v8.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pvlib

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from raccoonsim.environment.field import PowerField  # noqa: E402
from raccoonsim.schema.scenario import Scenario  # noqa: E402

DATA = Path(pvlib.__file__).parent / "data"
FILES = {"Greensboro NC": "723170TYA.CSV", "Sand Point AK": "703165TY.csv", "Miami FL": "12839.tm2"}
TILTS = (0.0, 30.0)
ALBEDO = 0.2
#: PVWatts v8's standard module's CS1H-320MS: Vmp [V], Imp [A], area [m2] (ssc/cmod_pvwattsv8.cpp)
V8_VMP_V, V8_IMP_A, V8_AREA_M2 = 35.8, 9.01, 1.6864
V8_PANEL = {"peak_power_w": 1000.0, "model": "cec", "cec_module": "PVWatts_v8_standard_CS1H_320MS",
            "spectral_modifier": "airmass", "temperature_model": "noct_sam", "noct_c": 45.0,
            "noct_module_efficiency": V8_VMP_V * V8_IMP_A / (1000.0 * V8_AREA_M2),
            "iam_model": "sam_desoto", "iam_refractive_index": 1.526, "iam_ar_refractive_index": 1.3}
#: the panel as this benchmark configured it before the options above
BEFORE_PANEL = {"peak_power_w": 1000.0, "gamma_per_c": -0.0037, "iam_model": "physical",
                "iam_ar_refractive_index": 1.3, "low_light": "single_diode",
                "cec_module": "Canadian_Solar_Inc__CS1H_325MS"}


def pvwatts_v8(path: Path, tilt_deg: float) -> dict[str, np.ndarray]:
    """PVWatts v8 (PySAM) hourly outputs for a 1 kW fixed open-rack array without losses."""
    import PySAM.Pvwattsv8 as pv8

    m = pv8.new()
    m.SolarResource.solar_resource_file = str(path)
    m.SolarResource.use_wf_albedo = 0
    m.SolarResource.albedo = (ALBEDO,) * 12
    d = m.SystemDesign
    d.system_capacity, d.dc_ac_ratio, d.inv_eff, d.losses = 1.0, 1.0, 99.5, 0.0
    d.array_type, d.module_type, d.gcr = 0, 0, 0.01
    d.tilt, d.azimuth = tilt_deg, 180.0
    m.Lifetime.system_use_lifetime_output = 0
    m.Lifetime.analysis_period = 1
    m.execute()
    o = m.Outputs
    return {k: np.asarray(getattr(o, k), dtype=float) for k in ("dc", "poa", "tpoa", "tcell", "tamb", "wspd")}


def site_of(path: Path) -> dict:
    """The weather file's site (TMY3 or TMY2 header, via pvlib)."""
    read = pvlib.iotools.read_tmy2 if path.suffix.lower() == ".tm2" else pvlib.iotools.read_tmy3
    meta = read(path)[1]
    return {"latitude_deg": meta["latitude"], "longitude_deg": meta["longitude"], "altitude_m": meta["altitude"],
            "timezone": f"Etc/GMT{-int(meta['TZ']):+d}"}


def scenario(path: Path, tilt_deg: float, panel: dict) -> Scenario:
    """Our open-sky scenario on the weather file (the file's site, a typical year, hourly steps)."""
    return Scenario.model_validate({
        "site": site_of(path),
        "simulation": {"start": "2025-01-01", "duration_days": 365, "step_s": 3600, "position_step_m": 10.0},
        "weather": {"model": "file", "path": str(path), "year": "typical", "transposition": "perez",
                    "albedo": ALBEDO},
        "canopy": {"source": "none"},
        "panel": {"model": "pvwatts", "tilt_deg": tilt_deg, "azimuth_deg": 180.0, **panel},
    })


def ours_dc_kwh(path: Path, tilt_deg: float, panel: dict | None = None, **changes) -> float:
    """Our panel's annual DC energy [kWh] on the file, 1 kW, open sky (``V8_PANEL`` with ``changes``)."""
    pf = PowerField(scenario(path, tilt_deg, {**(V8_PANEL if panel is None else panel), **changes}),
                    np.random.default_rng(0))
    total = 0.0
    for day in range(pf.n_days()):
        total += float(pf.day(day).pv_mpp_w[:, 0].sum()) * pf.step_s / 3600.0
    return total / 1000.0


#: our open-sky plane of array through a linear panel of 1 kW with no cover and no temperature loss
BARE_PANEL = {"peak_power_w": 1000.0, "model": "pvwatts", "gamma_per_c": 0.0, "iam_model": "none", "low_light": "none"}


def comparison(path: Path, tilt_deg: float, before: bool = True) -> dict[str, float]:
    """v8's and our annual DC energy [kWh] on ``path`` at ``tilt_deg``, and the residual's parts.

    Returns ``v8``, ``ours`` (as v8's standard module), ``poa`` (our open-sky plane-of-array
    irradiation over v8's) and ``chain`` (ours over v8 with our plane of array scaled to v8's:
    the cover, spectrum, cell temperature and module together); with ``before`` also
    ``before`` (the panel as configured before, :data:`BEFORE_PANEL`) and ``linear`` (no cover,
    linear to zero irradiance).
    """
    v8 = pvwatts_v8(path, tilt_deg)
    ref = v8["dc"].sum() / 1000.0
    ours = ours_dc_kwh(path, tilt_deg)
    poa = ours_dc_kwh(path, tilt_deg, BARE_PANEL) / (v8["poa"].sum() / 1000.0)
    out = {"v8": ref, "ours": ours, "poa": poa, "chain": ours / poa / ref}
    if before:
        out["before"] = ours_dc_kwh(path, tilt_deg, BEFORE_PANEL)
        out["linear"] = ours_dc_kwh(path, tilt_deg, BEFORE_PANEL, iam_model="none", low_light="none")
    return out


def poa_split(path: Path, tilt_deg: float) -> dict[str, float]:
    """Where our open-sky plane of array differs from v8's, as fractions of v8's annual irradiation.

    ``edge``: the hours in which the sun rises or sets (its apparent elevation changes sign
    between the hour's start and end), ``full``: the hours with the sun up from start to end;
    ``closure``: the file's daytime GHI over DNI cos z + DHI, z at the hour's centre (ours keeps
    GHI and DNI, v8 DNI and DHI).
    """
    v8 = pvwatts_v8(path, tilt_deg)["poa"]
    sc = scenario(path, tilt_deg, BARE_PANEL)
    pf = PowerField(sc, np.random.default_rng(0))
    ours = np.concatenate([pf.day(d).pv_mpp_w[:, 0] for d in range(pf.n_days())])
    import pandas as pd

    starts = pd.date_range(sc.simulation.start, periods=ours.size + 1, freq="h", tz=sc.site.timezone)
    elevation = pvlib.solarposition.get_solarposition(starts, sc.site.latitude_deg, sc.site.longitude_deg,
                                                      sc.site.altitude_m)["apparent_elevation"].to_numpy()
    up0, up1 = elevation[:-1] > 0, elevation[1:] > 0
    diff = ours - v8
    if path.suffix.lower() == ".tm2":
        data, meta = pvlib.iotools.read_tmy2(path)
        ghi, dni, dhi = (data[k].to_numpy(dtype=float) for k in ("GHI", "DNI", "DHI"))
        centres = data.index + pd.Timedelta(minutes=30)  # pvlib labels TMY2 hours by their start
    else:
        data, meta = pvlib.iotools.read_tmy3(path, map_variables=True)
        ghi, dni, dhi = (data[k].to_numpy(dtype=float) for k in ("ghi", "dni", "dhi"))
        centres = data.index - pd.Timedelta(minutes=30)  # and TMY3 hours by their end
    zenith = pvlib.solarposition.get_solarposition(centres, meta["latitude"], meta["longitude"])["apparent_zenith"]
    cosz = np.maximum(np.cos(np.radians(zenith.to_numpy())), 0.0)
    day = ghi > 0
    return {"edge": float(diff[up0 != up1].sum() / v8.sum()), "full": float(diff[up0 & up1].sum() / v8.sum()),
            "closure": float(ghi[day].sum() / (dni * cosz + dhi)[day].sum())}


def main() -> int:
    print(f"{'weather file':14s} {'tilt':>5s} {'v8 [kWh]':>9s} {'ours':>8s} {'diff':>7s} {'before':>8s} {'linear':>8s} "
          f"{'poa ours/v8':>12s} {'chain':>7s}")
    for name, f in FILES.items():
        for tilt in TILTS:
            c = comparison(DATA / f, tilt)
            print(f"{name:14s} {tilt:5.0f} {c['v8']:9.1f} {c['ours']:8.1f} {100 * (c['ours'] / c['v8'] - 1):+6.2f}% "
                  f"{100 * (c['before'] / c['v8'] - 1):+7.2f}% {100 * (c['linear'] / c['v8'] - 1):+7.2f}% "
                  f"{c['poa']:12.4f} {100 * (c['chain'] - 1):+6.2f}%")
    print("\nThe plane of array's difference (ours - v8, % of v8's year) in the hours of sunrise and sunset and in the")
    print("hours the sun is up throughout; the file's daytime GHI over DNI cos z + DHI")
    for name, f in FILES.items():
        for tilt in TILTS:
            p = poa_split(DATA / f, tilt)
            print(f"{name:14s} {tilt:5.0f}  sunrise/sunset {100 * p['edge']:+6.2f}%  sun up {100 * p['full']:+6.2f}%  "
                  f"GHI closure {p['closure']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
