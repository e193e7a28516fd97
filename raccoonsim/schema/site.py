"""The scenario's sections for the place and the sky: ``site``, ``simulation``, ``weather`` and
``weather.clouds``."""

from __future__ import annotations

import datetime as dt
import json
import re
from pathlib import Path
from typing import Any, Literal
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pydantic import Field, field_validator, model_validator

from .base import Section, param


def _iana_zone(v: str) -> str:
    """``v`` if it names an IANA time zone; else ValueError."""
    try:
        ZoneInfo(v)
    except (ZoneInfoNotFoundError, ValueError, OSError):  # OSError: "America" is a folder of zones
        raise ValueError(f"unknown IANA time zone {v!r}") from None
    return v


#: The years a run may start in: pandas' nanosecond timestamps (1677-2262) and pvlib's solar
#: position hold, with room for the longest run (``simulation.duration_days`` <= 3660).
START_YEARS = (1900, 2199)
#: ISO 8601 as a scenario writes it: ``YYYY-MM-DD``, optionally ``THH:MM[:SS[.f]]`` (``T`` or a
#: space) and a UTC offset (``Z``, ``+HH:MM``, ``+HHMM``, ``+HH``).
_ISO = re.compile(r"\d{4}-\d{2}-\d{2}(?:[T ]\d{2}:\d{2}(?::\d{2}(?:\.\d{1,9})?)?(?:Z|[+-]\d{2}(?::?\d{2})?)?)?")
ISO_FORMS = "YYYY-MM-DD or YYYY-MM-DDTHH:MM[:SS][+HH:MM]"


def iso_date_time(v: Any) -> str:
    """``v`` as an ISO 8601 date or date-time string (a YAML date or date-time becomes its ISO text).

    Only ISO 8601 is read (``01.05.2025`` or ``01/06/2025`` could be either of two days), and only
    dates from :data:`START_YEARS`; anything else is a ValueError saying what is expected.
    """
    if isinstance(v, dt.datetime):
        v = v.isoformat()
    elif isinstance(v, dt.date):
        v = v.isoformat()
    if not isinstance(v, str):
        raise ValueError(f"expected a date or date-time ({ISO_FORMS})")
    text = v.strip()
    if not _ISO.fullmatch(text):
        raise ValueError(f"expected an ISO 8601 date or date-time ({ISO_FORMS}); other forms "
                         "such as 01.05.2025 are ambiguous")
    try:
        parsed = dt.datetime.fromisoformat(text.replace(" ", "T", 1))
    except ValueError as exc:
        raise ValueError(f"not a date: {exc}") from None
    lo, hi = START_YEARS
    if not lo <= parsed.year <= hi:
        raise ValueError(f"the year must be from {lo} to {hi}")
    return v


class Site(Section):
    """Where the robot is: the sun's geometry follows from it."""

    latitude_deg: float = param(33.574, "deg", "the issue: Crystal Cove, CA (near the paper's UC Irvine group)",
                                "Latitude, north positive.", ge=-90, le=90)
    longitude_deg: float = param(-117.840, "deg", "the issue: Crystal Cove, CA",
                                 "Longitude, east positive.", ge=-180, le=180)
    altitude_m: float = param(50.0, "m", "assumption: coastal terrace",
                              "Altitude above sea level (clear-sky air mass and pressure).", ge=-500, le=9000)
    timezone: str = param("America/Los_Angeles", "-", "the site's IANA zone",
                          "IANA time zone of the site; `simulation.start` is local time in it.")

    @field_validator("timezone")
    @classmethod
    def _known_zone(cls, v: str) -> str:
        return _iana_zone(v)


