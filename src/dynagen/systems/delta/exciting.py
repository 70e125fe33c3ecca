"""Exciting trajectories for the Delta robot: its working volume and motor limits as design constraints.

The generic design (:func:`dynagen.identification.design_excitation`: a rest-to-rest Fourier series per
joint, the condition number of the parameter-scaled ``Sigma = int Y^T Y dt`` minimised by IPOPT) needs the
robot's constraints; this module states them for :class:`DeltaRobot`, imposes them on the design grid as
CasADi expressions of the generated model, and checks the result afterwards on a 1 ms grid with the robot's
own numeric checks (independent of those expressions).

Constraints (:class:`ExcitationLimits`; every one at every time of the period):

* **joint box**: the robot's ``joint_range`` (default [-45 deg, 120 deg]) shrunk by ``joint_margin``;
* **serial singularity / branch**: ``-Phi_q,ii / (2 l_A l_B) >= s_min`` per chain, ``s_min = warn_tol +
  singularity_margin``: the serial measure s_q of :class:`DeltaRobot`, with its sign, so that the arm also
  stays on the elbow-out branch the inverse kinematics uses;
* **parallel singularity**: ``s_X >= s_min`` (s_X = smallest singular value of ``Phi_X / (2 l_B)``), imposed
  smoothly as ``A A^T - s_min^2 I`` positive semi-definite (its principal minors >= 0, ``A = Phi_X / 2 l_B``);
* **reach**: every chain ``reach_margin`` from failing to close, ``l_B - d_min,i >= r`` and ``d_max,i - l_B
  >= r`` (the distances of the platform point from chain i's elbow circle);
* **motor speed** ``|q'_i| <= speed`` and **motor torque** ``|tau_i| <= torque``, tau the inverse dynamics
  (as ``Y(q, q', q'') pi``) with the robot's parameters;
* **bandwidth**: the highest harmonic ``N / T <= max_frequency``.

The defaults and why (the slides give no motor data; Table 1: 0.2 m rear arms of 0.1 kg):

* ``torque = 1.0 N m`` and ``speed = 3.0 rad/s``: the envelope of what the slides themselves ask of this robot.
  The inverse dynamics along the slides' figure-eight needs up to 0.87 N m at up to 2.85 rad/s (its 20 rad/s
  z oscillation); the slides' circle, 0.26 N m at 0.15 rad/s; the quintic point-to-point move, 0.44 N m.
  The designed trajectory may ask as much as the most demanding of them, rounded up, and no more; the
  start-up spikes of the slides' gains (up to 31 N m, and 2143 N m for the set-point step) are not a motor
  rating.
* ``joint_margin = 5 deg``, ``singularity_margin = 0.10`` (s >= 0.15, three times the warning threshold
  ``warn_tol = 0.05``), ``reach_margin = 10 mm``: clearance from the edges of the working volume that the
  tracking error of a real run and a model error of a few per cent cannot use up (the slides' circle keeps
  17 mm of reach at its used height, the figure-eight 39 mm).
* ``max_frequency = 5 Hz``: the identification differentiates measured angles through a zero-phase
  low-pass filter (:mod:`dynagen.course.experiments.delta_identification`: 10 Hz); the motion must lie well
  inside its pass band, and far below the closed loop's bandwidth.
* ``grid_tighten``: the design grid samples the period (50 samples, 10 per period of the highest harmonic),
  and between two samples a constrained quantity may go further than at either: for a peak made of the
  highest harmonic by up to 1 - cos(pi / 10) = 4.9 %. On the grid every limit is therefore tightened (the
  speed and torque limits by 6 %, the joint margin by 0.5 deg, s_min by 0.01, the reach margin by 1 mm), and
  the 1 ms check afterwards uses the nominal limits.

The closed loop's reference: :class:`JointTrajectoryReference` (a :class:`JointReference` whose joint-space
trajectory is given). The laws of :mod:`dynagen.systems.delta.control` take a :class:`JointReference` built
from a Cartesian path, which they map to joint space through the generated inverse kinematics. The designed
trajectory lives in joint space; the subclass keeps the Cartesian image ``X_d(t) = FK(q_d(t))`` as the
reference's path (so every check of :class:`JointReference` runs unchanged on it, and ``track`` measures the
platform against it) but hands the laws ``q_d, q'_d, q''_d`` directly, in closed form: exact by construction
instead of to the rounding of an FK-IK round trip, and without the inverse kinematics, J and J' in the
closed-loop graph, whose C build is smaller for it. It also checks that ``IK(FK(q_d)) = q_d``: that the
trajectory lies on the inverse kinematics' branch, where the base class's checks apply.

Runtime module: numpy, CasADi and the generated Delta modules (through :class:`DeltaRobot`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi
import numpy as np

from ...identification import (ConstraintViolation, DesignError, ExcitationDesign, FourierTrajectory, PointConstraint,
                               design_excitation, information_matrix)
from ...trajectories import Path
from .control import JointReference
from .robot import AssemblyError, DeltaRobot

__all__ = ["ExcitationLimits", "ExcitationConstraintError", "DesignError", "excitation_constraints",
           "verify_excitation", "DeltaExcitation", "design_delta_excitation", "JointTrajectoryReference",
           "regressor_function", "cartesian_path", "trajectory_information", "adaptation_weight"]


class ExcitationConstraintError(ConstraintViolation):
    """A Delta excitation trajectory (or its limits) violates a constraint; names it, the time and the values."""


@dataclass(frozen=True)
class ExcitationLimits:
    """The limits an exciting trajectory of the Delta must respect (defaults and reasons: module docstring).

    Attributes
    ----------
    joint_margin : float
        Clearance from the robot's joint box [rad] (5 deg).
    singularity_margin : float
        s_X and s_q must stay ``warn_tol + singularity_margin`` or more (0.10).
    reach_margin : float
        Every chain this far from failing to close [m] (0.010).
    speed : float
        Motor speed limit |q'_i| [rad/s] (3.0).
    torque : float
        Motor torque limit |tau_i| [N m] (1.0).
    max_frequency : float
        Highest harmonic N / T allowed [Hz] (5.0).
    grid_tighten : float
        Relative tightening of the speed and torque limits on the design grid (0.06).
    grid_joint : float
        Extra joint clearance on the design grid [rad] (0.5 deg).
    grid_singularity : float
        Extra singularity clearance on the design grid (0.01).
    grid_reach : float
        Extra reach clearance on the design grid [m] (0.001).
    """

    joint_margin: float = math.radians(5.0)
    singularity_margin: float = 0.10
    reach_margin: float = 0.010
    speed: float = 3.0
    torque: float = 1.0
    max_frequency: float = 5.0
    grid_tighten: float = 0.06
    grid_joint: float = math.radians(0.5)
    grid_singularity: float = 0.01
    grid_reach: float = 0.001

    def s_min(self, robot: DeltaRobot) -> float:
        """The smallest singularity measure allowed, ``warn_tol + singularity_margin``."""
        return robot.warn_tol + self.singularity_margin

    def check(self, robot: DeltaRobot, period: float, harmonics: int, q0) -> None:
        """Refuse limits that no trajectory can meet, naming the limit.

        Raises
        ------
        ExcitationConstraintError
            A limit that is not a finite positive number (or a margin < 0); ``s_min >= 1`` (the measures never
            exceed 1); a joint box the margin empties; a start ``q0`` outside the shrunk box; a period too short
            for the harmonics (``N / T > max_frequency``).
        """
        for name in ("speed", "torque", "max_frequency"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise _limit_error(f"{name} limit", f"must be a finite number > 0, got {v!r}")
        for name in ("joint_margin", "singularity_margin", "reach_margin", "grid_tighten", "grid_joint",
                     "grid_singularity", "grid_reach"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise _limit_error(name, f"must be a finite number >= 0, got {v!r}")
        if self.grid_tighten >= 1:
            raise _limit_error("grid_tighten", f"must be < 1 (a fraction of the speed and torque limits), got "
                                               f"{self.grid_tighten!r}")
        s = self.s_min(robot) + self.grid_singularity
        if s >= 1:
            raise _limit_error("singularity margin", f"s_X, s_q >= warn_tol + singularity_margin (+ the grid's "
                                                     f"{self.grid_singularity:g}) = {s:g} is impossible: both "
                                                     "measures are at most 1")
        box = robot.joint_range
        m = self.joint_margin + self.grid_joint
        if not (box[:, 1] - box[:, 0] > 2 * m).all():
            j = int(np.argmin(box[:, 1] - box[:, 0])) + 1
            raise _limit_error("joint box", f"the margin {math.degrees(m):.4g} deg on both sides empties joint {j}'s "
                                            f"range [{math.degrees(box[j - 1, 0]):.4g}, "
                                            f"{math.degrees(box[j - 1, 1]):.4g}] deg")
        q0 = np.asarray(q0, dtype=float).reshape(3)
        out = (q0 < box[:, 0] + m) | (q0 > box[:, 1] - m)
        if out.any():
            j = int(np.argmax(out)) + 1
            raise _limit_error("joint box", f"the start q0 = {np.round(np.degrees(q0), 4).tolist()} deg puts joint "
                                            f"{j} outside [{math.degrees(box[j - 1, 0] + m):.4g}, "
                                            f"{math.degrees(box[j - 1, 1] - m):.4g}] deg (the box shrunk by the "
                                            "margin)")
        if not (period > 0 and math.isfinite(period)):
            raise _limit_error("period", f"must be a finite time > 0 s, got {period!r}")
        f_top = harmonics / period
        if f_top > self.max_frequency * (1 + 1e-12):
            raise _limit_error("bandwidth", f"the period {period:g} s is too short for {harmonics} harmonics: the "
                                            f"highest one is at N / T = {f_top:.4g} Hz > max_frequency = "
                                            f"{self.max_frequency:g} Hz; make the period at least "
                                            f"{harmonics / self.max_frequency:g} s or use fewer harmonics")

    def as_dict(self) -> dict:
        return asdict(self)


def _limit_error(constraint, why):
    return ExcitationConstraintError(f"excitation limit {constraint!r}: {why}", constraint, "", math.nan, math.nan,
                                     math.nan, math.nan)


def regressor_function(robot: DeltaRobot) -> casadi.Function:
    """``(q, dq, ddq) -> Y (3 x 3)``: the generated regressor with ``robot``'s parameters (pi = (m_nt, I_b, r_Gb))."""
    q, dq, ddq = casadi.SX.sym("q", 3), casadi.SX.sym("dq", 3), casadi.SX.sym("ddq", 3)
    Y = robot.casadi.regressor(q, dq, ddq, casadi.DM(robot.params))
    return casadi.Function("delta_regressor_at", [q, dq, ddq], [Y], ["q", "dq", "ddq"], ["Y"])


