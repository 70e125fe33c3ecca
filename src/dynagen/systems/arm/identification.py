"""Identification of a robot arm's dynamic parameters: three estimates side by side, and an identified URDF.

The arm's generated module gives the regressor ``tau = Y(q, q', q'') pi`` on the full dynamic parameters
``pi`` (per body ``(m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)`` at the body's joint frame, inertia about
the frame origin, Pinocchio's order; then the armature ``Ia``, viscous ``Fv`` and Coulomb ``Fc`` friction
of every joint) and the base regressor ``tau = Y_b pi_b`` on the base parameters ``pi_b = B pi``
(``pi_ind + K pi_dep``; :func:`base_parameter_map` recovers ``B`` from the generated ``base_parameters``).
From stacked samples of ``(Y_b, tau)`` or ``(Y, tau)``:

Weighted least squares on the base parameters: :func:`weighted_least_squares`
    Gautier's two-step weighted least squares (Gautier, "Numerical calculation of the base inertial
    parameters of robots", 1991; Gautier and Poignet 2001): an ordinary estimate, then every joint's rows
    weighted by 1 / the standard deviation of that joint's residual (its degrees of freedom counted from
    the hat matrix), and the estimate again, with standard deviations from the weighted residual
    (:func:`dynagen.identification.least_squares` with those weights).

The full parameters by minimum-norm least squares: :func:`minimum_norm_full`
    ``pi = pinv(Y) tau``. The data fix only ``B pi``; the minimum-norm choice of the rest is a property of
    the units, not of the robot, and typically gives bodies with zero or negative mass or inertias no body
    has (:func:`physical_check` says which).

The physically consistent full parameters: :func:`physically_consistent`
    The full parameters whose base parameters fit the weighted torques best, every body's pseudo-inertia
    positive definite and armature and friction non-negative. The constraint is a change of variables
    (Rucker and Wensing, "Smooth parameterization of rigid-body inertia", IEEE RA-L 7(2), 2022): the
    pseudo-inertia (Wensing, Kim and Slotine, IEEE RA-L 3(1), 2018)::

        J = [[Sigma, h], [h^T, m]],  Sigma = 0.5 tr(I_O) 1 - I_O  (the second moment int r r^T dm),

    (``h = m c`` the first moment, ``I_O`` the inertia about the frame origin) is positive definite exactly
    when the body is a positive mass distribution that is not concentrated on a plane; every such ``J`` is
    ``U U^T`` for exactly one upper-triangular ``U`` with a positive diagonal, written with ten free numbers
    ``theta = (alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3)``::

        U = exp(alpha) [[exp(d1), s12,     s13,     t1],
                        [0,       exp(d2), s23,     t2],
                        [0,       0,       exp(d3), t3],
                        [0,       0,       0,       1 ]]

    (:func:`log_cholesky_pseudo_inertia`, :func:`log_cholesky_parameters`). Every ``theta`` is a physical
    body, so the problem has no matrix inequality left; IPOPT (through ``casadi.nlpsol``, exact Hessian)
    solves it from the nominal (URDF) parameters, a consistent start. An SDP solver (cvxpy) is not a
    dependency; the log-Cholesky route needs only CasADi, which the runtime has.

An identified URDF: :func:`identified_urdf`
    The consistent estimate written back into the arm's URDF: each body's mass, centre of mass and inertia
    about it on the body's first link (the joint's child), the other links merged into that body written
    massless, ``<dynamics damping="Fv" friction="Fc">`` on each joint.

Runtime module: numpy, scipy and CasADi only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from fractions import Fraction

import casadi
import numpy as np

from ...errors import DynagenError
from ...identification import LeastSquaresResult, least_squares
from ...kinematic_tree import Inertial, KinematicTree

__all__ = [
    "IdentificationError", "base_parameter_map", "params_from_dynamic", "pseudo_inertia",
    "dynamic_parameters_from_pseudo_inertia", "log_cholesky_pseudo_inertia", "log_cholesky_parameters",
    "body_parameters_from_log_cholesky", "BodyCheck", "physical_check", "BaseEstimate", "weighted_least_squares",
    "FullEstimate", "minimum_norm_full", "ConsistentEstimate", "physically_consistent", "identified_urdf",
]

#: Parameters per body in ``pi``: (m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz).
BODY_SIZE = 10


class IdentificationError(DynagenError, ValueError):
    """Data or an estimate that cannot be identified or written as it is; the message names the value."""


# ============================================================================================ the arm's parameters
def _bodies(arm) -> int:
    n = len(arm.numpy.BODY_LINKS)
    cols = arm.numpy.REGRESSOR_COLUMNS
    if len(cols) != BODY_SIZE * n + 3 * len(arm.orderings["q"]):
        raise IdentificationError(f"{arm.name}: {len(cols)} regressor columns, expected {BODY_SIZE} per body "
                                  f"({n} bodies) and armature, viscous and Coulomb friction per joint")
    return n


def params_from_dynamic(arm, pi) -> np.ndarray:
    """The arm's parameter vector (``arm.param_names``) with the dynamic parameters ``pi`` put in.

    Parameters
    ----------
    arm : dynagen.systems.arm.Arm
    pi : array_like, shape (p,)
        In the order of ``arm.numpy.REGRESSOR_COLUMNS``; the parameters that are not dynamic parameters (the
        gravity ``g``) keep the arm's values.

    Returns
    -------
    ndarray, shape (len(arm.param_names),)
    """
    cols = arm.numpy.REGRESSOR_COLUMNS
    pi = _vector(pi, len(cols), "pi")
    params = np.array(arm.params, dtype=float)
    names = list(arm.param_names)
    params[[names.index(c) for c in cols]] = pi
    return params


def base_parameter_map(arm, *, seed: int = 0) -> np.ndarray:
    """The matrix ``B`` with ``pi_b = B pi`` (``pi_b = pi_ind + K pi_dep``), read from the generated code.

    Column ``k`` is ``base_parameters(p + e_k) - base_parameters(p)`` at the arm's parameters ``p`` (adding
    1 keeps every mass and moment positive, as ``check_params`` wants). That this is the whole map is
    checked, not assumed: ``B pi = base_parameters`` at the arm's parameters and at a random positive
    perturbation of them.

    Parameters
    ----------
    arm : dynagen.systems.arm.Arm
    seed : int
        Of the random check point.

    Returns
    -------
    B : ndarray, shape (len(BASE_COLUMNS), len(REGRESSOR_COLUMNS))

    Raises
    ------
    IdentificationError
        If ``base_parameters`` is not linear in ``pi`` (it then depends on another parameter, say ``g``).
    """
    N = arm.numpy
    cols = N.REGRESSOR_COLUMNS
    names = list(arm.param_names)
    idx = [names.index(c) for c in cols]
    p0 = np.array(arm.params, dtype=float)
    b0 = N.base_parameters(p0)
    B = np.empty((len(b0), len(cols)))
    for k, i in enumerate(idx):
        p = p0.copy()
        p[i] += 1.0
        B[:, k] = N.base_parameters(p) - b0
    rng = np.random.default_rng(seed)
    p1 = p0.copy()
    p1[idx] = p0[idx] * rng.uniform(0.5, 1.5, len(idx)) + rng.uniform(0, 0.1, len(idx))
    for p in (p0, p1):
        ref = N.base_parameters(p)
        err = np.abs(B @ N.dynamic_parameters(p) - ref).max()
        if err > 1e-12 * max(np.abs(ref).max(), 1.0):
            raise IdentificationError(f"{arm.name}: base_parameters is not linear in the dynamic parameters "
                                      f"(B pi differs by {err:.3g}): it depends on another parameter")
    return B


# ============================================================================================ pseudo-inertia
def _vector(v, n, name):
    v = np.asarray(v, dtype=float)
    if v.shape != (n,):
        raise IdentificationError(f"{name} must have shape ({n},), got {v.shape}")
    if not np.isfinite(v).all():
        raise IdentificationError(f"{name} must be finite; entry {int(np.flatnonzero(~np.isfinite(v))[0])} is "
                                  f"{v[~np.isfinite(v)][0]!r}")
    return v


def _body_array(pi_body, name="pi_body") -> np.ndarray:
    p = np.asarray(pi_body, dtype=float)
    if p.ndim == 1 and p.size % BODY_SIZE == 0 and p.size > BODY_SIZE:
        p = p.reshape(-1, BODY_SIZE)
    if p.ndim < 1 or p.shape[-1] != BODY_SIZE:
        raise IdentificationError(f"{name} must have shape (..., {BODY_SIZE}) (or a flat multiple of "
                                  f"{BODY_SIZE}), got {np.shape(pi_body)}")
    if not np.isfinite(p).all():
        raise IdentificationError(f"{name} must be finite")
    return p


def pseudo_inertia(pi_body) -> np.ndarray:
    """The pseudo-inertia ``J = [[0.5 tr(I_O) 1 - I_O, h], [h^T, m]]`` of bodies' standard parameters.

    Parameters
    ----------
    pi_body : array_like, shape (..., 10)
        ``(m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)`` [kg, kg m, kg m^2], inertia about the frame origin.

    Returns
    -------
    J : ndarray, shape (..., 4, 4) [kg m^2, kg m, kg]
        ``int [r; 1] [r; 1]^T dm`` of the body.
    """
    p = _body_array(pi_body)
    m, h = p[..., 0], p[..., 1:4]
    I = _inertia_matrix(p[..., 4:])
    tr = np.trace(I, axis1=-2, axis2=-1)
    J = np.zeros(p.shape[:-1] + (4, 4))
    J[..., :3, :3] = 0.5 * tr[..., None, None] * np.eye(3) - I
    J[..., :3, 3] = h
    J[..., 3, :3] = h
    J[..., 3, 3] = m
    return J


def _inertia_matrix(I6):
    Ixx, Ixy, Iyy, Ixz, Iyz, Izz = (I6[..., k] for k in range(6))
    return np.stack([np.stack([Ixx, Ixy, Ixz], -1), np.stack([Ixy, Iyy, Iyz], -1), np.stack([Ixz, Iyz, Izz], -1)], -2)


def dynamic_parameters_from_pseudo_inertia(J) -> np.ndarray:
    """The standard parameters (..., 10) of pseudo-inertias ``J`` (..., 4, 4) (the inverse of :func:`pseudo_inertia`).

    ``m = J_33``, ``h = J_:3,3``, ``I_O = tr(Sigma) 1 - Sigma`` with ``Sigma = J_:3,:3``.
    """
    J = np.asarray(J, dtype=float)
    if J.shape[-2:] != (4, 4):
        raise IdentificationError(f"J must have shape (..., 4, 4), got {J.shape}")
    S = 0.5 * (J[..., :3, :3] + np.swapaxes(J[..., :3, :3], -1, -2))
    I = np.trace(S, axis1=-2, axis2=-1)[..., None, None] * np.eye(3) - S
    return np.stack([J[..., 3, 3], J[..., 0, 3], J[..., 1, 3], J[..., 2, 3], I[..., 0, 0], I[..., 0, 1], I[..., 1, 1],
                     I[..., 0, 2], I[..., 1, 2], I[..., 2, 2]], -1)


def _log_cholesky_entries(theta, exp):
    """The entries of ``U`` (rows, upper triangle) for one body's ``theta`` (10 scalars: floats, arrays or
    CasADi symbols, with that library's ``exp``)."""
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = theta
    e = exp(alpha)
    return [[e * exp(d1), e * s12, e * s13, e * t1],
            [0, e * exp(d2), e * s23, e * t2],
            [0, 0, e * exp(d3), e * t3],
            [0, 0, 0, e]]


