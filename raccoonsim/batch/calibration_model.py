"""The simulated log as a function of the calibration's parameter vector, and its least-squares fit.

The vector holds three kinds of parameter:

- scalar scenario keys (the leaf area density or index, the Linke turbidity), each in units of its
  ``scale``;
- the per-segment factors c_k of ``canopy.transmittance_correction``
  (:mod:`raccoonsim.environment.transmittance_correction`), each with a prior row
  ``sqrt(n0) P_k (c_k - 1)`` among the residuals: a ridge (Tikhonov) penalty that counts as n0
  readings of the segment's typical power P_k (the root mean square of its logged readings)
  saying "no correction", so that a segment with n_k readings moves about n_k / (n_k + n0) of
  the way to what they say and one with none stays at 1 (Hoerl & Kennard 1970, Technometrics
  12(1); the Bayesian reading: a normal prior on c_k centred on 1);
- the clear-sky index k_d of each log day with enough daylight readings
  (``weather.daily_clear_sky_index``).

A factor or a day touches only its own readings, so the finite-difference Jacobian perturbs
columns with disjoint rows together (the grouping of Curtis, Powell & Reid 1974, J. Inst. Maths
Applics 13): a fit of 15 segments and 5 days costs about as many evaluations a step as one of
two scalars. A field is built once per stand (the canopy's scalar values) and reused under
other skies (:meth:`~raccoonsim.environment.field.PowerField.with_sky`) and corrections
(:meth:`~raccoonsim.environment.field.PowerField.with_correction`).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..config.loading import load_scenario
from ..environment import transmittance_correction as correction_mod
from ..environment.field import PowerField, power_field
from ..hardware import mppt as mppt_mod
from ..hardware import sensors
from ..power.wire_field import FieldAlongWire
from ..schema.scenario import Scenario
from .robot_log import RobotLog

CORRECTION_KEY = "canopy.transmittance_correction"
CLOUD_KEY = "weather.daily_clear_sky_index"
#: n0: the prior of each correction factor weighs as much as this many readings at its segment's power
PRIOR_READINGS = 12.0
#: bounds of a correction factor and of a day's clear-sky index in the fit
CORRECTION_BOUNDS = (0.05, 5.0)
CLOUD_BOUNDS = (0.05, 1.0)


def simulate_field(pf: PowerField, sc: Scenario, log: RobotLog) -> tuple[np.ndarray, np.ndarray]:
    """The log's power column as the field ``pf`` of scenario ``sc`` gives it, and the sun's elevation
    at each reading [W], [deg] (:func:`raccoonsim.batch.calibration.simulate_log`)."""
    along = FieldAlongWire(pf.positions_m)
    out = np.zeros(len(log))
    elevation = np.zeros(len(log))
    days = log.step // pf.steps_per_day
    j, w = along.weights(log.position_m)
    for d in np.unique(days):
        rows = np.flatnonzero(days == d)
        f = pf.day(int(d))
        k = log.step[rows] - int(d) * pf.steps_per_day
        out[rows] = along.rows_at(f.pv_mpp_w, k, j[rows], w[rows])
        elevation[rows] = f.sun_elevation_deg[k]
    if log.kind == "reading":
        tracker = mppt_mod.MpptParams.from_scenario(sc.mppt, sc.panel)
        panel_w = np.asarray(mppt_mod.tracked_power_at_w(out, tracker), dtype=float)
        panel_v = np.where(panel_w > 0, np.asarray(tracker.panel_voltage_at(out), dtype=float), 0.0)
        out = sensors.mean_power_reading_w(panel_w, panel_v, sensors.Ina219Params.from_scenario(sc.sensor))
    return out, elevation


def local_dates(log: RobotLog, timezone: str) -> np.ndarray:
    """Each reading's local date at the site, ``YYYY-MM-DD``."""
    return np.asarray(log.time.tz_convert(timezone).strftime("%Y-%m-%d"))


