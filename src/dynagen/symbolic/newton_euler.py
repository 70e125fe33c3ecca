"""Recursive Newton-Euler on a kinematic tree, with named intermediates per link.

Khalil and Kleinfinger's customized symbolic Newton-Euler: each link's non-trivial quantities (its
rotation, angular velocity and acceleration, the acceleration of its origin, its wrench, the wrench
it passes to its parent) are named variables, so the operation count grows linearly in the number
of links instead of exploding as a flattened expression does. One recursion serves every quantity:

* the inverse dynamics ``tau = M q'' + C q' + G`` (forward pass of velocities and accelerations from
  the root, with gravity as the root's acceleration; backward pass of wrenches);
* the gravity vector (the same recursion at rest) and the mass matrix (column j: a unit
  acceleration of joint j, at rest, without gravity; only the subtree of j moves);
* the regressor in the ten standard parameters of each body (the wrench of a body is linear in
  ``(m, m c, I_O)``), propagated to the joints the same way, plus friction and armature columns;
* the Coriolis matrix from the Christoffel symbols of M (tangent passes through M's steps), so
  ``M' - 2 C`` is skew-symmetric;
* forward kinematics and geometric Jacobians of named frames, the kinetic and potential energy.

The recursion is written once over an *algebra*: :class:`Symbolic` names each quantity as an
:class:`dynagen.codegen.spec.Assign` step, :class:`Numeric` evaluates it with floats (the regressor
sampled at random states, for the base parameters). Conventions are Pinocchio's: each moving joint
carries the body made of its child link and every link fixed to it; a body's parameters are
``(m, mc_x, mc_y, mc_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)`` in the body (joint) frame, the inertia
about the frame's origin; frame Jacobians give the linear velocity of the frame's origin and the
angular velocity, both in the root frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import sympy as sp

from ..codegen.spec import Assign
from ..errors import RobotDescriptionError
from ..kinematic_tree import KinematicTree, rpy_matrix

__all__ = ["Body", "Frame", "RigidBodyTree", "Recursion", "Symbolic", "Numeric", "INERTIA_NAMES", "rigid_body_tree",
           "tangent", "derivative_of"]

#: The ten standard parameters of a body, in Pinocchio's order (``Inertia.toDynamicParameters``).
INERTIA_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

#: Angles closer than this to a multiple of pi/2 are taken as that multiple: URDFs write pi/2 with 9 to 12
#: digits, and the exact angle keeps the rotation's structural zeros (fewer operations, same model to 1e-9).
SNAP = 1e-9


# ---------------------------------------------------------------------- exact constants


def _rational(v) -> sp.Rational:
    if isinstance(v, Fraction):
        return sp.Rational(v.numerator, v.denominator)
    if isinstance(v, (int, np.integer)):
        return sp.Integer(int(v))
    f = float(v)
    if abs(f) < 1e-15:
        return sp.Integer(0)
    return sp.Rational(repr(f))


def _cos_sin(angle) -> tuple:
    """Exact cos and sin of an angle: exact at multiples of pi/2 (within SNAP), else the floats' decimals."""
    a = float(angle)
    k = round(a / (math.pi / 2))
    if abs(a - k * math.pi / 2) < SNAP:
        return [(1, 0), (0, 1), (-1, 0), (0, -1)][k % 4]
    return _rational(math.cos(a)), _rational(math.sin(a))


