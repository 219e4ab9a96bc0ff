"""The scenario: a YAML file in, a frozen `Scenario` of numpy arrays out (docs/scenarios.md).

    spec      the Scenario dataclasses, loading and validation (`load_scenario`)
    kinds     the controller kinds and their parameters (`controller.kind`, `controller.params`)
    faults    the faults a scenario injects (`physics.faults`), as data
    warnings  what `validate` warns about in a valid file
"""

from .spec import Scenario, load_scenario, scenario_from_dict

__all__ = ["Scenario", "load_scenario", "scenario_from_dict"]
