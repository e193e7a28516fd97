"""From the user's files to a validated :class:`raccoonsim.schema.scenario.Scenario`: reading a
scenario's YAML with ``--set`` overrides (:mod:`.loading`), the cross-section checks that need
the physics of the hardware and the environment below it (:mod:`.checks`), and sweep files
and their plans of runs (:mod:`.sweepfile`). Every failure is one
:class:`raccoonsim.errors.ScenarioError` naming the file and the dotted key.
"""
