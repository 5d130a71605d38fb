"""The paper's arm experiments as named scenarios, run with each method and measured."""

from hocbf.paper.scenarios.arm import METHODS, ArmScenario, BarrierParams
from hocbf.paper.scenarios.registry import BOUND_STUDY, SCENARIOS, get_scenario
from hocbf.paper.scenarios.run_result import Obstacle, RunResult
from hocbf.paper.scenarios.runner import run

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
