"""The scenario schema: the single source of truth for every parameter.

One pydantic model per YAML section, ``extra="forbid"`` everywhere, units in the key names
(see DESIGN.md). Each field carries its unit and the source of its default in
``json_schema_extra``; ``docs/scenario.md`` is generated from these models
(``python -m raccoonsim.schema.docs > docs/scenario.md``) and a test keeps the two in step.

Loading (YAML, ``--set`` overrides, one-line errors) is in :mod:`raccoonsim.loading`.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union, get_args, get_origin
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import pandas as pd
import numpy as np
from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator, model_validator
from pydantic_core import PydanticCustomError

from .catalogs import cec_module_names
from .geometry import catenary_length_m


PAPER = "paper"


def _f(default: Any, unit: str, source: str, description: str, **kw: Any) -> Any:
    """A field with its unit and the source of its default recorded for the docs."""
    return Field(default, description=description,
                 json_schema_extra={"unit": unit, "source": source}, **kw)


def _iana_zone(v: str) -> str:
    try:
        ZoneInfo(v)
    except (ZoneInfoNotFoundError, ValueError, OSError):  # OSError: "America" is a folder of zones
        raise ValueError(f"unknown IANA time zone {v!r}") from None
    return v


def _holds_bool(v: Any, depth: int = 0) -> bool:
    if isinstance(v, (bool, np.bool_)):
        return True
    if isinstance(v, (list, tuple)) and depth < 4:
        return any(_holds_bool(x, depth + 1) for x in v)
    return False


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans(cls, v: Any) -> Any:
        """No key takes a boolean: pydantic would read `true` as 1 (`pga_gain: yes` as gain 1)."""
        if _holds_bool(v):
            raise ValueError("a boolean is not a valid value (YAML reads true/false, yes/no and on/off "
                             "as booleans)")
        return v


class Site(_Section):
    """Where the robot is: the sun's geometry follows from it."""

    latitude_deg: float = _f(33.574, "deg", "the issue: Crystal Cove, CA (near the paper's UC Irvine group)",
                             "Latitude, north positive.", ge=-90, le=90)
    longitude_deg: float = _f(-117.840, "deg", "the issue: Crystal Cove, CA",
                              "Longitude, east positive.", ge=-180, le=180)
    altitude_m: float = _f(50.0, "m", "assumption: coastal terrace",
                           "Altitude above sea level (clear-sky air mass and pressure).", ge=-500, le=9000)
    timezone: str = _f("America/Los_Angeles", "-", "the site's IANA zone",
                       "IANA time zone of the site; `simulation.start` is local time in it.")

    @field_validator("timezone")
    @classmethod
    def _known_zone(cls, v: str) -> str:
        return _iana_zone(v)


class Simulation(_Section):
    """When, for how long, and on which grid the environment is computed."""

    start: str = _f("2025-06-01", "local date/time", "the issue: 1 June",
                    "Start of the run, local time at the site (ISO date or date-time).")
    duration_days: float = _f(28.0, "d", "the issue: a 28-day deployment",
                              "Simulated duration.", gt=0, le=3660)
    step_s: float = _f(60.0, "s", "assumption: a minute resolves moving canopy shade",
                       "Environment grid step: sun, irradiance and the power field are "
                       "computed on this grid, and the time series has one row per step. "
                       "Must divide a day.", ge=1, le=3600)
    position_step_m: float = _f(0.25, "m", "assumption: below a crown's penumbra width",
                                "Spacing of the wire positions on which the power field is computed.",
                                gt=0.01, le=10)

    @field_validator("start")
    @classmethod
    def _parses(cls, v: Any) -> str:
        v = str(v)
        try:
            ts = pd.Timestamp(v)
        except (ValueError, TypeError):
            raise ValueError(f"cannot parse {v!r} as a date or date-time") from None
        if ts is pd.NaT:
            raise ValueError(f"cannot parse {v!r} as a date or date-time")
        return v

    @field_validator("step_s")
    @classmethod
    def _divides_day(cls, v: float) -> float:
        if abs(86400.0 / v - round(86400.0 / v)) > 1e-9:
            raise ValueError("must divide a day (86400 s) into whole steps")
        return v


class Clouds(_Section):
    """Stochastic clouds (`weather.model: clouds`): a seeded Markov chain of sky states.

    Every hour the sky is `clear`, `broken` or `overcast` (rows and columns of the transition
    matrix in that order). Within a broken hour the sun is alternately visible and obscured
    (a two-state process at the grid step, as in Morf's STSIM). The defaults were calibrated on
    the Greensboro NC TMY3 file that ships with pvlib (`raccoonsim.weather.calibrate_clouds`).
    """

    transition_per_hour: list[list[float]] = _f(
        [[0.839, 0.154, 0.007], [0.258, 0.588, 0.154], [0.038, 0.300, 0.662]], "-",
        "calibrated: Greensboro NC TMY3 (pvlib data), daylight hours classified by clear-sky index",
        "Hourly transition probabilities between clear, broken and overcast (3 x 3, rows sum to 1).")
    clear_index: float = _f(0.94, "-", "calibrated: mean clear-sky index of the clear hours",
                            "Clear-sky index of a clear hour (beam and diffuse scale with it).", ge=0, le=1.5)
    overcast_index: float = _f(0.30, "-", "calibrated: mean clear-sky index of the overcast hours",
                               "Clear-sky index of an overcast hour (all diffuse).", ge=0, le=1.5)
    broken_visible_index: float = _f(1.05, "-", "assumption: cloud enhancement next to bright cumulus",
                                     "Clear-sky index while the sun is visible in a broken hour "
                                     "(clear-sky beam plus extra diffuse).", ge=0, le=1.5)
    broken_obscured_index: float = _f(0.35, "-", "assumption: thick cumulus (Morf 2011: 0.2-0.45)",
                                      "Clear-sky index while a cloud covers the sun in a broken hour (all diffuse).",
                                      ge=0, le=1.5)
    broken_sun_fraction: float = _f(0.36, "-", "calibrated: mean clear-sky index of the broken hours",
                                    "Fraction of a broken hour the sun is visible.", ge=0, le=1)
    broken_cycle_s: float = _f(900.0, "s", "assumption: cumulus of ~1 km at 5 m/s wind aloft",
                               "Mean duration of one visible-plus-obscured cycle in a broken hour (at least a "
                               "minute: the switching is sampled on the grid).", ge=60, le=86400)
    noise_sd: float = _f(0.02, "-", "assumption: minute-scale fluctuation within a state",
                         "Standard deviation of white noise added to the clear-sky index.", ge=0, le=0.5)

    @field_validator("transition_per_hour")
    @classmethod
    def _stochastic(cls, v: list[list[float]]) -> list[list[float]]:
        if len(v) != 3 or any(len(row) != 3 for row in v):
            raise ValueError("must be a 3 x 3 matrix (clear, broken, overcast)")
        for row in v:
            if any(not (0.0 <= p <= 1.0) for p in row) or abs(sum(row) - 1.0) > 1e-6:
                raise ValueError("each row must hold probabilities that sum to 1")
        return v


