"""A fixed-base tree of rigid bodies with hinge joints, its kinematics and dynamics in CasADi.

The rigid-body backend of :meth:`hocbf.robots.Manipulator.from_mujoco`: the tree is given
numerically (each body's pose in its parent, its inertia, its hinges), and every term is
written with SX operations on q and q'. Spatial vectors are taken in absolute (world)
coordinates at the world origin (Featherstone, *Rigid Body Dynamics Algorithms*, 2008,
ch. 2): a motion vector is (omega, v_O), v_O the velocity of the body-fixed point at the
world origin, a hinge's motion subspace is S = (a, r x a) for its world axis a through the
world point r, and forces of a subtree add without any change of frame. With these,

* M(q) by the composite-rigid-body algorithm, M_jk = S_j' I^c S_k, I^c the spatial inertia
  of the subtree the deeper of the two joints moves, plus the joint armature on the diagonal;
* G(q) and c(q, q') = C(q, q') q' by recursive Newton-Euler with q'' = 0 (G with gravity
  and q' = 0, c with q' and no gravity).

A body's hinges act in sequence, each about its axis through its anchor in the frame the
previous ones left (as MuJoCo's kinematics does); a hinge that is not among the actuated
coordinates is frozen at its reference angle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Hinge:
    """A revolute joint of a body: ``axis`` (3,) unit vector and ``anchor`` (3,) point [m]
    in the body frame; ``index`` its coordinate in q (None: frozen at its reference); the
    rotation angle is q[index] - ``ref`` [rad] (MuJoCo's qpos0)."""

    axis: np.ndarray
    anchor: np.ndarray
    index: int | None
    ref: float = 0.0


@dataclass(frozen=True)
class Body:
    """A body: pose (``pos`` [m], rotation ``R`` (3, 3)) in its parent's frame before its
    hinges; centre of mass ``com`` [m] and principal axes ``com_R`` (3, 3) in its own frame;
    ``mass`` [kg] and principal moments ``inertia`` (3,) [kg m^2]; ``parent`` the index of
    the parent body (-1: the world)."""

    name: str
    parent: int
    pos: np.ndarray
    R: np.ndarray
    com: np.ndarray
    com_R: np.ndarray
    mass: float
    inertia: np.ndarray
    hinges: tuple[Hinge, ...] = field(default_factory=tuple)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a quaternion [w, x, y, z] (normalised here)."""
    w, x, y, z = np.asarray(quat, dtype=float) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues: exp(angle [axis]x) for a unit axis."""
    K = ca.DM(np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]]))
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