def excitation_constraints(robot: DeltaRobot, limits: ExcitationLimits) -> list:
    """The design constraints of :class:`ExcitationLimits` as :class:`dynagen.identification.PointConstraint`.

    Built on the generated CasADi model of ``robot``: ``forward_kinematics``, ``constraint_jacobians``,
    ``inverse_kinematics_margins``, ``regressor`` and ``dynamic_parameters``.
    """
    p = casadi.DM(robot.params)
    q, dq, ddq = casadi.SX.sym("q", 3), casadi.SX.sym("dq", 3), casadi.SX.sym("ddq", 3)
    ca = robot.casadi
    X = ca.forward_kinematics(q, p)
    Phi_X, Phi_q = ca.constraint_jacobians(q, X, p)
    lA, lB = robot.param("l_A"), robot.param("l_B")
    pi = ca.dynamic_parameters(p)
    tau = casadi.mtimes(ca.regressor(q, dq, ddq, p), pi)
    _, _, d_min, d_max = ca.inverse_kinematics_margins(X, p)
    s_min = limits.s_min(robot)
    s_grid = s_min + limits.grid_singularity
    A = Phi_X / (2 * lB)
    G = casadi.mtimes(A, A.T) - s_grid ** 2 * casadi.SX.eye(3)
    minors = casadi.vertcat(G[0, 0] * G[1, 1] - G[0, 1] ** 2, G[0, 0] * G[2, 2] - G[0, 2] ** 2,
                            G[1, 1] * G[2, 2] - G[1, 2] ** 2, casadi.det(G))
    box = robot.joint_range
    joints = ("joint 1", "joint 2", "joint 3")
    chains = ("chain 1", "chain 2", "chain 3")

    def fn(name, expr):
        return casadi.Function(name, [q, dq, ddq], [expr], ["q", "dq", "ddq"], ["c"])

    v, T = limits.speed, limits.torque
    return [
        PointConstraint(f"joint box shrunk by {math.degrees(limits.joint_margin):g} deg", fn("joint_box", q),
                        box[:, 0] + limits.joint_margin, box[:, 1] - limits.joint_margin, limits.grid_joint, "rad",
                        joints),
        PointConstraint(f"motor speed |q'_i| <= {v:g} rad/s", fn("speed", dq), -v, v, limits.grid_tighten * v,
                        "rad/s", joints),
        PointConstraint(f"motor torque |tau_i| <= {T:g} N m", fn("torque", tau), -T, T, limits.grid_tighten * T,
                        "N m", joints),
        PointConstraint(f"serial singularity s_q >= {s_min:g} (elbow-out branch)",
                        fn("serial", -casadi.diag(Phi_q) / (2 * lA * lB)), s_min, np.inf, limits.grid_singularity,
                        "", chains),
        PointConstraint(f"parallel singularity s_X >= {s_min:g} (A A^T - {s_grid:g}^2 I positive semi-definite, "
                        f"A = Phi_X / 2 l_B)", fn("parallel", minors), 0.0, np.inf, 0.0, "",
                        ("minor 12", "minor 13", "minor 23", "det")),
        PointConstraint(f"reach margin >= {limits.reach_margin * 1e3:g} mm",
                        fn("reach", casadi.vertcat(lB - d_min, d_max - lB)), limits.reach_margin, np.inf,
                        limits.grid_reach, "m",
                        tuple(f"{c} (l_B - d_min)" for c in chains) + tuple(f"{c} (d_max - l_B)" for c in chains)),
    ]