def _body_from_theta(theta, exp):
    """Standard parameters (10 scalars) of one body's log-Cholesky ``theta``: ``J = U U^T`` read back."""
    U = _log_cholesky_entries(theta, exp)
    J = [[sum(U[i][k] * U[j][k] for k in range(max(i, j), 4)) for j in range(4)] for i in range(4)]
    tr = J[0][0] + J[1][1] + J[2][2]
    # I_O = tr(Sigma) 1 - Sigma.
    return [J[3][3], J[0][3], J[1][3], J[2][3], tr - J[0][0], -J[0][1], tr - J[1][1], -J[0][2], -J[1][2],
            tr - J[2][2]]


def log_cholesky_pseudo_inertia(theta) -> np.ndarray:
    """``J = U U^T`` of log-Cholesky parameters (Rucker and Wensing 2022).

    Parameters
    ----------
    theta : array_like, shape (..., 10)
        ``(alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3)``; any real values.

    Returns
    -------
    J : ndarray, shape (..., 4, 4)
        Symmetric positive definite; ``m = J_33 = exp(2 alpha)``.
    """
    th = np.asarray(theta, dtype=float)
    if th.shape[-1:] != (BODY_SIZE,):
        raise IdentificationError(f"theta must have shape (..., 10), got {th.shape}")
    U = np.zeros(th.shape[:-1] + (4, 4))
    for i, row in enumerate(_log_cholesky_entries([th[..., k] for k in range(10)], np.exp)):
        for j, u in enumerate(row):
            U[..., i, j] = u
    return U @ np.swapaxes(U, -1, -2)


