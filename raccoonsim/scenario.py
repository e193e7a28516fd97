"""The scenario schema: the single source of truth for every parameter.

One pydantic model per YAML section, ``extra="forbid"`` everywhere, units in the key names
(see DESIGN.md). Each field carries its unit and the source of its default in
``json_schema_extra``; ``docs/scenario.md`` is generated from these models
(``python -m raccoonsim._gendocs > docs/scenario.md``) and a test keeps the two in step.

Loading (YAML, ``--set`` overrides, one-line errors) is in :mod:`raccoonsim.loading`.
"""

from __future__ import annotations

from typing import Any, Literal, get_args, get_origin
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import pandas as pd
from pydantic import BaseModel, ConfigDict, Field, field_validator


PAPER = "paper"


def _f(default: Any, unit: str, source: str, description: str, **kw: Any) -> Any:
    """A field with its unit and the source of its default recorded for the docs."""
    return Field(default, description=description,
                 json_schema_extra={"unit": unit, "source": source}, **kw)


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False)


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
        try:
            ZoneInfo(v)
        except (ZoneInfoNotFoundError, ValueError):
            raise ValueError(f"unknown IANA time zone {v!r}") from None
        return v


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


class Weather(_Section):
    """The sky over the site and the air around the panel."""

    model: Literal["clearsky"] = _f("clearsky", "-", "first version: clear sky only",
                                    "Sky model. `clearsky`: pvlib's Ineichen clear sky.")
    linke_turbidity: float = _f(3.0, "-", "assumption: typical coastal summer value (Remund et al. 2003 maps: 2.5-3.5)",
                                "Linke turbidity for the Ineichen clear-sky model.", ge=1, le=10)
    air_temperature_c: float = _f(20.0, "degC", "assumption: Crystal Cove June mean",
                                  "Air temperature for the cell-temperature model.", ge=-60, le=60)
    wind_speed_m_s: float = _f(1.0, "m/s", "assumption: sheltered under canopy",
                               "Wind speed for the cell-temperature model.", ge=0, le=60)
    albedo: float = _f(0.15, "-", "assumption: forest floor and litter",
                       "Ground reflectance for the ground-reflected component on tilted panels.", ge=0, le=1)


class Wire(_Section):
    """The wire between two trees: a straight line from anchor A to anchor B."""

    length_m: float = _f(30.0, "m", "the issue: a 30 m wire",
                         "Length of the wire between its anchors A (x = 0) and B (x = length).", gt=0, le=1000)
    azimuth_deg: float = _f(90.0, "deg", "assumption: east-west, the sun's shade moves along the wire",
                            "Compass direction from anchor A to anchor B (0 north, 90 east).", ge=0, lt=360)
    height_a_m: float = _f(8.0, "m", "assumption: below the crowns, reachable by a ladder",
                           "Height of anchor A above the ground.", gt=0, le=100)
    height_b_m: float = _f(8.0, "m", "assumption",
                           "Height of anchor B above the ground. Different heights make a sloped wire.",
                           gt=0, le=100)


class Canopy(_Section):
    """The trees that shade the wire."""

    source: Literal["none", "synthetic"] = _f("synthetic", "-", "-",
                                              "`none`: open sky. `synthetic`: a canopy raster generated from the seed.")
    n_trees: int = _f(30, "-", "assumption: a closed stand (sky view 0.22-0.49 along a 30 m wire)",
                      "Number of trees in the synthetic stand.", ge=0, le=2000)
    tree_height_min_m: float = _f(14.0, "m", "assumption: coast live oak / sycamore stand",
                                  "Smallest tree height.", gt=0, le=120)
    tree_height_max_m: float = _f(22.0, "m", "assumption", "Largest tree height.", gt=0, le=120)
    crown_radius_min_m: float = _f(2.5, "m", "assumption", "Smallest crown radius.", gt=0, le=50)
    crown_radius_max_m: float = _f(5.0, "m", "assumption", "Largest crown radius.", gt=0, le=50)
    crown_depth_fraction: float = _f(0.45, "-", "assumption: crowns start above the wire",
                                     "Vertical crown depth as a fraction of tree height "
                                     "(the crown is an ellipsoid whose top is the tree top).", gt=0, le=1)
    lateral_extent_m: float = _f(12.0, "m", "assumption",
                                 "Trees stand within this distance either side of the wire's line.", ge=0, le=500)
    margin_m: float = _f(25.0, "m", "assumption: a crown 20 m up shades 25 m away at 40 deg elevation",
                         "The raster and the stand extend this far beyond each end of the wire.", ge=0, le=500)
    cell_size_m: float = _f(0.5, "m", "assumption: LiDAR canopy height models are 0.5-1 m",
                            "Raster cell size.", gt=0.05, le=10)
    leaf_area_density_m2_m3: float = _f(1.0, "m2/m3", "assumption: dense broadleaf crowns, LAD 0.5-1.5 m2/m3",
                                        "One-sided leaf area per crown volume.", ge=0, le=10)
    extinction_coefficient: float = _f(0.5, "-", "Campbell & Norman (1998): spherical leaf angle distribution, G = 0.5",
                                       "Leaf projection (G) function in Beer-Lambert attenuation "
                                       "T = exp(-G * LAD * path length).", ge=0, le=5)