class Weather(_Section):
    """The sky over the site and the air around the panel."""

    model: Literal["clearsky", "clouds", "file"] = _f(
        "clearsky", "-", "-",
        "Sky model. `clearsky`: pvlib's Ineichen clear sky. `clouds`: clear sky times a seeded "
        "stochastic clear-sky index (`weather.clouds`). `file`: a TMY3, TMY2, EPW or CSV weather file.")
    path: str | None = _f(None, "path", "-",
                          "Weather file for `model: file`, relative to the scenario file (`pvlib:NAME` "
                          "is a file in pvlib's data folder, e.g. its sample TMY3 `pvlib:723170TYA.CSV`). CSV columns: "
                          "`time`, `ghi`, optional `dni`, `dhi`, `temp_air`, `wind_speed` (see docs/model.md).")
    format: Literal["auto", "tmy3", "tmy2", "epw", "csv"] = _f(
        "auto", "-", "-", "Weather file format; `auto` goes by the extension and the first line.")
    interval_label: Literal["ending", "beginning"] = _f(
        "ending", "-", "TMY3/TMY2/EPW specifications: hour-ending",
        "For CSV files: whether a row's time stamps the end or the beginning of the interval it averages. "
        "TMY3, TMY2 and EPW are hour-ending by their specifications.")
    csv_timezone: str = _f("UTC", "-", "-",
                           "Time zone of a CSV's time stamps that carry no UTC offset (IANA name, "
                           "e.g. `Etc/GMT+8` for Pacific standard time).")
    year: Literal["auto", "typical", "actual"] = _f(
        "auto", "-", "-",
        "`typical`: the file is a typical year, mapped onto the simulated dates by month, day and hour. "
        "`actual`: the file's own dates must cover the run. `auto`: typical for TMY3/TMY2/EPW, actual for CSV.")
    decomposition: Literal["erbs", "dirint"] = _f(
        "erbs", "-", "Erbs et al. (1982), Solar Energy 28(4)",
        "pvlib model that splits GHI into DNI and DHI when the file has GHI only.")
    transposition: Literal["isotropic", "perez"] = _f(
        "isotropic", "-", "Liu & Jordan (1963); Perez et al. (1990), Solar Energy 44(5)",
        "Sky-diffuse model. `perez`: the circumsolar part is shaded like the beam, the rest by the sky view.")
    linke_turbidity: float = _f(3.0, "-", "assumption: typical coastal summer value (Remund et al. 2003 maps: 2.5-3.5)",
                                "Linke turbidity for the Ineichen clear-sky model.", ge=1, le=10)
    air_temperature_c: float = _f(20.0, "degC", "assumption: Crystal Cove June mean",
                                  "Air temperature for the cell-temperature model (a weather file's own wins).",
                                  ge=-60, le=60)
    wind_speed_m_s: float = _f(1.0, "m/s", "assumption: sheltered under canopy",
                               "Wind speed for the cell-temperature model (a weather file's own wins).", ge=0, le=60)
    albedo: float = _f(0.15, "-", "assumption: forest floor and litter",
                       "Ground reflectance for the ground-reflected component on tilted panels.", ge=0, le=1)
    clouds: Clouds = Field(default_factory=Clouds)

    @field_validator("csv_timezone")
    @classmethod
    def _known_zone(cls, v: str) -> str:
        return _iana_zone(v)