def body_parameters_from_log_cholesky(theta) -> np.ndarray:
    """Standard parameters (..., 10) of log-Cholesky parameters (..., 10): always a physical body."""
    th = np.asarray(theta, dtype=float)
    if th.shape[-1:] != (BODY_SIZE,):
        raise IdentificationError(f"theta must have shape (..., 10), got {th.shape}")
    return np.stack(_body_from_theta([th[..., k] for k in range(10)], np.exp), -1)


def log_cholesky_parameters(J) -> np.ndarray:
    """The log-Cholesky parameters (..., 10) of positive definite pseudo-inertias ``J`` (..., 4, 4).

    ``U`` is the upper-triangular factor ``J = U U^T``: with ``P`` the order-reversing permutation,
    ``P J P = L L^T`` (Cholesky) and ``U = P L P``.

    Raises
    ------
    IdentificationError
        If a ``J`` is not positive definite (no such body; :func:`physical_check` says why).
    """
    J = np.asarray(J, dtype=float)
    if J.shape[-2:] != (4, 4):
        raise IdentificationError(f"J must have shape (..., 4, 4), got {J.shape}")
    rev = J[..., ::-1, ::-1]
    try:
        L = np.linalg.cholesky(0.5 * (rev + np.swapaxes(rev, -1, -2)))
    except np.linalg.LinAlgError:
        raise IdentificationError("a pseudo-inertia is not positive definite: it has no log-Cholesky "
                                  "parameters (see physical_check)") from None
    U = L[..., ::-1, ::-1]
    e = U[..., 3, 3]
    V = U / e[..., None, None]
    return np.stack([np.log(e), np.log(V[..., 0, 0]), np.log(V[..., 1, 1]), np.log(V[..., 2, 2]), V[..., 0, 1],
                     V[..., 1, 2], V[..., 0, 2], V[..., 0, 3], V[..., 1, 3], V[..., 2, 3]], -1)


