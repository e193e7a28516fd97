"""Policies: where on the wire the robot goes, and when. Each policy is a generator of Move / Wait /
Measure requests that never touches SimPy (:mod:`.protocol`): the engine in :mod:`raccoonsim.sim`
runs it and answers its readings. :mod:`.registry` maps ``policy.kind`` to its module (the
paper's solar tracking :mod:`.sts`, :mod:`.stationary`, :mod:`.periodic_sweep`, the dynamic
programming :mod:`.oracle` and its planner :mod:`.planning`, and the learning :mod:`.shade_map`).
"""
