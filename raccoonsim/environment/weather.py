"""The sky's irradiance at the site: clear sky, stochastic clouds, or a weather file.

Every model ends in the same place: GHI, DNI and DHI (plus air temperature and wind) at the
centres of one day's grid steps, from :meth:`Sky.day`. Nothing at the step resolution is
kept beyond the day asked for.

Clear sky
    Ineichen & Perez (2002) through pvlib, with ``weather.linke_turbidity``.

Weather files (``weather.model: file``)
    Read with ``pvlib.iotools`` (TMY3, TMY2, EPW) or as a plain CSV (columns ``time``,
    ``ghi``, optional ``dni``, ``dhi``, ``temp_air``, ``wind_speed``). Hourly records are
    averages over their hour. pvlib labels TMY3 rows by the hour's end and TMY2 and EPW rows
    by the hour's start (its readers subtract one from the file's hour); a CSV says which
    with ``weather.interval_label``. Where the file has GHI only, pvlib's Erbs (1982) or
    DIRINT (Perez 1992) model splits it. To reach the simulation step the *clear-sky
    index* is interpolated, not the irradiance: per record
    ``k_t = GHI / mean(GHI_cs over the record's hour)`` and ``k_b = DNI / mean(DNI_cs)``,
    placed at the hour's centre, interpolated linearly to the step centres and multiplied by
    the clear sky there, so sunrise, sunset and the sun's daily arc keep their shape
    (the approach of e.g. Grantham et al. 2016; hours with almost no clear-sky light take
    the nearest usable index). A typical-year file (TMY) is mapped onto the simulated dates
    by month, day and hour; 29 February repeats the 28th.

Stochastic clouds (``weather.model: clouds``)
    Every hour the sky is clear, broken or overcast, by a Markov chain
    (``weather.clouds.transition_per_hour``). Clear: ``k = clear_index`` for beam and
    diffuse. Overcast: all diffuse, ``GHI = overcast_index * GHI_cs``. Broken: the sun is
    visible (clear-sky beam, ``GHI = broken_visible_index * GHI_cs``, cloud enhancement) or
    obscured (all diffuse, ``broken_obscured_index``), switching with exponential dwell
    times whose means split ``broken_cycle_s`` by ``broken_sun_fraction`` (the two-state
    model of Morf 2011, Solar Energy 85(7), doi:10.1016/j.solener.2011.03.018). The hourly
    states for the whole run are drawn up front (a few bytes an hour); the within-hour
    switching and noise of each day come from that day's own child seed, so a day's sky does
    not depend on which days were computed before it. :func:`calibrate_clouds` estimates
    the parameters from a TMY file; the defaults are its result for pvlib's Greensboro TMY3.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pvlib

from ..errors import ScenarioError
from ..schema.scenario import Clouds, Scenario
from . import solar
from .solar import SunSky

#: Below this interval-mean clear-sky irradiance [W/m2] an hour's clear-sky index is not used.
MIN_CLEAR_SKY_W_M2 = 20.0
#: Clear-sky indices are clipped to this range (cloud enhancement rarely exceeds 1.5 hourly).
MAX_INDEX = 1.5
CSV_COLUMNS = ("time", "ghi", "dni", "dhi", "temp_air", "wind_speed")


# ---- reading weather files ----------------------------------------------------------------
@dataclass(frozen=True)
class WeatherRecords:
    """A weather file's records: each the mean over ``[start, start + interval)``."""

    path: str
    format: str
    start_utc: pd.DatetimeIndex  # interval starts, UTC
    interval_s: float
    ghi_w_m2: np.ndarray
    dni_w_m2: np.ndarray  # NaN where the file has none
    dhi_w_m2: np.ndarray
    air_temperature_c: np.ndarray  # NaN where the file has none
    wind_speed_m_s: np.ndarray
    utc_offset_s: float  # the file's local standard time, for mapping a typical year
    typical: bool
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    altitude_m: float | None = None

    @property
    def has_beam(self) -> bool:
        return bool(np.isfinite(self.dni_w_m2).any())


