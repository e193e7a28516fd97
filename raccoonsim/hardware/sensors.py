"""The INA219 power sensor on the panel: what the robot's policy reads.

Texas Instruments INA219 datasheet, SBOS448G (2015):

- Shunt-voltage ADC: register LSB 10 uV whatever the PGA; full scale +-40 mV x PGA gain
  (1, 2, 4, 8 -> 40, 80, 160, 320 mV), i.e. +-4000 x gain counts (two's complement,
  12 bits + sign at /1 up to 15 bits + sign at /8; the ADC itself is a 12-bit converter).
- Bus-voltage ADC: LSB 4 mV, full scale 16 V (4000 counts) or 32 V (8000 counts),
  unsigned. It measures IN- against ground: with the usual high-side wiring
  (panel+ -> IN+ -> shunt -> IN- -> load) that is the load side of the shunt.
- Current and power: Current = Shunt x Cal / 4096, Power = Current x Bus / 5000, i.e. the
  power register is the product of the current and bus readings.

Model of one reading (g the gain error, V_os the shunt offset, n_sh, n_bus seeded Gaussian
noise of rms ``shunt_noise``, ``bus_noise``):

    code_sh  = clip(round(((1 + g) I R_sh + V_os + n_sh) / 10 uV), -4000 gain, +4000 gain)
    code_bus = clip(round(((1 + g) V_bus + n_bus) / 4 mV), 0, V_range / 4 mV)
    V_sh = 10 uV code_sh,   V_bus' = 4 mV code_bus
    I' = V_sh / R_sh,       P' = V_bus' I'            (the INA219's power = current x bus)

``overflow`` is set when either code had to be clipped at its full scale (a negative bus
voltage reads 0 without the flag). The datasheet states no rounding convention; this model
rounds to the nearest LSB (ties to even; with noise they have zero probability). The
current and power registers' own LSB (set by the calibration register) is not modelled: the
robot's firmware is taken to compute I' and P' from the shunt and bus readings in floating
point, as above. ``model: ideal`` passes the truth through.

The datasheet's typical errors (offset +-10 uV, gain +-0.2 %) are the scenario's defaults;
the noise levels are assumptions (``raccoonsim.scenario.Sensor``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..schema.scenario import Sensor

SHUNT_LSB_V = 10e-6  # [V] shunt-voltage register LSB (datasheet)
BUS_LSB_V = 4e-3  # [V] bus-voltage register LSB (datasheet)
SHUNT_FS_GAIN1_V = 0.040  # [V] shunt full scale at PGA gain 1 (datasheet)


@dataclass(frozen=True)
class Ina219Params:
    """INA219 configuration and errors, in SI units (V, ohm, fraction)."""

    model: str = "ina219"  # "ina219" or "ideal"
    shunt_ohm: float = 0.1
    pga_gain: int = 8
    bus_range_v: float = 16.0
    shunt_offset_v: float = 10e-6
    gain_error: float = 0.002
    shunt_noise_v: float = 5e-6
    bus_noise_v: float = 2e-3

    @classmethod
    def from_scenario(cls, s: Sensor) -> Ina219Params:
        return cls(s.model, float(s.shunt_ohm), int(s.pga_gain), float(s.bus_range_v), s.shunt_offset_uv * 1e-6,
                   float(s.gain_error), s.shunt_noise_uv * 1e-6, s.bus_noise_mv * 1e-3)

    @property
    def shunt_full_scale_v(self) -> float:
        """+-40 mV x PGA gain."""
        return SHUNT_FS_GAIN1_V * self.pga_gain

    @cached_property  # (read twice per reading: computed once; a frozen dataclass keeps it)
    def shunt_max_code(self) -> int:
        """Largest shunt-register magnitude: 4000 x gain."""
        return round(self.shunt_full_scale_v / SHUNT_LSB_V)

    @cached_property
    def bus_max_code(self) -> int:
        """Largest bus-register value: 4000 (16 V) or 8000 (32 V)."""
        return round(self.bus_range_v / BUS_LSB_V)


@dataclass(frozen=True)
class Reading:
    """One reading (floats) or many (arrays): bus and shunt voltages [V], current [A], power [W]."""

    bus_v: float | np.ndarray
    shunt_v: float | np.ndarray
    current_a: float | np.ndarray
    power_w: float | np.ndarray
    overflow: bool | np.ndarray


class Ina219:
    """An INA219 with its own seeded noise stream.

    Each :meth:`read_many` call draws the shunt noise for all its readings, then the bus
    noise; :meth:`read` is :meth:`read_many` of one reading. The same generator state gives
    the same readings. ``model: ideal`` draws nothing.
    """

    def __init__(self, params: Ina219Params, rng: np.random.Generator):
        self.params = params
        self.rng = rng

    @classmethod
    def from_scenario(cls, s: Sensor, rng: np.random.Generator) -> Ina219:
        return cls(Ina219Params.from_scenario(s), rng)

    def read_many(self, voltage_v, current_a) -> Reading:
        """Readings of bus voltage ``voltage_v`` [V] (at IN-) and current ``current_a`` [A] (arrays broadcast)."""
        p = self.params
        v, i = np.broadcast_arrays(np.asarray(voltage_v, dtype=float), np.asarray(current_a, dtype=float))
        if p.model == "ideal":
            return Reading(v.copy(), i * p.shunt_ohm, i.copy(), v * i, np.zeros(v.shape, dtype=bool))
        n_sh = self.rng.normal(0.0, p.shunt_noise_v, v.shape)
        n_bus = self.rng.normal(0.0, p.bus_noise_v, v.shape)
        g = 1.0 + p.gain_error
        code_sh = np.rint((g * i * p.shunt_ohm + p.shunt_offset_v + n_sh) / SHUNT_LSB_V)
        code_bus = np.rint((g * v + n_bus) / BUS_LSB_V)
        over = (np.abs(code_sh) > p.shunt_max_code) | (code_bus > p.bus_max_code)
        code_sh = np.clip(code_sh, -p.shunt_max_code, p.shunt_max_code)
        code_bus = np.clip(code_bus, 0, p.bus_max_code)
        shunt_v = code_sh * SHUNT_LSB_V
        bus_v = code_bus * BUS_LSB_V
        cur = shunt_v / p.shunt_ohm
        return Reading(bus_v, shunt_v, cur, bus_v * cur, over)

    def read(self, voltage_v: float, current_a: float) -> Reading:
        """One reading, as floats."""
        r = self.read_many(np.asarray([voltage_v], dtype=float), np.asarray([current_a], dtype=float))
        return Reading(float(r.bus_v[0]), float(r.shunt_v[0]), float(r.current_a[0]), float(r.power_w[0]),
                       bool(r.overflow[0]))


def shunt_loss_w(panel_power_w, panel_voltage_v, params: Ina219Params):
    """I^2 R dissipated in the shunt between the panel and the charger, I = P / V_panel.

    Zero for the ``ideal`` sensor (no shunt) and where the panel gives no voltage. Floats give
    a float, arrays an array.
    """
    r = params.shunt_ohm if params.model == "ina219" else 0.0
    if np.ndim(panel_power_w) == 0 and np.ndim(panel_voltage_v) == 0:
        v = float(panel_voltage_v)
        return (float(panel_power_w) / v) ** 2 * r if v > 0 else 0.0
    p = np.asarray(panel_power_w, dtype=float)
    v = np.asarray(panel_voltage_v, dtype=float)
    cur = np.divide(p, v, out=np.zeros(np.broadcast(p, v).shape), where=v > 0)
    return cur * cur * r


def read_panel_power(sensor: Ina219, panel_power_w, panel_voltage_v, high_side: bool = True):
    """The power the robot reads while the panel delivers ``panel_power_w`` at ``panel_voltage_v``.

    I = P / V_panel (0 where V_panel <= 0). With the INA219 (``high_side``, the usual wiring
    panel+ -> IN+ -> shunt -> IN- -> charger), the bus ADC sees IN-, i.e.
    V_bus = V_panel - I R_sh, so even an error-free INA219 reads P - I^2 R_sh, the power that
    passes the shunt (at the defaults, 2 W at 5.97 V: 0.335 A, 11 mW or 0.56 % less). The
    ``ideal`` sensor reads the panel power itself. Floats give a float, arrays an array.
    """
    if isinstance(panel_power_w, float) and isinstance(panel_voltage_v, float):  # one reading: floats
        return _read_one(sensor, panel_power_w, panel_voltage_v, high_side)
    p = np.asarray(panel_power_w, dtype=float)
    v = np.asarray(panel_voltage_v, dtype=float)
    cur = np.divide(p, v, out=np.zeros(np.broadcast(p, v).shape), where=v > 0)
    if sensor.params.model == "ideal":
        out = np.broadcast_to(p, cur.shape).astype(float)
    else:
        v_bus = v - cur * sensor.params.shunt_ohm if high_side else v
        out = sensor.read_many(v_bus, cur).power_w
    return float(out) if out.ndim == 0 else out


def _read_one(sensor: Ina219, p: float, v: float, high_side: bool) -> float:
    """``read_panel_power`` of one reading in float arithmetic: the same expressions, and the
    same draws from the generator (``normal()`` of one value equals ``normal(size=1)``)."""
    cur = p / v if v > 0 else 0.0
    q = sensor.params
    if q.model == "ideal":
        return p
    v_bus = v - cur * q.shunt_ohm if high_side else v
    # normal(0, s) is 0 + s * standard_normal() in numpy's Generator (the same draw, the same
    # number); the method without loc and scale costs half as much
    z = sensor.rng.standard_normal
    n_sh = 0.0 + q.shunt_noise_v * z()
    n_bus = 0.0 + q.bus_noise_v * z()
    g = 1.0 + q.gain_error
    code_sh = round((g * cur * q.shunt_ohm + q.shunt_offset_v + n_sh) / SHUNT_LSB_V)  # half to even, as np.rint
    code_bus = round((g * v_bus + n_bus) / BUS_LSB_V)
    code_sh = min(max(code_sh, -q.shunt_max_code), q.shunt_max_code)
    code_bus = min(max(code_bus, 0), q.bus_max_code)
    shunt_v = code_sh * SHUNT_LSB_V
    bus_v = code_bus * BUS_LSB_V
    return float(bus_v * (shunt_v / q.shunt_ohm))