class Simulation(Section):
    """When, for how long, and on which grid the environment is computed."""

    start: str = param("2025-06-01", "local date/time", "the issue: 1 June",
                       "Start of the run, local time at the site: an ISO 8601 date or date-time "
                       "(`2025-06-01`, `2025-06-01T06:30`, quoted or not; with a UTC offset it is that instant), "
                       "in the years 1900 to 2199. A local time the clocks skip (daylight saving begins) is "
                       "refused; one they pass twice (it ends) is the first of the two, daylight time.")
    duration_days: float = param(28.0, "d", "the issue: a 28-day deployment",
                                 "Simulated duration.", gt=0, le=3660)
    warmup_days: float = param(7.0, "d", "assumption: a week brings a 2 Ah pack to the site's daily cycle",
                               "Days simulated before `start` and not recorded: the recorded period starts from "
                               "the battery's state and the robot's position at their end, so the answer does not "
                               "hang on `battery.initial_soc` (which becomes the SOC at the warm-up's start). "
                               "0: the recorded period starts from `battery.initial_soc` at `robot.start_m`.",
                               ge=0, le=366)
    step_s: float = param(60.0, "s", "assumption: a minute resolves moving canopy shade",
                          "Environment grid step: sun, irradiance and the power field are "
                          "computed on this grid, and the time series has one row per step. "
                          "Must divide a day.", ge=1, le=3600)
    position_step_m: float = param(0.25, "m", "assumption: below a crown's penumbra width",
                                   "Spacing of the wire positions on which the power field is computed.",
                                   gt=0.01, le=10)

    @field_validator("start", mode="before")
    @classmethod
    def _parses(cls, v: Any) -> str:
        # ISO 8601 that datetime.fromisoformat reads, in START_YEARS: pandas' Timestamp reads every
        # such text too (with its nanoseconds), so the schema needs no pandas to accept it
        return iso_date_time(v)

    @field_validator("step_s")
    @classmethod
    def _divides_day(cls, v: float) -> float:
        if abs(86400.0 / v - round(86400.0 / v)) > 1e-9:
            raise ValueError("must divide a day (86400 s) into whole steps")
        return v


#: The shipped cloud calibration (raccoonsim/data): the defaults of ``weather.clouds``.
CLOUD_CALIBRATION_FILE = Path(__file__).resolve().parents[1] / "data" / "clouds_greensboro_tmy3.json"
_CAL = json.loads(CLOUD_CALIBRATION_FILE.read_text(encoding="utf-8"))["parameters"]
_CAL_SOURCE = "calibrated: Greensboro NC TMY3 (pvlib data), raccoonsim/data/clouds_greensboro_tmy3.json"


def _stochastic_matrix(v: list[list[float]], n: int, what: str) -> None:
    """ValueError unless ``v`` is an n x n matrix of probabilities whose rows sum to 1."""
    if len(v) != n or any(len(row) != n for row in v):
        raise ValueError(f"{what}: must be a {n} x {n} matrix")
    for row in v:
        if any(not (0.0 <= p <= 1.0) for p in row) or abs(sum(row) - 1.0) > 1e-6:
            raise ValueError(f"{what}: each row must hold probabilities that sum to 1")


