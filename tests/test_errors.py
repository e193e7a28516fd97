"""The user's error type survives being made again from its args (simpy, pickling)."""

import pickle

from raccoonsim.errors import ScenarioError


def test_a_scenario_error_is_made_again_from_its_args_and_pickles():
    e = ScenarioError("f.yaml", "weather.path", "no such\n weather file")
    again = type(e)(*e.args)  # what simpy does when a process raises
    for other in (again, pickle.loads(pickle.dumps(e))):
        assert isinstance(other, ScenarioError)
        assert (other.source, other.key, other.message) == ("f.yaml", "weather.path", "no such weather file")
        assert str(other) == str(e) == "f.yaml: weather.path: no such weather file"
