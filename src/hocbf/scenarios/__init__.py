"""The paper's arm experiments as named scenarios, run with each method and measured."""

from hocbf.scenarios.arm import METHODS, ArmScenario, BarrierParams
from hocbf.scenarios.registry import BOUND_STUDY, SCENARIOS, get_scenario
from hocbf.scenarios.run_result import Obstacle, RunResult
from hocbf.scenarios.runner import run

__all__ = [
    "BOUND_STUDY",
    "METHODS",
    "SCENARIOS",
    "ArmScenario",
    "BarrierParams",
    "Obstacle",
    "RunResult",
    "get_scenario",
    "run",
]