def detect_format(path: str | Path) -> str:
    """``tmy3`` | ``tmy2`` | ``epw`` | ``csv`` from the extension and the first line."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".epw":
        return "epw"
    if ext in (".tm2", ".tmy2"):
        return "tmy2"
    with open(p, encoding="utf-8", errors="replace") as fh:
        first = fh.readline()
    # a TMY3 file starts with: USAF,Name,State,TZ,latitude,longitude,altitude (7 numbers and names)
    parts = first.strip().split(",")
    if len(parts) == 7 and parts[0].strip().isdigit():
        return "tmy3"
    return "csv"


def _col(df: pd.DataFrame, name: str) -> np.ndarray:
    if name in df.columns:
        return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
    return np.full(len(df), np.nan)


def _fixed_offset_s(index: pd.DatetimeIndex) -> float:
    off = index[0].utcoffset()
    return off.total_seconds() if off is not None else 0.0


@functools.lru_cache(maxsize=8)
def _read_cached(path: str, mtime_ns: int, fmt: str, interval_label: str, csv_timezone: str,
                 year: str) -> WeatherRecords:
    lat = lon = alt = None
    if fmt in ("tmy3", "tmy2", "epw"):
        if fmt == "tmy3":
            df, meta = pvlib.iotools.read_tmy3(path, map_variables=True)
            shift = -3600.0  # pvlib labels TMY3 rows by the hour's end
            ghi, dni, dhi = _col(df, "ghi"), _col(df, "dni"), _col(df, "dhi")
            tair, wind = _col(df, "temp_air"), _col(df, "wind_speed")
        elif fmt == "tmy2":
            df, meta = pvlib.iotools.read_tmy2(path)
            shift = 0.0  # pvlib's TMY2 index is the hour's start (file hour - 1)
            ghi, dni, dhi = _col(df, "GHI"), _col(df, "DNI"), _col(df, "DHI")
            tair, wind = _col(df, "DryBulb") / 10.0, _col(df, "Wspd") / 10.0  # TMY2 units: 0.1 degC, 0.1 m/s
        else:
            df, meta = pvlib.iotools.read_epw(path)
            shift = 0.0  # pvlib's EPW index is the hour's start (file hour - 1)
            ghi, dni, dhi = _col(df, "ghi"), _col(df, "dni"), _col(df, "dhi")
            tair, wind = _col(df, "temp_air"), _col(df, "wind_speed")
        index = pd.DatetimeIndex(df.index)
        offset = _fixed_offset_s(index)
        start = index.tz_convert("UTC") + pd.Timedelta(seconds=shift)
        lat, lon, alt = meta.get("latitude"), meta.get("longitude"), meta.get("altitude")
        interval = 3600.0
        typical = year != "actual"
    else:
        df = pd.read_csv(path)
        df.columns = [str(c).strip().lower() for c in df.columns]
        for name in ("time", "ghi"):
            if name not in df.columns:
                raise ValueError(f"the CSV has no '{name}' column (columns: {', '.join(CSV_COLUMNS)})")
        times = pd.to_datetime(df["time"], errors="coerce")
        if times.isna().any():
            raise ValueError(f"row {int(times.isna().to_numpy().argmax()) + 2}: cannot parse the time")
        index = pd.DatetimeIndex(times)
        if index.tz is None:
            index = index.tz_localize(csv_timezone, ambiguous="NaT", nonexistent="NaT")
            if index.isna().any():
                raise ValueError(f"row {int(index.isna().argmax()) + 2}: the time does not exist or is "
                                 f"ambiguous in {csv_timezone} (use a standard-time zone such as Etc/GMT+8)")
        if len(index) < 2 or not index.is_monotonic_increasing or index.has_duplicates:
            raise ValueError("times must increase, one row per interval, at least two rows")
        steps = np.diff(index.tz_convert("UTC").as_unit("s").asi8).astype(float)
        interval = float(np.median(steps))
        if np.any(np.abs(steps - interval) > 1e-6):
            raise ValueError(f"times must be evenly spaced (the median step is {interval:g} s)")
        offset = _fixed_offset_s(index)
        start = index.tz_convert("UTC")
        if interval_label == "ending":
            start = start - pd.Timedelta(seconds=interval)
        ghi, dni, dhi = _col(df, "ghi"), _col(df, "dni"), _col(df, "dhi")
        tair, wind = _col(df, "temp_air"), _col(df, "wind_speed")
        typical = year == "typical"
        if typical and interval != 3600.0:
            raise ValueError("a typical-year CSV must be hourly")
    if np.isnan(ghi).all():
        raise ValueError("the file has no GHI values")
    for name, arr in (("ghi", ghi), ("dni", dni), ("dhi", dhi)):
        ok = arr[np.isfinite(arr)]
        if ok.size and (ok.min() < -10 or ok.max() > 1500):
            raise ValueError(f"{name} values outside -10..1500 W/m2 (found {ok.min():g}..{ok.max():g})")
    return WeatherRecords(path=path, format=fmt, start_utc=pd.DatetimeIndex(start), interval_s=interval,
                          ghi_w_m2=np.clip(np.nan_to_num(ghi, nan=0.0), 0, None),
                          dni_w_m2=np.clip(dni, 0, None), dhi_w_m2=np.clip(dhi, 0, None),
                          air_temperature_c=tair, wind_speed_m_s=wind, utc_offset_s=offset, typical=typical,
                          latitude_deg=lat, longitude_deg=lon, altitude_m=alt)


def read_weather(path: str | Path, fmt: str = "auto", interval_label: str = "ending", csv_timezone: str = "UTC",
                 year: str = "auto") -> WeatherRecords:
    """Read a weather file once (cached by path and modification time)."""
    path = str(Path(path).resolve())
    fmt = detect_format(path) if fmt == "auto" else fmt
    return _read_cached(path, os.stat(path).st_mtime_ns, fmt, interval_label, csv_timezone, year)


def load_records(sc: Scenario) -> WeatherRecords:
    """The scenario's weather file, or a one-line :class:`ScenarioError` naming ``weather.path``."""
    w = sc.weather
    if not w.path or not Path(w.path).is_file():
        raise ScenarioError(str(w.path), "weather.path", "no such weather file")
    try:
        return read_weather(w.path, w.format, w.interval_label, w.csv_timezone, w.year)
    except ScenarioError:
        raise
    except Exception as exc:  # pvlib's readers raise anything from KeyError to ParserError
        msg = " ".join(str(exc).split()) or exc.__class__.__name__
        raise ScenarioError(str(w.path), "weather.path", f"cannot read as {w.format} weather: {msg}") from None