class Clouds(Section):
    """Stochastic clouds (`weather.model: clouds`): a seeded Markov chain of sky states.

    Every hour the sky is `clear`, `broken` or `overcast` (rows and columns of the transition
    matrix in that order). Within a broken hour the sun is alternately visible and obscured
    (a two-state process at the grid step, as in Morf's STSIM). With `persistence: daily` (the
    default) each day first draws its type (dark, dim, mixed, clear, by its daily clearness: daily
    energy over clear-sky energy) from a day-to-day Markov chain, then its daily clearness from
    the type's distribution and its hours from the type's own hourly chain, the day's indices
    scaled to that clearness (Aguiar, Collares-Pereira & Conde 1988, Solar Energy 40(3)). The
    defaults were calibrated on the Greensboro NC TMY3 file that ships with pvlib
    (`raccoonsim.environment.weather.calibrate_clouds`; raccoonsim/data/clouds_greensboro_tmy3.json).
    """

    persistence: Literal["daily", "hourly"] = param(
        "daily", "-", "Aguiar et al. (1988), Solar Energy 40(3): day-to-day Markov chains of daily clearness",
        "`daily`: a day-type Markov chain sets each day's clearness and hourly chain (runs of dark days as "
        "in the calibration file). `hourly`: one hourly chain for every day (`transition_per_hour`; "
        "fewer runs of dark days).")
    day_clearness_bounds: list[float] = param(
        _CAL["day_clearness_bounds"], "-", "assumption: the 30 % and 50 % thresholds of dark-day runs, and 80 %",
        "Daily-clearness bounds between the day types dark < dim < mixed < clear (increasing).")
    day_transition: list[list[float]] = param(
        _CAL["day_transition"], "-", _CAL_SOURCE,
        "Day-to-day transition probabilities between the day types (dark, dim, mixed, clear; rows sum to 1).")
    day_clearness_quantiles: list[list[float]] = param(
        _CAL["day_clearness_quantiles"], "-", _CAL_SOURCE,
        "Per day type, evenly spaced quantiles (probabilities 0 to 1) of its days' daily clearness; a "
        "day's clearness is drawn between them.")
    day_transition_per_hour: list[list[list[float]]] = param(
        _CAL["day_transition_per_hour"], "-", _CAL_SOURCE,
        "Per day type, the hourly transition probabilities between clear, broken and overcast (3 x 3).")

    transition_per_hour: list[list[float]] = param(
        [[0.839, 0.154, 0.007], [0.258, 0.588, 0.154], [0.038, 0.300, 0.662]], "-",
        "calibrated: Greensboro NC TMY3 (pvlib data), daylight hours classified by clear-sky index",
        "Hourly transition probabilities between clear, broken and overcast (3 x 3, rows sum to 1).")
    clear_index: float = param(0.94, "-", "calibrated: mean clear-sky index of the clear hours",
                               "Clear-sky index of a clear hour (beam and diffuse scale with it).", ge=0, le=1.5)
    overcast_index: float = param(0.30, "-", "calibrated: mean clear-sky index of the overcast hours",
                                  "Clear-sky index of an overcast hour (all diffuse).", ge=0, le=1.5)
    broken_visible_index: float = param(1.05, "-", "assumption: cloud enhancement next to bright cumulus",
                                        "Clear-sky index while the sun is visible in a broken hour "
                                        "(clear-sky beam plus extra diffuse).", ge=0, le=1.5)
    broken_obscured_index: float = param(0.35, "-", "assumption: thick cumulus (Morf 2011: 0.2-0.45)",
                                         "Clear-sky index while a cloud covers the sun in a broken hour (all diffuse).",
                                         ge=0, le=1.5)
    broken_sun_fraction: float = param(0.36, "-", "calibrated: mean clear-sky index of the broken hours",
                                       "Fraction of a broken hour the sun is visible.", ge=0, le=1)
    broken_cycle_s: float = param(900.0, "s", "assumption: cumulus of ~1 km at 5 m/s wind aloft",
                                  "Mean duration of one visible-plus-obscured cycle in a broken hour (at least a "
                                  "minute: the switching is sampled on the grid).", ge=60, le=86400)
    noise_sd: float = param(0.02, "-", "assumption: minute-scale fluctuation within a state",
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

    @model_validator(mode="after")
    def _day_types_agree(self) -> "Clouds":
        bounds = self.day_clearness_bounds
        if not bounds or any(b <= a for a, b in zip(bounds[:-1], bounds[1:])) or not 0 < bounds[0] <= bounds[-1] < 2:
            raise ValueError("day_clearness_bounds: must increase, between 0 and 2")
        n = len(bounds) + 1
        _stochastic_matrix(self.day_transition, n, f"day_transition ({n} day types)")
        if len(self.day_clearness_quantiles) != n or any(len(q) < 2 or any(b < a for a, b in zip(q[:-1], q[1:]))
                                                         for q in self.day_clearness_quantiles):
            raise ValueError(f"day_clearness_quantiles: {n} lists (one a day type) of increasing quantiles")
        if len(self.day_transition_per_hour) != n:
            raise ValueError(f"day_transition_per_hour: {n} matrices, one a day type")
        for m in self.day_transition_per_hour:
            _stochastic_matrix(m, 3, "day_transition_per_hour")
        return self


class MarineLayer(Section):
    """A morning marine-layer overcast (coastal stratus, "June gloom"), over the clear-sky or cloud
    model (a weather file has its own clouds: ignored there).

    A day starts under the layer with `probability`: from midnight until its burn-off hour the
    sky is the layer's (`clear_sky_index`, all diffuse), then it clears over `clearing_h` to the
    sky model's own. Drawn from `weather.seed`. Coastal southern California in May-June has low
    stratus on most mornings, clearing late morning (Iacobellis & Cayan 2013, J. Geophys. Res.
    Atmos. 118, doi:10.1002/jgrd.50652; Clemesha et al. 2016, Geophys. Res. Lett. 43,
    doi:10.1002/2015GL067081).
    """

    probability: float = param(0.0, "-", "off unless set (Crystal Cove June: see the scenarios)",
                               "Probability that a day starts under the marine layer (0: off).", ge=0, le=1)
    burn_off_hour: float = param(10.5, "h", "assumption within Iacobellis & Cayan 2013: clearing late morning",
                                 "Mean local clock hour at which the layer burns off.", ge=6, le=18)
    burn_off_sd_h: float = param(1.5, "h", "assumption: some days clear by 9, some after noon",
                                 "Standard deviation of the burn-off hour (normal, clipped to 06-18 h).", ge=0, le=6)
    clearing_h: float = param(0.5, "h", "assumption: the deck thins and breaks within half an hour",
                              "Time over which the index rises from the layer's to the sky's own.", ge=0, le=4)
    months: list[int] = param(list(range(1, 13)), "-", "-",
                              "The months (1-12, local) whose days may start under the layer; other days never do "
                              "(e.g. `[5, 6]` for May gray and June gloom).")
    clear_sky_index: float = param(0.35, "-", "assumption: a few hundred metres of stratus pass ~30-40 % of the "
                                              "clear-sky GHI",
                                   "Clear-sky index under the layer (all of it diffuse).", ge=0, le=1)


    @field_validator("months")
    @classmethod
    def _months(cls, v: list[int]) -> list[int]:
        if any(not 1 <= m <= 12 for m in v):
            raise ValueError("months are 1 to 12")
        return v


class Weather(Section):
    """The sky over the site and the air around the panel."""

    model: Literal["clearsky", "clouds", "file"] = param(
        "clearsky", "-", "-",
        "Sky model. `clearsky`: pvlib's Ineichen clear sky. `clouds`: clear sky times a seeded "
        "stochastic clear-sky index (`weather.clouds`). `file`: a weather file (TMY3, TMY2, EPW, PVGIS, NSRDB, CSV or Parquet).")
    path: str | list[str] | None = param(
        None, "path", "-",
        "Weather file for `model: file`, relative to the scenario file (`pvlib:NAME` is a file in pvlib's "
        "data folder, e.g. its sample TMY3 `pvlib:723170TYA.CSV`); or a list of files, one weather "
        "realisation each (`weather.realisation` picks one). CSV and Parquet columns: `time`, `ghi`, "
        "optional `dni`, `dhi`, `temp_air`, `wind_speed` (see docs/model.md).")
    format: Literal["auto", "tmy3", "tmy2", "epw", "csv", "parquet", "pvgis_tmy", "pvgis_hourly", "nsrdb"] = param(
        "auto", "-", "-",
        "Weather file format; `auto` goes by the extension and the first line. `pvgis_tmy` (CSV, JSON "
        "or EPW) and `pvgis_hourly` (CSV or JSON): PVGIS outputs; `nsrdb`: an NSRDB PSM3/PSM4 CSV; "
        "`parquet`: the CSV's columns in a Parquet file.")
    realisation: int = param(
        0, "-", "-",
        "Which weather realisation of the files: the index into a list of `weather.path`; for one file "
        "with `year: typical` and several whole calendar years, the index of the year (each is mapped "
        "onto the simulated dates as a typical year). `raccoonsim.environment.weather_files.realisations` "
        "counts them.", ge=0)
    bootstrap_block_days: int | None = param(
        None, "d", "assumption: off",
        "Day-block bootstrap of the weather file (unset: off): the simulated days are filled with blocks "
        "of this many consecutive whole days of the file, each block drawn from the file's days within "
        "`bootstrap_window_days` of its day of year, seeded by `weather.seed`.", ge=1, le=366)
    bootstrap_window_days: int = param(
        15, "d", "assumption: a month's window keeps the season",
        "Season window of the bootstrap: a block starting on day of year d is drawn from the file's days "
        "within +- this of d (wrapping the year).", ge=0, le=183)
    interval_label: Literal["ending", "beginning"] = param(
        "ending", "-", "TMY3/TMY2/EPW specifications: hour-ending",
        "For CSV files: whether a row's time stamps the end or the beginning of the interval it averages. "
        "TMY3, TMY2 and EPW are hour-ending by their specifications.")
    csv_timezone: str = param("UTC", "-", "-",
                              "Time zone of a CSV's time stamps that carry no UTC offset (IANA name, "
                              "e.g. `Etc/GMT+8` for Pacific standard time).")
    year: Literal["auto", "typical", "actual"] = param(
        "auto", "-", "-",
        "`typical`: the file is a typical year, mapped onto the simulated dates by month, day and hour. "
        "`actual`: the file's own dates must cover the run. `auto`: typical for TMY3/TMY2/EPW, actual for CSV.")
    decomposition: Literal["erbs", "dirint"] = param(
        "erbs", "-", "Erbs et al. (1982), Solar Energy 28(4)",
        "pvlib model that splits GHI into DNI and DHI when the file has GHI only.")
    transposition: Literal["isotropic", "perez"] = param(
        "isotropic", "-", "Liu & Jordan (1963); Perez et al. (1990), Solar Energy 44(5)",
        "Sky-diffuse model. `perez`: the circumsolar part is shaded like the beam, the rest by the sky view.")
    linke_turbidity: float = param(3.0, "-", "assumption: typical coastal summer value (Remund et al. 2003 maps: 2.5-3.5)",
                                   "Linke turbidity for the Ineichen clear-sky model.", ge=1, le=10)
    air_temperature_c: float = param(20.0, "degC", "assumption: Crystal Cove June mean",
                                     "Air temperature for the cell-temperature model (a weather file's own wins).",
                                     ge=-60, le=60)
    wind_speed_m_s: float = param(1.0, "m/s", "assumption: sheltered under canopy",
                                  "Wind speed for the cell-temperature model (a weather file's own wins).", ge=0, le=60)
    albedo: float = param(0.15, "-", "assumption: forest floor and litter",
                          "Ground reflectance for the ground-reflected component on tilted panels.", ge=0, le=1)
    seed: int | None = param(None, "-", "-",
                             "Seed of the weather realisation (the stochastic clouds, a resampled weather file). "
                             "Unset: drawn from the scenario's `seed`. Setting it changes the weather only, "
                             "never the stand or the sensor noise: `raccoonsim survival` sets it per replicate.",
                             ge=0)
    daily_clear_sky_index: dict[str, float] | None = param(
        None, "-", "-",
        "`model: clearsky`: a clear-sky index k per local date (`YYYY-MM-DD: k`, 0.05 to 1) for cloudy days; each "
        "such day is a mix of clear sky and overcast, GHI = k GHI_cs with the beam a fraction "
        "(k - clouds.overcast_index) / (1 - clouds.overcast_index) of the clear sky's (docs/model.md). Dates not "
        "listed are clear. What `raccoonsim calibrate` fits from a log that spans cloudy days. Unset: every day clear.")
    clouds: Clouds = Field(default_factory=Clouds)
    marine_layer: MarineLayer = Field(default_factory=MarineLayer)

    @field_validator("path")
    @classmethod
    def _paths(cls, v: str | list[str] | None) -> str | list[str] | None:
        if isinstance(v, list) and not v:
            raise ValueError("an empty list of weather files")
        return v

    @field_validator("daily_clear_sky_index", mode="before")
    @classmethod
    def _dates(cls, v: Any) -> Any:
        if not isinstance(v, dict):
            return v
        out = {}
        for key, k in v.items():
            text = key.isoformat() if isinstance(key, dt.date) else str(key)
            try:
                day = dt.date.fromisoformat(text)
            except ValueError:
                raise ValueError(f"{text!r} is not a date YYYY-MM-DD") from None
            if isinstance(k, bool) or not isinstance(k, (int, float)) or not 0.05 <= float(k) <= 1.0:
                raise ValueError(f"{day.isoformat()}: the clear-sky index {k!r} is not a number in 0.05 to 1")
            out[day.isoformat()] = float(k)
        return out

    @field_validator("csv_timezone")
    @classmethod
    def _known_zone(cls, v: str) -> str:
        return _iana_zone(v)
