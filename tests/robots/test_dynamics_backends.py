"""The URDF backends: hocbf's own recursive terms (the default) against adam's."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hocbf.robots import Dynamics, Manipulator
from hocbf.robots.urdf import joint_infos, read_urdf, select_joints
from hocbf.robots.urdf_hinges import hinge_tree
from hocbf.robots.urdf_tree import reduce

DATA = Path(__file__).parent / "data"

FILES = ["panda7.urdf", "arm4_light_wrist.urdf", "planar_arm3.urdf"]


def _terms_size(robot: Manipulator) -> int:
    s = robot.system
    fn = ca.Function("t", [s.x], [s.M_expr, s.G_expr, s.C_expr], {"cse": True})
    return fn.n_instructions()


@pytest.mark.parametrize("name", FILES)
def test_tree_and_adam_backends_give_the_same_dynamics_and_frames(name):
    tree = Manipulator.from_urdf(DATA / name)
    adam = Manipulator.from_urdf(DATA / name, dynamics="adam")
    frame = tree.frames[-1]
    for x in tree.sample_states(6, seed=9):
        q, qd = x[: tree.n_dof], x[tree.n_dof :]
        for a, b in (
            (tree.system.mass(q), adam.system.mass(q)),
            (tree.system.coriolis(q, qd), adam.system.coriolis(q, qd)),
            (tree.system.gravity_force(q), adam.system.gravity_force(q)),
        ):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10)
        np.testing.assert_allclose(
            tree.frame_position(frame, q), adam.frame_position(frame, q), atol=1e-12
        )


def test_the_tree_backend_is_smaller_than_adams():
    tree = Manipulator.from_urdf(DATA / "panda7.urdf")
    adam = Manipulator.from_urdf(DATA / "panda7.urdf", dynamics=Dynamics.ADAM)
    assert _terms_size(tree) < 0.85 * _terms_size(adam)


def test_quarter_turns_of_the_urdf_are_exact_rotations():
    # rpy = +-pi/2 in the Panda's file: cos(pi/2) = 6e-17 would be carried through every
    # product of the graph; the tree holds exact 0 and +-1 there
    text, root = read_urdf(DATA / "panda7.urdf")
    infos = joint_infos(root)
    names = [j.name for j in select_joints(infos, None)]
    tree = hinge_tree(reduce("panda", root, infos, names).urdf, names, np.zeros(3))
    entries = np.concatenate([b.R.reshape(-1) for b in tree.bodies])
    small = np.abs(entries) < 1e-9
    assert small.sum() > 0 and np.all(entries[small] == 0.0)


def test_an_unknown_backend_is_named():
    with pytest.raises(ValueError, match="dynamics"):
        Manipulator.from_urdf(DATA / "planar_arm3.urdf", dynamics="pinocchio")