def _raise(name, t, values, lower, upper, labels, unit, scale=1.0, shown_unit=None):
    """Raise :class:`ExcitationConstraintError` at the worst excess of ``values`` (K, k) over [lower, upper]."""
    over = np.maximum(values - upper, lower - values)
    if not (over > 0).any():
        return
    k, j = np.unravel_index(int(np.argmax(over)), over.shape)
    v = float(values[k, j])
    bound = float(np.broadcast_to(upper, values.shape[1:])[j] if v > np.broadcast_to(upper, values.shape[1:])[j]
                  else np.broadcast_to(lower, values.shape[1:])[j])
    u = unit if shown_unit is None else shown_unit
    count = int((over > 0).any(axis=1).sum())
    raise ExcitationConstraintError(
        f"the trajectory violates {name!r} on the {1e3 * (t[1] - t[0]):.3g} ms check grid: {labels[j]} = "
        f"{v * scale:.6g} {u} at t = {t[k]:.6g} s against the limit {bound * scale:.6g} {u} (by "
        f"{float(over[k, j]) * scale:.3g} {u}; {count} of {t.size} samples outside)",
        name, labels[j], float(t[k]), v, bound, float(over[k, j]))


def verify_excitation(robot: DeltaRobot, trajectory: FourierTrajectory, limits: ExcitationLimits,
                      dt: float = 1e-3) -> dict:
    """Check every limit on a grid of step ``dt`` over one period with the robot's own numeric checks.

    Independent of the design's CasADi expressions: the joint box and speeds from the closed forms, the torques
    from the generated numpy ``inverse_dynamics``, the platform point from :meth:`DeltaRobot.forward_kinematics`
    (which refuses configurations that do not assemble), the branch by ``IK(FK(q)) = q``, the singularity
    measures by :meth:`DeltaRobot.singularity_measures` (s_X by an SVD), the reach margins by
    :meth:`DeltaRobot.inverse_kinematics_margins`, and :meth:`DeltaRobot.in_working_volume` at
    ``tol = s_min``. Also the start and end at rest.

    Returns
    -------
    dict
        The worst values: ``max_speed_rad_s``, ``max_torque_Nm``, ``min_s_X``, ``min_s_q``,
        ``min_reach_margin_m``, ``min_joint_clearance_deg`` (from the box), ``joint_span_deg``,
        ``rest_residual``, ``samples``, ``dt_s``.

    Raises
    ------
    ExcitationConstraintError
        Naming the constraint, the joint or chain, the time, the value and the limit.
    """
    n = int(math.ceil(trajectory.period / dt))
    t = np.arange(n + 1) * (trajectory.period / n)
    q, dq, ddq = trajectory.evaluate(t)
    box = robot.joint_range
    jl = ("joint 1", "joint 2", "joint 3")
    cl = ("chain 1", "chain 2", "chain 3")
    _raise(f"joint box shrunk by {math.degrees(limits.joint_margin):g} deg", t, q, box[:, 0] + limits.joint_margin,
           box[:, 1] - limits.joint_margin, jl, "rad", 180 / math.pi, "deg")
    _raise(f"motor speed |q'_i| <= {limits.speed:g} rad/s", t, dq, -limits.speed, limits.speed, jl, "rad/s")
    tau = robot.numpy.inverse_dynamics(q, dq, ddq, robot.params)
    _raise(f"motor torque |tau_i| <= {limits.torque:g} N m", t, tau, -limits.torque, limits.torque, jl, "N m")
    try:
        X = robot.forward_kinematics(q)
    except AssemblyError as exc:
        k = exc.index[0] if exc.index else 0
        raise ExcitationConstraintError(f"the trajectory violates 'assembly' at t = {t[k]:.6g} s: {exc}", "assembly",
                                        "", float(t[k]), math.nan, math.nan, float(exc.shortfall)) from exc
    q_back = robot.numpy.inverse_kinematics(X, robot.params)
    branch = np.abs(q_back - q)
    _raise("elbow-out branch (IK(FK(q)) = q)", t, branch, -np.inf, 1e-9, jl, "rad")
    s_min = limits.s_min(robot)
    s_X, s_q = robot.singularity_measures(q, X)
    _raise(f"parallel singularity s_X >= {s_min:g}", t, s_X[:, None], s_min, np.inf, ("s_X",), "")
    Phi_q = robot.constraint_jacobians(q, X)[1]
    s_chain = -np.diagonal(Phi_q, axis1=-2, axis2=-1) / (2 * robot.param("l_A") * robot.param("l_B"))
    _raise(f"serial singularity s_q >= {s_min:g} (elbow-out branch)", t, s_chain, s_min, np.inf, cl, "")
    _, margin, _, _ = robot.inverse_kinematics_margins(X)
    _raise(f"reach margin >= {limits.reach_margin * 1e3:g} mm", t, margin, limits.reach_margin, np.inf, cl, "m",
           1e3, "mm")
    inside = robot.in_working_volume(X, tol=s_min)
    if not inside.all():
        k = int(np.argmin(inside))
        raise ExcitationConstraintError(f"the trajectory leaves the working volume (in_working_volume at tol = "
                                        f"{s_min:g}) at t = {t[k]:.6g} s, X = {np.round(X[k], 6).tolist()} m",
                                        "working volume", "", float(t[k]), math.nan, math.nan, math.nan)
    rest = trajectory.rest_residual()
    if rest > 1e-9:
        raise ExcitationConstraintError(f"the trajectory does not start and end at rest at q0: residual {rest:.3g}",
                                        "rest", "", 0.0, rest, 0.0, rest)
    return {"samples": int(t.size), "dt_s": float(t[1] - t[0]),
            "max_speed_rad_s": float(np.abs(dq).max()), "max_acceleration_rad_s2": float(np.abs(ddq).max()),
            "max_torque_Nm": float(np.abs(tau).max()), "rms_torque_Nm": float(np.sqrt(np.mean(tau ** 2))),
            "min_s_X": float(s_X.min()), "min_s_q": float(s_q.min()), "min_reach_margin_m": float(margin.min()),
            "min_joint_clearance_deg": float(np.degrees(np.minimum(q - box[:, 0], box[:, 1] - q).min())),
            "joint_span_deg": [float(np.degrees(q.min())), float(np.degrees(q.max()))],
            "platform_span_m": [[float(v) for v in X.min(axis=0)], [float(v) for v in X.max(axis=0)]],
            "rest_residual": rest}


