# Crystal Cove in December, monitoring: two stations under the canopy sampled every two
# hours, an uplink every six hours, and a pack that makes it tight.
#
# The default wire and robot, a more open stand (every key not given here takes its default) for two
# weeks from 1 December under clear skies, with a mission: the robot tracks the sun with the
# paper's STS and, between its wake-ups, travels to each station to sample it, then returns.
# The question it answers: how often can it sample, and where, without dying?
#   raccoonsim run scenarios/crystal-cove-monitoring.yaml                                   # energy-aware
#   raccoonsim run scenarios/crystal-cove-monitoring.yaml --set mission.arbitration=always  # naive
#   raccoonsim size scenarios/crystal-cove-monitoring.yaml --vary mission.stations.0.interval_s --range 1800,43200
# docs/mission.md explains the arbitration.

name: crystal-cove-monitoring
seed: 0

simulation:
  start: "2025-12-01"
  duration_days: 14

weather:
  model: clearsky
  air_temperature_c: 13     # December mean at the coast
canopy:                     # the open stand the mission was sized on (the default's closed oak stand
  n_trees: 30               # leaves December's low sun too little to carry the logic at all)
  leaf_area_density_m2_m3: 1.0
  lateral_extent_m: 12      # within 12 m of the wire
  margin_m: 25              # and 25 m beyond its ends

battery:
  capacity_ah: 1.8          # a pack that lasts without the mission but not with every task done (1.5 Ah before
                            # the BMS cut-off at 2.5 V a cell took the bottom of the curve away)
  initial_soc: 0.8

mission:
  stations:
    - position_m: 4.0       # under the crowns near anchor A
      interval_s: 7200      # every two hours
    - position_m: 22.0      # and in the stand's middle
      interval_s: 7200
  sample_duration_s: 120    # a two-minute reading
  sample_power_w: 0.5       # the sensor payload at 5 V
  radio_energy_j: 30        # one uplink of the day's readings
  radio_power_w: 1.0
  uplink_interval_s: 21600  # every six hours
  reserve_soc: 0.3          # keep 30 % on top of what the logic needs until the next sun
  arbitration: energy_aware
  sun_elevation_deg: 25     # in December under the crowns the harvest only beats the load with the sun above ~25 deg
