"""Manipulators from a URDF or MuJoCo and barriers for robots (extras ``hocbf[urdf]``,
``hocbf[mujoco]``).

``Manipulator.from_urdf(path)`` gives an :class:`~hocbf.EulerLagrangeSystem` with M, C,
gravity and the URDF's limits; ``Manipulator.from_mujoco(model)`` one with MuJoCo's
armature, damping, actuators and control ranges; :mod:`hocbf.robots.barriers` builds joint-limit and
obstacle barriers (points and capsules against spheres and half-spaces) for it.
"""

from hocbf.robots.barriers import (
    Capsule,
    Point,
    halfspace_barriers,
    joint_limit_barriers,
    sphere_barriers,
    sphere_barriers_param,
    velocity_limit_barriers,
)
from hocbf.robots.limits import limit_barriers
from hocbf.robots.manipulator import CoriolisForm, Dynamics, Manipulator

__all__ = [
    "Capsule",
    "CoriolisForm",
    "Dynamics",
    "Manipulator",
    "Point",
    "halfspace_barriers",
    "joint_limit_barriers",
    "limit_barriers",
    "sphere_barriers",
    "sphere_barriers_param",
    "velocity_limit_barriers",
]
