"""The unshaded panel's annual DC energy against NREL's PVWatts v8 (PySAM), on pvlib's TMY3 file of Sand Point AK.

The comparison itself is ``benchmarks/pvwatts_v8.py`` (its docstring says what is set equal and
what still differs; it runs three climates). Here the hardest of them, Sand Point AK (the low
sun, high air masses and mostly diffuse light of 55 deg N), horizontal and tilted: with the
panel configured as v8's standard module (the CS1H-320MS single-diode model, De Soto's air-mass
modifier, SAM's NOCT cell temperature and De Soto cover) the annual DC energy is within 1 % of
v8's (-0.08 and -0.32 %); the plane of array within 1 % (-0.26 and -0.55 %); the rest of the
chain within 0.5 % once our plane of array is scaled to v8's (+0.17 and +0.23 %).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("PySAM.Pvwattsv8")

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("pvwatts_v8_bench", ROOT / "benchmarks" / "pvwatts_v8.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


BENCH = _bench()


@pytest.mark.parametrize("tilt", BENCH.TILTS)
def test_annual_dc_energy_agrees_with_pvwatts_v8(tilt):
    c = BENCH.comparison(BENCH.DATA / BENCH.FILES["Sand Point AK"], tilt, before=False)
    assert 500 < c["v8"] < 2000  # kWh a year from 1 kW: the run is real
    assert c["ours"] / c["v8"] - 1 == pytest.approx(0.0, abs=0.01)
    assert c["poa"] == pytest.approx(1.0, abs=0.01)
    assert c["chain"] == pytest.approx(1.0, abs=0.005)