def check_coverage(sc: Scenario, rec: WeatherRecords) -> None:
    """Raise if the file does not cover every simulated hour (an actual year) or date (a typical one)."""
    start = sc.start_timestamp().tz_convert("UTC")
    end = start + pd.Timedelta(days=sc.simulation.duration_days)
    if rec.typical:
        local = rec.start_utc + pd.Timedelta(seconds=rec.utc_offset_s)
        have = set(zip(local.month, local.day))
        days = pd.date_range(start.floor("D") - pd.Timedelta(days=1), end.ceil("D") + pd.Timedelta(days=1), freq="D")
        need = {(m, min(d, 28) if m == 2 else d) for m, d in zip(days.month, days.day)}
        missing = sorted(need - have)
        if missing:
            m, d = missing[0]
            raise ScenarioError(rec.path, "weather.path", f"the typical year has no records for {m:02d}-{d:02d}, "
                                                          f"which the run simulates")
        return
    first = rec.start_utc[0]
    last = rec.start_utc[-1] + pd.Timedelta(seconds=rec.interval_s)
    if first > start or last < end:
        tz = sc.site.timezone
        raise ScenarioError(rec.path, "weather.path",
                            f"covers {first.tz_convert(tz):%Y-%m-%d %H:%M} to {last.tz_convert(tz):%Y-%m-%d %H:%M} "
                            f"but the run needs {start.tz_convert(tz):%Y-%m-%d %H:%M} to "
                            f"{end.tz_convert(tz):%Y-%m-%d %H:%M} (or set weather.year: typical)")


# ---- clear sky --------------------------------------------------------------------------------
def _location(sc: Scenario) -> pvlib.location.Location:
    s = sc.site
    return pvlib.location.Location(s.latitude_deg, s.longitude_deg, tz=s.timezone, altitude=s.altitude_m)


def sun_position(sc: Scenario, times: pd.DatetimeIndex) -> pd.DataFrame:
    """pvlib's solar position (NREL SPA) at ``times``, interpolated between 15-minute knots
    (:func:`raccoonsim.solar.solar_position`: within 1e-5 deg of SPA)."""
    s = sc.site
    return solar.solar_position(times, s.latitude_deg, s.longitude_deg, s.altitude_m,
                                temperature_c=sc.weather.air_temperature_c)


