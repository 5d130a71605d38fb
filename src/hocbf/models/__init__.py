"""Plant models: the seed paper's 3-DOF planar arm and a planar double integrator."""

from hocbf.errors import ModelParameterError
from hocbf.models.double_integrator import disc_obstacle, double_integrator
from hocbf.models.planar_arm import PlanarArm3, PlanarArm3Params

__all__ = [
    "ModelParameterError",
    "PlanarArm3",
    "PlanarArm3Params",
    "disc_obstacle",
    "double_integrator",
]