class HingeTree:
    """Kinematics and dynamics of a tree of :class:`Body` with n actuated hinges.

    Bodies are listed parents first. All methods take SX q (n, 1) (and q' (n, 1)).

    Args:
        bodies: the tree.
        n_dof: the number of actuated hinges (their ``index`` runs over 0..n-1).
        gravity: (3,) gravitational acceleration in the world frame [m/s^2].
        armature: (n,) rotor inertia added to M's diagonal [kg m^2].
        frames: name -> (body index, position (3,), rotation (3, 3)) of a frame fixed in
            a body (a MuJoCo site, or the body frame itself).
    """

    def __init__(
        self,
        bodies: list[Body],
        n_dof: int,
        gravity: np.ndarray,
        armature: np.ndarray,
        frames: dict[str, tuple[int, np.ndarray, np.ndarray]],
    ) -> None:
        self.bodies = bodies
        self.n_dof = n_dof
        self.gravity = np.asarray(gravity, dtype=float)
        self.armature = np.asarray(armature, dtype=float)
        self.frames = frames

    # -- kinematics -------------------------------------------------------------------
    def _poses(self, q: ca.SX) -> tuple[list, list]:
        """World (R, p) of every body and the world motion subspace (index, S (6,)) of
        each of its actuated hinges."""
        poses: list[tuple[ca.SX, ca.SX]] = []
        subspaces: list[list[tuple[int, ca.SX]]] = []
        for body in self.bodies:
            if body.parent < 0:
                R, p = ca.SX(ca.DM(body.R)), ca.SX(ca.DM(body.pos))
            else:
                Rp, pp = poses[body.parent]
                R, p = ca.mtimes(Rp, ca.DM(body.R)), pp + ca.mtimes(Rp, ca.DM(body.pos))
            own = []
            for h in body.hinges:
                if h.index is None:
                    continue  # frozen at its reference: no rotation
                anchor = p + ca.mtimes(R, ca.DM(h.anchor))
                a = ca.mtimes(R, ca.DM(h.axis))
                own.append((h.index, ca.vertcat(a, ca.cross(anchor, a))))
                R = ca.mtimes(R, _rotation(h.axis, q[h.index] - h.ref))
                p = anchor - ca.mtimes(R, ca.DM(h.anchor))
            poses.append((R, p))
            subspaces.append(own)
        return poses, subspaces

    def frame_pose(self, name: str, q: ca.SX) -> ca.SX:
        """Homogeneous transform (4, 4) SX of frame ``name`` in the world frame."""
        index, pos, rot = self.frames[name]
        R, p = self._poses(q)[0][index]
        T = ca.SX.eye(4)
        T[:3, :3] = ca.mtimes(R, ca.DM(rot))
        T[:3, 3] = p + ca.mtimes(R, ca.DM(pos))
        return T

    def _inertias(self, poses: list) -> list[tuple[float, ca.SX, ca.SX]]:
        """Per body: mass, world centre of mass c (3, 1), world inertia about c (3, 3)."""
        out = []
        for body, (R, p) in zip(self.bodies, poses, strict=True):
            Rc = np.asarray(body.com_R, dtype=float)
            local = Rc @ np.diag(body.inertia) @ Rc.T  # constant, in the body frame
            out.append((body.mass, p + ca.mtimes(R, ca.DM(body.com)), _rotated(R, local)))
        return out

    # -- dynamics ---------------------------------------------------------------------
    def mass_matrix(self, q: ca.SX) -> ca.SX:
        """M(q) (n, n), armature included, by the composite-rigid-body algorithm.

        A composite is kept as (mass, first moment h = m c, rotational inertia J about the
        world origin), 10 numbers instead of a 6x6 matrix, so sums and products with a
        motion subspace S = (a, v) cost a third: I^c S = (J a + h x v, m v - h x a).
        """
        poses, subspaces = self._poses(q)
        composite = [(m, m * c, _about_origin(m, c, Ic)) for m, c, Ic in self._inertias(poses)]
        for i in reversed(range(len(self.bodies))):
            parent = self.bodies[i].parent
            if parent >= 0:
                (mp, hp, Jp), (mi, hi, Ji) = composite[parent], composite[i]
                composite[parent] = (mp + mi, hp + hi, Jp + Ji)
        M = ca.SX.zeros(self.n_dof, self.n_dof)
        chain = self._supports(subspaces)
        for i, own in enumerate(subspaces):
            m, h, J = composite[i]
            for j, S in own:
                a, v = S[:3], S[3:]
                top, bottom = ca.mtimes(J, a) + ca.cross(h, v), m * v - ca.cross(h, a)
                for k, Sk in chain[i]:  # joints that move body i: its own and its ancestors'
                    M[k, j] = M[j, k] = ca.dot(Sk[:3], top) + ca.dot(Sk[3:], bottom)
        for j in range(self.n_dof):
            M[j, j] += self.armature[j]
        return M

    def _supports(self, subspaces: list) -> list[list[tuple[int, ca.SX]]]:
        chain: list[list[tuple[int, ca.SX]]] = []
        for i, body in enumerate(self.bodies):
            chain.append((chain[body.parent] if body.parent >= 0 else []) + subspaces[i])
        return chain

    def gravity_term(self, q: ca.SX) -> ca.SX:
        """G(q) (n, 1)."""
        return self.bias(q, None, gravity=True)

    def coriolis_term(self, q: ca.SX, qd: ca.SX) -> ca.SX:
        """C(q, q') q' (n, 1)."""
        return self.bias(q, qd, gravity=False)

    def bias(self, q: ca.SX, qd: ca.SX | None, gravity: bool) -> ca.SX:
        """Inverse dynamics at q'' = 0 (n, 1): C q' (+ G with ``gravity``), Newton-Euler."""
        poses, subspaces = self._poses(q)
        inertias = self._inertias(poses)
        zero = ca.SX.zeros(3, 1)
        g = ca.DM(self.gravity) if gravity else ca.DM.zeros(3)
        vel: list[ca.SX] = []
        acc: list[ca.SX] = []
        force: list[ca.SX] = []
        for i, body in enumerate(self.bodies):
            if body.parent < 0:  # the world accelerates upwards instead of gravity pulling
                v, a = ca.vertcat(zero, zero), ca.vertcat(zero, -g)
            else:
                v, a = vel[body.parent], acc[body.parent]
            for j, S in subspaces[i]:
                if qd is not None:
                    vj = S * qd[j]
                    # (v + vj) x vj = v x vj: zero, and so dropped, below a resting base
                    a = a + _cross_motion(v, vj)
                    v = v + vj
            m, c, Ic = inertias[i]
            vel.append(v)
            acc.append(a)
            force.append(_inertia_times(m, c, Ic, a) + _cross_force(v, _inertia_times(m, c, Ic, v)))
        tau = ca.SX.zeros(self.n_dof, 1)
        for i in reversed(range(len(self.bodies))):
            for j, S in subspaces[i]:
                tau[j] = ca.dot(S, force[i])
            parent = self.bodies[i].parent
            if parent >= 0:
                force[parent] = force[parent] + force[i]
        return tau