@dataclass
class Layout:
    """Where each kind of parameter sits in the vector, and the fit's bounds and start."""

    scalars: list[Any]  # FreeParameter rows
    n_segments: int  # 0: no correction fitted
    dates: list[str]  # the days whose clear-sky index is fitted ([] : none)
    fixed: dict[str, Any]  # other overrides held fixed (a correction or a cloud dict from an earlier stage)

    @property
    def size(self) -> int:
        return len(self.scalars) + self.n_segments + len(self.dates)

    def parts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The vector's scalars (in their own units), correction factors and days' indices."""
        n_s, n_c = len(self.scalars), self.n_segments
        scales = np.array([p.scale for p in self.scalars])
        return x[:n_s] * scales, x[n_s:n_s + n_c], x[n_s + n_c:]

    def vector(self, values: np.ndarray, factors: np.ndarray, indices: np.ndarray) -> np.ndarray:
        scales = np.array([p.scale for p in self.scalars])
        return np.concatenate([np.asarray(values, float) / scales if len(self.scalars) else np.zeros(0),
                               np.asarray(factors, float), np.asarray(indices, float)])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        scales = np.array([p.scale for p in self.scalars])
        lo = np.concatenate([np.array([p.lower for p in self.scalars]) / scales if self.scalars else np.zeros(0),
                             np.full(self.n_segments, CORRECTION_BOUNDS[0]), np.full(len(self.dates), CLOUD_BOUNDS[0])])
        hi = np.concatenate([np.array([p.upper for p in self.scalars]) / scales if self.scalars else np.zeros(0),
                             np.full(self.n_segments, CORRECTION_BOUNDS[1]), np.full(len(self.dates), CLOUD_BOUNDS[1])])
        return lo, hi

    def overrides(self, x: np.ndarray, digits: int | None = None) -> dict[str, Any]:
        """The scenario keys the vector sets (``digits`` significant digits, or exact)."""
        def r(v: float) -> float:
            return float(v) if digits is None else float(f"{float(v):.{digits}g}")

        values, factors, indices = self.parts(np.asarray(x, dtype=float))
        out: dict[str, Any] = dict(self.fixed)
        out.update({p.key: r(v) for p, v in zip(self.scalars, values)})
        if self.n_segments:
            out[CORRECTION_KEY] = [r(c) for c in factors]
        if self.dates:
            out[CLOUD_KEY] = {d: r(min(k, 1.0)) for d, k in zip(self.dates, indices)}
        return out


class LogModel:
    """The simulated log at a parameter vector: ``power(x)`` [W] at the log's readings."""

    #: stands kept (each a canopy with its shading tables)
    KEEP = 4

    def __init__(self, base: Scenario, layout: Layout, log: RobotLog):
        self.base, self.layout, self.log = base, layout, log
        self._stands: OrderedDict[tuple, PowerField] = OrderedDict()
        self.evaluations = 0

    def scenario_at(self, x: np.ndarray) -> Scenario:
        """The scenario with the vector's values."""
        return load_scenario(self.base, self.layout.overrides(x))

    def field_at(self, sc: Scenario, x: np.ndarray) -> PowerField:
        """The power field of ``sc``, the scenario at ``x`` (a stand built once per canopy value)."""
        values, factors, _ = self.layout.parts(x)
        key = tuple(float(v) for p, v in zip(self.layout.scalars, values) if p.key.startswith("canopy."))
        key += tuple(sorted((k, repr(v)) for k, v in self.layout.fixed.items() if k.startswith("canopy.")
                            and k != CORRECTION_KEY))
        pf = self._stands.get(key)
        if pf is None:
            pf = power_field(sc)
            self._stands[key] = pf
            while len(self._stands) > self.KEEP:
                self._stands.popitem(last=False)
        else:
            self._stands.move_to_end(key)
        if pf.sc.weather != sc.weather:
            pf = pf.with_sky(sc)
        correction = sc.canopy.transmittance_correction
        return pf.with_correction(None if correction is None else np.asarray(correction, dtype=float))

    def power(self, x: np.ndarray, log: RobotLog | None = None) -> np.ndarray:
        """The simulated power column at ``x`` for the model's log (or ``log``)."""
        self.evaluations += 1
        sc = self.scenario_at(x)
        return simulate_field(self.field_at(sc, x), sc, self.log if log is None else log)[0]


def column_rows(layout: Layout, base: Scenario, log: RobotLog, positions_m: np.ndarray
                ) -> list[np.ndarray | None]:
    """For each column of the vector, the readings it can change (None: all of them)."""
    cols: list[np.ndarray | None] = [None] * len(layout.scalars)
    coupled = base.panel.tilt_deg > 0 and base.weather.albedo > 0  # the ground's light: the wire's mean
    if layout.n_segments:
        seg_m = base.canopy.transmittance_correction_segment_m
        along = FieldAlongWire(positions_m)
        j, _ = along.weights(log.position_m)
        left = correction_mod.segment_index(positions_m[j], seg_m, layout.n_segments)
        right = correction_mod.segment_index(positions_m[j + 1], seg_m, layout.n_segments)
        for k in range(layout.n_segments):
            cols.append(None if coupled else np.flatnonzero((left == k) | (right == k)))
    if layout.dates:
        dates = local_dates(log, base.site.timezone)
        cols.extend(np.flatnonzero(dates == d) for d in layout.dates)
    return cols