def _rpy_exact(rpy) -> sp.Matrix:
    (cr, sr), (cp, sp_), (cy, sy) = (_cos_sin(a) for a in rpy)
    Rx = sp.Matrix([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = sp.Matrix([[cp, 0, sp_], [0, 1, 0], [-sp_, 0, cp]])
    Rz = sp.Matrix([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz * Ry * Rx


def _axis_exact(axis) -> tuple:
    """A unit axis: exactly a signed basis vector where it is one (within SNAP), else its decimals."""
    v = [float(a) for a in axis]
    n = math.sqrt(sum(a * a for a in v))
    v = [a / n for a in v]
    for k in range(3):
        if abs(abs(v[k]) - 1) < SNAP:
            e = [0, 0, 0]
            e[k] = 1 if v[k] > 0 else -1
            return tuple(sp.Integer(x) for x in e)
    return tuple(_rational(a) for a in v)


# ---------------------------------------------------------------------- the merged tree


@dataclass
class Frame:
    """A named frame: a link fixed to body ``body``, at ``(R, p)`` in the body frame (exact)."""

    name: str
    body: int
    R: sp.Matrix
    p: tuple


@dataclass
class Body:
    """One moving joint and the rigid body it carries (its child link and every link fixed to it).

    Attributes
    ----------
    index : int
        Position in the coordinates' order.
    joint : dynagen.kinematic_tree.Joint
    parent : int
        Index of the parent body, -1 for the root.
    R0 : sympy.Matrix
        Constant rotation of the joint frame in the parent body's frame (origin and fixed joints composed).
    p0 : tuple
        Constant position of the joint frame's origin in the parent body's frame.
    axis : tuple
        The unit axis in the joint (child) frame.
    inertia : numpy.ndarray, (10,)
        The body's standard parameters from the description (its links merged), Pinocchio's order.
    links : tuple of str
        The links merged into it.
    """

    index: int
    joint: object
    parent: int
    R0: sp.Matrix
    p0: tuple
    axis: tuple
    inertia: np.ndarray
    links: tuple = ()

    @property
    def revolute(self) -> bool:
        return self.joint.kind in ("revolute", "continuous")


@dataclass
class RigidBodyTree:
    """A kinematic tree reduced to its moving bodies (fixed joints merged), ready for the recursion.

    Attributes
    ----------
    tree : KinematicTree
    bodies : list of Body
    frames : dict of str to Frame
        Every link's frame, by link name (the root's body index is -1).
    children : dict of int to list of int
    snapped : list of (str, str, float, str)
        ``(joint, what, value, taken as)``: the origin angles and axes read as exact multiples of pi/2 or basis
        vectors (:data:`SNAP`), for the report.
    """

    tree: KinematicTree
    bodies: list
    frames: dict
    children: dict = field(default_factory=dict)
    snapped: list = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.bodies)

    def subtree(self, j: int) -> list:
        """Body ``j`` and its descendants, parents before children."""
        out = [j]
        for k in out:
            out += self.children.get(k, [])
        return out

    def ancestors(self, j: int) -> list:
        """Body ``j`` and its ancestors, from ``j`` to the root's child."""
        out = []
        while j >= 0:
            out.append(j)
            j = self.bodies[j].parent
        return out


def _spatial_of(inertial, R, p) -> np.ndarray:
    """Standard parameters (Pinocchio's order) of a link inertial placed at (R, p) in a body frame."""
    m = float(inertial.mass)
    Rl = R @ rpy_matrix(inertial.rpy)
    c = R @ np.array([float(v) for v in inertial.xyz]) + p
    Ic = Rl @ inertial.tensor() @ Rl.T
    Io = Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, m * c[0], m * c[1], m * c[2], Io[0, 0], Io[0, 1], Io[1, 1], Io[0, 2], Io[1, 2], Io[2, 2]])


def rigid_body_tree(tree: KinematicTree) -> RigidBodyTree:
    """Merge the fixed joints of ``tree`` into the moving bodies and order the bodies depth first."""
    moving = tree.moving_joints()
    if not moving:
        raise RobotDescriptionError(f"{tree.name}: no moving joint (revolute, continuous or prismatic)")
    index = {j.name: k for k, j in enumerate(moving)}
    frames = {}
    bodies = [None] * len(moving)
    children: dict = {}

    def walk(link, body, R, p, Rn, pn):
        """``link`` sits at (R, p) [exact] / (Rn, pn) [float] in the frame of ``body``."""
        frames[link] = Frame(link, body, R, p)
        inert = tree.link(link).inertial
        if inert is not None and body >= 0:
            bodies[body].inertia = bodies[body].inertia + _spatial_of(inert, Rn, pn)
            bodies[body].links += (link,)
        elif body >= 0:
            bodies[body].links += (link,)
        for j in tree.children(link):
            Rj = R * _rpy_exact(j.rpy)
            pj = tuple(sp.Matrix(p) + R * sp.Matrix([_rational(v) for v in j.xyz]))
            Rjn = Rn @ rpy_matrix(j.rpy)
            pjn = pn + Rn @ np.array([float(v) for v in j.xyz])
            if j.moving:
                k = index[j.name]
                bodies[k] = Body(k, j, body, Rj, pj, _axis_exact(j.axis), np.zeros(10))
                children.setdefault(body, []).append(k)
                walk(j.child, k, sp.eye(3), (0, 0, 0), np.eye(3), np.zeros(3))
            else:
                walk(j.child, body, Rj, pj, Rjn, pjn)

    walk(tree.root, -1, sp.eye(3), (0, 0, 0), np.eye(3), np.zeros(3))
    return RigidBodyTree(tree, bodies, frames, children, _snapped(tree))


def _multiple_of_half_pi(k: int) -> str:
    """``k pi/2`` as one reads it: ``pi/2``, ``-pi``, ``3 pi/2``."""
    if k % 2 == 0:
        m = k // 2
        return {0: "0", 1: "pi", -1: "-pi"}.get(m, f"{m} pi")
    return {1: "pi/2", -1: "-pi/2"}.get(k, f"{k} pi/2")


def _snapped(tree: KinematicTree) -> list:
    """The angles and axes of ``tree`` that the derivation reads as exact, with what it reads them as."""
    out = []
    for j in tree.joints:
        for what, a in zip(("roll", "pitch", "yaw"), j.rpy):
            k = round(float(a) / (math.pi / 2))
            if 0 < abs(float(a) - k * math.pi / 2) < SNAP:
                out.append((j.name, what, float(a), _multiple_of_half_pi(k)))
        if j.moving:
            v = np.array([float(x) for x in j.axis])
            u = v / np.linalg.norm(v)
            for c in range(3):
                if 0 < abs(abs(u[c]) - 1) < SNAP:
                    out.append((j.name, "axis", float(v[c]), f"{'+' if u[c] > 0 else '-'}{'xyz'[c]}"))
    return out


# ---------------------------------------------------------------------- algebras


class Symbolic:
    """Names every non-trivial quantity as an :class:`Assign` step (Khalil's customization).

    Parameters
    ----------
    taken : set of str
        Names already used by the system (coordinates, parameters): intermediates avoid them.
    """

    def __init__(self, taken=()):
        self.steps: list = []
        self.taken = set(taken)
        self.zero = sp.Integer(0)
        self.one = sp.Integer(1)
        self.half = sp.Rational(1, 2)

    def const(self, v):
        return sp.sympify(v)

    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)
    tanh = staticmethod(sp.tanh)
    # Multiplied out, a rotation's entries show their structural zeros (the axis a basis vector, say).
    expand = staticmethod(sp.expand)

    @staticmethod
    def trivial(e) -> bool:
        e = sp.sympify(e)
        if e.is_Number or e.is_Symbol:
            return True
        return e.is_Mul and len(e.args) == 2 and e.args[0].is_Number and e.args[1].is_Symbol

    def _fresh(self, label: str) -> sp.Symbol:
        name, k = label, 1
        while name in self.taken:
            name, k = f"{label}_{k}", k + 1
        self.taken.add(name)
        return sp.Symbol(name, real=True)

    def name(self, e, label: str):
        """``e`` itself when trivial, else a new symbol defined by an Assign step."""
        e = sp.sympify(e)
        if self.trivial(e):
            return e
        s = self._fresh(label)
        self.steps.append(Assign((s,), (e,)))
        return s

    def vector(self, es, label: str, comment: str = ""):
        """Name the entries of a vector in one step (one CSE scope): ``label_x``, ``label_y``, ..."""
        es = list(es)
        suffixes = ["_x", "_y", "_z"] if len(es) == 3 else [f"_{k}" for k in range(len(es))] if len(es) > 1 else [""]
        return self.vector_flat(es, label, suffixes, comment)

    def matrix(self, rows, label: str, comment: str = ""):
        flat = [e for r in rows for e in r]
        named = self.vector_flat(flat, label, [f"{i}{j}" for i in range(len(rows)) for j in range(len(rows[0]))],
                                 comment)
        c = len(rows[0])
        return [named[i * c:(i + 1) * c] for i in range(len(rows))]

    def vector_flat(self, es, label, suffixes, comment=""):
        """Name the non-trivial entries of ``es`` ``label + suffix`` in one step."""
        out, targets, exprs = [], [], []
        for e, c in zip(es, suffixes):
            e = sp.sympify(e)
            if self.trivial(e):
                out.append(e)
            else:
                s = self._fresh(f"{label}{c}")
                targets.append(s)
                exprs.append(e)
                out.append(s)
        if targets:
            self.steps.append(Assign(tuple(targets), tuple(exprs), comment))
        return out


