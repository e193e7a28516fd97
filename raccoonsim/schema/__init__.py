"""The scenario schema, the layer above only the errors and the cache: every parameter of a run,
its unit, its default and where the default comes from, as frozen pydantic models (one per
YAML section: :mod:`.site`, :mod:`.wire_canopy`, :mod:`.electrical`, :mod:`.robot`,
:mod:`.faults`, gathered by :class:`raccoonsim.schema.scenario.Scenario`, whose module
re-exports them all). It validates values and their relations that need no physics, and
imports no model: the cross-checks that do (the motor, the MPPT, the wire) are in
:mod:`raccoonsim.config`; the catalogue the panel name is checked against is
:mod:`.catalogs`, the catenary the anchors give the wire's length by is :mod:`.geometry`, and
:mod:`.docs` writes ``docs/scenario.md`` from the models.
"""