# ============================================================================================ physical check
@dataclass(frozen=True)
class BodyCheck:
    """Whether one body's standard parameters are a physical rigid body.

    Attributes
    ----------
    body : str
    mass : float [kg]
    pseudo_inertia_eigenvalues : ndarray, shape (4,)
        Of ``J``, ascending; all > 0 is the condition (Wensing, Kim and Slotine 2018): a positive mass
        distribution, which implies the other two.
    principal_moments : ndarray, shape (3,)
        Of the inertia about the centre of mass (NaN for a mass <= 0, which has no centre), ascending.
    positive_definite, mass_positive, triangle : bool
        ``J`` positive definite; ``m > 0``; the principal moments at the centre of mass positive with the
        largest <= the sum of the other two.
    """

    body: str
    mass: float
    pseudo_inertia_eigenvalues: np.ndarray
    principal_moments: np.ndarray
    positive_definite: bool
    mass_positive: bool
    triangle: bool

    @property
    def physical(self) -> bool:
        return self.positive_definite and self.mass_positive and self.triangle

    def reason(self) -> str:
        """Why it is not physical ('' if it is)."""
        out = []
        if not self.mass_positive:
            out.append(f"mass {self.mass:.6g} kg is not > 0")
        if not self.positive_definite:
            out.append(f"pseudo-inertia eigenvalues {np.round(self.pseudo_inertia_eigenvalues, 9).tolist()} are "
                       "not all > 0")
        if not self.triangle:
            out.append(f"principal moments at the centre of mass {np.round(self.principal_moments, 9).tolist()} "
                       "are not positive or break the triangle inequality")
        return "; ".join(out)


def physical_check(pi_body, names=None) -> tuple:
    """Check bodies' standard parameters: pseudo-inertia positive definite, mass > 0, triangle inequality.

    Parameters
    ----------
    pi_body : array_like, shape (B, 10) or (10 B,)
        Per body ``(m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)``, inertia about the frame origin (the first
        ``10 B`` entries of a full ``pi``: pass ``pi[:10 * B]``).
    names : sequence of str, optional
        Body names (default ``body 1``, ...).

    Returns
    -------
    tuple of BodyCheck, one per body
    """
    p = _body_array(pi_body).reshape(-1, BODY_SIZE)
    names = [f"body {i + 1}" for i in range(len(p))] if names is None else list(names)
    if len(names) != len(p):
        raise IdentificationError(f"{len(names)} names for {len(p)} bodies")
    out = []
    for name, b in zip(names, p):
        J = pseudo_inertia(b)
        ev = np.linalg.eigvalsh(J)
        m = float(b[0])
        if m > 0:
            c = b[1:4] / m
            Ic = _inertia_matrix(b[4:]) - m * (c @ c * np.eye(3) - np.outer(c, c))
            pm = np.linalg.eigvalsh(Ic)
            # Rounding of I_O - m (|c|^2 1 - c c^T) aside: a relative slack of 1e-12 of the trace.
            tri = bool(pm[0] > 0 and pm[2] <= pm[0] + pm[1] + 1e-12 * abs(pm.sum()))
        else:
            pm, tri = np.full(3, np.nan), False
        out.append(BodyCheck(name, m, ev, pm, bool(ev[0] > 0), m > 0, tri))
    return tuple(out)


# ============================================================================================ estimates
def _stack(Y, tau, p=None, name="Y"):
    Y = np.asarray(Y, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2]:
        raise IdentificationError(f"{name} must have shape (K, n, p) and tau (K, n); got {Y.shape} and {tau.shape}")
    if p is not None and Y.shape[2] != p:
        raise IdentificationError(f"{name} must have {p} columns, got {Y.shape[2]}")
    for what, v in ((name, Y), ("tau", tau)):
        if not np.isfinite(v).all():
            bad = np.argwhere(~np.isfinite(v))[0]
            raise IdentificationError(f"{what} must be finite; entry {tuple(int(i) for i in bad)} is "
                                      f"{v[tuple(bad)]!r}")
    return Y, tau


