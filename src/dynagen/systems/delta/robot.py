"""Delta robot at run time: checked kinematics, singularity measures and the working volume.

Wraps the generated ``dynagen.generated.delta_numpy`` (and, on first use,
``delta_casadi``). Every call accepts one point or a batch (leading
dimensions), checks what the closed forms need, and raises instead of
returning NaN or a clamped value:

* :meth:`DeltaRobot.inverse_kinematics` raises :class:`UnreachableError`
  naming the chain(s) that cannot close and by how much (metres);
* :meth:`DeltaRobot.forward_kinematics` raises :class:`AssemblyError` when
  the three forearm spheres do not meet (and by how much);
* the inverse kinematics also raises :class:`JointLimitError` when the
  angles it finds leave the robot's joint box (``DeltaRobot.joint_range``),
  naming the joint, the angle, the box and the point;
* the Jacobian-based calls measure the distance to singularity and raise
  :class:`SingularConfigurationError` below ``singular_tol`` or warn
  (:class:`SingularityWarning`) below ``warn_tol``.

The joint box is part of the model: the inverse kinematics, the references
built on it (:class:`dynagen.systems.delta.JointReference`) and the working
volume (:meth:`DeltaRobot.working_volume`, :meth:`DeltaRobot.in_working_volume`)
all use the robot's own box unless told otherwise. The slides give no joint
limits; the default :data:`JOINT_RANGE` = [-45 deg, 120 deg] on every joint
is this project's assumption (why those numbers: ``working_volume``).

Singularity measures (both dimensionless, in [0, 1]):

``s_X``
    Smallest singular value of ``Phi_X / (2 l_B)``. The rows of that matrix
    are the unit forearm directions, so ``s_X = 1`` for mutually orthogonal
    forearms and ``0`` when they are coplanar (parallel singularity: the
    platform gains a free motion).
``s_q``
    Smallest ``|Phi_q,ii| / (2 l_A l_B)``: the cosine of the angle between
    forearm i and the direction in which elbow i moves. It is ``0`` where a
    rear arm and its forearm are aligned in the arm's plane (serial
    singularity: the boundary of reach, where ``J`` loses rank and
    ``J^-1`` blows up). On the elbow-out branch ``Phi_q,ii = -sqrt(Delta_i)``
    (derived in ``generated/delta.md``, section on the inverse kinematics).

Thresholds: ``SINGULAR_TOL = 1e-3`` (below it the joint-to-Cartesian gains
exceed their nominal size by 1000x; raise) and ``WARN_TOL = 0.05`` (the
gains are 20x nominal: warn). Over the default joint box ``JOINT_RANGE``
``s_X`` never drops below 0.08 (no parallel singularity there, as the
slides' design rules promise), so in practice the checks fire on ``s_q``
near the edge of reach.

Runtime module: imports numpy, scipy (through :mod:`dynagen.workspace`) and
the generated modules only, never sympy or jinja2. The slides' paths and the
readings chosen for them are the course's (:mod:`dynagen.course.slides`).
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass

import numpy as np

from dynagen.errors import DynagenError, DynagenWarning
from dynagen.model import Model

__all__ = [
    "DeltaRobot",
    "UnreachableError",
    "AssemblyError",
    "SingularConfigurationError",
    "SingularityWarning",
    "JointLimitError",
    "WorkingVolume",
    "SINGULAR_TOL",
    "WARN_TOL",
    "JOINT_RANGE",
    "working_volume_study",
]

SINGULAR_TOL = 1e-3
WARN_TOL = 0.05
#: Default joint box [rad], the same for the three joints: [-45 deg, 120 deg]. Not from the slides (they give no
#: joint limits): this project's assumption, argued in ``DeltaRobot.working_volume``.
JOINT_RANGE = (-math.pi / 4, 2 * math.pi / 3)
#: Clavel's elimination fails where its determinant vanishes (elbow projections collinear); refused below
#: this fraction of its value at the home posture.
CLAVEL_TOL = 1e-6


class UnreachableError(DynagenError, ValueError):
    """A platform point that at least one chain cannot reach.

    Attributes
    ----------
    index : tuple
        Batch index of the first unreachable point (``()`` for a single point).
    point : ndarray, shape (3,)
        That point [m].
    chains : tuple of int
        The chains (1, 2, 3) that cannot close at that point.
    shortfall : dict of int to float
        For each of those chains, by how much it misses [m] (> 0).
    count : int
        How many points of the batch are unreachable.
    """

    def __init__(self, message, index, point, chains, shortfall, count):
        super().__init__(message)
        self.index, self.point, self.chains, self.shortfall, self.count = index, point, chains, shortfall, count


class AssemblyError(DynagenError, ValueError):
    """Joint angles for which the forearms cannot meet at one platform point (or Clavel's method fails)."""

    def __init__(self, message, index, q, shortfall, count):
        super().__init__(message)
        self.index, self.q, self.shortfall, self.count = index, q, shortfall, count


class SingularConfigurationError(DynagenError, ValueError):
    """A configuration closer to a singularity than ``singular_tol``.

    Attributes
    ----------
    kind : str
        ``"parallel"`` (Phi_X, measure s_X) or ``"serial"`` (Phi_q, measure s_q).
    index : tuple
        Batch index of the worst configuration.
    measure : float
        Its singularity measure (see the module docstring).
    threshold : float
    """

    def __init__(self, message, kind, index, measure, threshold):
        super().__init__(message)
        self.kind, self.index, self.measure, self.threshold = kind, index, measure, threshold


class SingularityWarning(DynagenWarning):
    """A configuration within ``warn_tol`` of a singularity (but above ``singular_tol``)."""


class JointLimitError(DynagenError, ValueError):
    """Joint angles (of a platform point, by the inverse kinematics) outside the robot's joint box.

    Attributes
    ----------
    index : tuple
        Batch index of the first configuration outside the box (``()`` for a single one).
    point : ndarray, shape (3,) or None
        Its platform point [m] (``None`` when only joint angles were checked).
    q : ndarray, shape (3,)
        Its joint angles [rad].
    joints : tuple of int
        The joints (1, 2, 3) outside their range there.
    joint, angle, box : int, float, (float, float)
        The first of them, its angle [rad] and its range (lo, hi) [rad].
    excess : dict of int to float
        For each of ``joints``, by how much it is outside its range [rad] (> 0).
    count : int
        How many configurations of the batch are outside the box.
    """

    def __init__(self, message, index, point, q, joints, box, excess, count):
        super().__init__(message)
        self.index, self.point, self.q, self.joints, self.excess, self.count = index, point, q, joints, excess, count
        self.joint = joints[0]
        self.angle = float(q[self.joint - 1])
        self.box = box


#: Above this ratio of the extreme eigenvalues of A^T A, :func:`_smallest_singular_value` takes the SVD.
_GRAM_RATIO = 1e4


def _smallest_singular_value(A) -> np.ndarray:
    """Smallest singular value of each square matrix in ``A`` (..., n, n), to about 1e-12 relative or better.

    The square root of the smallest eigenvalue of the Gram matrix ``A^T A``, which numpy computes faster than
    the singular values of a batch of small matrices. Its error relative to ``sigma_min`` is about
    machine epsilon times ``cond(A)^2``, so matrices whose Gram eigenvalues are more than ``1e4`` apart (``cond``
    above 100) get the SVD itself: the result is within about 2e-12 of the SVD's everywhere (tested).
    """
    A = np.asarray(A, dtype=float)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"need square matrices (..., n, n), got shape {A.shape}")
    if A.size == 0:
        return np.zeros(A.shape[:-1][:-1])
    gram = np.swapaxes(A, -1, -2) @ A
    lam = np.linalg.eigvalsh(gram)
    lo, hi = lam[..., 0], lam[..., -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = ~(lo * _GRAM_RATIO > hi)
    out = np.sqrt(np.maximum(lo, 0.0))
    if exact.any():
        out[exact] = np.linalg.svd(A[exact], compute_uv=False)[..., -1]
    return out


def _joint_box(joint_range) -> np.ndarray:
    """A joint box as a read-only array of shape (3, 2), row i = (lo, hi) of joint i + 1 [rad].

    Parameters
    ----------
    joint_range : array_like, shape (2,) or (3, 2)
        One range (lo, hi) for the three joints, or one per joint [rad]; finite, lo < hi.
    """
    box = np.array(joint_range, dtype=float)
    if box.shape == (2,):
        box = np.tile(box, (3, 1))
    if box.shape != (3, 2):
        raise ValueError(f"joint_range must be one range (lo, hi) for all three joints or one per joint, shape (3, 2) "
                         f"[rad]; got shape {box.shape}")
    if not np.isfinite(box).all() or not (box[:, 0] < box[:, 1]).all():
        raise ValueError(f"joint_range must be finite with lo < hi for every joint, got {box.tolist()} rad")
    box.flags.writeable = False
    return box


def _deg(v):
    return math.degrees(float(v))


def _fmt(v):
    return np.array2string(np.asarray(v, dtype=float), precision=6, suppress_small=True)


def _first(mask):
    """Index tuple of the first True entry of ``mask`` (``()`` for a 0-d mask)."""
    if mask.ndim == 0:
        return ()
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _finite(a, name):
    """``a`` as a float array; refuses NaN and infinities, which the closed forms would pass through."""
    a = np.asarray(a, dtype=float)
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite; got {int((~np.isfinite(a)).sum())} non-finite entries")
    return a


def _chains_fail(disc, margin):
    # The margin and the discriminant change sign together; on the boundary of reach rounding can
    # make one of them -1e-17 while the other is +0, and the inverse kinematics needs disc >= 0.
    # Written as a negation so that NaN counts as failing.
    return ~((margin >= 0) & (disc >= 0))


def _where(index):
    return "" if index == () else f" (batch index {index})"


class DeltaRobot(Model):
    """The Delta robot of the slides with checked kinematics.

    Parameters
    ----------
    params : array_like, shape (9,), optional
        Full parameter vector in the order of ``PARAM_NAMES`` (l_A, m_A, R, l_B, m_B, m_c, m_n, I_A, g);
        default Table 1.
    singular_tol, warn_tol : float, optional
        Singularity thresholds (see the module docstring); ``0 <= singular_tol <= warn_tol < 1``.
    joint_range : array_like, shape (2,) or (3, 2), optional
        The joint box [rad]: one range (lo, hi) for the three joints or one per joint. Default
        :data:`JOINT_RANGE` = [-45 deg, 120 deg] on every joint, an assumption of this project: the slides give
        no joint limits (the reasons for these numbers are in :meth:`working_volume`). The inverse kinematics,
        the references and the working volume honour it.
    **overrides : float
        Parameters by name, e.g. ``DeltaRobot(l_B=0.45)``.

    Attributes
    ----------
    joint_range : ndarray, shape (3, 2)
        The joint box, row i = (lo, hi) of joint i + 1 [rad] (read-only; kept by :meth:`with_params` copies).

    Examples
    --------
    >>> robot = DeltaRobot()
    >>> q = robot.inverse_kinematics([0.0, 0.0, -0.3])
    >>> bool(np.allclose(robot.forward_kinematics(q), [0.0, 0.0, -0.3]))
    True
    """

    def __init__(self, params=None, *, singular_tol=SINGULAR_TOL, warn_tol=WARN_TOL, joint_range=JOINT_RANGE,
                 **overrides):
        super().__init__("delta", params, **overrides)
        if not 0 <= singular_tol <= warn_tol < 1:
            raise ValueError(f"need 0 <= singular_tol <= warn_tol < 1, got {singular_tol}, {warn_tol}")
        self.singular_tol, self.warn_tol = float(singular_tol), float(warn_tol)
        self.joint_range = _joint_box(joint_range)
        self._params_changed()

    def with_joint_range(self, joint_range) -> "DeltaRobot":
        """A copy (same parameters and tolerances) with another joint box (see the ``joint_range`` parameter)."""
        new = copy.copy(self)
        new.joint_range = _joint_box(joint_range)
        return new

    def _box(self, joint_range):
        return self.joint_range if joint_range is None else _joint_box(joint_range)

    def _params_changed(self) -> None:
        # Clavel's determinant at the home posture, 2 sqrt(3) 3 (R + l_A)^2, sets its scale.
        self._clavel_scale = 6 * math.sqrt(3) * (self.param("R") + self.param("l_A")) ** 2

    def output(self, x) -> np.ndarray:
        """The platform point X = FK(q) [m] of states ``x = (q, q')``, shape (..., 3) (unchecked closed form)."""
        return self.numpy.forward_kinematics(np.asarray(x, dtype=float)[..., :3], self.params)

    @property
    def reach(self) -> float:
        """Outer bound of every platform point's distance from the base centre, R + l_A + l_B [m]."""
        return self.param("R") + self.param("l_A") + self.param("l_B")

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics_margins(self, X):
        """Per-chain reachability of X: (discriminant, margin [m], d_min [m], d_max [m]), each (..., 3).

        Chain i closes iff ``d_min <= l_B <= d_max`` (distances from X to its elbow circle), iff
        ``margin = min(l_B - d_min, d_max - l_B) >= 0``.
        """
        return self.numpy.inverse_kinematics_margins(X, self.params)

    def failing_chains(self, X) -> np.ndarray:
        """Which chains cannot close at X; bool array of shape (..., 3) (a non-finite point fails every chain)."""
        X = np.asarray(X, dtype=float)
        # The generated margins refuse non-finite input; such a point is unreachable by every chain.
        finite = np.isfinite(X).all(axis=-1, keepdims=True)
        disc, margin, _, _ = self.inverse_kinematics_margins(np.where(finite, X, 0.0))
        return _chains_fail(disc, margin) | ~finite

    def reachable(self, X) -> np.ndarray:
        """Whether every chain can close at X; bool array of shape (...)."""
        return ~self.failing_chains(X).any(axis=-1)

    def check_reachable(self, X) -> None:
        """Raise :class:`UnreachableError` unless every point of X is reachable by every chain."""
        X = _finite(X, "X")
        disc, margin, d_min, d_max = self.inverse_kinematics_margins(X)
        bad = _chains_fail(disc, margin)
        if not bad.any():
            return
        pts = bad.any(axis=-1)
        index = _first(pts)
        X = np.broadcast_to(np.asarray(X, dtype=float), margin.shape)
        point, m, dmin, dmax = X[index], margin[index], d_min[index], d_max[index]
        l_B = self.param("l_B")
        chains = tuple(int(i) + 1 for i in np.flatnonzero(bad[index]))
        parts = []
        for c in chains:
            short = max(-float(m[c - 1]), 0.0)
            if dmin[c - 1] > l_B:
                why = (f"the point is farther than the forearm from every elbow position: nearest "
                       f"{dmin[c - 1]:.6g} m > l_B = {l_B:g} m")
            elif dmax[c - 1] < l_B:
                why = (f"the point is nearer than the forearm to every elbow position: farthest "
                       f"{dmax[c - 1]:.6g} m < l_B = {l_B:g} m")
            else:
                why = f"on the boundary of reach; discriminant {float(disc[index][c - 1]):.3g} from rounding"
            parts.append(f"chain {c} cannot close by {short:.6g} m ({why})")
        count = int(pts.sum())
        extra = "" if count == 1 else f"; {count} of {pts.size} points are unreachable, the worst by " \
                                      f"{-float(margin.min()):.6g} m"
        raise UnreachableError(f"X = {_fmt(point)} m{_where(index)} is out of reach: " + "; ".join(parts) + extra,
                               index, point.copy(), chains, {c: max(-float(m[c - 1]), 0.0) for c in chains}, count)

    def inverse_kinematics(self, X, joint_range=None) -> np.ndarray:
        """Joint angles q(X) [rad], elbow-out branch, inside the joint box; shape (..., 3).

        Parameters
        ----------
        X : array_like, shape (..., 3)
            Platform points [m].
        joint_range : array_like, shape (2,) or (3, 2), optional
            Joint box [rad] to check against instead of the robot's own ``joint_range``.

        Raises
        ------
        UnreachableError
            If a chain cannot close at some point; names the chain(s) and the shortfall in metres.
        JointLimitError
            If the elbow-out angles of some point leave the joint box (the elbow-in branch is not tried);
            names the joint, its angle, its range and the point.
        """
        self.check_reachable(X)
        q = self.numpy.inverse_kinematics(X, self.params)
        self.check_joint_range(q, X, joint_range)
        return q

    # ------------------------------------------------------------------ joint box
    def within_joint_range(self, q, joint_range=None) -> np.ndarray:
        """Whether every joint of q [rad] lies in the joint box (bounds included); bool, shape (...).

        NaN counts as outside.
        """
        box = self._box(joint_range)
        q = np.asarray(q, dtype=float)
        return ((q >= box[:, 0]) & (q <= box[:, 1])).all(axis=-1)

    def check_joint_range(self, q, X=None, joint_range=None) -> None:
        """Raise :class:`JointLimitError` unless every configuration q [rad] lies in the joint box.

        Parameters
        ----------
        q : array_like, shape (..., 3)
            Joint angles [rad].
        X : array_like, shape (..., 3), optional
            The platform points they belong to [m], named in the message.
        joint_range : array_like, shape (2,) or (3, 2), optional
            Box to check against instead of the robot's own.
        """
        box = self._box(joint_range)
        q = _finite(q, "q")
        inside = self.within_joint_range(q, box)
        if inside.all():
            return
        index = _first(~inside)
        qq = np.broadcast_to(q, inside.shape + (3,))[index]
        point = None if X is None else np.broadcast_to(np.asarray(X, dtype=float), inside.shape + (3,))[index].copy()
        low, high = qq < box[:, 0], qq > box[:, 1]
        joints = tuple(int(i) + 1 for i in np.flatnonzero(low | high))
        excess = {j: float(box[j - 1, 0] - qq[j - 1]) if low[j - 1] else float(qq[j - 1] - box[j - 1, 1])
                  for j in joints}
        parts = [f"joint {j} at {_deg(qq[j - 1]):.4f} deg ({qq[j - 1]:.6g} rad) is outside its range "
                 f"[{_deg(box[j - 1, 0]):.4g}, {_deg(box[j - 1, 1]):.4g}] deg "
                 f"([{box[j - 1, 0]:.6g}, {box[j - 1, 1]:.6g}] rad) by {_deg(excess[j]):.4g} deg" for j in joints]
        where = f"q = {_fmt(qq)} rad" if point is None else f"X = {_fmt(point)} m (q = {_fmt(qq)} rad)"
        count = int((~inside).sum())
        extra = "" if count == 1 else f"; {count} of {inside.size} configurations are outside the joint box"
        branch = "" if point is None else " on the elbow-out branch of the inverse kinematics"
        raise JointLimitError(f"{where}{_where(index)}{branch}: " + "; ".join(parts) + extra, index, point,
                              qq.copy(), joints, (float(box[joints[0] - 1, 0]), float(box[joints[0] - 1, 1])),
                              excess, count)

    # ------------------------------------------------------------------ direct kinematics
    def forward_kinematics_margins(self, q):
        """(discriminant, margin [m], Clavel determinant [m^2]), each of shape (...).

        ``margin = l_B - rho_c`` (rho_c: circumradius of the elbow triangle) is < 0 when the forearms are
        too short to meet, by that much.
        """
        return self.numpy.forward_kinematics_margins(q, self.params)

    def check_assembly(self, q) -> None:
        """Raise :class:`AssemblyError` unless the forearms meet for every q (and Clavel's method applies)."""
        q = _finite(q, "q")
        disc, margin, det = self.forward_kinematics_margins(q)
        degenerate = np.abs(det) < CLAVEL_TOL * self._clavel_scale
        bad = (disc < 0) | degenerate
        if not bad.any():
            return
        index = _first(bad)
        qq = np.broadcast_to(np.asarray(q, dtype=float), disc.shape + (3,))[index]
        count = int(bad.sum())
        extra = "" if count == 1 else f"; {count} of {bad.size} configurations fail"
        if disc[index] < 0:
            short = -float(margin[index])
            msg = (f"q = {_fmt(qq)} rad{_where(index)}: the forearm spheres do not meet; the elbows' circumradius "
                   f"exceeds l_B = {self.param('l_B'):g} m by {short:.6g} m{extra}")
        else:
            short = 0.0
            msg = (f"q = {_fmt(qq)} rad{_where(index)}: Clavel's elimination is degenerate (determinant "
                   f"{float(det[index]):.3g} m^2: the elbows' projections on the base plane are collinear){extra}")
        raise AssemblyError(msg, index, qq.copy(), short, count)

    def forward_kinematics(self, q) -> np.ndarray:
        """Platform point X(q) [m], the lower assembly (forearms hanging from the elbows), shape (..., 3).

        Raises
        ------
        AssemblyError
            If the three forearm spheres do not meet, with the shortfall in metres.
        """
        self.check_assembly(q)
        return self.numpy.forward_kinematics(q, self.params)

    # ------------------------------------------------------------------ singularities
    def constraint(self, q, X) -> np.ndarray:
        """Closure residuals Phi(q, X) = |X - C_i|^2 - l_B^2 [m^2], shape (..., 3)."""
        return self.numpy.constraint(q, X, self.params)

    def constraint_jacobians(self, q, X):
        """(Phi_X, Phi_q), each (..., 3, 3); Phi_q is diagonal."""
        return self.numpy.constraint_jacobians(q, X, self.params)

    def singularity_measures(self, q, X=None):
        """(s_X, s_q) in [0, 1], shape (...), at (q, X); X from the direct kinematics if omitted.

        See the module docstring for their meaning.
        """
        if X is None:
            X = self.forward_kinematics(q)
        Phi_X, Phi_q = self.constraint_jacobians(q, X)
        s_X = _smallest_singular_value(Phi_X) / (2 * self.param("l_B"))
        s_q = np.abs(np.diagonal(Phi_q, axis1=-2, axis2=-1)).min(axis=-1) / (2 * self.param("l_A") * self.param("l_B"))
        return s_X, s_q

    def check_singularity(self, q, X=None, stacklevel=2):
        """Raise below ``singular_tol``, warn below ``warn_tol``; returns (s_X, s_q)."""
        s_X, s_q = self.singularity_measures(q, X)
        for kind, s, name in (("parallel", s_X, "s_X (smallest singular value of Phi_X / 2 l_B)"),
                              ("serial", s_q, "s_q (smallest |Phi_q,ii| / 2 l_A l_B)")):
            if s.size == 0:
                continue
            worst = float(s.min())
            if worst >= self.warn_tol:
                continue
            index = _first(s == s.min())
            qq = np.broadcast_to(np.asarray(q, dtype=float), s.shape + (3,))[index]
            text = (f"{kind} singularity: at q = {_fmt(qq)} rad{_where(index)} {name} = {worst:.3g}")
            if worst < self.singular_tol:
                raise SingularConfigurationError(f"{text} < singular_tol = {self.singular_tol:g}", kind, index,
                                                 worst, self.singular_tol)
            warnings.warn(SingularityWarning(f"{text} is within warn_tol = {self.warn_tol:g} of the singularity"),
                          stacklevel=stacklevel + 1)
        return s_X, s_q

    def singularity_distance(self, X) -> np.ndarray:
        """min(s_X, s_q) at the inverse-kinematics solution of X, shape (...); 0 where X is unreachable.

        Meant for :func:`dynagen.workspace.check_path`: the edge of reach is a serial singularity
        (s_q = 0), so an unreachable point is given distance 0 rather than an error.
        """
        X = np.asarray(X, dtype=float)
        flat = X.reshape(-1, 3)
        ok = self.reachable(flat)
        out = np.zeros(ok.shape)
        if ok.any():
            Xi = flat[ok]
            s_X, s_q = self.singularity_measures(self.numpy.inverse_kinematics(Xi, self.params), Xi)
            out[ok] = np.minimum(s_X, s_q)
        return out.reshape(X.shape[:-1])

    # ------------------------------------------------------------------ Jacobians
    def jacobian(self, q) -> np.ndarray:
        """J(q) with X' = J q' [m/rad], shape (..., 3, 3); checks assembly and singularity."""
        X = self.forward_kinematics(q)
        self.check_singularity(q, X)
        return self.numpy.jacobian_at(q, X, self.params)

    def jacobian_at(self, q, X) -> np.ndarray:
        """J at a known consistent (q, X); checks the singularity (not the closure)."""
        self.check_singularity(q, X)
        return self.numpy.jacobian_at(q, X, self.params)

    def jacobian_dot(self, q, dq) -> np.ndarray:
        """J'(q, q') with X'' = J q'' + J' q' [m/(rad s)], shape (..., 3, 3)."""
        self.check_assembly(q)
        self.check_singularity(q)
        return self.numpy.jacobian_dot(q, dq, self.params)

    def joint_reference(self, X, dX, ddX):
        """(q, q', q'') for a Cartesian reference (X, X', X''): IK, q' = J^-1 X', q'' = J^-1 (X'' - J' q').

        Raises
        ------
        UnreachableError
            If X is out of reach.
        SingularConfigurationError
            If (q, X) is within ``singular_tol`` of a singularity (warns within ``warn_tol``).
        """
        q = self.inverse_kinematics(X)
        self.check_singularity(q, np.broadcast_to(np.asarray(X, dtype=float), q.shape))
        return self.numpy.joint_reference(X, dX, ddX, self.params)

    # ------------------------------------------------------------------ working volume
    def in_working_volume(self, X, joint_range=None, tol=None) -> np.ndarray:
        """Exact membership of the working volume that :meth:`working_volume` samples; bool, shape (...).

        X belongs when every chain reaches it, its elbow-out joint angles lie in the joint box
        (``joint_range``, shape (2,) or (3, 2) [rad]; default the robot's own) and both singularity measures
        are at least ``tol`` (default ``warn_tol``).
        """
        box = self._box(joint_range)
        tol = self.warn_tol if tol is None else float(tol)
        X = np.asarray(X, dtype=float)
        flat = X.reshape(-1, 3)
        ok = self.reachable(flat)
        if ok.any():
            Xi = flat[ok]
            q = self.numpy.inverse_kinematics(Xi, self.params)
            s_X, s_q = self.singularity_measures(q, Xi)
            inside = self.within_joint_range(q, box) & (s_X >= tol) & (s_q >= tol)
            ok[ok] = inside
        return ok.reshape(X.shape[:-1])

    def working_volume(self, samples=30000, seed=0, alpha=0.2, joint_range=None, tol=None,
                       face_fraction=0.3) -> "WorkingVolume":
        """Sample the joint space and build the alpha-shape of the platform points (the slides' Figure 3).

        Parameters
        ----------
        samples : int
            Joint samples drawn; those failing the filters below are dropped.
        seed : int
            Seed of the generator (the cloud is reproducible).
        alpha : float
            Alpha-ball radius r_alpha [m]; the slides use 0.2.
        joint_range : array_like, shape (2,) or (3, 2), optional
            Joint box [rad], one range for all joints or one per joint; default the robot's own
            ``joint_range``. The slides give no joint limits; the default of the class, :data:`JOINT_RANGE`
            = [-45 deg, 120 deg] on every joint, is this project's choice: below 120 deg every elbow stays
            on its own side of the central axis (rho_i = R + l_A cos(alpha_i) >= R - l_A/2 > 0, so the rear
            arm never folds across the base's axis and Clavel's determinant stays >= 0.0098 m^2); over the
            whole box the forearm spheres always meet, the platform stays below the base (z <= -0.09 m)
            and s_X >= 0.08 (no parallel singularity); -45 deg still covers the slides' paths (their joint
            angles span -34 deg .. 111 deg).
        tol : float, optional
            Samples with s_X or s_q below ``tol`` (default ``warn_tol``), or not on the elbow-out branch,
            are dropped: the volume is where the inverse kinematics is defined and well conditioned.
        face_fraction : float
            Fraction of the samples drawn on the faces of the joint box, whose images bound the volume;
            without them the alpha-shape shrinks inwards by about the sample spacing.

        Returns
        -------
        WorkingVolume
        """
        from dynagen.workspace import AlphaShape

        tol = self.warn_tol if tol is None else float(tol)
        box = self._box(joint_range)
        lo, hi = box[:, 0], box[:, 1]
        rng = np.random.default_rng(seed)
        q = rng.uniform(lo, hi, size=(int(samples), 3))
        n_face = int(face_fraction * samples)
        axis = rng.integers(0, 3, n_face)
        q[np.arange(n_face), axis] = np.where(rng.random(n_face) < 0.5, lo[axis], hi[axis])
        disc, _, det = self.forward_kinematics_margins(q)
        keep = (disc > 0) & (np.abs(det) >= CLAVEL_TOL * self._clavel_scale)
        q = q[keep]
        X = self.numpy.forward_kinematics(q, self.params)
        Phi_X, Phi_q = self.constraint_jacobians(q, X)
        diag = np.diagonal(Phi_q, axis1=-2, axis2=-1) / (2 * self.param("l_A") * self.param("l_B"))
        s_X = _smallest_singular_value(Phi_X) / (2 * self.param("l_B"))
        # Elbow-out (the inverse kinematics' branch) is Phi_q,ii < 0 for every chain.
        good = (diag <= -tol).all(axis=-1) & (s_X >= tol)
        return WorkingVolume(AlphaShape(X[good], alpha), X[good], q[good], box, float(alpha), tol, int(samples))


@dataclass(frozen=True)
class WorkingVolume:
    """A sampled working volume: the alpha-shape and the samples it was built from.

    Attributes
    ----------
    shape : dynagen.workspace.AlphaShape
        The solid (``contains``, ``volume``, ``distance_to_boundary``; accepted by ``check_path``).
    points : ndarray, shape (N, 3)
        Platform points of the kept samples [m].
    joints : ndarray, shape (N, 3)
        Their joint angles [rad].
    joint_range : ndarray, shape (3, 2)
        The joint box sampled, row i = (lo, hi) of joint i + 1 [rad].
    alpha : float
        Alpha-ball radius r_alpha [m].
    tol : float
        Singularity threshold of the filter.
    samples : int
        Joint samples drawn (before the filter).
    """

    shape: object
    points: np.ndarray
    joints: np.ndarray
    joint_range: np.ndarray
    alpha: float
    tol: float
    samples: int

    @property
    def volume(self) -> float:
        """Volume of the alpha-shape [m^3]."""
        return self.shape.volume

    def contains(self, X, tol=0.0) -> np.ndarray:
        """Whether points lie in the alpha-shape (see ``AlphaShape.contains``)."""
        return self.shape.contains(X, tol=tol)


def working_volume_study(robot=None, samples=30000, seed=0, mc_points=200000, alphas=(0.2, 0.05, 0.03),
                         volume=None):
    """What r_alpha = 0.2 gives: alpha-shape volumes against the exact (IK-based) volume.

    The exact working volume (``DeltaRobot.in_working_volume``) is estimated by Monte Carlo over the
    alpha-shape's bounding box; each alpha-shape (and the convex hull) is scored by its volume and by
    the fraction of Monte Carlo points it misclassifies.

    ``volume``: a :class:`WorkingVolume` of ``robot`` already built with ``alpha = alphas[0]``, used instead
    of building it again (``samples`` is then its own; ``seed`` still seeds the Monte Carlo points).

    Returns
    -------
    dict
        ``exact_volume_m3`` (with its standard error), ``robot_extent_m`` (bounding box of the cloud),
        and one entry per solid: ``volume_m3``, ``false_inside`` (fraction of box points the solid
        contains but the exact test rejects), ``false_outside``.
    """
    from dynagen.workspace import AlphaShape, ConvexHullVolume

    robot = DeltaRobot() if robot is None else robot
    if volume is None:
        wv = robot.working_volume(samples=samples, seed=seed, alpha=alphas[0])
    elif not isinstance(volume, WorkingVolume) or volume.alpha != alphas[0]:
        raise ValueError(f"volume must be a WorkingVolume built with alpha = alphas[0] = {alphas[0]:g}, got "
                         f"{getattr(volume, 'alpha', volume)!r}")
    else:
        wv, samples = volume, volume.samples
    lo, hi = wv.points.min(axis=0), wv.points.max(axis=0)
    rng = np.random.default_rng(seed + 1)
    P = rng.uniform(lo, hi, size=(int(mc_points), 3))
    exact = robot.in_working_volume(P, wv.joint_range, wv.tol)
    box = float(np.prod(hi - lo))
    frac = exact.mean()
    res = {
        "samples_drawn": samples, "samples_kept": int(len(wv.points)),
        "joint_range_deg": np.degrees(wv.joint_range).tolist(), "tol": wv.tol,
        "robot_extent_m": [float(v) for v in hi - lo], "bounds_m": [[float(v) for v in lo], [float(v) for v in hi]],
        "exact_volume_m3": box * float(frac), "exact_volume_stderr_m3": box * float(np.sqrt(frac * (1 - frac) / len(P))),
        "solids": {},
    }
    solids = {f"alpha={a:g}": (wv.shape if a == alphas[0] else AlphaShape(wv.points, a)) for a in alphas}
    solids["convex hull"] = ConvexHullVolume(wv.points)
    for key, s in solids.items():
        inside = s.contains(P)
        res["solids"][key] = {"volume_m3": float(s.volume), "false_inside": float((inside & ~exact).mean()),
                              "false_outside": float((~inside & exact).mean())}
    return res
