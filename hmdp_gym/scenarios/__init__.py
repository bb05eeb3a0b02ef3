"""Scenarios: the schema, the named generators and the adversarial families.

* :mod:`hmdp_gym.scenarios.schema`: the scenario dict, checked field by field (errors name the path);
* :mod:`hmdp_gym.scenarios.generators`: the paper's case study, seeded random two-lane traffic (18
  named settings) and nominal scenarios; :mod:`hmdp_gym.scenarios.multilane`: random traffic on
  three- and four-lane roads (8 settings); :mod:`hmdp_gym.scenarios.random_traffic`: all of them by name;
* :mod:`hmdp_gym.scenarios.adversarial`: seeded families of scripted traffic that turns against a
  lane change;
* :mod:`hmdp_gym.scenarios.commonroad`: recorded traffic, a scenario per lane change of a
  CommonRoad file (:func:`from_commonroad`; needs the ``commonroad`` extra), what it cannot map
  left out with a note (:class:`~hmdp_gym.scenarios.commonroad_notes.ImportNote`).

Every generator returns a schema dict, so any scenario the package draws can be written to a JSON
file and replayed.
"""

from __future__ import annotations

from hmdp_gym.scenarios.adversarial import (
    adversarial_kinds,
    adversarial_scenario,
    describe_kind,
    validate_kinds,
)
from hmdp_gym.scenarios.commonroad import NoLaneChangeError, from_commonroad, real_situations, shipped_files
from hmdp_gym.scenarios.generators import nominal_scenario, paper_scenario
from hmdp_gym.scenarios.random_traffic import (
    describe_setting,
    random_scenario,
    traffic_settings,
    validate_settings,
)
from hmdp_gym.scenarios.schema import Scenario, load_scenario_file, parse_scenario, scenario_to_dict

__all__ = [
    "NoLaneChangeError",
    "Scenario",
    "adversarial_kinds",
    "adversarial_scenario",
    "describe_kind",
    "describe_setting",
    "from_commonroad",
    "load_scenario_file",
    "nominal_scenario",
    "paper_scenario",
    "parse_scenario",
    "random_scenario",
    "real_situations",
    "scenario_to_dict",
    "shipped_files",
    "traffic_settings",
    "validate_kinds",
    "validate_settings",
]
