"""A robot arm at run time: its joint limits, the kinematics of its frames, inverse kinematics, and
Cartesian paths turned into joint references that respect the limits.

:class:`Arm` is a :class:`dynagen.model.Model` of a system derived from a kinematic tree
(``TreeSystem.from_urdf``, ``TreeSystem``): the generated module carries ``JOINT_LIMITS`` and the
``forward_kinematics_<frame>`` / ``jacobian_<frame>`` functions of the frames its script asked for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import DynagenError
from ...limits import JointLimits, LimitError, MotionCheck, check_joint_motion, joint_limits
from ...model import Model
from ...trajectories import Path, sinusoids

__all__ = ["Arm", "CartesianReference", "JointLimits", "LimitError", "UnreachableError", "MotionCheck", "fourier_fit"]


class UnreachableError(DynagenError, ValueError):
    """A Cartesian point the arm's frame cannot reach (inverse kinematics does not converge to it)."""



def fourier_fit(t, y, period: float, harmonics: int):
    """Least-squares Fourier series of samples ``y`` (N, n) on ``t`` (N,): offsets and (a, omega, phase) terms.

    ``y_j(t) ~ c_j + sum_k A_jk sin(k w t + phi_jk)``, ``w = 2 pi / period``; the form of
    :func:`dynagen.trajectories.sinusoids`.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    w = 2 * np.pi / period
    cols = [np.ones_like(t)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(k * w * t), np.sin(k * w * t)]
    A = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    center = coef[0]
    terms = []
    for j in range(y.shape[1]):
        row = []
        for k in range(1, harmonics + 1):
            a, b = coef[2 * k - 1, j], coef[2 * k, j]
            # a cos + b sin = A sin(k w t + phi) with A = hypot(a, b), phi = atan2(a, b).
            row.append((float(np.hypot(a, b)), float(k * w), float(np.arctan2(a, b))))
        terms.append(row)
    return center, terms


class Arm(Model):
    """A robot arm's generated model with its limits and frame kinematics.

    Parameters
    ----------
    system : str
        ``"panda"``, ``"ur5"``, ``"puma560"`` (packaged) or a name under ``path``.
    params, path, **overrides
        As for :class:`dynagen.model.Model`.

    Examples
    --------
    >>> arm = Arm("panda")
    >>> arm.frames
    ('panda_hand_tcp', 'panda_link8')
    >>> arm.limits.effort.tolist()
    [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    """

    def __init__(self, system: str = "panda", params=None, *, path=None, **overrides):
        super().__init__(system, params, path=path, **overrides)
        if not hasattr(self.numpy, "JOINT_LIMITS"):
            raise ValueError(f"{self.name} is not a kinematic-tree system (no JOINT_LIMITS): derive it with "
                             "dynagen.authoring.TreeSystem (from_urdf, or a KinematicTree)")
        self.limits = joint_limits(self)

    @property
    def n(self) -> int:
        return len(self.orderings["q"])

    @property
    def frames(self) -> tuple:
        """The frames with generated kinematics, in the order the script declared them."""
        pre = "forward_kinematics_"
        return tuple(f[len(pre):] for f in self.numpy.FUNCTIONS if f.startswith(pre))

    @property
    def tool(self) -> str:
        """The output frame (the end effector)."""
        return self.numpy.OUTPUT_FRAME

    def _frame(self, frame):
        frame = frame or self.tool
        if frame not in self.frames:
            raise ValueError(f"{self.name} has no kinematics for frame {frame!r}; it has {self.frames}")
        return frame

    def pose(self, q, frame: str | None = None):
        """Position (..., 3) [m] and rotation (..., 3, 3) of ``frame`` (default the tool) in the root frame."""
        return getattr(self.numpy, f"forward_kinematics_{self._frame(frame)}")(q, self.params)

    def jacobian(self, q, frame: str | None = None):
        """Geometric Jacobian (..., 6, n) of ``frame``: rows (v of its origin, omega), root frame."""
        return getattr(self.numpy, f"jacobian_{self._frame(frame)}")(q, self.params)

    # ------------------------------------------------------------------ limits
    def check_motion(self, t, q, dq=None, tau=None, *, margin: float = 0.0) -> MotionCheck:
        """Refuse a motion that leaves the joint limits (:func:`dynagen.limits.check_joint_motion`)."""
        return check_joint_motion(self, t, q, dq, tau, margin=margin)

    # ------------------------------------------------------------------ inverse kinematics
    def inverse_kinematics(self, targets, q0, *, frame: str | None = None, posture=None, tol: float = 1e-12,
                           iterations: int = 50, stride: int = 16):
        """Joint positions placing ``frame``'s origin at each target, nearest to a posture (redundant arms).

        Solves ``min |q - posture|^2`` subject to ``p(q) = target`` for every target by Gauss-Newton steps
        ``J^+ e + (I - J^+ J)(posture - q)``: first along every ``stride``-th target in turn, each from the
        previous solution (``q0`` for the first), so the solutions stay on one branch; then all targets at once
        (batched calls), from the coarse solutions interpolated between.

        Parameters
        ----------
        targets : array_like (N, 3)
            Positions [m] in the root frame, in the order of a path.
        q0 : array_like (n,)
        posture : array_like (n,), optional
            Default ``q0``.
        tol : float
            Distance [m] each target must be reached to.

        Raises
        ------
        UnreachableError
            Naming the first target that is not reached to ``tol``.
        """
        targets = np.atleast_2d(np.asarray(targets, float))
        q0 = np.asarray(q0, float)
        if q0.shape != (self.n,) or targets.ndim != 2 or targets.shape[1] != 3:
            raise ValueError(f"inverse_kinematics takes targets (N, 3) and q0 ({self.n},), got {targets.shape} and "
                             f"{q0.shape}")
        posture = q0.copy() if posture is None else np.asarray(posture, float)
        frame = self._frame(frame)
        # The same points from the same start give the same solutions (a path retimed, as a faster lap is):
        # keyed on everything the solution depends on, the parameters included.
        key = (frame, targets.tobytes(), targets.shape, q0.tobytes(), posture.tobytes(), tol, iterations, stride,
               self.params.tobytes())
        cache = self.__dict__.setdefault("_ik_cache", {})
        if key in cache:
            return cache[key].copy()
        n_t = len(targets)
        coarse = sorted(set(range(0, n_t, max(1, stride))) | {n_t - 1})
        q = q0.copy()
        qc = np.empty((len(coarse), self.n))
        for i, k in enumerate(coarse):
            q = self._solve(targets[k][None], q[None], posture, frame, tol, iterations, first=k)[0]
            qc[i] = q
        guess = np.column_stack([np.interp(np.arange(n_t), coarse, qc[:, j]) for j in range(self.n)])
        q = self._solve(targets, guess, posture, frame, tol, iterations, first=0)
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = q
        return q.copy()

    def _solve(self, targets, q, posture, frame, tol, iterations, first):
        eye = np.eye(self.n)
        q = q.copy()
        for _ in range(iterations):
            p, _ = self.pose(q, frame)
            e = targets - p
            J = self.jacobian(q, frame)[:, :3]
            Jp = np.linalg.pinv(J)
            step = np.einsum("kij,kj->ki", Jp, e) + np.einsum("kij,kj->ki", eye - Jp @ J, posture - q)
            q += step
            if np.abs(e).max() < tol and np.abs(step).max() < 1e-10:
                return q
        p, _ = self.pose(q, frame)
        err = np.linalg.norm(targets - p, axis=1)
        bad = np.flatnonzero(~(err <= 10 * tol))
        if bad.size:
            k = int(bad[0])
            raise UnreachableError(f"{self.name}: the frame {frame} cannot reach target {first + k} "
                                   f"{targets[k].tolist()} m (inverse kinematics stops {err[k]:.3g} m away)")
        return q

    def cartesian_reference(self, path: Path, duration: float, *, q0, period: float | None = None,
                            frame: str | None = None, samples: int = 801, harmonics: int = 24, margin: float = 0.05,
                            name: str | None = None) -> "CartesianReference":
        """A joint reference that moves ``frame`` along a Cartesian path, checked against the limits.

        The path (3 coordinates, periodic with ``period``: each lap ends where it starts, best at rest) is solved
        by :meth:`inverse_kinematics` on ``samples`` points of a lap, from ``q0`` (nearest to it), and fitted by a
        Fourier series of ``harmonics`` terms per joint (:func:`fourier_fit`), a
        :func:`dynagen.trajectories.sinusoids` path whose derivatives are exact. The fitted motion's positions,
        speeds and the torques of the inverse dynamics along it are checked against the limits over the whole
        ``duration`` (:meth:`check_motion`, ``margin`` of each range kept free).

        Parameters
        ----------
        path : Path
            Cartesian positions [m] of the frame's origin.
        duration : float
            The horizon the reference serves [s].
        q0 : array_like (n,)
            Joint positions the inverse kinematics starts from and stays nearest to (the arm's redundancy).
        period : float, optional
            The path's period (default ``duration``: one lap).

        Raises
        ------
        UnreachableError, LimitError
        """
        period = duration if period is None else period
        if not duration > 0 or not period > 0:
            raise ValueError(f"duration and period must be > 0 s, got {duration!r} and {period!r}")
        frame = self._frame(frame)
        t = np.linspace(0.0, period, samples)
        p = path.evaluate(t, 0)[0]
        if p.shape[1] != 3:
            raise ValueError(f"the Cartesian path must have 3 coordinates, {path.name} has {p.shape[1]}")
        gap = float(np.linalg.norm(p[-1] - p[0]))
        if gap > 1e-9:
            raise ValueError(f"{path.name} does not close over {period} s (it ends {gap:.3g} m from its start): "
                             "a Fourier-fitted joint path repeats, so the Cartesian path must too")
        q = self.inverse_kinematics(p, q0, frame=frame)
        center, terms = fourier_fit(t[:-1], q[:-1], period, harmonics)
        joints = sinusoids(center, terms, name or f"{path.name}-joints",
                           f"joint motion of {frame} along {path.name} (IK, {harmonics} harmonics)",
                           t_final=duration)
        ref = CartesianReference(self, path, joints, duration, frame, margin)
        ref.samples = (t, q)
        ref.harmonics = harmonics
        tf = np.linspace(0.0, duration, int(round((2 * samples - 2) * duration / period)) + 1)
        qf = joints.evaluate(tf, 0)[0]
        pf, _ = self.pose(qf, frame)
        ref.fit_error = float(np.linalg.norm(pf - path.evaluate(tf, 0)[0], axis=1).max())
        ref.usage = ref.check(tf, self)
        return ref


class CartesianReference:
    """A joint reference whose frame follows a Cartesian path (:meth:`Arm.cartesian_reference`).

    What the joint-space laws take (``symbolic(t)`` and ``joint(t)`` give q_d, q_d', q_d''); ``path`` is the
    Cartesian path the plant's output (its tool frame) follows, and :meth:`check` refuses a run that would
    leave the plant's joint limits or the reference's horizon.

    Attributes
    ----------
    arm : Arm
    path : Path
        The Cartesian path (3 coordinates) [m].
    joints : Path
        The fitted joint path (n coordinates).
    duration : float
        The horizon it is defined on [s].
    fit_error : float
        Largest distance of the fitted motion's frame from the path [m], on a grid twice as fine as the IK's.
    usage : MotionCheck
        How much of each limit the motion uses with the arm's parameters.
    samples : (ndarray (N,), ndarray (N, n))
        The inverse kinematics' times and joint positions over one lap, which the series fits.
    harmonics : int
    """

    def __init__(self, arm, path, joints, duration, frame, margin):
        self.arm, self.path, self.joints, self.duration, self.frame, self.margin = arm, path, joints, duration, frame, \
            margin
        self.fit_error = float("nan")
        self.usage = None

    def symbolic(self, t):
        return tuple(self.joints.symbolic(t, 2))

    def joint(self, t):
        return self.joints.evaluate(np.asarray(t, dtype=float), 2)

    def check(self, t, plant) -> MotionCheck:
        """Refuse a grid past the horizon, or a motion outside the plant's limits (its own parameters' torques)."""
        t = np.asarray(t, dtype=float)
        if t.min() < 0 or t.max() > self.duration + 1e-12:
            raise ValueError(f"the reference {self.joints.name} is defined on [0, {self.duration:g}] s; the run asks "
                             f"for [{t.min():g}, {t.max():g}] s")
        model = getattr(plant, "model", None) or plant
        q, dq, ddq = self.joint(t)
        tau = model.numpy.inverse_dynamics(q, dq, ddq, model.params)
        return check_joint_motion(model, t, q, dq, tau, margin=self.margin)