@dataclass
class DeltaExcitation:
    """A designed and verified exciting trajectory of the Delta.

    Attributes
    ----------
    trajectory : FourierTrajectory
    design : dynagen.identification.ExcitationDesign
    limits : ExcitationLimits
    verification : dict
        :func:`verify_excitation` on the 1 ms grid.
    robot : DeltaRobot
    """

    trajectory: FourierTrajectory
    design: ExcitationDesign
    limits: ExcitationLimits
    verification: dict
    robot: DeltaRobot


def design_delta_excitation(robot: DeltaRobot | None = None, q0=None, period: float = 2.5, harmonics: int = 5,
                            limits: ExcitationLimits | None = None, grid: int = 50, criterion: str = "condition",
                            initial=None, seed: int = 0, presearch: int = 64,
                            check_dt: float = 1e-3) -> DeltaExcitation:
    """Design an exciting rest-to-rest trajectory of the Delta and verify it on a fine grid.

    Parameters
    ----------
    robot : DeltaRobot, optional
        The model (its parameters, joint box and ``warn_tol``); default Table 1.
    q0 : array_like, shape (3,), optional
        Start and end at rest [rad]; default the home posture IK(0, 0, -0.3).
    period : float
        Base period T [s] (2.5).
    harmonics : int
        N per joint (5): the highest harmonic at N / T = 2 Hz.
    limits : ExcitationLimits, optional
    grid : int
        Design grid samples per period (50: 10 per period of the highest harmonic).
    criterion : {"condition", "logdet"}
        See :func:`dynagen.identification.design_excitation`.
    initial : array_like, optional
        Starting free coefficients (2 (N - 1), 3); default the best of ``presearch`` seeded random candidates.
    seed, presearch : int
        The search for a start (see :func:`dynagen.identification.design_excitation`).
    check_dt : float
        Step of the verification grid [s] (1 ms).

    Returns
    -------
    DeltaExcitation

    Raises
    ------
    ExcitationConstraintError
        Limits no trajectory can meet (:meth:`ExcitationLimits.check`), or a designed trajectory that violates a
        limit on the fine grid (the design constrained only its grid).
    dynagen.identification.DesignError
        A constraint violated at rest at q0, or IPOPT not converging (with the worst constraint).
    """
    robot = DeltaRobot() if robot is None else robot
    limits = ExcitationLimits() if limits is None else limits
    q0 = robot.inverse_kinematics([0.0, 0.0, -0.3]) if q0 is None else np.asarray(q0, dtype=float).reshape(3)
    limits.check(robot, period, harmonics, q0)
    pi = robot.numpy.dynamic_parameters(robot.params)
    design = design_excitation(regressor_function(robot), q0, period, harmonics, excitation_constraints(robot, limits),
                               scale=pi, grid=grid, criterion=criterion, initial=initial, seed=seed,
                               presearch=presearch,
                               names=tuple(robot.orderings.get("q", ("alpha1", "alpha2", "alpha3"))),
                               units=("rad", "rad", "rad"))
    verification = verify_excitation(robot, design.trajectory, limits, check_dt)
    return DeltaExcitation(design.trajectory, design, limits, verification, robot)


