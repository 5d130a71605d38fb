"""Named scenarios: the paper's cases, its input-bound study, and our stress variants."""

from __future__ import annotations

import dataclasses

from hocbf.paper.scenarios.arm import ArmScenario, BarrierParams
from hocbf.paper.scenarios.run_result import Obstacle

# Section 5, case 1 and case 2 parameters.
OBSTACLE_1 = BarrierParams(Obstacle((-1.0, 2.0), 0.1), k1=14.0, k2=4.0, alpha_e=1.0, k_F0=1.85)
OBSTACLE_2 = BarrierParams(Obstacle((-0.6, 2.2), 0.1), k1=15.0, k2=1.5, alpha_e=2.0, k_F0=1.0)
BOTH = (OBSTACLE_1, OBSTACLE_2)

_SCENARIOS = [
    ArmScenario("case1", "Case 1: one obstacle at (-1, 2), |u| <= 5 N m", (OBSTACLE_1,)),
    ArmScenario("case2", "Case 2: obstacles at (-1, 2) and (-0.6, 2.2), |u| <= 5 N m", BOTH),
    ArmScenario("bounds_umin5", "Input-bound study: u_min = -5 N m", BOTH, u_max=5.0),
    ArmScenario("bounds_umin4", "Input-bound study: u_min = -4 N m", BOTH, u_max=4.0),
    ArmScenario("bounds_umin3", "Input-bound study: u_min = -3 N m", BOTH, u_max=3.0),
    ArmScenario(
        "bounds_time_varying",
        "Input-bound study: u_max(t) = 3.5 + 1.5 cos(2 pi t / 5) N m, u_min = -u_max",
        BOTH,
        u_max=None,
    ),
]
# Stress variants (not in the paper): with the paper's parameters the QP without the
# feasibility constraint never became infeasible here, so these start the arm already
# moving towards obstacle 1 (q1' = 1 rad/s) with a tight bound |u| <= 1 N m and a 3 s
# reference; one keeps alpha_e = 1, the other raises it to 5.
_STRESS = dict(u_max=1.0, reference_duration=3.0, duration=4.0, qd0=(1.0, 0.0, 0.0))
_SCENARIOS += [
    ArmScenario(
        "stress_moving_start",
        "stress: case 1 started at q1' = 1 rad/s, |u| <= 1 N m, 3 s reference, alpha_e = 1",
        (OBSTACLE_1,),
        **_STRESS,
    ),
    ArmScenario(
        "stress_moving_start_ae5",
        "stress: as stress_moving_start with alpha_e = 5",
        (dataclasses.replace(OBSTACLE_1, alpha_e=5.0),),
        **_STRESS,
    ),
]
SCENARIOS: dict[str, ArmScenario] = {s.name: s for s in _SCENARIOS}
BOUND_STUDY = ("bounds_umin5", "bounds_umin4", "bounds_umin3", "bounds_time_varying")


def get_scenario(name: str) -> ArmScenario:
    """The scenario called ``name``; a clear error lists the valid names."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; valid names: {sorted(SCENARIOS)}") from None