class Numeric:
    """Evaluates the recursion with floats (one state at a time)."""

    zero = 0.0
    one = 1.0
    half = 0.5

    def __init__(self):
        self.steps = []

    @staticmethod
    def const(v):
        return float(v)

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    tanh = staticmethod(math.tanh)

    @staticmethod
    def expand(e):
        return e

    @staticmethod
    def name(e, label):
        return e

    @staticmethod
    def vector(es, label, comment=""):
        return list(es)

    @staticmethod
    def matrix(rows, label, comment=""):
        return [list(r) for r in rows]

    @staticmethod
    def vector_flat(es, label, suffixes, comment=""):
        return list(es)


# ---------------------------------------------------------------------- 3-vector arithmetic


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _mv(R, v):
    return [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]


def _mtv(R, v):
    return [R[0][i] * v[0] + R[1][i] * v[1] + R[2][i] * v[2] for i in range(3)]


def _add(*vs):
    return [sum(v[i] for v in vs) for i in range(3)]


def _scale(s, v):
    return [s * v[0], s * v[1], s * v[2]]


def _inertia_times(I, w):
    """``I w`` for I given as (Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    xx, xy, yy, xz, yz, zz = I
    return [xx * w[0] + xy * w[1] + xz * w[2], xy * w[0] + yy * w[1] + yz * w[2], xz * w[0] + yz * w[1] + zz * w[2]]


# ---------------------------------------------------------------------- the recursion


class Recursion:
    """The Newton-Euler recursion of one :class:`RigidBodyTree` over one algebra.

    Parameters
    ----------
    rbt : RigidBodyTree
    alg : Symbolic or Numeric
    q : sequence
        Coordinates (symbols or floats), in the bodies' order.
    """

    def __init__(self, rbt: RigidBodyTree, alg, q):
        self.rbt, self.alg, self.q = rbt, alg, list(q)
        self._rot = {}

    def _c(self, v):
        return self.alg.const(v)

    def rotation(self, k: int):
        """``R_k``: the joint frame of body k in its parent's frame, ``R0 Rot(axis, q_k)`` (named, cached)."""
        if k in self._rot:
            return self._rot[k]
        b, alg = self.rbt.bodies[k], self.alg
        R0 = [[self._c(b.R0[i, j]) for j in range(3)] for i in range(3)]
        if b.revolute:
            c = alg.name(alg.cos(self.q[k]), f"c{k + 1}")
            s = alg.name(alg.sin(self.q[k]), f"s{k + 1}")
            u = [self._c(a) for a in b.axis]
            # Rodrigues: I + s K + (1 - c) K^2 with K the cross-product matrix of the unit axis.
            K = [[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]]
            K2 = [[sum(K[i][m] * K[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
            Rq = [[(1 if i == j else 0) + s * K[i][j] + (1 - c) * K2[i][j] for j in range(3)] for i in range(3)]
            Rq = [[alg.expand(e) for e in r] for r in Rq]
            R = [[alg.expand(sum(R0[i][m] * Rq[m][j] for m in range(3))) for j in range(3)] for i in range(3)]
            R = alg.matrix(R, f"R{k + 1}_", f"rotation of body {k + 1} in its parent")
        else:
            R = R0
        self._rot[k] = R
        return R

    def position(self, k: int):
        """Origin of body k's frame in its parent's frame (moves with q_k for a prismatic joint)."""
        b = self.rbt.bodies[k]
        p = [self._c(v) for v in b.p0]
        if not b.revolute:
            R0 = [[self._c(b.R0[i, j]) for j in range(3)] for i in range(3)]
            p = _add(p, _scale(self.q[k], _mv(R0, [self._c(a) for a in b.axis])))
            p = self.alg.vector(p, f"p{k + 1}", f"origin of body {k + 1} (prismatic) in its parent")
        return p

    # -------------------------------------------------------------- kinematics
    def forward(self, dq, ddq, gravity, bodies=None, *, start=None):
        """Velocities and accelerations of the bodies (body frames).

        Parameters
        ----------
        dq, ddq : sequence
            Speeds and accelerations (zeros where they vanish, kept as exact zeros).
        gravity : scalar
            g along -z of the root frame (the root accelerates upwards by g instead).
        bodies : list of int, optional
            The bodies to visit, parents first (default all); a body whose parent is not visited starts
            from rest (a mass-matrix column's subtree).

        Returns
        -------
        dict of int to (w, dw, a)
        """
        alg, z = self.alg, self.alg.zero
        order = range(self.rbt.n) if bodies is None else bodies
        out = {}
        root = ([z, z, z], [z, z, z], [z, z, gravity])
        for k in order:
            b = self.rbt.bodies[k]
            wp, dwp, ap = out.get(b.parent, root) if (b.parent in out or b.parent < 0) else ([z] * 3, [z] * 3, [z] * 3)
            R, p = self.rotation(k), self.position(k)
            u = [self._c(a) for a in b.axis]
            ap_at = _add(ap, _cross(dwp, p), _cross(wp, _cross(wp, p)))
            w_in = _mtv(R, wp)
            a = _mtv(R, ap_at)
            if b.revolute:
                w = _add(w_in, _scale(dq[k], u))
                dw = _add(_mtv(R, dwp), _scale(ddq[k], u), _cross(w_in, _scale(dq[k], u)))
            else:
                w = w_in
                dw = _mtv(R, dwp)
                a = _add(a, _scale(ddq[k], u), _scale(2, _cross(w, _scale(dq[k], u))))
            w = alg.vector(w, f"w{k + 1}", f"body {k + 1}: angular velocity")
            dw = alg.vector(dw, f"dw{k + 1}", f"body {k + 1}: angular acceleration")
            a = alg.vector(a, f"a{k + 1}", f"body {k + 1}: acceleration of its origin")
            out[k] = (w, dw, a)
        return out

    # -------------------------------------------------------------- dynamics
    def wrenches(self, kin, params):
        """Each body's wrench at its origin (body frame), ``params[k]`` its ten standard parameters."""
        out = {}
        for k, (w, dw, a) in kin.items():
            m, hx, hy, hz = params[k][:4]
            I = params[k][4:]
            h = [hx, hy, hz]
            f = _add(_scale(m, a), _cross(dw, h), _cross(w, _cross(w, h)))
            n = _add(_inertia_times(I, dw), _cross(w, _inertia_times(I, w)), _cross(h, a))
            out[k] = (self.alg.vector(f, f"f{k + 1}", f"body {k + 1}: force"),
                      self.alg.vector(n, f"n{k + 1}", f"body {k + 1}: moment at its origin"))
        return out

    def backward(self, own, *, stop=None):
        """Wrenches transmitted by the joints: each body's own plus its children's, moved to its frame.

        ``stop`` (a body index): do not pass wrenches above it (a mass-matrix column needs the joints of
        its subtree only). Returns ``{k: (F, N)}`` for the bodies of ``own``.
        """
        alg = self.alg
        tot = {}
        for k in sorted(own, reverse=True):  # depth-first order: children come after their parents
            F, N = own[k]
            for c in self.rbt.children.get(k, []):
                if c not in tot:
                    continue
                Fc, Nc = tot[c]
                R, p = self.rotation(c), self.position(c)
                RF = _mv(R, Fc)
                F = _add(F, RF)
                N = _add(N, _mv(R, Nc), _cross(p, RF))
            tot[k] = (alg.vector(F, f"F{k + 1}", f"joint {k + 1}: transmitted force"),
                      alg.vector(N, f"N{k + 1}", f"joint {k + 1}: transmitted moment"))
        return tot

    def joint_force(self, k, F, N):
        u = [self._c(a) for a in self.rbt.bodies[k].axis]
        return _dot(u, N) if self.rbt.bodies[k].revolute else _dot(u, F)

    def inverse_dynamics(self, dq, ddq, gravity, params):
        """Joint forces of the rigid bodies (no friction, no armature), one per body."""
        kin = self.forward(dq, ddq, gravity)
        tot = self.backward(self.wrenches(kin, params))
        return [self.joint_force(k, *tot[k]) for k in range(self.rbt.n)]

    def mass_matrix(self, params):
        """M of the rigid bodies: column j from a unit acceleration of joint j at rest, without gravity."""
        n, z, alg = self.rbt.n, self.alg.zero, self.alg
        M = [[z] * n for _ in range(n)]
        for j in range(n):
            sub = self.rbt.subtree(j)
            ddq = [alg.one if k == j else z for k in range(n)]
            kin = self._unit_forward(j, sub)
            tot = self._sub_backward(kin, params, sub, j)
            for i in sub:
                M[i][j] = M[j][i] = self.joint_force(i, *tot[i])
        return M

    def _unit_forward(self, j, sub):
        # Same recursion as forward() with q' = 0 and q'' = e_j: only the subtree of j moves, and each quantity
        # is named per column (M_j) so that two columns never share a name.
        alg, z = self.alg, self.alg.zero
        out = {}
        for k in sub:
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            u = [self._c(a) for a in b.axis]
            if k == j:
                dw = u if b.revolute else [z] * 3
                a = [z] * 3 if b.revolute else u
            else:
                _, dwp, ap = out[b.parent]
                dw = _mtv(R, dwp)
                a = _mtv(R, _add(ap, _cross(dwp, p)))
                dw = alg.vector(dw, f"dw{k + 1}_{j + 1}", f"column {j + 1}, body {k + 1}: angular acceleration")
                a = alg.vector(a, f"a{k + 1}_{j + 1}", f"column {j + 1}, body {k + 1}: acceleration")
            out[k] = ([z] * 3, dw, a)
        return out

    def _sub_backward(self, kin, params, sub, j):
        alg = self.alg
        own = {}
        for k, (w, dw, a) in kin.items():
            m, hx, hy, hz = params[k][:4]
            I = params[k][4:]
            h = [hx, hy, hz]
            f = _add(_scale(m, a), _cross(dw, h))
            n_ = _add(_inertia_times(I, dw), _cross(h, a))
            own[k] = (f, n_)
        tot = {}
        for k in sorted(sub, reverse=True):
            F, N = own[k]
            for c in self.rbt.children.get(k, []):
                if c not in tot:
                    continue
                Fc, Nc = tot[c]
                R, p = self.rotation(c), self.position(c)
                RF = _mv(R, Fc)
                F = _add(F, RF)
                N = _add(N, _mv(R, Nc), _cross(p, RF))
            tot[k] = (alg.vector(F, f"F{k + 1}_{j + 1}", f"column {j + 1}: force through joint {k + 1}"),
                      alg.vector(N, f"N{k + 1}_{j + 1}", f"column {j + 1}: moment through joint {k + 1}"))
        return tot

    # -------------------------------------------------------------- articulated bodies
    def forward_dynamics(self, dq, tau, gravity, params, armature=None):
        """Joint accelerations by Featherstone's articulated-body algorithm (O(n), spatial vectors in body frames).

        Three passes: velocities and velocity-product accelerations from the root; articulated inertias
        ``I^A`` and bias forces ``p^A`` from the leaves (each body hands its parent ``X^T (I^A - U U^T / D) X``);
        accelerations from the root. ``armature`` adds the rotor inertia to each joint's ``D``. Spatial
        vectors are (angular, linear) pairs of 3-vectors, a body's inertia ``[[I_O, S(h)], [-S(h), m 1]]``.
        """
        alg, z, n = self.alg, self.alg.zero, self.rbt.n
        vel, cvec, IA, pA, S = {}, {}, {}, {}, {}
        for k in range(n):
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            u = [self._c(a) for a in b.axis]
            s = (u, [z] * 3) if b.revolute else ([z] * 3, u)
            S[k] = s
            if b.parent < 0:
                w, v = [z] * 3, [z] * 3
            else:
                wp, vp = vel[b.parent]
                w, v = _mtv(R, wp), _mtv(R, _add(vp, _cross(wp, p)))
            sw, sv = _scale(dq[k], s[0]), _scale(dq[k], s[1])
            c = (_cross(w, sw), _add(_cross(w, sv), _cross(v, sw)))
            w, v = _add(w, sw), _add(v, sv)
            w = alg.vector(w, f"w{k + 1}", f"body {k + 1}: angular velocity")
            v = alg.vector(v, f"v{k + 1}", f"body {k + 1}: velocity of its origin")
            vel[k] = (w, v)
            cvec[k] = (alg.vector(c[0], f"cw{k + 1}", f"body {k + 1}: velocity-product acceleration"),
                       alg.vector(c[1], f"cv{k + 1}", ""))
            m, hx, hy, hz = params[k][:4]
            xx, xy, yy, xz, yz, zz = params[k][4:]
            Sh = [[0, -hz, hy], [hz, 0, -hx], [-hy, hx, 0]]
            IA[k] = [[xx, xy, xz] + Sh[0], [xy, yy, yz] + Sh[1], [xz, yz, zz] + Sh[2],
                     [-Sh[0][0], -Sh[0][1], -Sh[0][2], m, 0, 0], [-Sh[1][0], -Sh[1][1], -Sh[1][2], 0, m, 0],
                     [-Sh[2][0], -Sh[2][1], -Sh[2][2], 0, 0, m]]
            IA[k] = [[z + e for e in row] for row in IA[k]]
            nI = _add(_inertia_times(params[k][4:], w), _cross([hx, hy, hz], v))
            fI = _add(_scale(m, v), _scale(-1, _cross([hx, hy, hz], w)))
            # v x* (I v): (w x n + v x f, w x f)
            pA[k] = [_add(_cross(w, nI), _cross(v, fI)), _cross(w, fI)]
        U, D, uu = {}, {}, {}
        for k in reversed(range(n)):
            b = self.rbt.bodies[k]
            I = IA[k] = _sym6(alg, IA[k], f"IA{k + 1}_", f"body {k + 1}: articulated inertia")
            pa = pA[k] = [alg.vector(pA[k][0], f"pAn{k + 1}", f"body {k + 1}: articulated bias force"),
                          alg.vector(pA[k][1], f"pAf{k + 1}", "")]
            s6 = S[k][0] + S[k][1]
            Uk = [sum(I[r][c] * s6[c] for c in range(6) if s6[c] != 0) for r in range(6)]
            Uk = alg.vector(Uk, f"U{k + 1}", f"joint {k + 1}: U = I^A S")
            Dk = sum(s6[r] * Uk[r] for r in range(6) if s6[r] != 0)
            if armature is not None:
                Dk = Dk + armature[k]
            Dk = alg.name(Dk, f"D{k + 1}")
            iD = alg.name(1 / Dk, f"iD{k + 1}")
            uk = alg.name(tau[k] - sum(s6[r] * (pa[0] + pa[1])[r] for r in range(6) if s6[r] != 0), f"u{k + 1}")
            U[k], D[k], uu[k] = Uk, iD, uk
            if b.parent < 0:
                continue
            # What the parent sees: I^a = I^A - U U^T / D, p^a = p^A + I^a c + U u / D, moved to its frame.
            Ia = [[I[r][c] - Uk[r] * Uk[c] * iD for c in range(6)] for r in range(6)]
            Ia = _sym6(alg, Ia, f"Ia{k + 1}_", f"body {k + 1}: inertia handed to its parent")
            c6 = cvec[k][0] + cvec[k][1]
            pa6 = [pa[0][r] + sum(Ia[r][c] * c6[c] for c in range(6)) + Uk[r] * uk * iD for r in range(3)] + \
                  [pa[1][r] + sum(Ia[3 + r][c] * c6[c] for c in range(6)) + Uk[3 + r] * uk * iD for r in range(3)]
            pa6 = alg.vector(pa6, f"pa{k + 1}_", f"body {k + 1}: bias force handed to its parent")
            R, p = self.rotation(k), self.position(k)
            IP = _congruence(alg, Ia, R, p, f"XIa{k + 1}_")
            nP = _add(_mv(R, pa6[:3]), _cross(p, _mv(R, pa6[3:])))
            fP = _mv(R, pa6[3:])
            par = b.parent
            IA[par] = [[IA[par][r][c] + IP[r][c] for c in range(6)] for r in range(6)]
            pA[par] = [_add(pA[par][0], nP), _add(pA[par][1], fP)]
        acc, ddq = {}, [z] * n
        for k in range(n):
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            dwp, ap = acc[b.parent] if b.parent >= 0 else ([z] * 3, [z, z, gravity])
            dw = _add(_mtv(R, dwp), cvec[k][0])
            a = _add(_mtv(R, _add(ap, _cross(dwp, p))), cvec[k][1])
            dw = alg.vector(dw, f"dwp{k + 1}", f"body {k + 1}: acceleration before its joint's")
            a = alg.vector(a, f"ap{k + 1}", "")
            s6 = S[k][0] + S[k][1]
            a6 = dw + a
            qdd = alg.name((uu[k] - sum(U[k][r] * a6[r] for r in range(6))) * D[k], f"ddq{k + 1}")
            ddq[k] = qdd
            acc[k] = (alg.vector(_add(dw, _scale(qdd, S[k][0])), f"dwf{k + 1}", f"body {k + 1}: angular "
                                                                                 "acceleration"),
                      alg.vector(_add(a, _scale(qdd, S[k][1])), f"af{k + 1}", ""))
        return ddq

    # -------------------------------------------------------------- regressor
    def regressor(self, dq, ddq, gravity):
        """``Y`` with ``tau = Y pi``, pi the bodies' standard parameters (10 per body, Pinocchio's order).

        Returns a list of n rows of 10 n entries.
        """
        alg, z, n = self.alg, self.alg.zero, self.rbt.n
        kin = self.forward(dq, ddq, gravity)
        Y = [[z] * (10 * n) for _ in range(n)]
        ex, ey, ez = [1, 0, 0], [0, 1, 0], [0, 0, 1]
        basis_I = [(1, 0, 0, 0, 0, 0), (0, 1, 0, 0, 0, 0), (0, 0, 1, 0, 0, 0), (0, 0, 0, 1, 0, 0),
                   (0, 0, 0, 0, 1, 0), (0, 0, 0, 0, 0, 1)]
        for i in range(n):
            w, dw, a = kin[i]
            cols = [(a, [z] * 3)]
            for e in (ex, ey, ez):
                cols.append((_add(_cross(dw, e), _cross(w, _cross(w, e))), _cross(e, a)))
            for E in basis_I:
                cols.append(([z] * 3, _add(_inertia_times(E, dw), _cross(w, _inertia_times(E, w)))))
            cols = [(alg.vector(F, f"yf{i + 1}_{c}", f"body {i + 1}, parameter {INERTIA_NAMES[c]}: force"),
                     alg.vector(N, f"yn{i + 1}_{c}", f"body {i + 1}, parameter {INERTIA_NAMES[c]}: moment"))
                    for c, (F, N) in enumerate(cols)]
            self._columns_up(Y, i, cols, "y")
        return Y

    def _columns_up(self, Y, i, cols, label):
        """Body i's ten wrench columns into Y: at joint i and every joint above it, each moved one frame at a time."""
        alg, k = self.alg, i
        while True:
            for c, (F, N) in enumerate(cols):
                Y[k][10 * i + c] = self.joint_force(k, F, N)
            parent = self.rbt.bodies[k].parent
            if parent < 0:
                return
            R, p = self.rotation(k), self.position(k)
            moved = []
            for c, (F, N) in enumerate(cols):
                RF = _mv(R, F)
                moved.append((alg.vector(RF, f"{label}f{i + 1}_{c}_{parent + 1}", ""),
                              alg.vector(_add(_mv(R, N), _cross(p, RF)), f"{label}n{i + 1}_{c}_{parent + 1}", "")))
            cols, k = moved, parent

    def reference_regressor(self, dq, dqr, ddqr, gravity):
        """``Y_r`` with ``Y_r pi = M q_r'' + C(q, q') q_r' + G``, C from the Christoffel symbols of M.

        The Slotine-Li adaptive law needs the dynamics evaluated at a reference speed and acceleration
        while the velocities come from the state. In spatial vectors (body frames), the reference motion
        ``v_r`` and ``a_r = X a_r,parent + S q_r'' + v x S q_r'`` ride on the true velocities ``v``, and each
        body's wrench is ``I a_r + B(I, v) v_r`` with Echeandia and Wensing's
        ``B(I, v) u = (v x* I u - I (v x u) + u x* I v) / 2``, the factorization whose C is Christoffel's
        (Niemeyer and Slotine's ``v x* I u`` gives a skew-compatible C too, but not one of M alone, so the
        base parameters' groupings would not hold for it). At ``q_r = q`` it is the regressor.
        """
        alg, z, n = self.alg, self.alg.zero, self.rbt.n
        zero3 = [z, z, z]
        vel, ref = {}, {}
        Y = [[z] * (10 * n) for _ in range(n)]
        basis = []
        for c in range(10):
            e = [z] * 10
            e[c] = alg.one
            basis.append(e)
        cols_of = {}
        for k in range(n):
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            u = [self._c(a) for a in b.axis]
            if b.parent < 0:
                (w_p, v_p), (wr_p, vr_p), (dwr_p, ar_p) = (zero3, zero3), (zero3, zero3), (zero3, [z, z, gravity])
            else:
                (w_p, v_p), (wr_p, vr_p, dwr_p, ar_p) = vel[b.parent], ref[b.parent]

            def moved(w, v):  # X: a parent motion vector in this body's frame
                return _mtv(R, w), _mtv(R, _add(v, _cross(w, p)))

            w, v = moved(w_p, v_p)
            wr, vr = moved(wr_p, vr_p)
            dwr, ar = moved(dwr_p, ar_p)
            if b.revolute:
                Sd, Sdr, Sddr = (_scale(dq[k], u), zero3), (_scale(dqr[k], u), zero3), (_scale(ddqr[k], u), zero3)
            else:
                Sd, Sdr, Sddr = (zero3, _scale(dq[k], u)), (zero3, _scale(dqr[k], u)), (zero3, _scale(ddqr[k], u))
            w, v = _add(w, Sd[0]), _add(v, Sd[1])
            # v x_m (S q_r'): (w x s_w, w x s_v + v x s_w), the reference acceleration's velocity-product term.
            cw = _cross(w, Sdr[0])
            cv = _add(_cross(w, Sdr[1]), _cross(v, Sdr[0]))
            dwr = _add(dwr, Sddr[0], cw)
            ar = _add(ar, Sddr[1], cv)
            wr, vr = _add(wr, Sdr[0]), _add(vr, Sdr[1])
            w = alg.vector(w, f"w{k + 1}", f"body {k + 1}: angular velocity")
            v = alg.vector(v, f"v{k + 1}", f"body {k + 1}: velocity of its origin")
            wr = alg.vector(wr, f"wr{k + 1}", f"body {k + 1}: reference angular velocity")
            vr = alg.vector(vr, f"vr{k + 1}", f"body {k + 1}: reference velocity")
            dwr = alg.vector(dwr, f"dwr{k + 1}", f"body {k + 1}: reference angular acceleration")
            ar = alg.vector(ar, f"ar{k + 1}", f"body {k + 1}: reference spatial acceleration (linear part)")
            vel[k] = (w, v)
            ref[k] = (wr, vr, dwr, ar)
            # v x_m v_r, the motion cross product, for the I (v x v_r) term of B.
            xw = _cross(w, wr)
            xv = _add(_cross(w, vr), _cross(v, wr))
            cols = []
            for c in range(10):
                m, hx, hy, hz = basis[c][:4]
                I = basis[c][4:]
                h = [hx, hy, hz]

                def inertia(om, lin):  # I (om, lin) = (I_O om + h x lin, m lin - h x om)
                    return (_add(_inertia_times(I, om), _cross(h, lin)),
                            _add(_scale(m, lin), _scale(-1, _cross(h, om))))

                def fcross(om, lin, n_, f_):  # (om, lin) x* (n, f) = (om x n + lin x f, om x f)
                    return _add(_cross(om, n_), _cross(lin, f_)), _cross(om, f_)

                n_a, f_a = inertia(dwr, ar)
                n_r, f_r = inertia(wr, vr)
                n_v, f_v = inertia(w, v)
                n_x, f_x = inertia(xw, xv)
                n1, f1 = fcross(w, v, n_r, f_r)
                n3, f3 = fcross(wr, vr, n_v, f_v)
                N = _add(n_a, _scale(alg.half, _add(n1, _scale(-1, n_x), n3)))
                F = _add(f_a, _scale(alg.half, _add(f1, _scale(-1, f_x), f3)))
                cols.append((alg.vector(F, f"rf{k + 1}_{c}", ""), alg.vector(N, f"rn{k + 1}_{c}", "")))
            cols_of[k] = cols
        for i in range(n):
            self._columns_up(Y, i, cols_of[i], "r")
        return Y

    # -------------------------------------------------------------- kinematics of frames
    def placements(self):
        """World rotation and position of every body frame: ``{k: (R_0k, p_0k)}``, parents first."""
        alg = self.alg
        out = {}
        for k in range(self.rbt.n):
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            if b.parent < 0:
                Rw, pw = R, p
            else:
                Rp, pp = out[b.parent]
                Rw = [[sum(Rp[i][m] * R[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
                pw = _add(pp, _mv(Rp, p))
                Rw = alg.matrix(Rw, f"R0_{k + 1}_", f"body {k + 1}: rotation in the root frame")
                pw = alg.vector(pw, f"p0_{k + 1}", f"body {k + 1}: origin in the root frame")
            out[k] = (Rw, pw)
        return out

    def frame_pose(self, frame: Frame, place):
        """World rotation and position of a named frame."""
        if frame.body < 0:
            R = [[self._c(frame.R[i, j]) for j in range(3)] for i in range(3)]
            return R, [self._c(v) for v in frame.p]
        Rb, pb = place[frame.body]
        Rf = [[self._c(frame.R[i, j]) for j in range(3)] for i in range(3)]
        R = [[sum(Rb[i][m] * Rf[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
        p = _add(pb, _mv(Rb, [self._c(v) for v in frame.p]))
        return R, p

    def frame_jacobian(self, frame: Frame, place, p_frame):
        """6 x n geometric Jacobian of a frame: rows (v of its origin, omega), both in the root frame."""
        z, n = self.alg.zero, self.rbt.n
        J = [[z] * n for _ in range(6)]
        if frame.body < 0:
            return J
        for k in self.rbt.ancestors(frame.body):
            Rk, pk = place[k]
            u = _mv(Rk, [self._c(a) for a in self.rbt.bodies[k].axis])
            if self.rbt.bodies[k].revolute:
                lin = _cross(u, [p_frame[i] - pk[i] for i in range(3)])
                ang = u
            else:
                lin, ang = u, [z] * 3
            for i in range(3):
                J[i][k] = lin[i]
                J[3 + i][k] = ang[i]
        return J

    def energy(self, dq, gravity, params, place):
        """Kinetic and potential energy of the bodies."""
        alg, z = self.alg, self.alg.zero
        vel = {}
        T = z
        V = z
        for k in range(self.rbt.n):
            b = self.rbt.bodies[k]
            R, p = self.rotation(k), self.position(k)
            u = [self._c(a) for a in b.axis]
            if b.parent < 0:
                wp, vp = [z] * 3, [z] * 3
            else:
                wp, vp = vel[b.parent]
            w_in = _mtv(R, wp)
            v = _mtv(R, _add(vp, _cross(wp, p)))
            if b.revolute:
                w = _add(w_in, _scale(dq[k], u))
            else:
                w = w_in
                v = _add(v, _scale(dq[k], u))
            w = alg.vector(w, f"w{k + 1}", f"body {k + 1}: angular velocity")
            v = alg.vector(v, f"v{k + 1}", f"body {k + 1}: velocity of its origin")
            vel[k] = (w, v)
            m, hx, hy, hz = params[k][:4]
            h = [hx, hy, hz]
            I = params[k][4:]
            T = T + m * _dot(v, v) / 2 + _dot(v, _cross(w, h)) + _dot(w, _inertia_times(I, w)) / 2
            Rw, pw = place[k]
            # V = g (m z_origin + (R_0k h)_z): gravity along -z of the root frame.
            V = V + gravity * (m * pw[2] + Rw[2][0] * hx + Rw[2][1] * hy + Rw[2][2] * hz)
        return T, V


# ---------------------------------------------------------------------- generic step calculus


def tangent(steps, seeds: dict, alg: Symbolic, label: str):
    """Forward-mode derivatives of named steps along one direction.

    Parameters
    ----------
    steps : sequence of Assign
    seeds : dict of sympy.Symbol to expression
        Derivatives of the inputs along the direction (``{q_k: 1}``); inputs not named have derivative 0.
    alg : Symbolic
        Where the derivative steps are recorded (named ``<label><target>``).

    Returns
    -------
    dict of sympy.Symbol to expression
        The derivative of every input and step target that has a non-zero one.
    """
    d = dict(seeds)
    for st in steps:
        targets, exprs = [], []
        for t, e in zip(st.targets, st.exprs):
            de = sp.Integer(0)
            for s in e.free_symbols:
                ds = d.get(s)
                if ds is not None and ds != 0:
                    de += sp.diff(e, s) * ds
            if de != 0:
                targets.append(t)
                exprs.append(de)
        for t, e in zip(targets, exprs):
            d[t] = alg.name(e, f"{label}{t.name}")
    return d


def derivative_of(expr, d: dict):
    """Derivative of an expression of step symbols along the direction whose step derivatives are ``d``."""
    expr = sp.sympify(expr)
    out = sp.Integer(0)
    for s in expr.free_symbols:
        ds = d.get(s)
        if ds is not None and ds != 0:
            out += sp.diff(expr, s) * ds
    return out


def _sym6(alg, M, label, comment=""):
    """Name the upper triangle of a symmetric 6x6 and mirror it."""
    idx = [(r, c) for r in range(6) for c in range(r, 6)]
    named = alg.vector_flat([M[r][c] for r, c in idx], label, [f"{r}{c}" for r, c in idx], comment)
    out = [[None] * 6 for _ in range(6)]
    for (r, c), e in zip(idx, named):
        out[r][c] = out[c][r] = e
    return out


def _mat3(M, r0, c0):
    return [[M[r0 + i][c0 + j] for j in range(3)] for i in range(3)]


def _mm(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _mt(A):
    return [[A[j][i] for j in range(3)] for i in range(3)]


def _congruence(alg, I, R, p, label):
    """``X^T I X`` for a child's spatial inertia I: its blocks rotated by R, then its origin moved by p.

    With ``I = [[A, B], [B^T, C]]`` in the child frame, ``A' = R A R^T`` (and B', C' alike) in the parent's
    axes, and ``T = [[1, 0], [-S, 1]]`` (``S = S(p)``) taking a motion at the parent's origin to the child's:
    ``T^T I' T`` has top-left ``A' + S B'^T - B' S - S C' S``, top-right ``B' + S C'``, bottom-right ``C'``.
    """
    A, B, C = _mat3(I, 0, 0), _mat3(I, 0, 3), _mat3(I, 3, 3)
    Rt = _mt(R)
    A2 = _mm(_mm(R, A), Rt)
    B2 = _mm(_mm(R, B), Rt)
    C2 = _mm(_mm(R, C), Rt)
    A2, B2, C2 = (alg.matrix(M, f"{label}{b}", "") for M, b in ((A2, "A"), (B2, "B"), (C2, "C")))
    S = [[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]]
    SC = _mm(S, C2)
    TR = [[B2[i][j] + SC[i][j] for j in range(3)] for i in range(3)]
    SBt = _mm(S, _mt(B2))
    SCS = _mm(SC, S)
    TL = [[A2[i][j] + SBt[i][j] + SBt[j][i] - SCS[i][j] for j in range(3)] for i in range(3)]
    out = [[None] * 6 for _ in range(6)]
    for i in range(3):
        for j in range(3):
            out[i][j] = TL[i][j]
            out[i][3 + j] = TR[i][j]
            out[3 + j][i] = TR[i][j]
            out[3 + i][3 + j] = C2[i][j]
    return out