@dataclass(frozen=True)
class BaseEstimate:
    """Weighted least-squares estimate of the base parameters.

    Attributes
    ----------
    names : tuple of str
        The base parameters (``BASE_COLUMNS``, or ``p1``, ...).
    estimate, std : ndarray, shape (p,)
        The estimate and its standard deviations (from the weighted residual).
    relative_std : ndarray, shape (p,)
        ``100 std / |estimate|`` [%] (inf for an estimate of exactly zero).
    weights : ndarray, shape (n,)
        The per-joint row weights, 1 / each joint's residual standard deviation [1/(N m)].
    fit : dynagen.identification.LeastSquaresResult
        The weighted fit (covariance, rank, singular values, intervals).
    """

    names: tuple
    estimate: np.ndarray
    std: np.ndarray
    relative_std: np.ndarray
    weights: np.ndarray
    fit: LeastSquaresResult

    def poorly_identified(self, percent: float = 1.0) -> tuple:
        """The parameters whose relative standard deviation exceeds ``percent``."""
        return tuple(n for n, r in zip(self.names, self.relative_std) if not r <= percent)


def weighted_least_squares(Y_b, tau, *, names=None, rtol: float = 1e-9, settle: float = 1e-4,
                           max_iter: int = 20) -> BaseEstimate:
    """Two-step weighted least squares (Gautier's) on the base parameters, with standard deviations.

    Step one: the ordinary estimate. Step two: each joint's rows weighted by ``1 / s_j``, ``s_j^2 =
    |r_j|^2 / (K - tr P_jj)`` that joint's residual variance (``P`` the hat matrix of the weighted stacked
    rows, ``P_jj`` the block of joint j's rows: its exact share of the fitted degrees of freedom), and the
    estimate again; step two is repeated until the weights change by less than ``settle`` (relative), since
    the first, unweighted, residual mixes the joints' noise. The covariance is ``s^2 (A^T A)^-1`` of the
    weighted rows ``A``.

    Parameters
    ----------
    Y_b : array_like, shape (K, n, p)
        Base regressor at K samples.
    tau : array_like, shape (K, n)
        Measured joint torques [N m].
    names : sequence of str, optional
        The base parameters' names.
    rtol : float
        Numerical rank tolerance (see :func:`dynagen.identification.least_squares`).
    settle : float
        Relative change of the weights below which they are taken as settled.
    max_iter : int
        Most reweighting passes.

    Returns
    -------
    BaseEstimate

    Raises
    ------
    IdentificationError
        On bad shapes or non-finite data; ValueError (from ``least_squares``) on rank-deficient data, naming
        the combination the data do not see.
    """
    Y_b, tau = _stack(Y_b, tau, name="Y_b")
    p = Y_b.shape[2]
    names = tuple(f"p{i + 1}" for i in range(p)) if names is None else tuple(names)
    if len(names) != p:
        raise IdentificationError(f"{len(names)} names for {p} base parameters")
    K, n, _ = Y_b.shape
    w = np.ones(n)
    for _ in range(max_iter):
        fit = least_squares(Y_b, tau, w, rtol)
        r = tau - Y_b @ fit.estimate
        # Each joint's residual has K - tr(P_jj) degrees of freedom, P the hat matrix of the weighted stacked
        # rows and P_jj its block of joint j's rows (the p parameters take tr P = p in all, not p / n from
        # each joint): then s_j^2 is unbiased once the weights are right. They are not after one ordinary
        # fit: its residual on a wrist joint carries the error the large shoulder noise put into the shared
        # parameters (18 % too large on the Panda's joint 5 at 300 samples), so the weights are recomputed
        # from the weighted fit until they settle.
        U = np.linalg.svd((Y_b * w[None, :, None]).reshape(K * n, p), full_matrices=False)[0]
        dof = K - (U ** 2).sum(axis=1).reshape(K, n).sum(axis=0)
        s = np.sqrt((r ** 2).sum(axis=0) / dof)
        if not (s > 0).all():
            raise IdentificationError(f"joint(s) {np.flatnonzero(~(s > 0)).tolist()} have a residual of exactly "
                                      "zero: weights from the residual are undefined")
        w_new = (1.0 / s) / np.mean(1.0 / s)
        done = np.abs(w_new / w - 1).max() < settle
        w = w_new
        if done:
            break
    fit = least_squares(Y_b, tau, w * np.mean(1.0 / s), rtol)
    est, std = fit.estimate, fit.std
    with np.errstate(divide="ignore"):
        rel = 100 * std / np.abs(est)
    return BaseEstimate(names, est, std, rel, fit.weights, fit)


