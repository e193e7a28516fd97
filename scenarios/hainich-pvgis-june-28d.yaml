# Hainich National Park, Germany: four weeks of June on a 30 m wire under old beech, with the
# weather from a PVGIS-format typical year.
#
# The weather file data/hainich-pvgis-tmy.csv is in the CSV layout the PVGIS TMY tool writes
# (read with pvlib.iotools.read_pvgis_tmy; weather.format: auto finds it), but its numbers are
# SYNTHETIC: pvlib's clear sky at the site times the project's calibrated cloud model, seeded
# (scenarios/data/make_pvgis_example.py says how). Put a real PVGIS download in its place for a
# study: the same keys read it. Every key not given takes its default (crystal-cove-28d.yaml's
# robot, panel, pack and tracker); docs/scenario.md documents them. Try:
#   raccoonsim run scenarios/hainich-pvgis-june-28d.yaml
#   raccoonsim run scenarios/hainich-pvgis-june-28d.yaml --set weather.bootstrap_block_days=3 --set weather.seed=1

name: hainich-pvgis-june-28d
seed: 4                     # draws the synthetic stand

site:                       # Hainich NP, Thuringia (the beech forest of the FLUXNET site DE-Hai)
  latitude_deg: 51.08
  longitude_deg: 10.45
  altitude_m: 440
  timezone: Europe/Berlin

simulation:
  start: "2025-06-01"
  duration_days: 28

weather:
  model: file
  path: data/hainich-pvgis-tmy.csv   # PVGIS TMY CSV layout; a typical year, mapped onto June 2025
  albedo: 0.15              # forest floor

wire:
  length_m: 30
  azimuth_deg: 90           # east-west
  height_a_m: 10            # below the beech crowns
  height_b_m: 10

canopy:
  source: synthetic
  n_trees: 30               # European beech, some ash and maple
  tree_height_min_m: 25
  tree_height_max_m: 33
  crown_radius_min_m: 3.0
  crown_radius_max_m: 6.0
  crown_depth_fraction: 0.5
  leaf_area_density_m2_m3: 0.8    # beech in full leaf
  lateral_extent_m: 12      # the stand of 30 trees within 12 m of the wire
  margin_m: 25              # and 25 m beyond its ends