class Panel(_Section):
    """The robot's solar panel."""

    peak_power_w: float = _f(2.0, "W", "assumption: a small 6 V panel; the default stand's deepest shade at 14:00 then gives the paper's 0.07 W",
                             "MPP power at STC (1000 W/m2, 25 degC cell).", gt=0, le=1000)
    gamma_per_c: float = _f(-0.004, "1/degC", "typical crystalline silicon datasheet value",
                            "Temperature coefficient of MPP power (PVWatts).", ge=-0.02, le=0)
    tilt_deg: float = _f(0.0, "deg", "assumption: panel flat on the robot's top",
                         "Panel tilt from horizontal.", ge=0, le=90)
    azimuth_deg: float = _f(180.0, "deg", "assumption", "Direction the tilted panel faces (180 south).", ge=0, lt=360)


class Mppt(_Section):
    """The MPPT charger between the panel and the battery."""

    model: Literal["ideal"] = _f("ideal", "-", "first version",
                                 "`ideal`: a fixed tracking efficiency and a settling time.")
    tracking_efficiency: float = _f(0.98, "-", "assumption: P&O steady-state tracking 97-99 % (Femia et al. 2005)",
                                    "Fraction of the available MPP power the tracker extracts once settled.",
                                    gt=0, le=1)
    settling_s: float = _f(0.05, "s", PAPER + ": P&O MPPTs settle within 50 ms",
                           "Time for the tracker to reach the MPP after the operating point changes.", ge=0, le=60)
    charger_efficiency: float = _f(0.90, "-", "assumption: same class as the paper's ~90 % converters",
                                   "Efficiency of the MPPT charger's DC-DC stage into the battery.", gt=0, le=1)


class Converters(_Section):
    """The DC-DC converters from the battery to the motor and logic rails."""

    boost_efficiency: float = _f(0.90, "-", PAPER + ": ~90 % average", "Boost (battery to 12 V, H-bridge) efficiency.",
                                 gt=0, le=1)
    boost_output_v: float = _f(12.0, "V", PAPER, "Boost output voltage for the motor driver.", gt=0, le=60)
    buck_boost_efficiency: float = _f(0.90, "-", PAPER + ": ~90 % average",
                                      "Buck-boost (battery to 5 V logic) efficiency.", gt=0, le=1)
    buck_boost_output_v: float = _f(5.0, "V", PAPER, "Logic rail voltage.", gt=0, le=60)


class Battery(_Section):
    """The 2-cell battery pack."""

    capacity_ah: float = _f(2.0, "Ah", "assumption: a 2S pack of 18650-class cells",
                            "Usable charge between SOC 0 (4.0 V) and SOC 1 (8.2 V).", gt=0, le=1000)
    initial_soc: float = _f(0.8, "-", "assumption: charged before the climb", "State of charge at the start.",
                            ge=0, le=1)
    v_max: float = _f(8.2, "V", PAPER + ": 8.2 V", "Charge voltage limit (CV level), 4.1 V per cell.", gt=0, le=100)
    v_min: float = _f(4.0, "V", PAPER + ": the electronics run down to 4 V",
                      "Electronics' floor: below it the boost and the logic rail drop out (brownout).", gt=0, le=100)
    internal_resistance_ohm: float = _f(0.15, "ohm", "assumption: two 18650 cells, ~70 mOhm each",
                                        "Series resistance R0 of the pack.", ge=0, le=100)
    max_charge_current_a: float = _f(1.0, "A", "assumption: 0.5 C for a 2 Ah pack", "Charge current limit (CC stage).",
                                     gt=0, le=1000)
    restart_soc: float = _f(0.05, "-", "assumption: firmware undervoltage lockout hysteresis",
                            "After a brownout the robot restarts only once SOC is back above this.", ge=0, le=1)


class Loads(_Section):
    """What the electronics draw."""

    logic_w: float = _f(0.12, "W", "assumption: MCU mostly sleeping, two INA219, radio off (average)",
                        "Average power of the logic at the 5 V rail, drawn whenever the robot is alive.", ge=0, le=100)


