"""The two systems and two bound settings on which Theorem 1 is measured."""

import numpy as np

from hocbf import (
    HOCBF,
    EnergyBarrier,
    FeasibilityGuaranteedFilter,
    HOCBFFilter,
    InputBounds,
    Linear,
)
from hocbf.models import PlanarArm3, disc_obstacle, double_integrator


def double_integrator_case(u_max):
    def make():
        sys = double_integrator(2)
        bar = HOCBF(sys, disc_obstacle((0.0, 0.0), 0.5), [Linear(2.0), Linear(3.0)])
        bounds = InputBounds([-u_max] * 2, [u_max] * 2)

        def sampler(rng):
            return np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-2, 2, 2)])

        return (
            HOCBFFilter(sys, bar, bounds),
            FeasibilityGuaranteedFilter(sys, bar, bounds, k_F0=1.0),
            sampler,
        )

    return make


ARM = PlanarArm3()


def arm_case(u_max):
    def make():
        sys = ARM.system
        bar = HOCBF(sys, ARM.obstacle_barrier((-1.0, 2.0), 0.1), [Linear(14.0), Linear(4.0)])
        bounds = InputBounds([-u_max] * 3, [u_max] * 3)
        energy = EnergyBarrier(bar, alpha_e=1.0)

        def sampler(rng):  # around the paper's workspace, moderate joint speeds
            q = np.array([0.45, 0.0, 0.6]) + rng.uniform(-0.6, 0.6, 3)
            return np.concatenate([q, rng.uniform(-1.0, 1.0, 3)])

        return (
            HOCBFFilter(sys, bar, bounds),
            FeasibilityGuaranteedFilter(sys, energy, bounds, k_F0=1.85),
            sampler,
        )

    return make


CASES = {
    "double_integrator_u1": double_integrator_case(1.0),
    "double_integrator_u5": double_integrator_case(5.0),
    "arm_u1": arm_case(1.0),
    "arm_u5": arm_case(5.0),
}


def sample_states(sampler, plain, n, seed):
    """n states from ``sampler`` inside the safe set b >= 0 of the plain filter's barrier."""
    rng = np.random.default_rng(seed)
    barrier = plain.barriers[0]
    out = []
    while len(out) < n:
        x = sampler(rng)
        if barrier.value(x) >= 0:
            out.append(x)
    return np.array(out)
