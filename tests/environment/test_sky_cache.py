"""The sky cache: a chunk of sun, open-sky irradiance, plane of array and beam IAM read back from
disk is the computed one to the bit, a changed input computes it again, and a warm run imports
no pvlib."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from raccoonsim.cache import prune, save_npz
from raccoonsim.environment import field as field_mod
from raccoonsim.schema.scenario import Scenario

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "scenarios" / "crystal-cove-28d.yaml"


def _scenario(**weather) -> Scenario:
    sc = Scenario()
    sim = sc.simulation.model_copy(update={"duration_days": 2.0, "step_s": 600.0})
    return sc.model_copy(update={"simulation": sim, "weather": sc.weather.model_copy(update=weather)})


def _days(sc: Scenario, n: int = 2) -> list:
    pf = field_mod.power_field(sc)
    try:
        return [pf.day(d) for d in range(n)]
    finally:
        pf.close()


def _same(a, b) -> None:
    for x, y in zip(a, b):
        assert np.array_equal(x.pv_mpp_w, y.pv_mpp_w) and x.pv_mpp_w.tobytes() == y.pv_mpp_w.tobytes()
        assert x.sun_elevation_deg.tobytes() == y.sun_elevation_deg.tobytes()
        assert x.times.equals(y.times)


@pytest.mark.parametrize("model", ["clearsky", "clouds"])
def test_a_cached_sky_gives_the_computed_field_to_the_bit(tmp_path, monkeypatch, model):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", "off")
    want = _days(_scenario(model=model))
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    first = _days(_scenario(model=model))  # computed, then saved
    assert len(list(tmp_path.glob("sky-*.npz"))) == 1
    second = _days(_scenario(model=model))  # read back
    _same(want, first)
    _same(want, second)


def test_a_changed_input_computes_the_sky_again(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    _days(_scenario(linke_turbidity=3.0))
    changed = _days(_scenario(linke_turbidity=4.0))
    assert len(list(tmp_path.glob("sky-*.npz"))) == 2
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", "off")
    _same(_days(_scenario(linke_turbidity=4.0)), changed)
    sc = _scenario()
    seeds = field_mod.component_seeds(sc.seed, sc.weather.seed)
    key = field_mod.sky_cache_key(sc, seeds["weather"], 0, 288, False)
    assert field_mod.sky_cache_key(sc, seeds["weather"], 0, 288, False) == key
    other_seed = field_mod.component_seeds(sc.seed, 7)["weather"]
    tilted = sc.model_copy(update={"panel": sc.panel.model_copy(update={"tilt_deg": sc.panel.tilt_deg + 5})})
    for k in (field_mod.sky_cache_key(sc, other_seed, 0, 288, False),
              field_mod.sky_cache_key(tilted, seeds["weather"], 0, 288, False),
              field_mod.sky_cache_key(sc, seeds["weather"], 1, 288, False),
              field_mod.sky_cache_key(sc, seeds["weather"], 0, 288, True)):
        assert k != key


def test_a_changed_weather_file_computes_the_sky_again(tmp_path):
    sc = Scenario()
    csv = tmp_path / "w.csv"
    csv.write_text("x\n")
    sc = sc.model_copy(update={"weather": sc.weather.model_copy(update={"model": "file", "path": str(csv)})})
    key = field_mod.sky_cache_key(sc, None, 0, 10, False)
    csv.write_text("x,y\n")
    assert field_mod.sky_cache_key(sc, None, 0, 10, False) != key
    csv.unlink()
    assert field_mod.sky_cache_key(sc, None, 0, 10, False) is None  # computed, and its error raised


def test_the_sky_cache_is_pruned_oldest_first(tmp_path, monkeypatch):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    for i in range(4):
        path = tmp_path / f"sky-{i}.npz"
        save_npz(path, a=np.zeros(1000))
        os.utime(path, ns=(i * 10**9, i * 10**9))
    other = tmp_path / "skyview-x.npz"
    save_npz(other, a=np.zeros(1000))
    size = (tmp_path / "sky-0.npz").stat().st_size
    assert prune("sky", 2 * size, keep=tmp_path / "sky-0.npz") == 2
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["sky-0.npz", "sky-3.npz", "skyview-x.npz"]


def test_a_warm_run_imports_no_pvlib(tmp_path):
    probe = ("import sys, json\nfrom raccoonsim.cli import main\n"
             f"main(['run', {str(DEFAULT)!r}, '--days', '1', '--out', sys.argv[1], '-q', '--no-plot'])\n"
             "print(json.dumps(sorted(m for m in ('pvlib', 'scipy.integrate', 'scipy.optimize') if m in sys.modules)))")
    env = dict(os.environ, RACCOONSIM_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(ROOT))

    def loaded(out: str) -> list[str]:
        done = subprocess.run([sys.executable, "-c", probe, str(tmp_path / out)], capture_output=True, text=True,
                              env=env, cwd=ROOT, check=True)
        return json.loads(done.stdout.strip().splitlines()[-1])

    assert "pvlib" in loaded("cold")  # fills the caches
    assert loaded("warm") == []
    a, b = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("cold", "warm"))
    for k in ("harvested_wh", "consumed_wh", "final_soc"):
        if k in a:
            assert a[k] == b[k]


def test_the_sky_arrays_are_the_dataclasses_fields():
    from raccoonsim.environment import solar

    assert set(field_mod.SKY_ARRAYS) == ({f.name for f in dataclasses.fields(solar.SunSky)} - {"times"}
                                         | {f.name for f in dataclasses.fields(solar.PlaneOfArray)})


def test_a_cached_synthetic_stand_is_the_drawn_one_and_leaves_the_generator_as_the_draw_does(tmp_path, monkeypatch):
    from raccoonsim.environment import canopy_raster as cr

    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    sc = Scenario()
    rng = np.random.default_rng(5)
    want = cr.synthetic_canopy(sc.canopy, sc.wire, rng)
    after = rng.random(3)
    for _ in range(2):  # computed and saved, then read back
        rng = np.random.default_rng(5)
        got = cr.synthetic_canopy_cached(sc.canopy, sc.wire, rng)
        assert got.digest() == want.digest()
        assert (got.lad_m2_m3 is None) == (want.lad_m2_m3 is None)
        assert (got.opaque_top_m is None) == (want.opaque_top_m is None)
        assert np.array_equal(rng.random(3), after)
    assert len(list(tmp_path.glob("canopy-*.npz"))) == 1
    other = cr.synthetic_canopy_cached(sc.canopy, sc.wire, np.random.default_rng(6))
    assert other.digest() != want.digest() and len(list(tmp_path.glob("canopy-*.npz"))) == 2
