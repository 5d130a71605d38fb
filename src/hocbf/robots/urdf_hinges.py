"""A reduced URDF as a :class:`~hocbf.robots.rigid_body.HingeTree`: hocbf's own recursive
rigid-body terms (composite-rigid-body M, Newton-Euler G and C q') for a URDF robot.

The reduction (:mod:`hocbf.robots.urdf_tree`) leaves one link per actuated joint plus the
root; each becomes a :class:`Body` placed by its joint's origin (xyz, rpy) in the parent
link, rotating about the joint's axis through the joint frame's origin, with the link's
lumped inertial. The same equations as adam's (equal to round-off, tests/robots), in fewer
SX operations: on the 7-DOF Panda M, G and C q' take 3.0k instructions against adam's 4.2k,
and its QP (55) step about a tenth less (docs/robots.md).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from hocbf.robots.rigid_body import Body, Hinge, HingeTree
from hocbf.robots.urdf import JointInfo, numbers
from hocbf.robots.urdf_tree import link_inertials, rotation, tree_order


def hinge_tree(reduced_urdf: str, joints: list[str], gravity: np.ndarray) -> HingeTree:
    """The HingeTree of a reduced URDF (text), q in the order of ``joints``.

    Args:
        reduced_urdf: :attr:`hocbf.robots.urdf_tree.Reduced.urdf` (bodies and actuated
            revolute/continuous joints only).
        joints: the actuated joint names, in the order of q.
        gravity: (3,) m/s^2 in the root frame.

    Every body's own frame is a frame of the tree (its name, no offset).
    """
    root_elem = ET.fromstring(reduced_urdf)
    inertials = link_inertials(root_elem)
    root, order = tree_order(inertials, [_placement(j) for j in root_elem.findall("joint")])
    index = {name: k for k, name in enumerate(joints)}
    bodies = [_body(root, -1, np.zeros(3), np.eye(3), inertials[root], ())]
    where = {root: 0}
    for j in order:  # parents first
        hinge = Hinge(np.array(j.axis, dtype=float), np.zeros(3), index[j.name])
        pose = (np.array(j.xyz, dtype=float), _snapped(rotation(j.rpy)))
        bodies.append(_body(j.child, where[j.parent], *pose, inertials[j.child], (hinge,)))
        where[j.child] = len(bodies) - 1
    frames = {b.name: (k, np.zeros(3), np.eye(3)) for k, b in enumerate(bodies)}
    return HingeTree(bodies, len(joints), np.asarray(gravity, float), np.zeros(len(joints)), frames)


def _snapped(R: np.ndarray) -> np.ndarray:
    """R with entries within 1e-15 of 0 or +-1 made exact: rpy = pi/2 (the usual URDF
    quarter turn) gives cos = 6e-17, a product the SX graph then carries everywhere."""
    out = R.copy()
    for target in (-1.0, 0.0, 1.0):
        out[np.abs(R - target) < 1e-15] = target
    return out


def _placement(j: ET.Element) -> JointInfo:
    """A joint of the reduced file (written by the reduction, checked before): its links,
    origin and axis; the limits are the original file's business."""
    what = f"joint '{j.get('name')}'"
    origin = j.find("origin")
    return JointInfo(
        j.get("name", ""), j.get("type", ""), j.find("parent").get("link", ""),  # type: ignore[union-attr]
        j.find("child").get("link", ""), -np.inf, np.inf, np.inf, np.inf,  # type: ignore[union-attr]
        axis=numbers(j.find("axis"), "xyz", 3, (1.0, 0.0, 0.0), what),  # type: ignore[arg-type]
        xyz=numbers(origin, "xyz", 3, (0.0, 0.0, 0.0), what),  # type: ignore[arg-type]
        rpy=numbers(origin, "rpy", 3, (0.0, 0.0, 0.0), what),  # type: ignore[arg-type]
    )  # fmt: skip


def _body(name, parent, pos, R, inertial, hinges) -> Body:
    if inertial is None:  # a massless frame (the reduction refuses one that a joint moves)
        return Body(name, parent, pos, R, np.zeros(3), np.eye(3), 0.0, np.zeros(3), hinges)
    moments, axes = np.linalg.eigh(inertial.inertia)  # principal moments and axes
    return Body(name, parent, pos, R, inertial.com, axes, inertial.mass, moments, hinges)
