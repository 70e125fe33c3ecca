"""Delta robot control: the references the laws track, the slides' four joint-space laws, and excitation.

References
----------
:class:`JointReference` maps a Cartesian path ``X_d(t)`` (:mod:`dynagen.trajectories`) exactly to joint space
with the generated ``delta_joint_reference`` (``q_d = IK(X_d)``, ``q'_d = J^-1 X'_d``,
``q''_d = J^-1 (X''_d - J' q'_d)``), inside the law's CasADi graph. Before anything is simulated it checks the
sampled path against the reach (:class:`PathOutOfReachError`), the joint box ``DeltaRobot.joint_range``
(:class:`PathOutOfJointRangeError`) and the singularities, each refusal giving the first time (bisected to
1e-9 s).

Laws
----
Each law is the generic law of :mod:`dynagen.laws` on the Delta's model (the controller's own parameter
vector; the plant is simulated with its own, true, one), with a :class:`JointReference` and the slides'
default gains; where the slides print a different law, an argument selects the printed one:

* :class:`PDGravity`: :class:`dynagen.laws.PDGravity`, eq. (4);
* :class:`ComputedTorque`: :class:`dynagen.laws.ComputedTorque`; ``form="slides"`` is eq. (5) as printed;
* :class:`Backstepping`: :class:`dynagen.laws.Backstepping`, eq. (6) with the coupling term that cancels
  the cross term of V; ``coupling="slides"`` is the printed ``+J^T e``;
* :class:`AdaptiveBackstepping`: :class:`dynagen.laws.SlotineLi` with ``form="backstepping"`` on the regressor
  of ``pi = (m_nt, I_b, r_Gb)`` (the generated ``reference_regressor``), weighted by the slides' R;
  ``update="slides"`` is the printed sign of the update.

The sliding laws use the slides' signs, ``e = q - q_d``, ``s = q' - q'_r``, which are Slotine and Li's and
those of :mod:`dynagen.laws`. The slides' equations, the derivation and what the printed forms change are in
the generated reports: ``generated/delta.md`` (the model, ``pi`` and the regressor) and
``generated/errata.md`` (findings ``delta.eq4`` to ``delta.eq6``, ``delta.adaptive-*``).

Parameter convergence
---------------------
:func:`excitation` evaluates the slides' ``Sigma = int_T^{T+Delta} Y^T Y dt`` on sliding windows: singular
values, condition number, numerical rank at a tolerance relative to the largest singular value, and the time
constants ``Delta R K_d / sigma_i`` of the estimation error along each singular direction.

Runtime module: numpy, casadi, the generated Delta modules and :mod:`dynagen.laws`; never sympy or jinja2.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import casadi
import numpy as np

from ... import laws
from ...control import Controller
from ...trajectories import Path
from .robot import DeltaRobot, JointLimitError, SingularConfigurationError, SingularityWarning, UnreachableError

__all__ = [
    "PathOutOfReachError",
    "PathOutOfJointRangeError",
    "JointReference",
    "DeltaController",
    "PDGravity",
    "ComputedTorque",
    "Backstepping",
    "AdaptiveBackstepping",
    "Excitation",
    "rest_state",
    "excitation",
]

# ---------------------------------------------------------------------------------------------- references
class PathOutOfReachError(UnreachableError):
    """A reference path that leaves the robot's reach; raised before anything is simulated.

    Attributes
    ----------
    time : float
        First time the path leaves the reach [s], bisected between the last reachable and the first
        unreachable sample (to 1e-9 s).
    sample_time : float
        Time of the first unreachable sample [s].
    path : str
        The path's name.
    (and those of :class:`dynagen.delta.UnreachableError` at the first unreachable sample)
    """

    def __init__(self, message, time, sample_time, path, index, point, chains, shortfall, count):
        super().__init__(message, index, point, chains, shortfall, count)
        self.time, self.sample_time, self.path = time, sample_time, path


class PathOutOfJointRangeError(JointLimitError):
    """A reference path whose joint angles leave the robot's joint box; raised before anything is simulated.

    Attributes
    ----------
    time : float
        First time a joint leaves its range [s], bisected between the last sample inside the box and the
        first outside (to 1e-9 s).
    sample_time : float
        Time of the first sample outside the box [s].
    path : str
        The path's name.
    worst_time : float
        Sample time of the largest excursion [s].
    worst_joint, worst_angle : int, float
        The joint and its angle [rad] there.
    (and those of :class:`dynagen.systems.delta.JointLimitError` at the first sample outside the box, whose
    sample number is ``index``; ``count`` is the number of samples outside the box)
    """

    def __init__(self, message, time, sample_time, path, worst, limit, index, count):
        super().__init__(message, index, limit.point, limit.q, limit.joints, limit.box, limit.excess, count)
        self.time, self.sample_time, self.path = time, sample_time, path
        self.worst_time, self.worst_joint, self.worst_angle = worst


def _first_time(ok, t_in, t_out):
    """Bisect to 1e-9 s the first time in (t_in, t_out] at which ``ok(t)`` fails (``ok(t_in)`` holds)."""
    lo, hi = float(t_in), float(t_out)
    while hi - lo > 1e-9:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return hi


class JointReference:
    """A Cartesian path ``X_d(t)`` mapped exactly to joint space, checked against the reach first.

    Parameters
    ----------
    path : dynagen.trajectories.Path
        Cartesian reference (3) [m] with exact derivatives.
    t_final : float
        End of the horizon over which the path is checked (and may be tracked) [s].
    robot : DeltaRobot, optional
        Kinematic model used for the mapping (default Table 1). Controllers use their own copy.
    t0 : float
        Start of the horizon [s].
    check_dt : float
        Sampling step of the reachability check [s]; sample finer than the path's fastest feature
        (the figure-eight's z oscillation has period 0.31 s).
    volume : dynagen.delta.WorkingVolume, optional
        If given, the sampled path must also stay inside its alpha-shape (``workspace.check_path``), with
        clearance ``margin`` [m]; raises :class:`dynagen.workspace.WorkspaceError` otherwise.
    margin : float
        Clearance from the alpha-shape's boundary [m] (only with ``volume``).

    Raises
    ------
    PathOutOfReachError
        If some chain cannot close at some sample: the first time the path leaves, the chains and by how much.
    PathOutOfJointRangeError
        If the joint angles leave ``robot.joint_range`` at some sample: the first time, the joint, its angle,
        its range, the point, and the largest excursion.
    dynagen.delta.SingularConfigurationError
        If the path comes within ``robot.singular_tol`` of a singularity (a ``SingularityWarning`` within
        ``robot.warn_tol``), with the time.

    Attributes
    ----------
    summary : dict
        Evidence of the check: samples, smallest reach margin [m], smallest singularity measures s_X and s_q,
        joint span [deg], the joint box [deg] and the smallest clearance from it [deg], the alpha-shape check
        if any.
    """

    def __init__(self, path: Path, t_final: float, robot: DeltaRobot | None = None, *, t0: float = 0.0,
                 check_dt: float = 1e-3, volume=None, margin: float = 0.0):
        self.path = path
        self.robot = DeltaRobot() if robot is None else robot
        self.t0, self.t_final = float(t0), float(t_final)
        if not self.t_final > self.t0:
            raise ValueError(f"need t_final > t0, got t0 = {t0}, t_final = {t_final}")
        if not check_dt > 0:
            raise ValueError(f"check_dt must be > 0 s, got {check_dt}")
        if path.size != 3:
            raise ValueError(f"a Delta reference is a 3-D point path, {path.name!r} has {path.size} components")
        self.summary = self._check(check_dt, volume, margin)

    # -- the check ---------------------------------------------------------------------------------------------
    def _position(self, t):
        return self.path.evaluate(t, 0)[0]

    def _check(self, check_dt, volume, margin):
        robot = self.robot
        n = int(math.ceil((self.t_final - self.t0) / check_dt)) + 1
        t = np.linspace(self.t0, self.t_final, max(n, 2))
        X = self._position(t)
        ok = robot.reachable(X)
        if not ok.all():
            self._refuse(t, X, ok)
        _, margins, _, _ = robot.inverse_kinematics_margins(X)
        q = robot.numpy.inverse_kinematics(X, robot.params)
        inside = robot.within_joint_range(q)
        if not inside.all():
            self._refuse_joint_range(t, X, q, inside)
        box = robot.joint_range
        s_X, s_q = robot.singularity_measures(q, X)
        s = np.minimum(s_X, s_q)
        k = int(np.argmin(s))
        if s[k] < robot.warn_tol:
            kind = "parallel" if s_X[k] <= s_q[k] else "serial"
            text = (f"path {self.path.name!r} comes within {s[k]:.3g} of a {kind} singularity at t = {t[k]:.6g} s, "
                    f"X = {np.array2string(X[k], precision=5)} m")
            if s[k] < robot.singular_tol:
                raise SingularConfigurationError(f"{text} (< singular_tol = {robot.singular_tol:g}); refused",
                                                 kind, (k,), float(s[k]), robot.singular_tol)
            warnings.warn(SingularityWarning(f"{text} (< warn_tol = {robot.warn_tol:g})"), stacklevel=3)
        summary = {
            "samples": int(t.size), "check_dt_s": float(t[1] - t[0]),
            "min_reach_margin_m": float(margins.min()),
            "min_s_X": float(s_X.min()), "min_s_q": float(s_q.min()),
            "joint_span_deg": [float(np.degrees(q.min())), float(np.degrees(q.max()))],
            "joint_range_deg": np.degrees(box).tolist(),
            "min_joint_range_clearance_deg": float(np.degrees(np.minimum(q - box[:, 0], box[:, 1] - q).min())),
        }
        if volume is not None:
            from ...workspace import WorkspaceError, check_path

            chk = check_path(t, X, volume.shape, margin=margin)
            summary["alpha_shape"] = chk.message()
            if not chk.ok:
                raise WorkspaceError(f"path {self.path.name!r} refused: {chk.message()}")
        return summary

    def _refuse(self, t, X, ok):
        k = int(np.argmin(ok))
        robot = self.robot
        if k == 0:
            t_cross = float(t[0])
        else:
            t_cross = _first_time(lambda tt: bool(robot.reachable(self._position(np.array([tt]))[0])), t[k - 1], t[k])
        detail, chains, shortfall = f"X = {np.array2string(X[k], precision=6)} m is out of reach", (), {}
        try:
            robot.check_reachable(X[k])
        except UnreachableError as exc:
            detail, chains, shortfall = str(exc), exc.chains, exc.shortfall
        count = int((~ok).sum())
        start = "starts out of reach" if k == 0 else f"leaves the reach at t = {t_cross:.9g} s"
        raise PathOutOfReachError(
            f"reference {self.path.name!r} ({self.path.description}) {start} (first unreachable sample "
            f"t = {t[k]:.6g} s; {count} of {t.size} samples on [{self.t0:g}, {self.t_final:g}] s are unreachable): "
            f"{detail}", t_cross, float(t[k]), self.path.name, (k,), X[k].copy(), chains, shortfall, count)

    def _refuse_joint_range(self, t, X, q, inside):
        k = int(np.argmin(inside))
        robot = self.robot

        def in_box(tt):
            Xt = self._position(np.array([tt]))[0]
            return bool(robot.reachable(Xt)) and bool(robot.within_joint_range(
                robot.numpy.inverse_kinematics(Xt, robot.params)))

        t_cross = float(t[0]) if k == 0 else _first_time(in_box, t[k - 1], t[k])
        try:
            robot.check_joint_range(q[k], X[k])
        except JointLimitError as exc:
            limit = exc
        box = robot.joint_range
        excess = np.maximum(box[:, 0] - q, q - box[:, 1])
        n, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
        worst = (float(t[n]), int(j) + 1, float(q[n, j]))
        count = int((~inside).sum())
        start = "starts outside the joint box" if k == 0 else f"leaves the joint box at t = {t_cross:.9g} s"
        raise PathOutOfJointRangeError(
            f"reference {self.path.name!r} ({self.path.description}) {start} (first sample outside "
            f"t = {t[k]:.6g} s; {count} of {t.size} samples on [{self.t0:g}, {self.t_final:g}] s are outside): "
            f"{limit}. Farthest outside: joint {worst[1]} at {np.degrees(worst[2]):.4f} deg ({worst[2]:.6g} rad) "
            f"at t = {worst[0]:.6g} s, X = {np.array2string(X[n], precision=6)} m",
            t_cross, float(t[k]), self.path.name, worst, limit, (k,), count)

    # -- evaluation ---------------------------------------------------------------------------------------------
    def symbolic(self, t):
        """``(q_d, q'_d, q''_d)`` as CasADi expressions of the symbol ``t`` (generated joint_reference)."""
        X, dX, ddX = self.path.symbolic(t, 2)
        q, dq, ddq = self.robot.casadi.joint_reference(X, dX, ddX, casadi.DM(self.robot.params))
        return q, dq, ddq

    def cartesian(self, t):
        """Numeric ``(X_d, X'_d, X''_d)`` on the grid ``t`` (N,), each (N, 3) [m, m/s, m/s^2]."""
        return self.path.evaluate(np.asarray(t, dtype=float), 2)

    def joint(self, t):
        """Numeric ``(q_d, q'_d, q''_d)`` on the grid ``t`` (N,), each (N, 3) [rad, rad/s, rad/s^2]."""
        self.check_horizon(t)
        X, dX, ddX = self.cartesian(t)
        return self.robot.numpy.joint_reference(X, dX, ddX, self.robot.params)

    def check_horizon(self, t) -> None:
        """Refuse times outside the horizon ``[t0, t_final]`` the path was checked on (``ValueError``)."""
        t = np.asarray(t, dtype=float)
        tol = 1e-9 * max(1.0, abs(self.t_final))
        if t.min() < self.t0 - tol or t.max() > self.t_final + tol:
            raise ValueError(f"reference {self.path.name!r} was checked on [{self.t0:g}, {self.t_final:g}] s only; "
                             f"asked for [{t.min():g}, {t.max():g}] s")

    def __repr__(self):
        return f"JointReference({self.path.name!r}, t in [{self.t0:g}, {self.t_final:g}] s)"


# ---------------------------------------------------------------------------------------------- controllers
def _law_model(reference, model):
    """The law's model: ``model``, or by default the robot the checked ``reference`` was mapped with."""
    if not isinstance(reference, JointReference):
        raise TypeError(f"reference must be a JointReference (checked path), got {reference!r}")
    return reference.robot if model is None else model


class DeltaController(Controller):
    """What the Delta adds to each generic law: a checked :class:`JointReference`, its horizon, ``q - q_d``.

    The laws derive from it and from their law of :mod:`dynagen.laws`, which is built with the law's model
    (the argument ``model``, a :class:`DeltaRobot`; default ``reference.robot``): its parameter vector enters
    every generated function the law calls, while the plant is simulated with its own, true, parameters. The
    tracked path is the reference's Cartesian path, followed by the platform point (the Delta's output).
    """

    nx, nu = 6, 3
    name = "delta"

    def check_tracking(self, t, plant) -> None:
        """Refuse a grid outside the horizon the reference was checked on."""
        self.reference.check_horizon(t)

    def joint_errors(self, t, x):
        """``(q - q_d, q' - q'_d)`` [rad, rad/s] on the grid ``t`` (N,) for states ``x`` (N, 6) (the slides' sign)."""
        qd, dqd, _ = self.reference.joint(t)
        x = np.asarray(x, dtype=float)
        return x[:, :3] - qd, x[:, 3:] - dqd


class PDGravity(DeltaController, laws.PDGravity):
    """PD with gravity compensation, eq. (4): ``tau = K_P e + K_D e' + G(q)``, ``e = q_d - q``.

    Parameters
    ----------
    reference : JointReference
    kp, kd : float or array_like
        K_P [N m/rad] and K_D [N m s/rad]; slides: 1500 and 60.
    model : DeltaRobot, optional
        Model for G(q).
    """

    def __init__(self, reference, kp=1500.0, kd=60.0, model=None):
        laws.PDGravity.__init__(self, _law_model(reference, model), reference, kp, kd)


class ComputedTorque(DeltaController, laws.ComputedTorque):
    """Computed torque, ``e = q_d - q``: textbook (default) or the slides' eq. (5).

    Parameters
    ----------
    reference : JointReference
    kp, kd : float or array_like
        K_P and K_D; slides: 500 and 100. In the textbook form they are [s^-2] and [s^-1] (the error obeys
        ``e'' + K_D e' + K_P e = 0``: poles -5.28 and -94.7 s^-1 for the defaults); in the slides' form they are
        torque gains [N m/rad], [N m s/rad].
    form : {"textbook", "slides"}
        ``"textbook"``: ``tau = M (q''_d + K_D e' + K_P e) + C q' + G``.
        ``"slides"``: ``tau = M q''_d + C q' + G + K_P e + K_D e'`` (eq. 5 as printed).
    model : DeltaRobot, optional
        Model for M, C, G.
    """

    def __init__(self, reference, kp=500.0, kd=100.0, form="textbook", model=None):
        laws.ComputedTorque.__init__(self, _law_model(reference, model), reference, kp, kd, form)


class Backstepping(DeltaController, laws.Backstepping):
    """Backstepping, eq. (6) with the Lyapunov sign: ``tau = M q''_r + C q'_r + G - K_d s - e``, ``e = q - q_d``.

    That is :class:`dynagen.laws.Backstepping` (the slides' signs are Slotine and Li's). :meth:`lyapunov` gives
    ``V = 1/2 s^T M s + 1/2 e^T e`` and ``W = s^T K_d s + e^T Lambda e`` (``V' = -W`` with the true model).

    Parameters
    ----------
    reference : JointReference
    kd : float or array_like
        K_d [N m s/rad]; slides: 50.
    lam : float or array_like
        Lambda [s^-1]; slides: 400.
    model : DeltaRobot, optional
        Model for M, C, G.
    coupling : {"lyapunov", "slides"}
        ``"lyapunov"``: the coupling term ``-e`` that cancels the cross term of V'; ``"slides"``: the printed
        ``+J(q)^T e``, kept to measure what it changes (V' is then no longer ``-W``).
    """

    def __init__(self, reference, kd=50.0, lam=400.0, model=None, coupling="lyapunov"):
        laws.Backstepping.__init__(self, _law_model(reference, model), reference, kd, lam)
        if coupling not in ("lyapunov", "slides"):
            raise ValueError(f"coupling must be 'lyapunov' or 'slides', got {coupling!r}")
        self.coupling = coupling
        if coupling == "slides":
            self.name = "delta_bs_slides"

    @property
    def gains(self):
        """The law's gains under the slides' names (3x3 arrays)."""
        return {"K_d": self.kd, "Lambda": self.lam}

    def coupling_term(self, x, e):
        """``-e`` (the Lyapunov term), or the printed ``+J(q)^T e``; ``e = q - q_d``."""
        if self.coupling == "lyapunov":
            return -e
        return casadi.mtimes(self.evaluate("jacobian", x).T, e)


class AdaptiveBackstepping(DeltaController, laws.SlotineLi):
    """Adaptive backstepping: ``tau = Y pi_hat - K_d s - e``, ``pi_hat' = -R^-1 Y^T s``; ``z = pi_hat`` (nz = 3).

    That is :class:`dynagen.laws.SlotineLi` (``form="backstepping"``, weight ``R = Gamma^-1``) on the generated
    Slotine-Li regressor ``Y(q, q', q'_r, q''_r)`` of ``pi = (m_nt, I_b, r_Gb)``.
    :meth:`lyapunov` gives ``V = 1/2 s^T M s + 1/2 e^T e + 1/2 pi~^T R pi~`` and ``W = s^T K_d s + e^T Lambda e``.

    Parameters
    ----------
    reference : JointReference
    kd, lam : float or array_like
        K_d and Lambda as in :class:`Backstepping`; slides: 50 and 400.
    R : float or array_like
        Adaptation weight (scalar times identity, or SPD 3x3); slides: 30. Units make ``pi~^T R pi~`` an
        energy, i.e. R_ii in J per (unit of pi_i)^2.
    pi0 : array_like, shape (3,), optional
        Initial estimate (m_nt [kg], I_b [kg m^2], r_Gb [kg m]); default half the model's pi.
    model : DeltaRobot, optional
        Kinematics (and g) for the regressor; its masses enter only through the default ``pi0``.
    adapt : bool
        False freezes pi_hat at pi0 (then the law is :class:`Backstepping` with the model pi0).
    update : {"lyapunov", "slides"}
        ``"lyapunov"``: ``pi_hat' = -R^-1 Y^T s`` (this module's ``s = q' - q'_r``); ``"slides"``: the printed
        ``+R^-1 Y^T s`` with the same ``s``, kept to show that it makes V grow.
    """

    def __init__(self, reference, kd=50.0, lam=400.0, R=30.0, pi0=None, model=None, adapt=True,
                 update="lyapunov"):
        if update not in ("lyapunov", "slides"):
            raise ValueError(f"update must be 'lyapunov' or 'slides', got {update!r}")
        model = _law_model(reference, model)
        if pi0 is None:
            pi0 = 0.5 * model.numpy.dynamic_parameters(model.params)
        # Checked here too, so that a bad R is refused under its own name rather than as the generic weight.
        R = laws.gain(R, 3, "R")
        laws.SlotineLi.__init__(self, model, reference, kd, lam, None, pi0, weight=R, regressor="regressor",
                                form="backstepping", adapt=adapt)
        self.R, self.Rinv, self.pi0 = self.gamma_inv, self.gamma, self.theta0
        self.update = update
        if adapt and update == "slides":
            self.name = "delta_abs_slides"

    @property
    def gains(self):
        """The law's gains under the slides' names (3x3 arrays)."""
        return {"K_d": self.kd, "Lambda": self.lam, "R": self.R}

    def estimate_rate(self, Y, s):
        """``-R^-1 Y^T s`` (the Lyapunov sign), or the printed ``+R^-1 Y^T s``; ``s = q' - q'_r``."""
        if self.update == "lyapunov":
            return super().estimate_rate(Y, s)
        return casadi.mtimes(casadi.DM(self.Rinv), casadi.mtimes(Y.T, s))


# ---------------------------------------------------------------------------------------------- running
def rest_state(robot: DeltaRobot, X) -> np.ndarray:
    """Plant state (q, q') at rest with the platform at ``X`` [m]: ``q = IK(X)``, ``q' = 0``; shape (6,)."""
    return np.concatenate([robot.inverse_kinematics(np.asarray(X, dtype=float)), np.zeros(3)])


# ---------------------------------------------------------------------------------------------- excitation
@dataclass
class Excitation:
    """The slides' ``Sigma = int_T^{T+Delta} Y^T Y dt`` on sliding windows.

    Attributes
    ----------
    T : ndarray (W,)
        Window starts [s].
    window : float
        Delta [s].
    singular_values : ndarray (W, 3)
        Of Sigma, descending.
    condition : ndarray (W,)
        sigma_max / sigma_min (inf if sigma_min = 0).
    rank : ndarray (W,) of int
        Number of singular values above ``rtol * sigma_max``.
    rtol : float
        The rank tolerance, relative to the largest singular value.
    directions : ndarray (W, 3, 3)
        Right singular vectors (columns), the parameter combinations the windows excite, strongest first.
    scale : ndarray (3,)
        Parameter scaling D used (Sigma_s = D Sigma D); ones for the raw Sigma.
    """

    T: np.ndarray
    window: float
    singular_values: np.ndarray
    condition: np.ndarray
    rank: np.ndarray
    rtol: float
    directions: np.ndarray
    scale: np.ndarray

    def time_constants(self, R, kd) -> np.ndarray:
        """Decay times ``Delta R K_d / sigma_i`` [s] of the estimation error along each direction, (W, 3).

        Quasi-static estimate for scalar R and K_d: ``s ~ K_d^-1 Y pi~`` gives ``pi~' ~ -(R K_d)^-1 Y^T Y pi~``;
        only meaningful for the raw Sigma (``scale`` all ones).
        """
        with np.errstate(divide="ignore"):
            return self.window * float(R) * float(kd) / self.singular_values

    def summary(self) -> dict:
        """Worst, median and best window: smallest singular value, condition number, rank."""
        sv, cond = self.singular_values, self.condition
        return {"windows": int(len(self.T)), "window_s": float(self.window), "rank_rtol": float(self.rtol),
                "rank_min": int(self.rank.min()), "rank_max": int(self.rank.max()),
                "fraction_full_rank": float(np.mean(self.rank == 3)),
                "sigma_max_median": float(np.median(sv[:, 0])), "sigma_min_median": float(np.median(sv[:, -1])),
                "condition_median": float(np.median(cond)), "condition_max": float(cond.max()),
                "condition_min": float(cond.min())}


def excitation(t, Y, window: float, step: float | None = None, rtol: float = 1e-3, scale=None) -> Excitation:
    """Sliding-window ``Sigma(T) = int_T^{T+window} Y^T Y dt`` with singular values, condition and rank.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s] (any increasing grid; trapezoidal rule).
    Y : array_like, shape (N, 3, 3)
        Regressor samples.
    window : float
        Delta [s].
    step : float, optional
        Spacing of the window starts [s]; default ``window / 10``.
    rtol : float
        Numerical rank tolerance relative to the largest singular value of each window. Default 1e-3:
        a direction below it is excited over 1000x less than the best one (its estimation error decays
        over 1000x slower), which is no convergence on any practical horizon; the quadrature and
        integration noise floor (~1e-8) is far below it.
    scale : array_like, shape (3,), optional
        Scale the parameters first (``Sigma_s = D Sigma D``, ``D = diag(scale)``), e.g. by their true values
        so that the singular values compare relative errors instead of mixed units.

    Returns
    -------
    Excitation
    """
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if Y.shape != (t.size, 3, 3):
        raise ValueError(f"Y must have shape ({t.size}, 3, 3), got {Y.shape}")
    if not 0 < window <= t[-1] - t[0]:
        raise ValueError(f"window must be in (0, {t[-1] - t[0]:g}] s, got {window}")
    D = np.ones(3) if scale is None else np.asarray(scale, dtype=float).reshape(3)
    YD = Y * D[None, None, :]
    YtY = np.einsum("nki,nkj->nij", YD, YD)
    cum = np.concatenate([np.zeros((1, 3, 3)),
                          np.cumsum(0.5 * (YtY[1:] + YtY[:-1]) * np.diff(t)[:, None, None], axis=0)])
    step = window / 10 if step is None else float(step)
    T = np.arange(t[0], t[-1] - window + 1e-9 * window, step)

    def at(tt):
        return np.stack([np.interp(tt, t, cum[:, i, j]) for i in range(3) for j in range(3)], -1).reshape(-1, 3, 3)

    Sigma = at(T + window) - at(T)
    Sigma = 0.5 * (Sigma + np.swapaxes(Sigma, 1, 2))
    _, sv, vt = np.linalg.svd(Sigma)
    with np.errstate(divide="ignore"):
        cond = np.where(sv[:, -1] > 0, sv[:, 0] / np.where(sv[:, -1] > 0, sv[:, -1], 1.0), np.inf)
    rank = (sv > rtol * sv[:, :1]).sum(axis=1)
    return Excitation(T, float(window), sv, cond, rank, float(rtol), np.swapaxes(vt, 1, 2), D)