@dataclass(frozen=True)
class FullEstimate:
    """Minimum-norm least-squares estimate of the full parameters.

    Attributes
    ----------
    estimate : ndarray, shape (p,)
    rank : int
        Numerical rank of the stacked regressor (at ``rcond``): how many combinations the data fix.
    singular_values : ndarray
        Of the stacked regressor, descending.
    residual_rms : float
        RMS of ``tau - Y pi`` [N m].
    checks : tuple of BodyCheck
        :func:`physical_check` of the bodies.
    """

    estimate: np.ndarray
    rank: int
    singular_values: np.ndarray
    residual_rms: float
    checks: tuple

    @property
    def nonphysical(self) -> tuple:
        """Names of the bodies that fail :func:`physical_check`."""
        return tuple(c.body for c in self.checks if not c.physical)


def minimum_norm_full(Y, tau, *, bodies: int = None, names=None, rcond: float = 1e-10) -> FullEstimate:
    """Least squares on the full parameters, minimum-norm solution (``numpy.linalg.lstsq``).

    The stacked regressor has rank ``p_b`` (the base parameters) < ``p``: the data fix ``B pi`` only and the
    minimum-norm choice of the rest, in the parameters' SI units, is what :func:`physical_check` examines.

    Parameters
    ----------
    Y : array_like, shape (K, n, p)
        Full regressor at K samples.
    tau : array_like, shape (K, n)
        Joint torques [N m].
    bodies : int, optional
        Number of bodies (the first ``10 bodies`` columns); default ``len(names)`` or ``(p - 3 n) / 10``
        (armature, viscous and Coulomb friction per joint after the bodies).
    names : sequence of str, optional
        The bodies' names.
    rcond : float
        Singular values below ``rcond`` times the largest are treated as zero.

    Returns
    -------
    FullEstimate
    """
    Y, tau = _stack(Y, tau)
    K, n, p = Y.shape
    if bodies is None:
        bodies = len(names) if names is not None else (p - 3 * n) // BODY_SIZE
    if not 0 < BODY_SIZE * bodies <= p:
        raise IdentificationError(f"bodies = {bodies}: the regressor has {p} columns")
    A, y = Y.reshape(K * n, p), tau.reshape(K * n)
    est, _, rank, sv = np.linalg.lstsq(A, y, rcond=rcond)
    r = y - A @ est
    return FullEstimate(est, int(rank), sv, float(np.sqrt(np.mean(r ** 2))),
                        physical_check(est[:BODY_SIZE * bodies], names))


@dataclass(frozen=True)
class ConsistentEstimate:
    """The physically consistent estimate of the full parameters.

    Attributes
    ----------
    estimate : ndarray, shape (p,)
        Full parameters ``pi`` (bodies, then armature, viscous, Coulomb friction).
    theta : ndarray, shape (bodies, 10)
        The bodies' log-Cholesky parameters.
    base : ndarray, shape (p_b,)
        ``B pi``: its base parameters.
    base_target : ndarray, shape (p_b,)
        The base parameters it was fitted to.
    torque_rms_increase : float
        ``sqrt(e^T H e)`` with ``e = base - base_target``: the RMS [N m] (of the relatively weighted torques)
        that the constraint (and the regularization) add to the fit of the base parameters.
    status : str
        IPOPT's return status.
    iterations : int
    seconds : float
    checks : tuple of BodyCheck
    """

    estimate: np.ndarray
    theta: np.ndarray
    base: np.ndarray
    base_target: np.ndarray
    torque_rms_increase: float
    status: str
    iterations: int
    seconds: float
    checks: tuple