class Wire(_Section):
    """The wire between two trees, from anchor A to anchor B: straight, or a catenary if it sags.

    `length_m` is the wire's length along the curve, and positions on it (`position_m`) are
    distances along the wire from A. The horizontal span follows from the length, the anchor
    heights and the sag; or give both anchors' map coordinates (`anchor_a_xy_m`,
    `anchor_b_xy_m`, in the canopy raster's coordinates): then the span and the azimuth are
    theirs and the length follows from them, the heights and the sag.
    """

    length_m: float = _f(30.0, "m", "the issue: a 30 m wire",
                         "Length of the wire along its curve, from anchor A (position 0) to anchor B (position = length).", gt=0, le=1000)
    azimuth_deg: float = _f(90.0, "deg", "assumption: east-west, the sun's shade moves along the wire",
                            "Compass direction from anchor A to anchor B (0 north, 90 east).", ge=0, lt=360)
    height_a_m: float = _f(8.0, "m", "assumption: below the crowns, reachable by a ladder",
                           "Height of anchor A above the ground.", gt=0, le=100)
    height_b_m: float = _f(8.0, "m", "assumption",
                           "Height of anchor B above the ground. Different heights make a sloped wire.",
                           gt=0, le=100)
    sag_m: float = _f(0.0, "m", "assumption: a taut wire",
                      "Mid-span sag: how far the wire hangs below the straight line between the anchors, "
                      "measured vertically at the middle of the span. The wire is then a catenary; "
                      "`length_m` is its length along the curve.", ge=0, le=100)
    anchor_a_xy_m: tuple[float, float] | None = _f(
        None, "m", "-", "Map coordinates (x east, y north) of anchor A, in the canopy raster's coordinates.")
    anchor_b_xy_m: tuple[float, float] | None = _f(
        None, "m", "-", "Map coordinates (x east, y north) of anchor B, in the canopy raster's coordinates.")

    @model_validator(mode="before")
    @classmethod
    def _from_anchors(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        a, b = data.get("anchor_a_xy_m"), data.get("anchor_b_xy_m")
        if a is None and b is None:
            return data
        xy_a, xy_b = _finite_pair(a), _finite_pair(b)
        if (a is not None and xy_a is None) or (b is not None and xy_b is None):
            return data  # field validation reports the bad value, at its own key
        if xy_a is None or xy_b is None:
            missing = "anchor_a_xy_m" if a is None else "anchor_b_xy_m"
            raise PydanticCustomError("anchors", "give both anchors or neither (missing {m})", {"m": missing})
        (ax, ay), (bx, by) = xy_a, xy_b
        try:
            ha = float(data.get("height_a_m", cls.model_fields["height_a_m"].default))
            hb = float(data.get("height_b_m", cls.model_fields["height_b_m"].default))
            sag = float(data.get("sag_m", 0.0) or 0.0)
        except (TypeError, ValueError):
            return data  # field validation reports the bad value
        if not all(np.isfinite((ha, hb, sag))) or any(isinstance(data.get(k), bool) for k in
                                                        ("height_a_m", "height_b_m", "sag_m")):
            return data  # field validation reports the bad value
        horiz = float(np.hypot(bx - ax, by - ay))
        if horiz < 0.1:
            raise PydanticCustomError("anchors", "the anchors are less than 0.1 m apart", {})
        try:
            length = float(catenary_length_m(horiz, hb - ha, sag)) if sag > 0 else float(np.hypot(horiz, hb - ha))
        except ValueError as exc:
            raise PydanticCustomError("anchors", "{m}", {"m": str(exc)}) from None
        longest = _upper_bound(cls, "length_m")
        if not np.isfinite(length) or length > longest:
            raise PydanticCustomError("anchors", "the anchors make a wire {d} m long; wire.length_m is at most {m}",
                                      {"d": f"{length:.4g}", "m": f"{longest:g}"})
        azimuth = float(np.degrees(np.arctan2(bx - ax, by - ay)) % 360.0)
        out = dict(data)
        for key, value, tol in (("length_m", length, 0.01), ("azimuth_deg", azimuth, 0.1)):
            given = data.get(key)
            if given is not None:
                try:
                    diff = abs(float(given) - value)
                except (TypeError, ValueError):
                    continue  # field validation reports the bad value
                if isinstance(given, bool) or not np.isfinite(diff):
                    continue  # a boolean or NaN must not be replaced by the anchors' value: it is reported
                if key == "azimuth_deg":
                    diff = min(diff, 360.0 - diff)
                if diff > tol:
                    raise PydanticCustomError("anchors", "{k} = {g} disagrees with the anchors ({v}); "
                                              "give one or the other", {"k": key, "g": given, "v": f"{value:.2f}"})
            out[key] = value
        return out


def _finite_pair(v: Any) -> tuple[float, float] | None:
    """``v`` as two finite coordinates, or None if it is not that."""
    if not isinstance(v, (list, tuple)) or len(v) != 2 or _holds_bool(v):
        return None
    try:
        x, y = float(v[0]), float(v[1])
    except (TypeError, ValueError):
        return None
    return (x, y) if np.isfinite(x) and np.isfinite(y) else None


def _upper_bound(model: type[BaseModel], name: str) -> float:
    for m in model.model_fields[name].metadata:
        for attr in ("le", "lt"):
            if getattr(m, attr, None) is not None:
                return float(getattr(m, attr))
    return float("inf")


class Canopy(_Section):
    """The trees that shade the wire.

    `synthetic` draws a stand of ellipsoidal crowns from the seed; `file` reads a canopy
    height model (GeoTIFF, or `.npy` with a YAML of its grid) in which the wire's anchors are
    placed by `wire.anchor_a_xy_m` and `wire.anchor_b_xy_m`.
    """

    source: Literal["none", "synthetic", "file"] = _f(
        "synthetic", "-", "-",
        "`none`: open sky. `synthetic`: a canopy raster generated from the seed. "
        "`file`: a canopy height model from `canopy.path`.")
    path: str | None = _f(None, "path", "-",
                          "Canopy height model for `source: file`, relative to the scenario file: a GeoTIFF "
                          "(`.tif`) in metres, or a `.npy` array with a `.yaml` beside it giving `cell_size_m` "
                          "and `origin_xy_m` (the north-west corner); rows run north to south.")
    min_height_m: float = _f(2.0, "m", "assumption: lower returns are shrubs and ground",
                             "Cells of a canopy height model below this height hold no foliage.", ge=0, le=100)
    n_trees: int = _f(30, "-", "assumption: a closed stand (sky view 0.22-0.49 along a 30 m wire)",
                      "Number of trees in the synthetic stand.", ge=0, le=2000)
    tree_height_min_m: float = _f(14.0, "m", "assumption: coast live oak / sycamore stand",
                                  "Smallest tree height.", gt=0, le=120)
    tree_height_max_m: float = _f(22.0, "m", "assumption", "Largest tree height.", gt=0, le=120)
    crown_radius_min_m: float = _f(2.5, "m", "assumption", "Smallest crown radius.", gt=0, le=50)
    crown_radius_max_m: float = _f(5.0, "m", "assumption", "Largest crown radius.", gt=0, le=50)
    crown_depth_fraction: float = _f(0.45, "-", "assumption: crowns start above the wire",
                                     "Vertical crown depth as a fraction of tree height (synthetic: the crown is "
                                     "an ellipsoid whose top is the tree top; file: foliage fills each cell from "
                                     "(1 - fraction) x height to its height).", gt=0, le=1)
    trunk_diameter_m: float = _f(0.5, "m", "assumption: mature coast live oak, 0.3-1 m",
                                 "Diameter of the synthetic trees' opaque trunks, from the ground to the crown's "
                                 "middle (at least one raster cell). 0: no trunks.", ge=0, le=10)
    lateral_extent_m: float = _f(12.0, "m", "assumption",
                                 "Trees stand within this distance either side of the wire's line.", ge=0, le=500)
    margin_m: float = _f(25.0, "m", "assumption: a crown 20 m up shades 25 m away at 40 deg elevation",
                         "The raster and the stand extend this far beyond each end of the wire.", ge=0, le=500)
    cell_size_m: float = _f(0.5, "m", "assumption: LiDAR canopy height models are 0.5-1 m",
                            "Raster cell size of the synthetic stand (a file has its own).", gt=0.05, le=10)
    leaf_area_density_m2_m3: float = _f(1.0, "m2/m3", "assumption: dense broadleaf crowns, LAD 0.5-1.5 m2/m3",
                                        "One-sided leaf area per crown volume (leaf-on).", ge=0, le=10)
    leaf_area_density_spread: float = _f(0.0, "-", "-",
                                         "Synthetic stands: each tree's LAD is drawn uniformly within this "
                                         "fraction either side of `leaf_area_density_m2_m3`.", ge=0, lt=1)
    leaf_area_index: float | None = _f(None, "m2/m2", "-",
                                       "If given, sets the LAD so that the raster's leaf area per ground area "
                                       "is this (leaf-on); replaces `leaf_area_density_m2_m3`.", ge=0, le=20)
    extinction_coefficient: float = _f(0.5, "-", "Campbell & Norman (1998): spherical leaf angle distribution, G = 0.5",
                                       "Leaf projection (G) function in Beer-Lambert attenuation "
                                       "T = exp(-G * LAD * path length).", ge=0, le=5)
    leaf_habit: Literal["evergreen", "deciduous"] = _f(
        "evergreen", "-", "assumption: coast live oak is evergreen",
        "`deciduous` crowns lose their leaves between leaf fall and leaf out; `evergreen` never.")
    leaf_fall_start: str = _f("10-15", "MM-DD", "assumption: eastern US deciduous forest (USA-NPN)",
                              "Deciduous: leaves start to fall on this day.")
    leaf_fall_end: str = _f("11-30", "MM-DD", "assumption: eastern US deciduous forest (USA-NPN)",
                            "Deciduous: crowns are bare from this day.")
    leaf_out_start: str = _f("03-25", "MM-DD", "assumption: eastern US deciduous forest (USA-NPN)",
                             "Deciduous: buds break on this day.")
    leaf_out_end: str = _f("05-10", "MM-DD", "assumption: eastern US deciduous forest (USA-NPN)",
                           "Deciduous: crowns are in full leaf from this day.")
    leaf_off_fraction: float = _f(0.2, "-", "assumption: woody area index ~20 % of leaf-on plant area (Breda 2003)",
                                  "Fraction of the leaf-on optical depth left in bare crowns (branches, twigs).",
                                  ge=0, le=1)

    @field_validator("leaf_fall_start", "leaf_fall_end", "leaf_out_start", "leaf_out_end")
    @classmethod
    def _month_day(cls, v: Any) -> str:
        v = str(v)
        try:
            pd.Timestamp(f"2001-{v}")
            if len(v) != 5 or v[2] != "-":
                raise ValueError
        except (ValueError, TypeError):
            raise ValueError(f"expected a month and day as MM-DD, got {v!r}") from None
        return v


class Panel(_Section):
    """The robot's solar panel."""

    model: Literal["pvwatts", "cec"] = _f(
        "pvwatts", "-", "Dobos (2014) PVWatts; De Soto et al. (2006) / CEC single-diode",
        "`pvwatts`: PVWatts DC with a temperature coefficient. `cec`: pvlib's single-diode model with the CEC "
        "parameters of `panel.cec_module`, scaled to `peak_power_w`.")
    cec_module: str = _f("Lumeta_LEF028B", "-", "pvlib's CEC database: a 12-cell (6 V class) mono-Si module",
                         "Module name in pvlib's CEC database for `model: cec`.")
    peak_power_w: float = _f(2.0, "W", "assumption: a small 6 V panel; the default stand's deepest shade at 14:00 then gives the paper's 0.07 W",
                             "MPP power at STC (1000 W/m2, 25 degC cell).", gt=0, le=1000)
    gamma_per_c: float = _f(-0.004, "1/degC", "typical crystalline silicon datasheet value",
                            "Temperature coefficient of MPP power (PVWatts).", ge=-0.02, le=0)
    tilt_deg: float = _f(0.0, "deg", "assumption: panel flat on the robot's top",
                         "Panel tilt from horizontal.", ge=0, le=90)
    azimuth_deg: float = _f(180.0, "deg", "assumption", "Direction the tilted panel faces (180 south).", ge=0, lt=360)

    @field_validator("cec_module")
    @classmethod
    def _known_module(cls, v: str) -> str:
        if v not in cec_module_names():
            raise ValueError(f"{v!r} is not in pvlib's CEC module database")
        return v


class Mppt(_Section):
    """The MPPT charger between the panel and the battery."""

    model: Literal["ideal", "perturb_observe"] = _f(
        "perturb_observe", "-", PAPER + ": a perturb-and-observe MPPT",
        "`perturb_observe`: the tracking efficiency (per irradiance) and the settling time come from a "
        "simulation of P&O on the panel's single-diode I-V curve (`panel.cec_module`), once per scenario. "
        "`ideal`: the fixed `tracking_efficiency` and `settling_s`.")
    po_step_v: float = _f(0.05, "V", "assumption: under 1 % of a 6 V panel's MPP voltage",
                          "P&O: size of each perturbation of the panel's operating voltage (at least "
                          "1/2000 of the panel's open-circuit voltage: the P&O simulation climbs the whole curve).",
                          gt=0, le=5)
    po_period_s: float = _f(0.002, "s", "assumption: 500 Hz, within small MPPT chargers' 0.1-10 ms",
                            "P&O: time between perturbations (the converter settles within it).", gt=0, le=1)
    tracking_efficiency: float = _f(0.98, "-", "assumption: P&O steady-state tracking 97-99 % (Femia et al. 2005)",
                                    "`ideal`: fraction of the available MPP power the tracker extracts once settled.",
                                    gt=0, le=1)
    settling_s: float = _f(0.05, "s", PAPER + ": P&O MPPTs settle within 50 ms",
                           "`ideal`: time for the tracker to reach the MPP after the operating point changes.",
                           ge=0, le=60)
    charger_efficiency: float = _f(0.90, "-", "assumption: same class as the paper's ~90 % converters",
                                   "Efficiency of the MPPT charger's DC-DC stage into the battery.", gt=0, le=1)


class Sensor(_Section):
    """The INA219 power sensor on the panel: what the robot's policy reads.

    Datasheet: Texas Instruments INA219, SBOS448G (2015): 12-bit ADC, shunt-voltage LSB 10 uV,
    bus-voltage LSB 4 mV, PGA ranges of 40/80/160/320 mV, bus range 16 or 32 V.
    """

    model: Literal["ideal", "ina219"] = _f("ina219", "-", PAPER + ": INA219 power sensors",
                                           "`ina219`: quantised, offset, gain-errored, noisy readings. "
                                           "`ideal`: the true panel power.")
    shunt_ohm: float = _f(0.1, "ohm", "assumption: the common INA219 breakout's 0.1 ohm shunt",
                          "Shunt resistor.", gt=0, le=10)
    pga_gain: Literal[1, 2, 4, 8] = _f(8, "-", "INA219 datasheet: gain /8 gives the +-320 mV range",
                                       "PGA gain divider: full-scale shunt voltage 40 mV x gain.")
    bus_range_v: Literal[16, 32] = _f(16, "V", "INA219 datasheet; a 6 V panel fits 16 V",
                                      "Bus-voltage range.")
    shunt_offset_uv: float = _f(10.0, "uV", "INA219 datasheet: shunt offset +-10 uV typical, +-100 uV max",
                                "Offset of the shunt-voltage reading.", ge=-100, le=100)
    gain_error: float = _f(0.002, "-", "INA219 datasheet: gain error +-0.2 % typical, +-0.5 % max (INA219A)",
                           "Relative gain error of both readings.", ge=-0.005, le=0.005)
    shunt_noise_uv: float = _f(5.0, "uV", "assumption: a few LSB of input-referred noise at 532 us conversion",
                               "Standard deviation of the shunt reading's noise (seeded).", ge=0, le=1000)
    bus_noise_mv: float = _f(2.0, "mV", "assumption: half a bus LSB",
                             "Standard deviation of the bus reading's noise (seeded).", ge=0, le=1000)


class Converters(_Section):
    """The DC-DC converters from the battery to the motor and logic rails.

    `curve`: efficiency versus output power, interpolated in a table, plus a quiescent draw
    while the converter is on (the boost only while the motor runs, the buck-boost always).
    The default curves follow the shape of typical small boost (e.g. TI TPS61088) and
    buck-boost (TI TPS63020) datasheet curves, set so that the mean over the robot's operating
    range is about the paper's 90 %.
    """

    model: Literal["constant", "curve"] = _f("curve", "-", "-",
                                             "`curve`: load-dependent efficiency tables. `constant`: the fixed "
                                             "`boost_efficiency` and `buck_boost_efficiency`.")
    boost_efficiency: float = _f(0.90, "-", PAPER + ": ~90 % average",
                                 "`constant`: boost (battery to 12 V, H-bridge) efficiency.", gt=0, le=1)
    boost_output_v: float = _f(12.0, "V", PAPER, "Boost output voltage for the motor driver.", gt=0, le=60)
    boost_curve: list[tuple[float, float]] = _f(
        [(0.05, 0.70), (0.1, 0.80), (0.25, 0.87), (0.5, 0.90), (1.0, 0.92), (2.0, 0.93), (5.0, 0.93)],
        "[W, -]", "assumption: shape of TI TPS61088-class boost curves at 12 V out; ~90 % at the motor's 0.3-1 W",
        "`curve`: (output power, efficiency) points of the boost, interpolated linearly in power.")
    boost_quiescent_w: float = _f(0.004, "W", "assumption: ~0.5 mA at 8 V while enabled",
                                  "`curve`: boost draw while enabled (only while the motor runs).", ge=0, le=10)
    buck_boost_efficiency: float = _f(0.90, "-", PAPER + ": ~90 % average",
                                      "`constant`: buck-boost (battery to 5 V logic) efficiency.", gt=0, le=1)
    buck_boost_output_v: float = _f(5.0, "V", PAPER, "Logic rail voltage.", gt=0, le=60)
    buck_boost_curve: list[tuple[float, float]] = _f(
        [(0.01, 0.75), (0.05, 0.85), (0.1, 0.89), (0.25, 0.91), (0.5, 0.92), (1.0, 0.92), (2.0, 0.90)],
        "[W, -]", "assumption: shape of TI TPS63020-class buck-boost curves at 5 V out; ~90 % at 0.1-0.5 W",
        "`curve`: (output power, efficiency) points of the buck-boost, interpolated linearly in power.")
    buck_boost_quiescent_w: float = _f(0.0002, "W", "assumption: ~25 uA quiescent at 8 V (TPS63020 class)",
                                       "`curve`: buck-boost draw while the robot is alive.", ge=0, le=10)
    buck_boost_min_input_v: float = _f(3.0, "V", "assumption: above the TPS63020's 1.8 V, below the pack's floor",
                                       "Below this battery voltage the logic rail browns out. (The boost's input "
                                       "floor is `battery.v_min`: below it the motor cannot run.)", gt=0, le=60)

    @field_validator("boost_curve", "buck_boost_curve")
    @classmethod
    def _curve(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        if len(v) < 2:
            raise ValueError("give at least two (power_w, efficiency) points")
        p = [x[0] for x in v]
        if any(b <= a for a, b in zip(p, p[1:])) or p[0] <= 0:
            raise ValueError("powers must be positive and increasing")
        if any(not (0 < x[1] <= 1) for x in v):
            raise ValueError("efficiencies must lie in (0, 1]")
        return v


class Battery(_Section):
    """The 2-cell battery pack: a Thevenin equivalent circuit (R0 plus one or two RC pairs)."""

    capacity_ah: float = _f(2.0, "Ah", "assumption: a 2S pack of 18650-class cells",
                            "Usable charge between SOC 0 (4.0 V) and SOC 1 (8.2 V), when new.", gt=0, le=1000)
    initial_soc: float = _f(0.8, "-", "assumption: charged before the climb", "State of charge at the start.",
                            ge=0, le=1)
    v_max: float = _f(8.2, "V", PAPER + ": 8.2 V", "Charge voltage limit (CV level), 4.1 V per cell.", gt=0, le=100)
    v_min: float = _f(4.0, "V", PAPER + ": the electronics run down to 4 V",
                      "The boost's input floor: below this terminal voltage the motor cannot run; the pack's "
                      "OCV at SOC 0.", gt=0, le=100)
    internal_resistance_ohm: float = _f(0.15, "ohm", "assumption: two 18650 cells, ~70 mOhm each",
                                        "Series resistance R0 of the pack.", ge=0, le=100)
    rc1_resistance_ohm: float = _f(0.04, "ohm", "assumption: 2 x ~20 mOhm charge-transfer resistance (18650 ECM fits)",
                                   "First RC pair's resistance (0: none).", ge=0, le=100)
    rc1_time_constant_s: float = _f(30.0, "s", "assumption: 18650 ECM fits, 10-60 s",
                                    "First RC pair's time constant R1*C1.", gt=0, le=1e6)
    rc2_resistance_ohm: float = _f(0.0, "ohm", "-", "Second RC pair's resistance (0: none, a 1-RC model).",
                                   ge=0, le=100)
    rc2_time_constant_s: float = _f(1000.0, "s", "assumption: diffusion, 300-3000 s",
                                    "Second RC pair's time constant R2*C2.", gt=0, le=1e7)
    max_charge_current_a: float = _f(1.0, "A", "assumption: 0.5 C for a 2 Ah pack", "Charge current limit (CC stage).",
                                     gt=0, le=1000)
    charge_cutoff_current_a: float = _f(0.1, "A", "assumption: C/20, the usual Li-ion termination",
                                        "CV stage: charging ends when the taper current falls below this.", ge=0)
    recharge_drop_v: float = _f(0.2, "V", "assumption: 0.1 V per cell, the usual charger restart hysteresis",
                                "After termination, charging restarts once the OCV falls this far below v_max.",
                                ge=0, le=10)
    coulombic_efficiency: float = _f(0.995, "-", "assumption: Li-ion 99-99.9 %",
                                     "Fraction of the charge current stored.", gt=0, le=1)
    self_discharge_per_month: float = _f(0.02, "1/month", "assumption: Li-ion 1-3 % a month",
                                         "Fraction of the capacity lost per 30 days at rest.", ge=0, le=0.5)
    fade_per_full_cycle: float = _f(0.0, "-", "assumption: off; Li-ion loses ~2e-4 of its capacity per full cycle",
                                    "Capacity lost per equivalent full cycle (charge throughput / (2 x capacity)).",
                                    ge=0, le=0.01)
    restart_soc: float = _f(0.05, "-", "assumption: firmware undervoltage lockout hysteresis",
                            "After a brownout the robot restarts only once SOC is back above this (above 0: a "
                            "brownout is at SOC 0).", gt=0, le=1)


class Loads(_Section):
    """What the electronics draw."""

    logic_w: float = _f(0.12, "W", "assumption: MCU mostly sleeping, two INA219, radio off (average)",
                        "Average power of the logic at the 5 V rail, drawn whenever the robot is alive.", ge=0, le=100)


class Station(_Section):
    """A place on the wire to sample at least every ``interval_s``."""

    position_m: float = _f(10.0, "m", "-", "Where the station is, along the wire from anchor A.", ge=0)
    interval_s: float = _f(7200.0, "s", "-", "Longest time the station may go unsampled.", ge=60, le=30 * 86400)


class Mission(_Section):
    """Monitoring: sampling stations, the payload, the radio, and the energy-aware arbitration."""

    stations: list[Station] = Field(default_factory=list, description="Sampling stations (none: no mission).",
                                    json_schema_extra={"unit": "-", "source": "-"})
    sample_duration_s: float = _f(120.0, "s", "assumption: a soil-moisture or camera reading",
                                  "How long one sample takes at a station.", gt=0, le=86400)
    sample_power_w: float = _f(0.5, "W", "assumption: a small sensor payload at 5 V",
                               "Payload power while sampling, at the 5 V rail.", ge=0, le=100)
    radio_energy_j: float = _f(30.0, "J", "assumption: a LoRa/cellular uplink of a few kB",
                               "Energy of one uplink at the 5 V rail.", ge=0, le=1e5)
    radio_power_w: float = _f(1.0, "W", "assumption: a small radio transmitting",
                              "Radio power during an uplink (duration = energy / power).", gt=0, le=100)
    uplink_interval_s: float = _f(21600.0, "s", "the issue: an uplink every six hours",
                                  "Time between uplinks.", ge=60, le=30 * 86400)
    reserve_soc: float = _f(0.3, "-", "assumption: keep a third of the pack for a night and a dull day",
                            "SOC the energy-aware arbitration keeps, on top of the need until the next sun.",
                            ge=0, lt=1)
    arbitration: Literal["always", "energy_aware"] = _f(
        "energy_aware", "-", "the issue (Notomista and Egerstedt: persistification by an energy barrier)",
        "`always`: every task when due. `energy_aware`: start a task only if the stored energy stays above "
        "`reserve_soc` plus the need until the next expected sun after it; otherwise defer it.")
    sun_elevation_deg: float = _f(10.0, "deg", "assumption: below it the canopy leaves little to harvest",
                                  "The next expected sun: the next time the sun rises above this elevation.",
                                  ge=0, le=60)
    retry_s: float = _f(1800.0, "s", "assumption", "Wait before looking again at a deferred task.", gt=0, le=86400)


class Robot(_Section):
    """The robot's mechanics on the wire."""

    mass_kg: float = _f(1.5, "kg", "assumption: a RaccoonBot-sized robot", "Robot mass.", gt=0, le=100)
    speed_m_s: float = _f(1.0 / 60.0, "m/s", PAPER + ": 1 m/min, held by a PID loop",
                          "Cruise speed along the wire.", gt=0, le=5)
    friction_coefficient: float = _f(0.05, "-", "assumption: rolling friction mostly in the support pulleys",
                                     "Pulley friction force as a fraction of the weight's normal component.", ge=0, le=2)
    gear_ratio: float = _f(28.0, "-", PAPER + ": 28:1 worm gear", "Gear reduction from motor to wheels.", gt=0)
    gear_efficiency: float = _f(0.35, "-", "assumption: a self-locking worm gear is below 50 % efficient",
                                "Forward efficiency of the worm gear.", gt=0, le=1)
    wheel_radius_m: float = _f(0.02, "m", "assumption", "Drive wheel radius.", gt=0, le=1)
    motor_torque_constant_n_m_a: float = _f(
        0.2, "N m/A", "assumption: a 12 V gearmotor whose free speed at 12 V drives the robot at ~2.5 m/min "
        "(the paper: 1 m/min is under half the maximum)",
        "Torque constant (= back-EMF constant in V s/rad) at the shaft that drives the worm (a gearmotor's output).",
        gt=0, le=100)
    motor_resistance_ohm: float = _f(8.0, "ohm", "assumption: small 12 V gearmotor", "Winding resistance.",
                                     gt=0, le=1000)
    motor_no_load_current_a: float = _f(0.03, "A", "assumption: small 12 V gearmotor",
                                        "No-load current (the motor's own friction).", ge=0, le=10)
    motor_inertia_kg_m2: float = _f(2e-5, "kg m2", "assumption: gearmotor rotor reflected to its output",
                                    "Rotor inertia at the drive shaft (the robot's mass is added, reflected).",
                                    gt=0, le=1)
    pid_kp: float = _f(0.15, "1/(m/min)", "assumption: tuned so a step to 1 m/min is within 2 % in ~0.5 s, "
                       "without overshoot or ringing (the loop is unstable above ~0.46)",
                       "Speed PID: proportional gain, duty per m/min of speed error.", ge=0, le=100)
    pid_ki: float = _f(4.0, "1/(m/min s)", "assumption: tuned with pid_kp", "Speed PID: integral gain.", ge=0, le=1000)
    pid_kd: float = _f(0.0, "s/(m/min)", "assumption", "Speed PID: derivative gain.", ge=0, le=100)
    pid_period_s: float = _f(0.01, "s", "assumption: a 100 Hz control loop",
                             "Speed PID: sample period (a start-up is simulated at a tenth of it, so at most 1 kHz).",
                             ge=0.001, le=1)
    start_m: float = _f(1.0, "m", "assumption: installed near anchor A", "Position on the wire at the start of the run (from anchor A).", ge=0)


class Policy(_Section):
    """Where on the wire the robot goes, and when: the solar-tracking policy."""

    kind: Literal["paper_sts", "stationary", "periodic_sweep", "oracle", "shade_map"] = _f(
        "paper_sts", "-", PAPER,
        "`paper_sts`: the paper's solar-tracking algorithm. `stationary`: never moves. "
        "`periodic_sweep`: traverses the whole wire every `sweep_period_s` and parks at the best reading. "
        "`oracle`: knows the true power field and plans the day's moves by dynamic programming "
        "(an upper bound for scoring the others; see docs/policies.md). `shade_map`: learns power versus "
        "position and time of day from its own readings (exploring on the first sunny day) and plans each "
        "day on that map as the oracle plans on the truth (see docs/policies.md).")
    power_threshold_w: float = _f(0.05, "W", PAPER + ": P0 > 0.05 W means sun around",
                                  "Below this measured power the robot sleeps.", ge=0)
    drop_fraction: float = _f(0.2, "-", PAPER + ": condition A, 20 % below G_best",
                              "Re-search when P0 < G_best * (1 - drop_fraction).", ge=0, le=1)
    initial_step_m: float = _f(7.8, "m", PAPER + ": the 14:03 trial", "Step of a search after start-up or sleep.", gt=0)
    reinit_step_m: float = _f(2.25, "m", PAPER + ": the 14:28 trial", "Step of a search re-entered on condition A.",
                              gt=0)
    initial_inertia: float = _f(1.0, "-", "open in the paper: I starts at 1", "Inertia coefficient I at a search's start.",
                                gt=0, le=10)
    damping: float = _f(0.5, "-", "open in the paper: halving on each reversal, as a bisection",
                        "Damping zeta: I <- I * zeta on each change of direction.", gt=0, lt=1)
    min_step_m: float = _f(0.25, "m", "open in the paper: one field cell; smaller steps cannot see a difference",
                           "A search ends when |step * I| falls below this.", gt=0)
    max_iterations: int = _f(60, "-", "assumption: a safety bound, never reached with the defaults",
                             "Upper bound on moves in one search.", ge=1, le=10000)
    wait_s: float = _f(0.05, "s", PAPER + ": T_p >= 50 ms for the MPPT", "Wait after a move before measuring.", ge=0)
    check_period_s: float = _f(1500.0, "s", PAPER + ": trials 25 minutes apart",
                               "Period of the wake-ups that check P0 and condition A.", ge=1, le=86400)
    sweep_period_s: float = _f(3600.0, "s", "assumption: an hour, about twice the time a sweep of the 30 m wire takes",
                               "`periodic_sweep`: time parked between the end of one sweep and the start of the next.",
                               gt=0, le=86400)
    sweep_step_m: float = _f(1.0, "m", "assumption: narrower than a sun fleck (crowns of 2.5-5 m radius)",
                             "`periodic_sweep`: spacing of the readings along a sweep.", gt=0)
    oracle_epoch_s: float = _f(300.0, "s", "assumption: finer than the 25 min wake-ups, coarser than a 1 m move (60 s)",
                               "`oracle`: spacing of the decision epochs of its plan (the time grid).",
                               gt=0, le=86400)
    oracle_position_step_m: float = _f(1.0, "m", "assumption: narrower than a sun fleck",
                                       "`oracle`: spacing of the positions it plans over (the position grid).",
                                       gt=0)
    retry_wait_s: float = _f(30.0, "s", "assumption: the firmware retries a failed reading soon, not at once",
                             "Wait before retrying a failed sensor reading.", gt=0, le=86400)
    max_retries: int = _f(3, "-", "assumption",
                          "Quick retries of a failed reading; after these it retries every check_period_s.",
                          ge=0, le=1000)
    map_known_fraction: float = _f(0.5, "-", "tuned: 0.3, 0.5 and 0.8 tried on the default scenario's first 7 days "
                                   "(0.8 re-explores for days; docs/policies.md)",
                                   "`shade_map`: explore (walk the wire, reading every `sweep_step_m`) while fewer "
                                   "plan positions than this hold a reading from an earlier day within `map_reach_s` "
                                   "of the time of day.",
                                   ge=0, le=1)
    map_slot_s: float = _f(300.0, "s", "assumption: the oracle's epoch; a sun fleck crosses a 1 m cell in minutes",
                           "`shade_map`: width of the map's time-of-day slots (and of its holds between readings).",
                           ge=10, le=3600)
    map_reach_s: float = _f(3600.0, "s", "assumption: a walk of the 30 m wire and back takes an hour",
                            "`shade_map`: how near in the time of day (either side) a past reading must be "
                            "for its position to count as known.", gt=0, le=86400)
    map_hold_fraction: float = _f(0.75, "-", "tuned: 0.6, 0.75 and 0.9 tried on the default scenario's first 5 days, "
                                  "0.75 kept after the four scenarios of docs/policies.md (in sample)",
                                  "`shade_map`: while exploring, hold (a slot at a time, at most `map_hold_slots`) where a "
                                  "reading reaches this fraction of the clear-sky ceiling.", gt=0, le=2)
    map_hold_slots: int = _f(6, "-", "tuned: 1, 3, 6 and 12 tried on the four scenarios of docs/policies.md "
                             "(in sample), then 3, 6 and 12 per patch on the six; 6 slots of 300 s stay within "
                             "`map_reach_s`, so the walk's map still covers the day",
                             "`shade_map`: while exploring, the most slots held in one sunny patch (moves along "
                             "it included) before walking on through it; the count restarts after a reading "
                             "below the hold level and at each end of the wire.", ge=1, le=1000)
    map_probe_drop: float = _f(0.1, "-", "tuned: 0.05 and 0.1 tried on the four scenarios of docs/policies.md "
                               "(in sample)",
                               "`shade_map`: while following its plan, read the neighbouring plan positions when a "
                               "sunlit reading, relative to the clear-sky ceiling, falls this far below the best "
                               "since the last move (0: never).", ge=0, lt=1)


# ---- faults injected into the simulated robot (section `faults`, a list) --------------------
class _Fault(_Section):
    start_day: float = _f(0.0, "d", "-", "When the fault starts, in days after the run's start.", ge=0)


class _WindowFault(_Fault):
    duration_h: float = _f(1.0, "h", "-", "How long the fault lasts.", gt=0, le=24 * 3660)


class SensorDropout(_WindowFault):
    """The INA219 returns no reading (`none`) or a stuck register (`stuck`) for a window."""

    kind: Literal["sensor_dropout"]
    mode: Literal["none", "stuck"] = _f(
        "none", "-", "-", "`none`: the I2C read fails. `stuck`: the register holds its last value; the firmware "
        "sees no conversion-ready flag (INA219 datasheet, CNVR) and rejects it the same way.")


class MotorStall(_WindowFault):
    """The robot cannot move for a window; a move in progress stops where it is."""

    kind: Literal["motor_stall"]


class Overcast(_WindowFault):
    """The clear-sky index is forced low (diffuse light only) for a window."""

    kind: Literal["overcast"]
    clear_sky_index: float = _f(0.15, "-", "assumption: thick stratus (Morf 2011: overcast 0.1-0.3)",
                                "Global clear-sky index during the window (no beam).", ge=0, le=1)


class WirePerturbation(_WindowFault):
    """Gusts that swing the wire (the paper's swinging-rope test): motion pauses during each gust."""

    kind: Literal["wire_perturbation"]
    gust_period_s: float = _f(600.0, "s", "assumption", "Time between the starts of gusts.", gt=0)
    gust_s: float = _f(120.0, "s", "assumption", "Length of each gust (the robot holds still).", gt=0)

    @model_validator(mode="after")
    def _gust_fits(self):
        if self.gust_s >= self.gust_period_s:
            raise ValueError("gust_s must be shorter than gust_period_s (motion would never resume)")
        return self


class BatteryFade(_Fault):
    """The pack loses a fraction of its capacity, linearly in time from ``start_day`` to the run's end."""

    kind: Literal["battery_fade"]
    fraction: float = _f(0.1, "-", "-", "Fraction of the capacity lost by the end of the run.", gt=0, lt=1)


class LogicReset(_Fault):
    """The logic rail resets at ``start_day``: the policy restarts from its initial conditions."""

    kind: Literal["brownout"]


def _fault_kind(v: Any) -> Any:
    """The entry's ``kind`` (a callable discriminator: the sections' before-validators rule out
    pydantic's field-based one)."""
    return v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)


Fault = Annotated[Union[Annotated[SensorDropout, Tag("sensor_dropout")], Annotated[MotorStall, Tag("motor_stall")],
                        Annotated[Overcast, Tag("overcast")], Annotated[WirePerturbation, Tag("wire_perturbation")],
                        Annotated[BatteryFade, Tag("battery_fade")], Annotated[LogicReset, Tag("brownout")]],
                  Discriminator(_fault_kind)]


class Scenario(_Section):
    name: str = _f("unnamed", "-", "-", "A short name for the run, printed and written to the outputs.")
    seed: int = _f(0, "-", "-", "Seed of the one random generator (the synthetic canopy, later noise and clouds).",
                   ge=0)
    site: Site = Field(default_factory=Site)
    simulation: Simulation = Field(default_factory=Simulation)
    weather: Weather = Field(default_factory=Weather)
    wire: Wire = Field(default_factory=Wire)
    canopy: Canopy = Field(default_factory=Canopy)
    panel: Panel = Field(default_factory=Panel)
    mppt: Mppt = Field(default_factory=Mppt)
    sensor: Sensor = Field(default_factory=Sensor)
    converters: Converters = Field(default_factory=Converters)
    battery: Battery = Field(default_factory=Battery)
    loads: Loads = Field(default_factory=Loads)
    robot: Robot = Field(default_factory=Robot)
    policy: Policy = Field(default_factory=Policy)
    mission: Mission = Field(default_factory=Mission)
    faults: list[Fault] = Field(default_factory=list, description="Faults injected into the simulated robot "
                                "(see docs/faults.md): each an entry with its `kind` (sections below).",
                                json_schema_extra={"unit": "-", "source": "-"})

    # ---- derived values used by the engine -------------------------------------------
    def start_timestamp(self) -> pd.Timestamp:
        ts = pd.Timestamp(self.simulation.start)
        tz = self.site.timezone
        return ts.tz_localize(tz) if ts.tzinfo is None else ts.tz_convert(tz)

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


# ---- schema walking ------------------------------------------------------------------------
def field_model(model: type[BaseModel], name: str) -> type[BaseModel] | None:
    ann = model.model_fields[name].annotation
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in get_args(ann) if get_origin(ann) is not None else ():
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
    return None


#: the fault entries by ``kind`` (for the docs and the engine)
FAULT_KINDS: dict[str, type[BaseModel]] = {
    get_args(c.model_fields["kind"].annotation)[0]: c
    for c in (SensorDropout, MotorStall, Overcast, WirePerturbation, BatteryFade, LogicReset)}