def cartesian_path(trajectory: FourierTrajectory, robot: DeltaRobot, name: str = "excitation") -> Path:
    """``X_d(t) = FK(q_d(t))`` as a Cartesian :class:`Path` (the generated CasADi direct kinematics on SX)."""
    p = casadi.DM(robot.params)
    return Path(name, lambda t: robot.casadi.forward_kinematics(trajectory.symbolic(t)[0], p),
                f"platform path FK(q_d(t)) of the {trajectory.describe()}", trajectory.period)


class JointTrajectoryReference(JointReference):
    """A designed joint trajectory ``q_d(t)`` as the reference of the Delta's laws (why: module docstring).

    Parameters
    ----------
    trajectory : FourierTrajectory
        Joint angles [rad], 3 coordinates.
    t_final : float
        End of the horizon [s] (any number of periods).
    robot : DeltaRobot, optional
    name : str
        Name of the Cartesian path ``FK(q_d(t))``.
    t0, check_dt :
        As :class:`JointReference`, whose checks (reach, joint box, singularity) run on ``FK(q_d(t))``.

    Raises
    ------
    ValueError
        If ``IK(FK(q_d)) != q_d`` on the check grid (the trajectory is not on the inverse kinematics' branch), and
        whatever :class:`JointReference` raises.
    """

    def __init__(self, trajectory: FourierTrajectory, t_final: float, robot: DeltaRobot | None = None, *,
                 name: str = "excitation", t0: float = 0.0, check_dt: float = 1e-3):
        if trajectory.size != 3:
            raise ValueError(f"a Delta joint trajectory has 3 coordinates, got {trajectory.size}")
        robot = DeltaRobot() if robot is None else robot
        self.trajectory = trajectory
        super().__init__(cartesian_path(trajectory, robot, name), t_final, robot, t0=t0, check_dt=check_dt)
        n = int(math.ceil((self.t_final - self.t0) / check_dt)) + 1
        t = np.linspace(self.t0, self.t_final, max(n, 2))
        q = trajectory.evaluate(t)[0]
        back = self.robot.numpy.inverse_kinematics(self.path.evaluate(t, 0)[0], self.robot.params)
        err = np.abs(back - q).max(axis=1)
        k = int(np.argmax(err))
        if err[k] > 1e-9:
            raise ValueError(f"trajectory {name!r} is not on the inverse kinematics' (elbow-out) branch: "
                             f"IK(FK(q_d)) differs from q_d by {err[k]:.3g} rad at t = {t[k]:.6g} s")
        self.summary["ik_fk_roundtrip_rad"] = float(err.max())

    def symbolic(self, t):
        """``(q_d, q'_d, q''_d)`` in closed form as CasADi expressions of the symbol ``t``."""
        return self.trajectory.symbolic(t)

    def joint(self, t):
        """Numeric ``(q_d, q'_d, q''_d)`` on the grid ``t`` (N,), each (N, 3)."""
        self.check_horizon(t)
        return self.trajectory.evaluate(np.asarray(t, dtype=float))

    def __repr__(self):
        return f"JointTrajectoryReference({self.path.name!r}, t in [{self.t0:g}, {self.t_final:g}] s)"