class Robot(_Section):
    """The robot's mechanics on the wire."""

    mass_kg: float = _f(1.5, "kg", "assumption: a RaccoonBot-sized robot", "Robot mass.", gt=0, le=100)
    speed_m_s: float = _f(1.0 / 60.0, "m/s", PAPER + ": 1 m/min, held by a PID loop",
                          "Cruise speed along the wire.", gt=0, le=5)
    friction_coefficient: float = _f(0.05, "-", "assumption: rolling friction mostly in the support pulleys",
                                     "Friction force as a fraction of the weight's normal component.", ge=0, le=2)
    gear_ratio: float = _f(28.0, "-", PAPER + ": 28:1 worm gear", "Gear reduction from motor to wheels.", gt=0)
    gear_efficiency: float = _f(0.35, "-", "assumption: a self-locking worm gear is below 50 % efficient",
                                "Forward efficiency of the worm gear.", gt=0, le=1)
    wheel_radius_m: float = _f(0.02, "m", "assumption", "Drive wheel radius.", gt=0, le=1)
    motor_efficiency: float = _f(0.6, "-", "assumption: small brushed DC gearmotor", "Motor efficiency.", gt=0, le=1)
    motor_no_load_w: float = _f(0.4, "W", "assumption: ~35 mA no-load current at 12 V",
                                "Electrical power the motor draws while turning, beyond the load's.", ge=0, le=100)
    start_m: float = _f(1.0, "m", "assumption: installed near anchor A", "Position on the wire at the start of the run (from anchor A).", ge=0)


class Policy(_Section):
    """Where on the wire the robot goes, and when: the solar-tracking policy."""

    kind: Literal["paper_sts", "stationary"] = _f("paper_sts", "-", PAPER,
                                                  "`paper_sts`: the paper's solar-tracking algorithm. "
                                                  "`stationary`: never moves.")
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
                               "Period of the wake-ups that check P0 and condition A.", gt=0, le=86400)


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
    converters: Converters = Field(default_factory=Converters)
    battery: Battery = Field(default_factory=Battery)
    loads: Loads = Field(default_factory=Loads)
    robot: Robot = Field(default_factory=Robot)
    policy: Policy = Field(default_factory=Policy)

    # ---- derived values used by the engine -------------------------------------------
    def start_timestamp(self) -> pd.Timestamp:
        ts = pd.Timestamp(self.simulation.start)
        tz = self.site.timezone
        return ts.tz_localize(tz) if ts.tzinfo is None else ts.tz_convert(tz)

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")


# ---- cross-section checks: each names the key it blames ----------------------------------
def _cross_checks(sc: Scenario) -> list[tuple[str, str]]:
    bad: list[tuple[str, str]] = []
    if sc.simulation.duration_days * 86400.0 < sc.simulation.step_s:
        bad.append(("simulation.duration_days", f"shorter than one grid step (simulation.step_s = "
                                                f"{sc.simulation.step_s:g} s)"))
    wire_dh = abs(sc.wire.height_b_m - sc.wire.height_a_m)
    if wire_dh >= sc.wire.length_m:
        bad.append(("wire.height_b_m", "the anchors' height difference must be less than wire.length_m"))
    if sc.robot.start_m > sc.wire.length_m:
        bad.append(("robot.start_m", f"must lie on the wire (0 to wire.length_m = {sc.wire.length_m:g})"))
    if sc.battery.v_min >= sc.battery.v_max:
        bad.append(("battery.v_min", "must be below battery.v_max"))
    if sc.canopy.tree_height_min_m > sc.canopy.tree_height_max_m:
        bad.append(("canopy.tree_height_min_m", "must not exceed canopy.tree_height_max_m"))
    if sc.canopy.crown_radius_min_m > sc.canopy.crown_radius_max_m:
        bad.append(("canopy.crown_radius_min_m", "must not exceed canopy.crown_radius_max_m"))
    if sc.simulation.position_step_m > sc.wire.length_m:
        bad.append(("simulation.position_step_m", "must not exceed wire.length_m"))
    if sc.policy.reinit_step_m > sc.wire.length_m or sc.policy.initial_step_m > sc.wire.length_m:
        key = "policy.initial_step_m" if sc.policy.initial_step_m > sc.wire.length_m else "policy.reinit_step_m"
        bad.append((key, "a search step longer than the wire cannot be taken"))
    return bad


# ---- schema walking ------------------------------------------------------------------------
def _field_model(model: type[BaseModel], name: str) -> type[BaseModel] | None:
    ann = model.model_fields[name].annotation
    if isinstance(ann, type) and issubclass(ann, BaseModel):
        return ann
    for a in get_args(ann) if get_origin(ann) is not None else ():
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
    return None
