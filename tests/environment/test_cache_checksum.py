"""Cache files carry a checksum of their content: a valid .npz with wrong contents is discarded
(one line on stderr naming it) and computed again, never used."""

from __future__ import annotations

import json

import numpy as np
import pytest

from raccoonsim.cache import CHECKSUM_KEY
from raccoonsim.cli import main
from raccoonsim.environment import canopy as cm
from raccoonsim.hardware import perturb_observe as po
from raccoonsim.schema.scenario import Scenario

PTS = np.array([[5.0, 0.0, 10.0], [15.0, 0.0, 10.0], [25.0, 0.0, 10.0]])
AZ = np.array([91.0, 0.0, 270.0, 135.5, 200.0])
EL = np.array([45.5, 89.0, 30.0, 60.2, 12.7])


def _tamper(path, how):
    """Rewrite the cache file with its old checksum but other contents (still a valid .npz)."""
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in arrays.items():
        if k == CHECKSUM_KEY or v.dtype == bool:
            continue
        arrays[k] = np.full_like(v, np.nan if how == "nan" else 1.0)
    np.savez(path, **arrays)


def _one_warning(err, prefix):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("warning: cache file ") and prefix in lines[0] and "checksum" in lines[0], lines


@pytest.fixture
def raster():
    sc = Scenario()
    return cm.canopy_for_scenario(sc.canopy, sc.wire, np.random.default_rng(2))


@pytest.mark.parametrize("how", ["nan", "ones"])
def test_a_tampered_shading_table_is_recomputed(tmp_path, monkeypatch, capsys, raster, how):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    want = cm.ShadingTable(raster, PTS).lookup(AZ, EL)
    t = cm.ShadingTable.cached(raster, PTS)
    t.lookup(AZ, EL)
    assert t.save()
    assert cm.ShadingTable.cached(raster, PTS).bins_loaded > 0  # sound: read
    capsys.readouterr()
    _tamper(t.cache_path, how)
    bad = cm.ShadingTable.cached(raster, PTS)
    _one_warning(capsys.readouterr().err, str(t.cache_path))
    assert bad.bins_loaded == 0
    np.testing.assert_array_equal(bad.lookup(AZ, EL), want)
    assert bad.save()
    assert cm.ShadingTable.cached(raster, PTS).bins_loaded == bad.bins_computed  # the new file is sound
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("how", ["nan", "ones"])
def test_a_tampered_sky_view_is_recomputed(tmp_path, monkeypatch, capsys, raster, how):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    ref = cm.sky_view(raster, PTS)
    cm.sky_view_cached(raster, PTS)
    (path,) = tmp_path.glob("skyview-*.npz")
    capsys.readouterr()
    _tamper(path, how)
    got = cm.sky_view_cached(raster, PTS)
    _one_warning(capsys.readouterr().err, str(path))
    np.testing.assert_array_equal(got.hemisphere_t, ref.hemisphere_t)
    np.testing.assert_array_equal(got.horizon_t, ref.horizon_t)
    again = cm.sky_view_cached(raster, PTS)  # rewritten, sound
    assert capsys.readouterr().err == ""
    np.testing.assert_array_equal(again.hemisphere_t, ref.hemisphere_t)


@pytest.mark.parametrize("how", ["nan", "ones"])
def test_tampered_po_characteristics_are_recomputed(tmp_path, monkeypatch, capsys, how):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    args = ("Lumeta_LEF028B", 2.0, 0.05, 0.002, (20.0, 1000.0), 25.0)
    po.po_characteristics_cached.cache_clear()
    first = po.po_characteristics_cached(*args)
    (path,) = tmp_path.glob("po-*.npz")
    capsys.readouterr()
    _tamper(path, how)
    po.po_characteristics_cached.cache_clear()
    got = po.po_characteristics_cached(*args)
    _one_warning(capsys.readouterr().err, str(path))
    np.testing.assert_array_equal(got.tracking_efficiency, first.tracking_efficiency)
    assert got.settling_s == first.settling_s and got.band == first.band
    po.po_characteristics_cached.cache_clear()


def test_a_cache_file_without_a_checksum_is_recomputed(tmp_path, monkeypatch, capsys, raster):
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(tmp_path))
    t = cm.ShadingTable.cached(raster, PTS)
    want = t.lookup(AZ, EL)
    np.savez(t.cache_path, table=np.ones_like(t._table), done=np.ones(t._done.shape, dtype=bool))
    bad = cm.ShadingTable.cached(raster, PTS)  # an older raccoonsim's file: unverified, so not used
    assert capsys.readouterr().err == ""
    assert bad.bins_loaded == 0
    np.testing.assert_array_equal(bad.lookup(AZ, EL), want)
    assert bad.save()  # saved over it, with a checksum
    assert cm.ShadingTable.cached(raster, PTS).bins_loaded == bad.bins_computed


def test_a_run_with_a_tampered_shading_cache_gives_the_sound_result(tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    monkeypatch.setenv("RACCOONSIM_CACHE_DIR", str(cache))
    argv = ["run", "scenarios/crystal-cove-28d.yaml", "--days", "1", "-q", "--no-plot"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    (path,) = cache.glob("shading-*.npz")
    _tamper(path, "ones")
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "b")]) == 0
    err = capsys.readouterr().err
    assert f"warning: cache file {path}" in err
    a = json.loads((tmp_path / "a" / "summary.json").read_text())
    b = json.loads((tmp_path / "b" / "summary.json").read_text())
    for key in ("harvested_wh", "min_soc", "final_soc", "distance_m"):
        if key in a:
            assert a[key] == b[key], key