def trajectory_information(robot: DeltaRobot, trajectory: FourierTrajectory, samples: int = 2000,
                           scale=None) -> np.ndarray:
    """``Sigma = int_0^T Y^T Y dt`` over one period of ``trajectory`` with the numpy regressor (rectangle rule on
    ``samples`` uniform points; spectrally accurate for the periodic integrand), optionally scaled ``D Sigma D``."""
    t = np.arange(int(samples)) * (trajectory.period / int(samples))
    q, dq, ddq = trajectory.evaluate(t)
    return information_matrix(t, robot.numpy.regressor(q, dq, ddq, robot.params), scale, periodic=True)


def adaptation_weight(Sigma, period: float, kd: float, time_constant: float) -> np.ndarray:
    """The adaptation weight R that makes every estimation direction decay with ``time_constant``.

    For the adaptive backstepping ``pi_hat' = -R^-1 Y^T s`` the sliding variable follows the parameter error
    quasi-statically, ``s ~ K_d^-1 Y pi~`` (the s-dynamics, about K_d / M ~ 7e3 1/s, are far faster than the
    adaptation), so ``pi~' ~ -(K_d R)^-1 Y^T Y pi~``; averaged over a period of a periodic reference,
    ``-(K_d R)^-1 (Sigma / T) pi~``. With ``R = (time_constant / K_d) Sigma / T`` that is
    ``-pi~ / time_constant`` along every direction, however badly Sigma is conditioned.

    Parameters
    ----------
    Sigma : array_like, shape (p, p)
        Raw ``int_0^T Y^T Y dt`` over one period (unscaled).
    period : float
        T [s].
    kd : float
        K_d (scalar, times the identity) [N m s/rad].
    time_constant : float
        The decay time wanted [s].

    Returns
    -------
    ndarray, shape (p, p)
        Symmetric positive definite.
    """
    Sigma = np.asarray(Sigma, dtype=float)
    if not (time_constant > 0 and kd > 0 and period > 0):
        raise ValueError("time_constant, kd and period must be > 0")
    R = time_constant / kd * Sigma / period
    R = 0.5 * (R + R.T)
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ValueError("Sigma is not positive definite: no R equalises the decay along every direction")
    return R
