"""Fixed-base manipulators from a URDF or a MuJoCo model as Euler-Lagrange systems.

From a URDF (extra ``hocbf[urdf]``), the rigid-body terms come from adam
(``adam-robotics[casadi]``); from MuJoCo (extra ``hocbf[mujoco]``) from
:mod:`hocbf.robots.rigid_body` on the model's body tree. Either way they are CasADi SX:
M(q) (the joint block of adam's floating-base mass matrix, base fixed at the identity),
the gravity torque G(q) and the Coriolis-centrifugal vector c(q, q') = C(q, q') q'. The
Coriolis matrix is C = 1/2 dc/dq': c_k = sum_ij Gamma_kij q'_i q'_j with Christoffel
symbols Gamma_kij symmetric in (i, j), so 1/2 dc_k/dq'_j = sum_i Gamma_kij q'_i, which is
exactly the Christoffel form (M' - 2C skew). It is also far smaller than differentiating
M three times (docs/robots.md); ``coriolis="christoffel"`` builds that form instead.
"""

from __future__ import annotations

import enum
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from hocbf.core.bounds import InputBounds
from hocbf.core.euler_lagrange import EulerLagrangeSystem, christoffel_coriolis
from hocbf.core.options import parse_option
from hocbf.core.symbolic import as_vector
from hocbf.errors import ModelParameterError, SolverNotInstalledError
from hocbf.robots.urdf import JointInfo, joint_infos, link_names, read_urdf, select_joints
from hocbf.robots.urdf_tree import Reduced, reduce

_SKEW_TOL = 1e-8
_SINGULAR_RTOL = 1e-12  # M(q) with smallest / largest eigenvalue below this is singular


class CoriolisForm(enum.Enum):
    """How C(q, q') is built from the rigid-body terms (both give M' - 2C skew)."""

    JACOBIAN = "jacobian"  # C = 1/2 d(C q')/dq' from the Newton-Euler vector (smaller)
    CHRISTOFFEL = "christoffel"  # Christoffel symbols of M (for comparison)


class Dynamics(enum.Enum):
    """Which rigid-body backend a URDF robot's M, G and C q' come from (equal to round-off)."""

    TREE = "tree"  # hocbf.robots.rigid_body on the reduced tree (fewer SX operations)
    ADAM = "adam"  # adam-robotics' KinDynComputations (extra hocbf[urdf])


def _kindyn(urdf: str, joints: list[str], gravity: np.ndarray) -> Any:
    try:
        from adam.casadi import KinDynComputations
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise SolverNotInstalledError(
            "hocbf.robots needs adam-robotics with CasADi: pip install 'hocbf[urdf]'"
        ) from exc
    return KinDynComputations(urdf, joints, gravity=np.r_[gravity, 0.0, 0.0, 0.0])


def _viscous(d: np.ndarray) -> Any:
    """D(q, q') = diag(d) q', or None (no damping term at all) when every d_i is 0."""
    if not d.any():
        return None
    gains = ca.DM(d)
    return lambda qq, ww: gains * ww


@runtime_checkable
class RigidBodyTerms(Protocol):
    """A rigid-body backend: SX q (n, 1) and q' (n, 1) in, SX terms out."""

    def mass_matrix(self, q: ca.SX) -> ca.SX: ...  # M(q) (n, n)

    def gravity_term(self, q: ca.SX) -> ca.SX: ...  # G(q) (n, 1)

    def coriolis_term(self, q: ca.SX, qd: ca.SX) -> ca.SX: ...  # C(q, q') q' (n, 1)

    def frame_pose(self, name: str, q: ca.SX) -> ca.SX: ...  # (4, 4) in the root frame


class _AdamTerms:
    """adam's floating-base terms with the base fixed at the identity (joint blocks)."""

    def __init__(self, kindyn: Any) -> None:
        self._kd, self._H = kindyn, ca.DM.eye(4)

    def mass_matrix(self, q: ca.SX) -> ca.SX:
        return self._kd.mass_matrix(self._H, q)[6:, 6:]

    def gravity_term(self, q: ca.SX) -> ca.SX:
        return self._kd.gravity_term(self._H, q)[6:]

    def coriolis_term(self, q: ca.SX, qd: ca.SX) -> ca.SX:
        return self._kd.coriolis_term(self._H, q, np.zeros(6), qd)[6:]

    def frame_pose(self, name: str, q: ca.SX) -> ca.SX:
        return self._kd.forward_kinematics(name, self._H, q)