def physically_consistent(arm, Y_b, pi_b_hat, weights=None, *, nominal=None, regularization: float = 1e-12,
                          tol: float = 1e-12, max_iter: int = 500) -> ConsistentEstimate:
    """The physically consistent full parameters that best reproduce identified base parameters.

    Solves, over the bodies' log-Cholesky parameters ``theta`` and the armature and friction ``x >= 0``::

        min  e^T H e + lambda R,   e = B pi(theta, x) - pi_b_hat,
        H = A^T A / (K n),  A = the stacked base regressor, each joint's rows weighted by w_j / mean(w),

    so ``e^T H e`` is exactly the increase of the mean squared (relatively weighted) torque residual over
    that of ``pi_b_hat`` when ``pi_b_hat`` is the least-squares estimate on the same rows: fitting the base
    parameters in this metric is fitting the torques. ``B pi`` leaves ``p - p_b`` directions free (masses
    and moments the data cannot separate); ``R`` picks them near the nominal parameters:
    ``R = |theta - theta_0|^2 + |x - x_0|^2`` (``x`` in SI units), with a small ``lambda`` [(N m)^2] so that
    it decides only what the data leave open. The distance is taken in the log-Cholesky coordinates, not in
    ``J``: it is then quadratic in the unknowns, which gives IPOPT's Newton steps the curvature they need in
    the directions the data leave flat (a distance in ``J`` is quartic in ``theta`` and, with the small
    ``lambda``, left IPOPT crawling along those directions for hundreds of iterations).

    Parameters
    ----------
    arm : dynagen.systems.arm.Arm
        Gives ``B`` (:func:`base_parameter_map`), the bodies and the nominal parameters.
    Y_b : array_like, shape (K, n, p_b)
        The base regressor on the rows that identified ``pi_b_hat``.
    pi_b_hat : array_like, shape (p_b,)
        Identified base parameters (:attr:`BaseEstimate.estimate`).
    weights : array_like, shape (n,), optional
        Per-joint row weights (:attr:`BaseEstimate.weights`; only their ratios matter). Default: equal.
    nominal : array_like, shape (p,), optional
        The start and the regularization's centre, physically consistent (default: the arm's own
        parameters, the URDF's).
    regularization : float
        ``lambda`` [(N m)^2].
    tol, max_iter
        IPOPT's tolerance and iteration limit.

    Returns
    -------
    ConsistentEstimate

    Raises
    ------
    IdentificationError
        On bad shapes, a nominal start that is not physical (naming the body), or IPOPT not converging.
    """
    t0 = time.perf_counter()
    N = arm.numpy
    nb = _bodies(arm)
    n = len(arm.orderings["q"])
    B = base_parameter_map(arm)
    pb, p = B.shape
    pi_b_hat = _vector(pi_b_hat, pb, "pi_b_hat")
    Y_b = np.asarray(Y_b, dtype=float)
    if Y_b.ndim != 3 or Y_b.shape[1:] != (n, pb) or not np.isfinite(Y_b).all():
        raise IdentificationError(f"Y_b must be finite with shape (K, {n}, {pb}), got shape {Y_b.shape}")
    K = Y_b.shape[0]
    w = np.ones(n) if weights is None else _vector(weights, n, "weights")
    if not (w > 0).all():
        raise IdentificationError(f"weights must be > 0, got {w.tolist()}")
    w = w / w.mean()
    A = (Y_b * w[None, :, None]).reshape(K * n, pb)
    H = A.T @ A / (K * n)
    if not float(regularization) >= 0:
        raise IdentificationError(f"regularization must be >= 0, got {regularization!r}")
    pi0 = N.dynamic_parameters(np.asarray(arm.params, float)) if nominal is None else _vector(nominal, p, "nominal")
    bodies = [links[0] for links in N.BODY_LINKS]
    bad = [c for c in physical_check(pi0[:BODY_SIZE * nb], bodies) if not c.physical]
    if bad:
        raise IdentificationError(f"the nominal parameters are not physical: body {bad[0].body}: {bad[0].reason()}")
    x0 = pi0[BODY_SIZE * nb:]
    if (x0 < 0).any():
        k = int(np.flatnonzero(x0 < 0)[0])
        raise IdentificationError(f"nominal {N.REGRESSOR_COLUMNS[BODY_SIZE * nb + k]} = {x0[k]!r} must be >= 0")
    J0 = pseudo_inertia(pi0[:BODY_SIZE * nb].reshape(nb, BODY_SIZE))
    th0 = log_cholesky_parameters(J0)

    th = casadi.SX.sym("theta", BODY_SIZE * nb)
    x = casadi.SX.sym("x", p - BODY_SIZE * nb)
    parts = []
    for i in range(nb):
        ti = [th[BODY_SIZE * i + k] for k in range(BODY_SIZE)]
        parts += _body_from_theta(ti, casadi.exp)
    reg = casadi.sumsqr(th - casadi.DM(th0.reshape(-1)))
    pi_sym = casadi.vertcat(*parts, x)
    e = casadi.mtimes(casadi.DM(B), pi_sym) - casadi.DM(pi_b_hat)
    reg += casadi.sumsqr(x - casadi.DM(x0))
    f = casadi.bilin(casadi.DM(H), e, e) + float(regularization) * reg
    z = casadi.vertcat(th, x)
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": float(tol),
            "ipopt.max_iter": int(max_iter)}
    solver = casadi.nlpsol("arm_physically_consistent", "ipopt", {"x": z, "f": f}, opts)
    z0 = np.concatenate([th0.reshape(-1), x0])
    lbx = np.concatenate([np.full(th.numel(), -np.inf), np.zeros(x.numel())])
    sol = solver(x0=z0, lbx=lbx, ubx=np.full(z.numel(), np.inf))
    stats = solver.stats()
    status = str(stats.get("return_status", "unknown"))
    if status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level"):
        raise IdentificationError(f"IPOPT did not converge ({status}, {stats.get('iter_count')} iterations)")
    zs = np.asarray(sol["x"], dtype=float).reshape(-1)
    theta = zs[:BODY_SIZE * nb].reshape(nb, BODY_SIZE)
    pi = np.concatenate([body_parameters_from_log_cholesky(theta).reshape(-1), zs[BODY_SIZE * nb:]])
    base = B @ pi
    err = base - pi_b_hat
    return ConsistentEstimate(pi, theta, base, pi_b_hat, float(np.sqrt(max(err @ H @ err, 0.0))), status,
                              int(stats.get("iter_count", -1)), time.perf_counter() - t0,
                              physical_check(pi[:BODY_SIZE * nb], bodies))