def segment_weights(layout: Layout, base: Scenario, log: RobotLog) -> tuple[np.ndarray, np.ndarray]:
    """Per segment: the readings in it n_k and the root mean square of their logged power P_k [W]
    (the log's overall where a segment has none)."""
    seg = correction_mod.segment_index(log.position_m, base.canopy.transmittance_correction_segment_m,
                                       layout.n_segments)
    n = np.bincount(seg, minlength=layout.n_segments).astype(float)
    sq = np.bincount(seg, weights=log.power_w ** 2, minlength=layout.n_segments)
    overall = float(np.sqrt(np.mean(log.power_w ** 2))) if len(log) else 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        p = np.where(n > 0, np.sqrt(sq / np.maximum(n, 1.0)), overall)
    return n, np.maximum(p, 1e-6)


def groups(cols: Sequence[np.ndarray | None], n_rows: int) -> list[list[int]]:
    """Columns with pairwise disjoint rows, greedily grouped (a column touching every row alone)."""
    out: list[tuple[list[int], np.ndarray]] = []
    for c, rows in enumerate(cols):
        if rows is None:
            out.append(([c], np.ones(n_rows, dtype=bool)))
            continue
        mask = np.zeros(n_rows, dtype=bool)
        mask[rows] = True
        for members, used in out:
            if not used.all() and not (used & mask).any():
                members.append(c)
                used |= mask
                break
        else:
            out.append(([c], mask))
    return [m for m, _ in out]


@dataclass(frozen=True)
class FitResult:
    """The optimum: the vector, the residuals and their Jacobian there, and how it ended."""

    x: np.ndarray
    fun: np.ndarray
    jac: np.ndarray
    message: str


def fit(model: LogModel, x0: np.ndarray, max_evaluations: int, step: float = 1e-3) -> FitResult:
    """Least squares over the readings and the correction's prior rows (module doc).

    ``scipy.optimize.least_squares`` (trust-region reflective, Branch, Coleman & Li 1999) with a
    forward-difference Jacobian (relative step ``step``) that perturbs the groups of
    :func:`groups` together.
    """
    from scipy.optimize import least_squares

    layout, log = model.layout, model.log
    lo, hi = layout.bounds()
    x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)
    if layout.n_segments:
        _, p_k = segment_weights(layout, model.base, log)
        prior = np.sqrt(PRIOR_READINGS) * p_k
    else:
        prior = np.zeros(0)
    n_s, n_c = len(layout.scalars), layout.n_segments
    cols = column_rows(layout, model.base, log, model.field_at(model.scenario_at(x0), x0).positions_m)
    grouped = groups(cols, len(log))
    memo: dict[bytes, np.ndarray] = {}

    def data(x: np.ndarray) -> np.ndarray:
        key = np.asarray(x, dtype=float).tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = model.power(x) - log.power_w
        return memo[key]

    def residuals(x: np.ndarray) -> np.ndarray:
        return np.concatenate([data(x), prior * (x[n_s:n_s + n_c] - 1.0)])

    def jacobian(x: np.ndarray) -> np.ndarray:
        f0 = data(x).copy()
        m = len(log)
        jac = np.zeros((m + n_c, x.size))
        h = step * np.maximum(1.0, np.abs(x))
        sign = np.where(x + h <= hi, 1.0, -1.0)
        for members in grouped:
            xp = x.copy()
            xp[members] += sign[members] * h[members]
            df = model.power(xp) - log.power_w - f0
            for c in members:
                rows = cols[c]
                if rows is None:
                    jac[:m, c] = df / (sign[c] * h[c])
                else:
                    jac[rows, c] = df[rows] / (sign[c] * h[c])
        for i in range(n_c):
            jac[m + i, n_s + i] = prior[i]
        memo.clear()
        memo[np.asarray(x, dtype=float).tobytes()] = f0
        return jac

    if x0.size == 0:
        r = residuals(x0)
        return FitResult(x0, r, np.zeros((r.size, 0)), "nothing to fit")
    if all(len(g) == 1 for g in grouped) and not n_c:  # scalars alone: scipy's own differences
        res = least_squares(residuals, x0, bounds=(lo, hi), method="trf", diff_step=step, x_scale=1.0,
                            max_nfev=max_evaluations)
    else:
        res = least_squares(residuals, x0, jac=jacobian, bounds=(lo, hi), method="trf", x_scale=1.0,
                            max_nfev=max_evaluations)
    return FitResult(res.x, res.fun, np.asarray(res.jac), str(res.message))
