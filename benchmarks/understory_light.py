"""The default stand's light along the wire, beside the published understory light of closed forests.

For one clear day of a scenario (default: the default scenario's 15th day, mid June; the
scenario's marine-layer mornings are switched off, ``weather.marine_layer.probability=0``, so the
day is clear at 14:00 too: ``--as-is`` keeps them) it prints, over the wire's positions (minimum,
median, maximum):

- the leaf area index: the stand's leaf area per ground area within ``LAI_RADIUS_M`` of the
  wire (the ground an LAI-2000 under the wire samples: its rings to 60 deg see the crowns'
  middle within ~10 m), and what such an instrument would read there (Miller's effective LAI
  from the gap fractions of the sky view's rings, per position: below the true LAI where the
  leaves are grouped in crowns);
- the sky view: the cosine-weighted fraction of the sky seen through black leaves (the canopy
  openness a hemispherical photograph measures, weighted as a horizontal sensor sees it);
- the daily light fraction: the day's light under the canopy over the open sky's, in the PAR
  band (what a quantum sensor measures, the quantity of the cited ranges) and as the panel
  converts it (its spectral response over PAR and NIR, the cover's reflection);
- the sunfleck share: the part of the daily light that comes as unscattered beam, in PAR (what
  the cited measurements are) and as the panel converts it;
- the panel's MPP power at 14:00 local (median and deepest shade), and over the positions in
  shade then (the unscattered beam's transmittance below 5 %), beside the paper's 0.07 W;
- the panel's daily energy [Wh] per position.

Cited ranges (the rows' "published" column):

- leaf area index of closed broadleaf forests: 4-7 (the global compilation of Asner et al. 2003,
  Global Ecol. Biogeogr. 12, 191-205, doi:10.1046/j.1466-822X.2003.00026.x: mean 4.5 +- 2.5
  over all biomes after outlier removal, 5.1-6.7 for temperate evergreen forests, the highest
  natural class; Breda 2003, J. Exp. Bot. 54, 2403-2417, for the methods);
- daily light fraction under closed broadleaf canopies: ~1-5 % of full sun in temperate forests
  (Canham et al. 1990, Can. J. For. Res. 20, 620-631, doi:10.1139/x90-084), 2-10 % the range
  used here for a closed oak / broadleaf stand;
- canopy openness of closed broadleaf stands: ~3-10 % (hemispherical photographs, e.g. Canham
  et al. 1990; Frazer et al. 1999, Gap Light Analyzer manual);
- sunflecks: 10-80 % of the understory's daily light (Chazdon & Pearcy 1991, BioScience 41,
  760-766, doi:10.2307/1311725);
- the paper: the panel reads ~0.07 W under the trees with sun around.

    python benchmarks/understory_light.py [SCENARIO] [--day 14] [--as-is] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from raccoonsim.config.loading import load_scenario  # noqa: E402
from raccoonsim.environment.canopy import effective_leaf_area_index  # noqa: E402
from raccoonsim.environment.field import power_field  # noqa: E402

#: a position is in shade when the unscattered beam's transmittance is below this
UMBRA = 0.05

#: the neighbourhood of the wire over which the stand's leaf area index is taken [m]
LAI_RADIUS_M = 10.0

PUBLISHED = {
    "leaf area index within 10 m of the wire": "4-7",
    "effective LAI an LAI-2000 reads": "-",
    "sky view (canopy openness)": "0.03-0.10",
    "daily light fraction, PAR": "0.02-0.10",
    "daily light fraction, panel": "-",
    "sunfleck share of the PAR": "0.10-0.80",
    "sunfleck share of the panel's light": "-",
    "MPP power at 14:00 [W]": "-",
    "MPP power at 14:00 in shade [W]": "~0.07 (paper)",
    "daily energy [Wh]": "-",
}


def statistics(scenario, day: int) -> dict[str, np.ndarray]:
    """Per-position light statistics of ``scenario`` on simulated day ``day`` (see the module doc)."""
    pf = power_field(scenario)
    try:
        total, direct, open_sky, beam_t = pf.light(day)
        par, direct_par, open_par, _ = pf.light(day, weights=(1.0, 0.0))
        field = pf.day(day)
        svf = pf.views.fraction(pf.leaf_factor(field.times))
        lai = pf.raster.leaf_area_index_near(pf.points_xyz, LAI_RADIUS_M) \
            if hasattr(pf.raster, "leaf_area_index_near") else np.nan
        lai_effective = effective_leaf_area_index(pf.views)
    finally:
        pf.close()
    local = field.times.tz_convert(scenario.site.timezone)
    minutes = local.hour * 60 + local.minute
    k14 = int(np.argmin(np.abs(minutes - 14 * 60)))
    hours = field.step_s / 3600.0
    umbra = beam_t[k14] < UMBRA
    return {
        "leaf area index within 10 m of the wire": np.full(1, lai),
        "effective LAI an LAI-2000 reads": lai_effective,
        "sky view (canopy openness)": svf,
        "daily light fraction, PAR": par.sum(axis=0) / open_par.sum(),
        "daily light fraction, panel": total.sum(axis=0) / open_sky.sum(),
        "sunfleck share of the PAR": direct_par.sum(axis=0) / np.maximum(par.sum(axis=0), 1e-12),
        "sunfleck share of the panel's light": direct.sum(axis=0) / np.maximum(total.sum(axis=0), 1e-12),
        "MPP power at 14:00 [W]": field.pv_mpp_w[k14],
        "MPP power at 14:00 in shade [W]": field.pv_mpp_w[k14][umbra] if umbra.any() else np.full(1, np.nan),
        "daily energy [Wh]": field.pv_mpp_w.sum(axis=0) * hours,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", default=str(ROOT / "scenarios" / "crystal-cove-28d.yaml"))
    ap.add_argument("--day", type=int, default=14, help="simulated day, 0-based (default 14)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override")
    ap.add_argument("--as-is", action="store_true", help="keep the scenario's marine-layer mornings")
    args = ap.parse_args(argv)
    clear = [] if args.as_is else ["weather.marine_layer.probability=0"]
    sc = load_scenario(args.scenario, clear + args.set)
    stats = statistics(sc, args.day)
    n_shade = stats["MPP power at 14:00 in shade [W]"].size
    print(f"{sc.name}, day {args.day}, {stats['MPP power at 14:00 [W]'].size} positions along the wire "
          f"({n_shade} in shade at 14:00)")
    print(f"{'':38s} {'min':>8s} {'median':>8s} {'max':>8s}   published")
    for name, v in stats.items():
        print(f"{name:38s} {v.min():8.3f} {np.median(v):8.3f} {v.max():8.3f}   {PUBLISHED[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