# ============================================================================================ identified URDF
def _exact(v: float) -> Fraction:
    # The shortest decimal that reads back as the same float: the URDF carries the estimate to the last bit.
    return Fraction(repr(float(v)))


def identified_urdf(arm, pi_full, urdf_path, locked=None) -> str:
    """The arm's URDF with identified inertials and friction written back.

    Each body's mass ``m``, centre of mass ``c = h / m`` and inertia about it ``I_C = I_O - m (|c|^2 1 -
    c c^T)`` (axes of the body frame, ``rpy = 0``) go on the body's first link, the child of its joint (the
    body frame is that link's frame); the other links merged into the body (``BODY_LINKS``: the flange, hand
    and locked fingers on the Panda's last body) are written massless, so that the loaded tree has the same
    bodies. Each joint gets ``<dynamics damping="Fv" friction="Fc">`` (the model's Coulomb term is smoothed,
    ``Fc tanh(q' / COULOMB_SMOOTHING)``; the URDF records ``Fc``). The armature has no URDF element: it is
    not written (set a loader's rotor inertia, e.g. Pinocchio's ``model.armature``, from ``pi_full``).
    Joints listed in ``locked`` are written fixed at their position, as the model has them.

    Parameters
    ----------
    arm : dynagen.systems.arm.Arm
    pi_full : array_like, shape (p,)
        Full dynamic parameters (``REGRESSOR_COLUMNS``), e.g. :attr:`ConsistentEstimate.estimate`.
    urdf_path : str or Path
        The URDF the arm was derived from.
    locked : dict of str to float, optional
        The joints the derivation locked, with their positions.

    Returns
    -------
    str
        URDF text (no geometry).

    Raises
    ------
    IdentificationError
        If a body is not physical (naming it and why), friction is negative, or the URDF's bodies and joints
        are not the arm's.
    """
    N = arm.numpy
    nb = _bodies(arm)
    joints = list(arm.orderings["q"])
    cols = N.REGRESSOR_COLUMNS
    pi = _vector(pi_full, len(cols), "pi_full")
    tree = KinematicTree.from_urdf(urdf_path, locked=locked)
    bodies = [links[0] for links in N.BODY_LINKS]
    for c in physical_check(pi[:BODY_SIZE * nb], bodies):
        if not c.physical:
            raise IdentificationError(f"body {c.body!r} cannot be written as a URDF inertial: {c.reason()}")
    moving = {j.name: j for j in tree.joints if j.moving}
    inertials = {}
    for i, links in enumerate(N.BODY_LINKS):
        j = moving.get(joints[i])
        if j is None or j.child != links[0]:
            raise IdentificationError(f"{urdf_path}: joint {joints[i]!r} with child {links[0]!r} is not in the URDF "
                                      "(is it the URDF the arm was derived from, with the same locked joints?)")
        b = pi[BODY_SIZE * i:BODY_SIZE * (i + 1)]
        m, c = float(b[0]), b[1:4] / b[0]
        Ic = _inertia_matrix(b[4:]) - m * (c @ c * np.eye(3) - np.outer(c, c))
        inertials[links[0]] = Inertial(_exact(m), tuple(_exact(v) for v in c), (Fraction(0),) * 3,
                                       tuple(_exact(Ic[r, s]) for r, s in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2),
                                                                           (2, 2))))
        for other in links[1:]:
            inertials[other] = None
    friction = {}
    for k, jn in enumerate(joints):
        fv, fc = pi[cols.index(f"Fv_{jn}")], pi[cols.index(f"Fc_{jn}")]
        if fv < 0 or fc < 0:
            raise IdentificationError(f"joint {jn!r}: friction Fv = {fv!r}, Fc = {fc!r} must be >= 0")
        friction[jn] = (_exact(fv), _exact(fc))
    return tree.to_urdf(inertials=inertials, friction=friction)