def _symmetric(entries: dict[tuple[int, int], ca.SX]) -> ca.SX:
    """The symmetric (3, 3) SX with the given upper-triangle entries (each computed once)."""
    out = ca.SX.zeros(3, 3)
    for (i, j), value in entries.items():
        out[i, j] = out[j, i] = value
    return out


def _rotated(R: ca.SX, local: np.ndarray) -> ca.SX:
    """R local R^T for a constant symmetric ``local``: six entries, not nine."""
    T = ca.mtimes(R, ca.DM(local))
    return _symmetric({(i, j): ca.dot(T[i, :], R[j, :]) for i in range(3) for j in range(i, 3)})


def _about_origin(m: float, c: ca.SX, Ic: ca.SX) -> ca.SX:
    """The rotational inertia about the world origin: I_c + m (|c|^2 1 - c c^T)."""
    cc = ca.dot(c, c)
    return _symmetric({(i, j): Ic[i, j] + m * ((cc if i == j else 0) - c[i] * c[j])
                       for i in range(3) for j in range(i, 3)})  # fmt: skip


def _skew(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )


def _inertia_times(m: float, c: ca.SX, Ic: ca.SX, v: ca.SX) -> ca.SX:
    """I v for a motion vector v = (omega, v_O): (I_c omega + c x p, p), p = m (v_O + omega x c)."""
    w, vo = v[:3], v[3:]
    p = m * (vo + ca.cross(w, c))
    return ca.vertcat(ca.mtimes(Ic, w) + ca.cross(c, p), p)


def _cross_motion(v: ca.SX, u: ca.SX) -> ca.SX:
    """v x u for motion vectors."""
    return ca.vertcat(ca.cross(v[:3], u[:3]), ca.cross(v[:3], u[3:]) + ca.cross(v[3:], u[:3]))


def _cross_force(v: ca.SX, f: ca.SX) -> ca.SX:
    """v x* f for a motion vector v and a force vector f = (n_O, f)."""
    return ca.vertcat(ca.cross(v[:3], f[:3]) + ca.cross(v[3:], f[3:]), ca.cross(v[:3], f[3:]))