class Manipulator:
    """A fixed-base serial or tree manipulator with revolute joints, from a URDF or MuJoCo.

    Build with :meth:`from_urdf` or :meth:`from_mujoco`. q in rad, q' in rad/s, torques in
    N m, positions in m (in the URDF's root frame, or MuJoCo's world frame).

    Attributes:
        system: the :class:`EulerLagrangeSystem` M q'' + C q' + G = u, x = [q, q'] (from
            MuJoCo: M q'' + C q' + G + D = B u with u = ctrl).
        input_names: the inputs, in the order of u (the joints, or MuJoCo's actuators).
        mujoco_model: (from_mujoco only) the ``mujoco.MjModel`` read.
        joint_names: the actuated joints, in the order of q.
        lower, upper: joint position limits (n,), rad (inf for continuous joints).
        velocity_limits, effort_limits: (n,), rad/s and N m (inf where not given).
        damping: (n,) viscous damping d_i (N m s/rad) from ``<dynamics damping>``: the
            system has D(q, q') = diag(d) q' (none if every d_i is 0).
        friction: (n,) ``<dynamics friction>`` (N m): not modelled (a warning says so).
        frames: names of the links and frames whose positions can be asked for.
    """

    def __init__(
        self,
        kindyn: Any,
        joints: list[JointInfo],
        frames: list[str],
        name: str,
        coriolis: CoriolisForm | str = CoriolisForm.JACOBIAN,
        placement: Reduced | None = None,
        *,
        actuation: dict[str, Any] | None = None,
    ) -> None:
        """Build from a rigid-body backend: an adam ``KinDynComputations`` (URDF) or any
        object with the :class:`RigidBodyTerms` methods (``from_mujoco``'s tree).

        ``actuation`` (from_mujoco): ``B`` (n, n_u) constant input matrix, ``passive``
        (q, q') -> D (n,) or None, ``has_damping``, and the input box ``lower``/``upper``
        with the inputs' ``names``; None: B = I and the box from the joints' efforts.
        """
        terms = _AdamTerms(kindyn) if hasattr(kindyn, "forward_kinematics") else kindyn
        self._kd = terms
        self.joint_names = [j.name for j in joints]
        self.n_dof = n = len(joints)
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.velocity_limits = np.array([j.velocity for j in joints])
        self.effort_limits = np.array([j.effort for j in joints])
        self.damping = np.array([j.damping for j in joints])
        self.friction = np.array([j.friction for j in joints])
        self.frames = list(frames)
        self._frame_set = set(self.frames)
        # link -> (the body the backend knows, the link's constant pose in it)
        self._placement = placement
        self.name = name
        act = actuation or {}
        self.mujoco_model: Any = None  # set by from_mujoco
        self.input_names = list(act.get("names", self.joint_names))
        self._box = (act.get("lower"), act.get("upper"))
        q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        M = terms.mass_matrix(q)
        G = terms.gravity_term(q)
        c = terms.coriolis_term(q, qd)  # C q', by Newton-Euler
        if parse_option(CoriolisForm, coriolis, "coriolis") is CoriolisForm.JACOBIAN:
            C = 0.5 * ca.jacobian(c, qd)
        else:
            C = christoffel_coriolis(M, q, qd)
        self._terms = ca.Function(f"{name}_rbd", [q, qd], [M, C, G, c])
        self.system = EulerLagrangeSystem(
            lambda qq: self._terms(qq, ca.SX.zeros(n))[0],
            lambda qq, ww: self._terms(qq, ww)[1],
            n,
            name=name,
            gravity=lambda qq: self._terms(qq, ca.SX.zeros(n))[2],
            coriolis_force=lambda qq, ww: self._terms(qq, ww)[3],  # drift without C q'
            input_matrix=act.get("B"),
            # MuJoCo: joint damping and servo bias; URDF: <dynamics damping>
            damping=act["passive"] if actuation else _viscous(self.damping),
            compact_lie=True,
        )
        self._check_mass_matrix(joints)
        rubbing = [j.name for j in joints if j.friction > 0]
        if rubbing:
            warnings.warn(
                f"{name}: joints {rubbing} have <dynamics friction> > 0; Coulomb friction "
                "is not modelled (the system has only the viscous damping)",
                UserWarning,
                stacklevel=3,
            )
        defect = self.system.skew_defect(self.sample_states(8))
        if defect > _SKEW_TOL:  # a backend change would show here, not in a filter
            raise ModelParameterError(
                f"{name}: M' - 2C is not skew-symmetric (defect {defect:.3g}); "
                "the Coriolis matrix is inconsistent with M"
            )
        self._fk: dict[str, ca.Function] = {}

    def _check_mass_matrix(self, joints: list[JointInfo]) -> None:
        """M(q) positive definite at the sample states, else the joint it fails along."""
        for x in self.sample_states(8, seed=1):
            eig, vec = np.linalg.eigh(self.system.mass(x[: self.n_dof]))
            if not eig[0] > _SINGULAR_RTOL * max(eig[-1], 0.0):
                j = joints[int(np.argmax(np.abs(vec[:, 0])))]
                raise ModelParameterError(
                    f"{self.name}: M(q) is singular or indefinite (eigenvalues "
                    f"{eig[0]:.3g} .. {eig[-1]:.3g}), mostly along joint '{j.name}': the "
                    f"bodies it moves (from link '{j.child}') have no inertia about its axis"
                )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        joints: Sequence[str] | None = None,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        frames: Sequence[str] | None = None,
        coriolis: CoriolisForm | str = CoriolisForm.JACOBIAN,
        dynamics: Dynamics | str = Dynamics.TREE,
    ) -> Manipulator:
        """Read a URDF (a path or the URDF text) into a :class:`Manipulator`.

        Args:
            path: a .urdf file or a URDF string (meshes are never loaded).
            joints: actuated joint names in the order of q; None takes every movable joint
                in file order. Movable joints left out are frozen at 0 (made fixed).
                Prismatic, floating and planar joints are refused (the error names them).
            gravity: gravitational acceleration in the root frame, m/s^2.
            frames: link or frame names to be used with :meth:`frame_position`; None
                allows every link. Unknown names raise here, not at first use.
            coriolis: a :class:`CoriolisForm` (or its value): ``"jacobian"`` (default) or
                ``"christoffel"``.
            dynamics: a :class:`Dynamics` (or its value): ``"tree"`` (default), hocbf's
                composite-rigid-body and Newton-Euler terms on the reduced tree, or
                ``"adam"``, adam-robotics' (the same values to round-off, in about a
                quarter more SX operations; docs/robots.md).
        """
        backend = parse_option(Dynamics, dynamics, "dynamics")
        text, root = read_urdf(path)
        infos = joint_infos(root)
        chosen = select_joints(infos, None if joints is None else list(joints))
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ModelParameterError(f"gravity must be 3 finite numbers in m/s^2, got {gravity!r}")
        names = [j.name for j in chosen]
        links = link_names(root)
        placement = reduce(root.get("name", "robot"), root, infos, names)
        if frames is not None:
            known = set(links)
            unknown = [f for f in frames if f not in known]
            if unknown:
                raise ModelParameterError(
                    f"frames {unknown[:10]} are not links of the URDF: {links[:20]}"
                )
        if backend is Dynamics.TREE:
            from hocbf.robots.urdf_hinges import hinge_tree

            kd = hinge_tree(placement.urdf, names, g)
        else:
            kd = _kindyn(placement.urdf, names, g)
        return cls(
            kd,
            chosen,
            links if frames is None else list(frames),
            root.get("name", "robot"),
            coriolis,
            placement,
        )

    @classmethod
    def from_mujoco(
        cls,
        model_or_path: Any,
        joints: Sequence[str] | None = None,
        frames: Sequence[str] | None = None,
        coriolis: CoriolisForm | str = CoriolisForm.JACOBIAN,
    ) -> Manipulator:
        """Read a MuJoCo model (``mujoco.MjModel`` or an MJCF path; extra ``hocbf[mujoco]``).

        The system is M(q) q'' + C q' + G + D = B u with u = ctrl (MuJoCo's units):
        M includes the joint armature, G comes from ``opt.gravity``, D(q, q') is the joint
        damping plus the actuators' bias (a position servo's -kp q - kv q'), B[:, a] =
        gear * gain of actuator a on its joint, and :attr:`bounds` is the ctrlrange. q is
        qpos of the joints (rad), positions are in the world frame (m).

        Args:
            model_or_path: the model, or a path MuJoCo compiles (MJCF, or URDF).
            joints: hinge joint names in the order of q; None takes every joint (all must
                be hinges). A hinge or slide left out is frozen at its reference (qpos0)
                in the model (MuJoCo still moves it: that is model error).
            frames: names of bodies and sites for :meth:`frame_position`; None: all.
            coriolis: as in :meth:`from_urdf`.

        Raises:
            ModelParameterError: naming the element, for what the model cannot express:
                free, ball or actuated slide joints, tendons, equality constraints,
                contacts that can act on the arm, friction loss, joint springs, gravity
                compensation, fluid forces, actuators that are not joint-transmission with
                a fixed gain and an affine (or no) bias, force clamps that the inputs can
                reach, activation dynamics, or a model without actuators (docs/robots.md
                lists them).
        """
        from hocbf.robots.mujoco_model import read_mujoco

        parts = read_mujoco(model_or_path, joints, frames)
        robot = cls(
            parts["tree"],
            parts["joints"],
            parts["frames"],
            parts["name"],
            coriolis,
            actuation=parts["actuation"],
        )
        robot.mujoco_model = parts["model"]
        return robot

    # -- limits ---------------------------------------------------------------------
    @property
    def bounds(self) -> InputBounds:
        """The input box: |u_i| <= effort_i (N m) from a URDF's effort limits, or the
        actuators' ctrlrange (units of ctrl) of a MuJoCo model."""
        lower, upper = self._box
        if lower is not None:
            bad = [
                n
                for n, lo, hi in zip(self.input_names, lower, upper, strict=True)
                if not (math.isfinite(lo) and math.isfinite(hi))
            ]
            if bad:
                raise ModelParameterError(
                    f"actuators {bad} have no ctrlrange in the MuJoCo model (ctrllimited)"
                )
            return InputBounds(lower, upper)
        bad = [
            n
            for n, e in zip(self.joint_names, self.effort_limits, strict=True)
            if not (math.isfinite(e) and e > 0)
        ]
        if bad:
            raise ModelParameterError(f"joints {bad} have no positive effort limit in the URDF")
        return InputBounds(-self.effort_limits, self.effort_limits)

    def limit_barriers(
        self, position: bool = True, velocity: bool = True, **options: Any
    ) -> list[Any]:
        """HOCBFs of the finite joint position (degree 2) and velocity (degree 1) limits.

        See :func:`hocbf.robots.limits.limit_barriers` for ``options`` (class-K gains,
        margins); infinite limits are skipped.
        """
        from hocbf.robots.limits import limit_barriers  # limits builds on this module

        return limit_barriers(self, position, velocity, **options)

    def sample_states(self, k: int, seed: int = 0) -> np.ndarray:
        """k states (k, 2n): q uniform within the limits (|q| <= pi if unlimited), q' ~ N(0, 1)."""
        rng = np.random.default_rng(seed)
        lo = np.where(np.isfinite(self.lower), self.lower, -np.pi)
        hi = np.where(np.isfinite(self.upper), self.upper, np.pi)
        return np.hstack(
            [rng.uniform(lo, hi, (k, self.n_dof)), rng.standard_normal((k, self.n_dof))]
        )

    # -- kinematics -----------------------------------------------------------------
    def frame_pose(self, name: str, q: Any) -> Any:
        """Homogeneous transform (4, 4) of link/frame ``name`` in the root frame.

        SX q (n, 1) gives an SX expression; numbers give an ndarray.
        """
        if name not in self._frame_set:
            raise ModelParameterError(f"unknown frame {name!r}; frames are {self.frames[:20]}")
        if isinstance(q, ca.SX):
            if self._placement is None:
                return self._kd.frame_pose(name, q)
            body = self._placement.body_of[name]
            T = self._kd.frame_pose(body, q)
            offset = self._placement.offset[name]
            return T if body == name else ca.mtimes(T, ca.DM(offset))
        if name not in self._fk:
            qs = ca.SX.sym("q", self.n_dof)
            self._fk[name] = ca.Function(f"fk_{name}", [qs], [self.frame_pose(name, qs)])
        return np.asarray(self._fk[name](as_vector(q, self.n_dof, "q")), dtype=float)

    def frame_position(self, name: str, q: Any, offset: Sequence[float] | None = None) -> Any:
        """Position (3,) in m of a point of frame ``name`` (its origin, or ``offset`` in it).

        SX q gives a (3, 1) SX expression; numbers give a (3,) ndarray.
        """
        T = self.frame_pose(name, q)
        p = T[:3, 3] if offset is None else T[:3, :3] @ np.asarray(offset, float) + T[:3, 3]
        if isinstance(q, ca.SX):
            return ca.reshape(p, 3, 1)
        return np.asarray(p, dtype=float).reshape(3)

    def __repr__(self) -> str:
        return f"Manipulator({self.name!r}, n_dof={self.n_dof}, joints={self.joint_names})"
