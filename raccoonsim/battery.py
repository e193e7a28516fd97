"""The 2-cell battery pack: OCV(SOC), series resistance, coulomb counting, limits.

Sign convention (stated once here, repeated wherever a signed power is taken):
**positive battery power and current charge the battery.**

Model (first version, an R_int equivalent circuit; e.g. Plett, *Battery Management
Systems* vol. 1, 2015, ch. 2):

    V = OCV(SOC) + I * R0                     terminal voltage
    P = V * I = OCV * I + I^2 * R0            terminal power
    I = (-OCV + sqrt(OCV^2 + 4 R0 P)) / (2 R0)  solved for a requested terminal power
    dSOC/dt = I / (3600 * Q)                   coulomb counting, Q in Ah
    E_stored(SOC) = 3600 * Q * integral_0^SOC OCV(s) ds   [J]

so over a step the terminal energy splits into the change of stored energy plus the I^2 R0
loss, exactly if OCV is taken at the step's mean SOC; the midpoint step used here estimates
that mean from a first guess of the current, which leaves an error of second order in dt
(about 3e-5 of the step's energy for a one-hour step, 1e-9 for the engine's minute steps).
OCV(SOC) is the piecewise-linear table ``data/ocv_2s_li_ion.csv`` spanning 4.0-8.2 V.

Limits
    charging: current <= ``max_charge_current_a`` (CC), terminal voltage <= ``v_max`` (CV:
    the current tapers as OCV rises), SOC <= 1; the caller curtails the harvest to match.
    discharging: terminal voltage >= ``v_min`` and SOC >= 0; a request that breaks either
    is infeasible, and the caller sheds the loads (a brownout).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from .scenario import Battery

_DATA = "ocv_2s_li_ion.csv"


def load_ocv_table() -> tuple[np.ndarray, np.ndarray]:
    """(soc, ocv_v) knots of the packaged OCV table."""
    text = resources.files("raccoonsim").joinpath("data", _DATA).read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line and not line.startswith("#")]
    assert rows[0].strip() == "soc,ocv_v", "unexpected OCV table header"
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    return data[:, 0], data[:, 1]


@dataclass(frozen=True)
class BatteryParams:
    capacity_ah: float
    v_max: float
    v_min: float
    r0_ohm: float
    max_charge_current_a: float
    restart_soc: float
    soc_knots: tuple[float, ...]
    ocv_knots_v: tuple[float, ...]

    @classmethod
    def from_scenario(cls, b: Battery) -> "BatteryParams":
        s, v = load_ocv_table()
        # Stretch the table's voltage axis onto the configured window, so SOC 0 is v_min
        # and SOC 1 is v_max when they differ from the defaults (4.0-8.2 V).
        v = b.v_min + (v - v[0]) * (b.v_max - b.v_min) / (v[-1] - v[0])
        return cls(b.capacity_ah, b.v_max, b.v_min, b.internal_resistance_ohm, b.max_charge_current_a,
                   b.restart_soc, tuple(s), tuple(v))

    @property
    def charge_c(self) -> float:
        """Capacity in coulombs."""
        return self.capacity_ah * 3600.0


def ocv_v(soc, p: BatteryParams):
    """Open-circuit voltage [V] at ``soc`` (piecewise-linear table, clamped to 0..1)."""
    return np.interp(soc, p.soc_knots, p.ocv_knots_v)


def stored_energy_wh(soc, p: BatteryParams):
    """Energy stored above SOC 0: Q * integral_0^soc OCV(s) ds, exact for the linear table."""
    s = np.asarray(p.soc_knots)
    v = np.asarray(p.ocv_knots_v)
    seg = np.diff(s)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * seg)])
    x = np.clip(np.asarray(soc, dtype=float), 0.0, 1.0)
    k = np.clip(np.searchsorted(s, x, side="right") - 1, 0, len(s) - 2)
    d = x - s[k]
    slope = (v[k + 1] - v[k]) / seg[k]
    return p.capacity_ah * (cum[k] + v[k] * d + 0.5 * slope * d * d)


def current_for_power_a(ocv: float, r0_ohm: float, power_w: float) -> float:
    """Current that makes terminal power ``power_w`` (positive charges); NaN if impossible.

    Root of R0 I^2 + OCV I - P = 0 nearer zero; for discharge beyond OCV^2 / (4 R0) there is
    none (the pack cannot deliver that much).
    """
    if r0_ohm <= 0.0:
        return power_w / ocv
    disc = ocv * ocv + 4.0 * r0_ohm * power_w
    if disc < 0.0:
        return math.nan
    # numerically stable form of (-OCV + sqrt(disc)) / (2 R0)
    return 2.0 * power_w / (ocv + math.sqrt(disc))


@dataclass(frozen=True)
class StepResult:
    soc: float  # SOC at the end of the step
    current_a: float  # positive charges
    voltage_v: float  # terminal voltage during the step
    power_w: float  # accepted terminal power, positive charges
    loss_w: float  # I^2 R0
    feasible: bool  # False: a discharge request the pack cannot meet (brownout)
    limited: bool  # True: a charge request was cut by CC, CV or a full pack


def step(soc: float, power_w: float, dt_s: float, p: BatteryParams) -> StepResult:
    """Advance the pack by ``dt_s`` under a requested terminal power (positive charges).

    Midpoint rule: the current is solved with OCV at the step's mean SOC, so
    P * dt = (E_stored(end) - E_stored(start)) + I^2 R0 dt to second order in dt.
    """
    q = p.charge_c
    r = p.r0_ohm
    ocv0 = float(ocv_v(soc, p))
    i0 = current_for_power_a(ocv0, r, power_w)
    if math.isnan(i0):
        return StepResult(soc, 0.0, ocv0, 0.0, 0.0, False, False)
    ocv_mid = float(ocv_v(soc + 0.5 * i0 * dt_s / q, p))
    i = current_for_power_a(ocv_mid, r, power_w)
    if math.isnan(i):
        return StepResult(soc, 0.0, ocv0, 0.0, 0.0, False, False)
    limited = False
    if i > 0.0:
        i_cv = (p.v_max - ocv_mid) / r if r > 0 else (math.inf if ocv_mid < p.v_max else 0.0)
        i_full = (1.0 - soc) * q / dt_s
        i_max = max(0.0, min(p.max_charge_current_a, i_cv, i_full))
        if i > i_max:
            i, limited = i_max, True
            # re-centre OCV on the step the clipped current really takes
            ocv_mid = float(ocv_v(soc + 0.5 * i * dt_s / q, p))
    elif i < 0.0:
        v = ocv_mid + i * r
        if v < p.v_min or soc + i * dt_s / q < 0.0:
            return StepResult(soc, 0.0, ocv0, 0.0, 0.0, False, False)
    v = ocv_mid + i * r
    new_soc = min(1.0, max(0.0, soc + i * dt_s / q))
    return StepResult(new_soc, i, v, v * i, i * i * r, True, limited)