def clear_sky(sc: Scenario, times: pd.DatetimeIndex, solpos: pd.DataFrame | None = None,
              dni_extra=None) -> pd.DataFrame:
    """Ineichen clear-sky ``ghi``, ``dni``, ``dhi`` at ``times`` (``dni_extra``: pvlib's
    ``get_extra_radiation(times)`` if already computed)."""
    loc = _location(sc)
    if solpos is None:
        solpos = sun_position(sc, times)
    return loc.get_clearsky(times, model="ineichen", solar_position=solpos, dni_extra=dni_extra,
                            linke_turbidity=sc.weather.linke_turbidity)


def interval_mean_clear_sky(sc: Scenario, starts_utc: pd.DatetimeIndex, interval_s: float,
                            n_sub: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Mean Ineichen clear-sky GHI and DNI over each interval ``[start, start + interval)``.

    The mean of ``n_sub`` evenly spaced samples at the sub-interval centres (the midpoint rule):
    the denominator of a record's clear-sky index, so that sunrise and sunset hours are not
    judged by their centre alone.
    """
    frac = (np.arange(n_sub) + 0.5) / n_sub
    step_ns = pd.Timedelta(seconds=interval_s).value
    sub = pd.DatetimeIndex((starts_utc.as_unit("ns").asi8[:, None]
                            + (frac[None, :] * step_ns).astype(np.int64)).ravel(), tz="UTC")
    cs = clear_sky(sc, sub, sun_position(sc, sub))
    return (cs["ghi"].to_numpy(dtype=float).reshape(-1, n_sub).mean(axis=1),
            cs["dni"].to_numpy(dtype=float).reshape(-1, n_sub).mean(axis=1))


# ---- the sky, a day at a time ------------------------------------------------------------------
class Sky:
    """The scenario's sky model: :meth:`day` gives irradiance at any step centres."""

    def __init__(self, sc: Scenario, rng_seed: np.random.SeedSequence | None = None):
        self.sc = sc
        self.model = sc.weather.model
        self.records = load_records(sc) if self.model == "file" else None
        if self.records is not None:
            check_coverage(sc, self.records)
        self._seed = rng_seed if rng_seed is not None else np.random.SeedSequence(sc.seed)
        self._hour0 = sc.start_timestamp().tz_convert("UTC").floor("h")
        self._start = sc.start_timestamp()
        from .faults import FaultSchedule

        self._faults = FaultSchedule.from_scenario(sc)
        self._states: np.ndarray | None = None
        if self.model == "clouds":
            n_hours = int(np.ceil(sc.simulation.duration_days * 24)) + 48
            chain_seed, self._day_seed = self._seed.spawn(2)
            self._states = markov_states(np.asarray(sc.weather.clouds.transition_per_hour), n_hours,
                                         np.random.default_rng(chain_seed))

    def day(self, centres: pd.DatetimeIndex, step_s: float, day_starts: list[int] | None = None) -> SunSky:
        """The sky at ``centres``: one simulated day, or several whose first steps are at the
        indices ``day_starts`` (the clouds are drawn a day at a time, seeded by the day)."""
        sc = self.sc
        sp = sun_position(sc, centres)
        extra = pvlib.irradiance.get_extra_radiation(centres)  # (once: the clear sky needs it too)
        cs = clear_sky(sc, centres, sp, extra)
        zen = sp["apparent_zenith"].to_numpy(dtype=float)
        ghi_cs, dni_cs = cs["ghi"].to_numpy(dtype=float), cs["dni"].to_numpy(dtype=float)
        n = len(centres)
        tair = np.full(n, sc.weather.air_temperature_c)
        wind = np.full(n, sc.weather.wind_speed_m_s)
        if self.model == "clearsky":
            ghi, dni = ghi_cs, dni_cs
            dhi = cs["dhi"].to_numpy(dtype=float)
        else:
            if self.model == "clouds":
                bounds = list(day_starts or [0]) + [n]
                parts = [self._cloud_indices(centres[a:b], step_s) for a, b in zip(bounds[:-1], bounds[1:])]
                kt = np.concatenate([q[0] for q in parts])
                kb = np.concatenate([q[1] for q in parts])
            else:
                kt, kb, t_file, w_file = self._file_indices(centres)
                tair = np.where(np.isfinite(t_file), t_file, tair)
                wind = np.where(np.isfinite(w_file), w_file, wind)
            ghi, dni, dhi = _compose(kt, kb, ghi_cs, dni_cs, zen)
        if self._faults.overcast:  # injected overcast: the global index forced, all of it diffuse
            forced = self._faults.overcast_index((centres - self._start).total_seconds().to_numpy())
            hit = np.isfinite(forced)
            if hit.any():
                ghi = np.where(hit, forced * ghi_cs, ghi)
                dni = np.where(hit, 0.0, dni)
                dhi = np.where(hit, ghi, dhi)
        dni_extra = np.asarray(extra, dtype=float)
        return SunSky(times=centres, azimuth_deg=sp["azimuth"].to_numpy(dtype=float),
                      elevation_deg=sp["apparent_elevation"].to_numpy(dtype=float), zenith_deg=zen,
                      ghi_w_m2=ghi, dni_w_m2=dni, dhi_w_m2=dhi, dni_extra_w_m2=dni_extra,
                      air_temperature_c=tair, wind_speed_m_s=wind)

    # -- clouds --
    def _cloud_indices(self, centres: pd.DatetimeIndex, step_s: float) -> tuple[np.ndarray, np.ndarray]:
        p: Clouds = self.sc.weather.clouds
        utc = centres.tz_convert("UTC")
        hours = np.floor((utc - self._hour0).total_seconds().to_numpy() / 3600.0).astype(np.int64)
        hours = np.clip(hours, 0, self._states.size - 1)
        state = self._states[hours]
        # a child seed per simulated day (by the day of the first centre), so days are independent
        day_no = int(hours[0] // 24) if hours.size else 0
        rng = np.random.default_rng(np.random.SeedSequence(self._day_seed.entropy,
                                                           spawn_key=self._day_seed.spawn_key + (day_no,)))
        visible = sun_visible(len(centres), step_s, p.broken_sun_fraction, p.broken_cycle_s, rng)
        kt = np.select([state == 0, state == 2, visible], [p.clear_index, p.overcast_index, p.broken_visible_index],
                       p.broken_obscured_index)
        kb = np.select([state == 0, state == 2, visible], [p.clear_index, 0.0, 1.0], 0.0)
        if p.noise_sd > 0:
            kt = kt + rng.normal(0.0, p.noise_sd, kt.size)
        return np.clip(kt, 0.0, MAX_INDEX), kb

    # -- files --
    def _window(self, t0: pd.Timestamp, t1: pd.Timestamp) -> tuple[pd.DatetimeIndex, np.ndarray]:
        """Indices of the records whose intervals reach into ``[t0, t1]``, as (starts, row numbers)."""
        rec = self.records
        if not rec.typical:
            i0 = max(int(rec.start_utc.searchsorted(t0, side="right")) - 1, 0)
            i1 = min(int(rec.start_utc.searchsorted(t1, side="right")), len(rec.start_utc))
            rows = np.arange(i0, i1)
            return rec.start_utc[rows], rows
        # typical year: for each calendar year touched, relabel the records with that year
        off = pd.Timedelta(seconds=rec.utc_offset_s)
        local = rec.start_utc + off
        m, d = local.month.to_numpy(), local.day.to_numpy()
        h, mi = local.hour.to_numpy(), local.minute.to_numpy()
        base = np.flatnonzero(~((m == 2) & (d == 29)))
        feb28 = np.flatnonzero((m == 2) & (d == 28))
        starts, rows = [], []
        for year in range((t0 + off).year - 1, (t1 + off).year + 2):
            leap = pd.Timestamp(year=year, month=1, day=1).is_leap_year
            r = np.concatenate([base, feb28]) if leap else base
            dd = np.concatenate([d[base], np.full(feb28.size, 29)]) if leap else d[base]
            ts = pd.to_datetime(pd.DataFrame({"year": year, "month": m[r], "day": dd, "hour": h[r], "minute": mi[r]}))
            ts = pd.DatetimeIndex(ts).tz_localize("UTC") - off
            sel = (ts >= t0 - pd.Timedelta(hours=3)) & (ts <= t1 + pd.Timedelta(hours=3))
            starts.append(ts[sel])
            rows.append(r[sel])
        st = starts[0].append(starts[1:])
        rw = np.concatenate(rows)
        order = np.argsort(st.asi8, kind="stable")
        st, rw = st[order], rw[order]
        keep = ~st.duplicated()
        return st[keep], rw[keep]

    def _file_indices(self, centres: pd.DatetimeIndex) -> tuple[np.ndarray, ...]:
        rec = self.records
        sc = self.sc
        utc = centres.tz_convert("UTC")
        span = pd.Timedelta(seconds=2 * rec.interval_s)
        starts, rows = self._window(utc[0] - span, utc[-1] + span)
        dt = pd.Timedelta(seconds=rec.interval_s)
        ghi = rec.ghi_w_m2[rows]
        dni, dhi = rec.dni_w_m2[rows], rec.dhi_w_m2[rows]
        # interval means of the clear sky: 12 samples across each record's interval
        ghi_cs, dni_cs = interval_mean_clear_sky(sc, starts, rec.interval_s)
        if not np.isfinite(dni).all():
            mid = starts + dt / 2
            zen_mid = sun_position(sc, mid)["apparent_zenith"].to_numpy(dtype=float)
            cosz = np.cos(np.radians(zen_mid))
            with np.errstate(divide="ignore", invalid="ignore"):
                closure = np.where(cosz > 0.05, (ghi - dhi) / cosz, 0.0)  # DNI = (GHI - DHI) / cos z
            split = decompose_dni(ghi, zen_mid, mid, sc.weather.decomposition)
            dni = np.where(np.isfinite(dni), dni, np.where(np.isfinite(closure), np.maximum(closure, 0.0), split))
        kt = _index(ghi, ghi_cs)
        kb = _index(dni, dni_cs)
        x = ((starts + dt / 2) - utc[0]).total_seconds().to_numpy()
        xq = (utc - utc[0]).total_seconds().to_numpy()
        out_t = np.interp(xq, x, _fill_nearest(rec.air_temperature_c[rows]))
        out_w = np.interp(xq, x, _fill_nearest(rec.wind_speed_m_s[rows]))
        return np.interp(xq, x, kt), np.interp(xq, x, kb), out_t, out_w


def _fill_nearest(a: np.ndarray) -> np.ndarray:
    """NaNs replaced by the nearest finite value (all-NaN stays NaN)."""
    a = np.asarray(a, dtype=float)
    ok = np.isfinite(a)
    if ok.all() or not ok.any():
        return a
    idx = np.arange(a.size)
    near = np.interp(idx, idx[ok], idx[ok])
    return a[np.round(near).astype(np.int64)]


def _index(measured: np.ndarray, clear: np.ndarray) -> np.ndarray:
    """Clear-sky index per record, where the clear sky gives enough light; nearest elsewhere."""
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(clear > MIN_CLEAR_SKY_W_M2, measured / clear, np.nan)
    k = _fill_nearest(np.clip(k, 0.0, MAX_INDEX))
    return np.nan_to_num(k, nan=1.0)


def _compose(kt: np.ndarray, kb: np.ndarray, ghi_cs: np.ndarray, dni_cs: np.ndarray,
             zenith_deg: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """GHI = kt * GHI_cs, DNI = kb * DNI_cs, DHI = GHI - DNI cos(z), with DNI cut so DHI >= 0."""
    cosz = np.maximum(np.cos(np.radians(zenith_deg)), 0.0)
    ghi = np.maximum(kt * ghi_cs, 0.0)
    dni = np.maximum(kb * dni_cs, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        dni = np.where(dni * cosz > ghi, np.where(cosz > 0, ghi / cosz, 0.0), dni)
    dhi = np.maximum(ghi - dni * cosz, 0.0)
    return ghi, dni, dhi


def decompose_dni(ghi: np.ndarray, zenith_deg: np.ndarray, times: pd.DatetimeIndex, model: str) -> np.ndarray:
    """DNI from GHI with pvlib's Erbs or DIRINT decomposition (hourly data)."""
    if model == "dirint":
        dni = pvlib.irradiance.dirint(pd.Series(ghi, index=times), zenith_deg, times)
    else:
        dni = pvlib.irradiance.erbs(ghi, zenith_deg, times)["dni"]
    return np.nan_to_num(np.asarray(dni, dtype=float), nan=0.0)


# ---- the cloud processes ------------------------------------------------------------------------
def markov_states(transition: np.ndarray, n: int, rng: np.random.Generator, start: int | None = None) -> np.ndarray:
    """``n`` states of a Markov chain (start drawn from its stationary distribution)."""
    P = np.asarray(transition, dtype=float)
    cum = np.cumsum(P, axis=1)
    cum[:, -1] = 1.0
    if start is None:
        start = int(np.searchsorted(np.cumsum(stationary_distribution(P)), rng.random(), side="right"))
    u = rng.random(n)
    out = np.empty(n, dtype=np.int8)
    s = min(start, P.shape[0] - 1)
    for i in range(n):  # a few thousand hourly draws; a loop is clearer than any trick
        out[i] = s
        s = min(int(np.searchsorted(cum[s], u[i], side="right")), P.shape[0] - 1)
    return out


def stationary_distribution(transition: np.ndarray) -> np.ndarray:
    """pi with pi P = pi, sum 1 (the left eigenvector for eigenvalue 1)."""
    P = np.asarray(transition, dtype=float)
    w, v = np.linalg.eig(P.T)
    pi = np.real(v[:, np.argmin(np.abs(w - 1.0))])
    return pi / pi.sum()


def sun_visible(n: int, step_s: float, sun_fraction: float, cycle_s: float, rng: np.random.Generator) -> np.ndarray:
    """Two-state (visible / obscured) sun at ``n`` steps: exponential dwell times with means
    ``f * cycle`` and ``(1 - f) * cycle``; the start is visible with probability ``f``."""
    if sun_fraction >= 1.0:
        return np.ones(n, dtype=bool)
    if sun_fraction <= 0.0:
        return np.zeros(n, dtype=bool)
    means = (sun_fraction * cycle_s, (1.0 - sun_fraction) * cycle_s)
    total = n * step_s
    out = np.zeros(n, dtype=bool)
    t = 0.0
    vis = rng.random() < sun_fraction
    edges = np.arange(n) * step_s + step_s / 2.0  # step centres
    while t < total:
        dur = rng.exponential(means[0] if vis else means[1])
        if vis:
            out[(edges >= t) & (edges < t + dur)] = True
        t += dur
        vis = not vis
    return out


def calibrate_clouds(path: str | Path, linke_turbidity: float = 3.0, clear_above: float = 0.8,
                     overcast_below: float = 0.4, visible_index: float = 1.05,
                     obscured_index: float = 0.35) -> dict[str, object]:
    """Estimate ``weather.clouds`` parameters from a TMY file's hourly clear-sky index.

    Daylight hours (interval-mean clear-sky GHI above 50 W/m2) are classified by
    ``k_t = GHI / GHI_cs``: clear above ``clear_above``, overcast below ``overcast_below``,
    broken between. Transitions are counted between consecutive daylight hours of a day;
    ``clear_index`` and ``overcast_index`` are the classes' mean k_t, and the broken hours'
    mean fixes ``broken_sun_fraction`` through ``f * visible + (1 - f) * obscured``.
    """
    rec = read_weather(path)
    if rec.latitude_deg is None:
        raise ValueError("calibration needs a TMY3, TMY2 or EPW file (with the site in its header)")
    sc = Scenario.model_validate({"site": {"latitude_deg": rec.latitude_deg, "longitude_deg": rec.longitude_deg,
                                           "altitude_m": rec.altitude_m or 0.0, "timezone": "UTC"},
                                  "weather": {"linke_turbidity": linke_turbidity}})
    ghi_cs, _ = interval_mean_clear_sky(sc, rec.start_utc, rec.interval_s)
    day = ghi_cs > 50.0
    kt = np.where(day, rec.ghi_w_m2 / np.where(day, ghi_cs, 1.0), np.nan)
    state = np.where(kt >= clear_above, 0, np.where(kt < overcast_below, 2, 1))
    counts = np.zeros((3, 3))
    for i in range(len(kt) - 1):
        if day[i] and day[i + 1]:
            counts[state[i], state[i + 1]] += 1
    P = counts / counts.sum(axis=1, keepdims=True)
    mean_k = [float(np.nanmean(np.where(day & (state == s), kt, np.nan))) for s in range(3)]
    f = (mean_k[1] - obscured_index) / (visible_index - obscured_index)
    return {"transition_per_hour": np.round(P, 3).tolist(), "clear_index": round(min(mean_k[0], MAX_INDEX), 2),
            "overcast_index": round(mean_k[2], 2), "broken_sun_fraction": round(float(np.clip(f, 0, 1)), 2),
            "hours": int(day.sum()), "fraction": np.round(np.bincount(state[day], minlength=3) / day.sum(), 3).tolist()}


def sun_and_clear_sky(sc: Scenario, times: pd.DatetimeIndex) -> SunSky:
    """Solar position and Ineichen clear-sky GHI/DNI/DHI at ``times`` (whatever ``weather.model``)."""
    clear = sc.model_copy(update={"weather": sc.weather.model_copy(update={"model": "clearsky"})})
    return Sky(clear).day(pd.DatetimeIndex(times), 60.0)
