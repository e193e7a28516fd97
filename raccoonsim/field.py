"""The power field: available panel MPP power on a time x wire-position grid, a day at a time.

    E_poa(t, s) = E_beam(t) * T_beam(sun(t), s) + E_sky(t) * SVF(s) + E_ground(t)
    T_cell(t, s) = Faiman(E_poa, T_air, wind)
    pv_mpp_w(t, s) = PVWatts(E_poa, T_cell, P_stc, gamma)

Open-sky components from :mod:`raccoonsim.solar`, canopy factors from :mod:`raccoonsim.canopy`.
Ground-reflected light is left unshaded (it is zero on a horizontal panel). Values on the
grid are evaluated at interval centres, so ``pv_mpp_w[k]`` stands for the mean over
``[t_k, t_k + step)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import canopy as canopy_mod
from . import solar
from .scenario import Scenario


@dataclass(frozen=True)
class DayField:
    """One day of the power field. ``t0_s`` is the day's start in seconds since the run's start."""

    day: int
    t0_s: float
    step_s: float
    times: pd.DatetimeIndex  # interval starts, tz-aware
    positions_m: np.ndarray  # (n_x,)
    pv_mpp_w: np.ndarray  # (n_t, n_x)
    sun_elevation_deg: np.ndarray  # (n_t,)

    @property
    def n_steps(self) -> int:
        return self.pv_mpp_w.shape[0]


def wire_positions_m(length_m: float, spacing_m: float) -> np.ndarray:
    """Positions from 0 to ``length_m`` inclusive, at most ``spacing_m`` apart, evenly spaced."""
    n = int(np.ceil(length_m / spacing_m - 1e-9)) + 1
    return np.linspace(0.0, length_m, n)


class PowerField:
    """Builds the canopy once, then yields the field one day at a time."""

    def __init__(self, sc: Scenario, canopy_rng: np.random.Generator):
        self.sc = sc
        self.start = sc.start_timestamp()
        self.step_s = sc.simulation.step_s
        self.steps_per_day = int(round(86400.0 / self.step_s))
        self.positions_m = wire_positions_m(sc.wire.length_m, sc.simulation.position_step_m)
        self.points_xyz = canopy_mod.wire_points_xyz(sc.wire, self.positions_m)
        if sc.canopy.source == "synthetic":
            self.raster = canopy_mod.synthetic_canopy(sc.canopy, sc.wire, canopy_rng)
        else:
            self.raster = None
        self.sky_view = canopy_mod.sky_view_fraction(self.raster, self.points_xyz)
        self.shading = canopy_mod.ShadingTable(self.raster, self.points_xyz)

    @property
    def total_steps(self) -> int:
        """Grid steps in the run: the duration rounded down to whole steps."""
        return int(np.floor(self.sc.simulation.duration_days * 86400.0 / self.step_s + 1e-9))

    @property
    def end_s(self) -> float:
        return self.total_steps * self.step_s

    def n_days(self) -> int:
        return -(-self.total_steps // self.steps_per_day)

    def day(self, day: int) -> DayField:
        """The field for simulated day ``day`` (0-based), truncated at the run's end."""
        total_steps = self.total_steps
        k0 = day * self.steps_per_day
        n = min(self.steps_per_day, total_steps - k0)
        offsets = (k0 + np.arange(n)) * self.step_s
        starts = self.start + pd.to_timedelta(offsets, unit="s")
        centres = starts + pd.Timedelta(seconds=self.step_s / 2.0)
        return self.field_at(pd.DatetimeIndex(centres), day, float(k0 * self.step_s), pd.DatetimeIndex(starts))

    def field_at(self, centres: pd.DatetimeIndex, day: int = 0, t0_s: float = 0.0,
                 starts: pd.DatetimeIndex | None = None) -> DayField:
        sc = self.sc
        sun = solar.sun_and_clear_sky(sc, centres)
        poa = solar.plane_of_array(sun, sc.panel.tilt_deg, sc.panel.azimuth_deg, sc.weather.albedo)
        t_beam = self.shading.lookup(sun.azimuth_deg, sun.elevation_deg)  # (n_t, n_x)
        e_poa = (poa.beam_w_m2[:, None] * t_beam + poa.sky_diffuse_w_m2[:, None] * self.sky_view[None, :]
                 + poa.ground_diffuse_w_m2[:, None])
        t_cell = solar.cell_temperature_c(e_poa, sc.weather.air_temperature_c, sc.weather.wind_speed_m_s)
        pv = solar.pv_dc_power_w(e_poa, t_cell, sc.panel.peak_power_w, sc.panel.gamma_per_c)
        return DayField(day=day, t0_s=t0_s, step_s=self.step_s,
                        times=starts if starts is not None else centres,
                        positions_m=self.positions_m, pv_mpp_w=pv, sun_elevation_deg=sun.elevation_deg)
