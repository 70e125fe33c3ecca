"""Ball and plate: references, the approximate-feedback-linearization controller, and its checks.

Runtime side of the slides' section "Approximated Feedback linearization"
(eq. 16-18, the gains K, the PD loop K_P = 400, K_D = 1000). The symbolic
work is in ``derivations/ballplate_afl.py``; this module only composes the
generated functions (``dynagen.generated.ballplate_afl_*`` and
``ballplate_*``) with numpy, scipy and CasADi.

The loop (per axis i = 1, 2, with y = (x, y) the ball on the plate):

* chain coordinates xi(x) and their desired values
  ``xi_d = (y_d, y_d', y_d'', y_d''')`` from a reference
  :class:`dynagen.trajectories.Path` (exact derivatives by AD);
* outer loop ``nu = y_d'''' - K (xi - xi_d)`` (eq. 18 closed with K);
* linearizing law ``u = E(x)^-1 (-Gamma(x) + nu)`` (eq. 17) for the plate
  angular accelerations u, with E's singular set kept away by a floor on
  ``|E_ii|`` on the operating branch (see :class:`BallPlateAFL`);
* every run of the law is reviewed (:meth:`BallPlateAFL.review`, called by
  :func:`dynagen.simulate.simulate`): if the floor on ``|E_ii|`` acted, a
  :class:`DecouplingFloorWarning` names the first time, the axis, the
  fraction of the run and the floor's value, since there the law is not
  eq. (17) and the error dynamics of eq. (18) do not hold;
* the plate: u becomes torques either exactly, ``tau = plate_torque(x, u)``
  (``wiring="torque"``, the default), or through the slides' PD loop on
  plate-angle references obtained by integrating u (``wiring="pd"``, with
  optional exact feedforward ``"pd+ff"``); ``wiring="acceleration"`` hands u
  to the acceleration-input plant of eq. (13).

Every controller is a :class:`dynagen.control.Controller`: the law is written
once in CasADi and runs inside the one-call CVODES closed loop.

Defaults and why
----------------
* ``DEFAULT_GAINS`` is the slides' k = (24, 50, 13, 10) per axis, as printed:
  it is stabilising (Hurwitz) but gives the roots -9.14, -0.52,
  -0.17 +- 2.23j (damping 0.074), so the loop rings. ``PLACED_GAINS`` are
  the poles (-1, -2, -3, -4), k = (24, 50, 35, 10) = (s+1)(s+2)(s+3)(s+4):
  three of the slides' four coefficients, so 13 is likely a misprint of 35
  (``generated/ballplate_afl.md``, section 6). The experiments run both.
* A reference must keep the ball inside ``|x|, |y| < l_p/2 - r - margin``
  (0.27 m with ``margin = 0.02`` m for Table 2): :func:`dynagen.simulate.track`
  refuses one that does not before simulating (``ReferenceOffPlate``). The
  course's paths are in :mod:`dynagen.course.slides`.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass

import casadi
import numpy as np

from ...control import Controller
from ...errors import DynagenWarning
from ...laws import chain_gains
from ...metrics import time_rms
from ...model import load_generated
from ...trajectories import Path
from .model import PLATE_MARGIN, BallPlate, ReferenceOffPlate

__all__ = [
    "SLIDES_GAINS", "PLACED_GAINS", "DEFAULT_GAINS", "DEFAULT_POLES", "SLIDES_PD", "PLATE_MARGIN", "ReferenceOffPlate",
    "WIRINGS", "DecouplingFloorWarning", "gain_matrix", "place_gains", "closed_loop_poles", "chain_matrices",
    "pd_inner_loop_poles", "jet_values", "BallPlateAFL", "state_on_reference", "Diagnostics", "diagnose",
    "ideal_trajectory", "error_gain_table", "tracking_error_bound", "afl_metrics",
]

# The derivation's constants: the slides' gain row, the placed one, the operating sign of E.
_AFL = load_generated("ballplate_afl", "numpy")

#: The slides' PD gains on the plate angles: K_P [N m/rad], K_D [N m s/rad].
SLIDES_PD = (400.0, 1000.0)
#: Default closed-loop poles of each error chain [1/s].
DEFAULT_POLES = tuple(_AFL.DEFAULT_POLES)


# --------------------------------------------------------------------------- gains
def chain_matrices():
    """``(A, B)`` of one Brunovsky chain of eq. (18): 4 integrators, input at the last."""
    A = np.diag(np.ones(3), 1)
    B = np.zeros((4, 1))
    B[3, 0] = 1.0
    return A, B


def gain_matrix(row) -> np.ndarray:
    """The slides' 2x8 gain matrix ``blockdiag(k, k)`` from a row ``k`` (4,) multiplying (xi_1..xi_4).

    A (2, 8) array is returned unchanged (after a shape check).
    """
    k = np.asarray(row, dtype=float)
    if k.shape == (2, 8):
        return k.copy()
    if k.shape != (4,):
        raise ValueError(f"gains must be a row (4,) per axis or the 2x8 matrix K, got shape {k.shape}")
    K = np.zeros((2, 8))
    K[0, :4] = k
    K[1, 4:] = k
    return K


def place_gains(poles) -> np.ndarray:
    """K (2, 8) placing each chain's poles at ``poles`` (4 values for both axes, or 8: x chain then y chain).

    Each axis's row is :func:`dynagen.laws.chain_gains` of its four poles (the coefficients of
    ``prod (s - p_i)``, the gains of the Brunovsky chain of :func:`chain_matrices`), laid out as the slides' K.

    Raises
    ------
    dynagen.laws.GainError
        (a ``ValueError``) if a pole is not in the open left half-plane or a complex one lacks its conjugate.

    Examples
    --------
    >>> place_gains([-1, -2, -3, -4])[0, :4].tolist()
    [24.0, 50.0, 35.0, 10.0]
    """
    p = np.asarray(poles)
    if p.shape == (4,):
        p = np.concatenate([p, p])
    if p.shape != (8,):
        raise ValueError(f"give 4 poles (both axes) or 8 (x then y), got shape {p.shape}")
    K = np.zeros((2, 8))
    for i in range(2):
        K[i, 4 * i:4 * i + 4] = chain_gains(p[4 * i:4 * i + 4])
    return K


def closed_loop_poles(K) -> np.ndarray:
    """Eigenvalues of ``A - B K`` for the 8-state chains of eq. (18), sorted by real part."""
    K = gain_matrix(K)
    A1, B1 = chain_matrices()
    A = np.kron(np.eye(2), A1)
    B = np.kron(np.eye(2), B1)
    ev = np.linalg.eigvals(A - B @ K)
    return ev[np.lexsort((ev.imag, ev.real))]


SLIDES_GAINS = gain_matrix(_AFL.SLIDES_GAIN_ROW)
PLACED_GAINS = gain_matrix(_AFL.PLACED_GAIN_ROW)
DEFAULT_GAINS = SLIDES_GAINS


def pd_inner_loop_poles(kp: float = SLIDES_PD[0], kd: float = SLIDES_PD[1], model: BallPlate | None = None) -> np.ndarray:
    """Poles of ``I_eff e'' + K_D e' + K_P e = 0`` for the plate-angle error with the ball at the centre.

    ``I_eff = I_p + I_b`` (the plate rows of M at x = y = 0). With the slides'
    gains: about -0.40 and -5714 1/s, i.e. a fast rate loop and a slow angle loop.
    """
    model = BallPlate() if model is None else model
    inertia = model.param("I_p") + model.param("I_b")
    return np.sort(np.roots([inertia, kd, kp]).real)


# --------------------------------------------------------------------------- references
def _jet(path: Path, t):
    """``J[c, k] = d^k y_d,c / dt^k`` (k = 0..4) as a CasADi (2, 5) of the symbol ``t``."""
    return casadi.horzcat(*path.symbolic(t, 4))


def jet_values(path: Path, t) -> np.ndarray:
    """Numeric ``J[n, c, k] = d^k y_d,c / dt^k`` (k = 0..4) on the grid ``t``, shape (N, 2, 5)."""
    return np.stack(path.evaluate(np.atleast_1d(np.asarray(t, dtype=float)), 4), axis=-1)


# --------------------------------------------------------------------------- the controller
WIRINGS = ("torque", "pd", "pd+ff", "acceleration")
# The axis (ball coordinate) of each diagonal entry E_11, E_22 of the decoupling matrix.
_AXES = ("x", "y")


class DecouplingFloorWarning(DynagenWarning, UserWarning):
    """The AFL law's floor on ``|E_ii|`` acted during a run: there u is not eq. (17)'s linearizing law.

    Attributes
    ----------
    time : float
        First output time at which the floor replaced an E_ii [s].
    axis : str
        Its axis, ``"x"`` (E_11) or ``"y"`` (E_22); ``"x and y"`` if both at that time.
    fraction : float
        Fraction of the output samples at which the floor acted on either axis.
    axis_fractions : dict of str to float
        The same per axis.
    floor : float
        The floor ``singular_fraction calE g`` [m/(s^2 rad)].
    """

    def __init__(self, message, time, axis, fraction, axis_fractions, floor):
        super().__init__(message)
        self.time, self.axis, self.fraction, self.axis_fractions, self.floor = (time, axis, fraction,
                                                                               axis_fractions, floor)


def _floor_active(E, E_used) -> np.ndarray:
    """Where the floor changed E: bool (N, 2), per axis (the rule of :attr:`Diagnostics.floor_active`)."""
    return np.asarray(E_used) != np.asarray(E)


class BallPlateAFL(Controller):
    """Approximate feedback linearization of the ball and plate (slides eq. 16-18) with a plate wiring.

    Parameters
    ----------
    reference : dynagen.trajectories.Path
        Desired ball path y_d(t) = (x_d, y_d) [m]; derivatives to 4th order come from AD.
    gains : array_like, optional
        Row (4,) per axis or the 2x8 K of the slides; default :data:`DEFAULT_GAINS`.
    wiring : {"torque", "pd", "pd+ff", "acceleration"}
        How the plate accelerations u reach the plant (module docstring):
        ``"torque"``: tau = plate_torque(x, u) exactly; ``"pd"``: the slides'
        PD on plate-angle references z = (alpha_r, beta_r, alpha_r', beta_r')
        with z' = (alpha_r', beta_r', u), tau = K_P (theta_r - theta) + K_D
        (theta_r' - theta'); ``"pd+ff"``: the same plus plate_torque(x, u);
        ``"acceleration"``: output u itself (for ``forward_dynamics_accel``).
    model : BallPlate, optional
        The model the controller believes (default: Table 2).
    kp, kd : float
        PD gains (the slides': 400, 1000).
    singular_fraction : float
        Avoidance of E's singular set ``2 x5 x7 = g cos x3`` (resp. x6, x8, x4):
        ``E_ii`` is replaced by ``s_i max(s_i E_ii, floor)`` with ``s_i`` the
        sign of ``E_ii`` at the operating point (-1) and ``floor =
        singular_fraction calE g``. It never divides by less than the floor and
        keeps the law continuous and of the operating sign (a plain
        sign-preserving floor ``sign(E) max(|E|, floor)`` would flip the
        control's sign, discontinuously, if the state crossed the set).
    x0 : array_like (8,), optional
        Plant initial state: the PD wirings start their plate references there (default: level, at rest).
    margin : float
        Clearance [m] from the plate's edge the reference must keep (checked by
        :func:`dynagen.simulate.track` before a run).
    """

    nx, nu = 8, 2

    def __init__(self, reference: Path, gains=None, wiring: str = "torque", model: BallPlate | None = None,
                 kp: float = SLIDES_PD[0], kd: float = SLIDES_PD[1], singular_fraction: float = 0.25, x0=None,
                 margin: float = PLATE_MARGIN):
        if wiring not in WIRINGS:
            raise ValueError(f"wiring must be one of {WIRINGS}, got {wiring!r}")
        if not isinstance(reference, Path):
            raise TypeError(f"reference must be a dynagen.trajectories.Path, got {reference!r}")
        if reference.size != 2:
            raise ValueError(f"a ball-and-plate reference has 2 coordinates (x, y); {reference.name!r} has "
                             f"{reference.size}")
        self.reference = reference
        self.K = gain_matrix(DEFAULT_GAINS if gains is None else gains)
        poles = closed_loop_poles(self.K)
        if np.any(poles.real >= 0):
            raise ValueError(f"gains K do not stabilise the chains of eq. (18): poles {poles}")
        self.wiring = wiring
        self.model = BallPlate() if model is None else model
        self.kp, self.kd = float(kp), float(kd)
        self.singular_fraction = float(singular_fraction)
        self.floor = self.model.decoupling_floor(singular_fraction)
        self.sign = np.asarray(_AFL.DECOUPLING_SIGN, dtype=float)
        self.margin = float(margin)
        self.nz = 4 if wiring.startswith("pd") else 0
        x0 = np.zeros(8) if x0 is None else np.asarray(x0, dtype=float).reshape(8)
        self._z0 = np.array([x0[2], x0[3], x0[6], x0[7]]) if self.nz else np.zeros(0)
        self.name = f"ballplate_afl_{wiring.replace('+', '_')}"

    def initial_state(self) -> np.ndarray:
        return self._z0.copy()

    def tracked_path(self) -> Path:
        """The ball's path on the plate, y_d(t) [m]."""
        return self.reference

    def check_tracking(self, t, plant) -> None:
        """Refuse a reference that takes the ball off the true plate (``plant``'s) within the run's horizon."""
        _true_plate(plant, self).check_on_plate(self.reference, t, self.margin)

    def start_state(self, t0: float, plant) -> np.ndarray:
        """The ball at rest at ``y_d(t0)``; the plate level and at rest."""
        x0 = np.zeros(8)
        x0[0:2] = self.reference.evaluate([t0], 0)[0][0]
        return x0

    def law(self, t, x):
        """CasADi expressions of the AFL law at (t, x): a dict with xi, xi_d, nu, Gamma, E (diagonal),
        E_used, u (plate accelerations)."""
        afl = self.model.afl_casadi
        p = casadi.DM(self.model.params)
        jet = _jet(self.reference, t)
        xi = afl.coordinates(x, p)
        xi_d = casadi.vertcat(jet[0, 0:4].T, jet[1, 0:4].T)
        nu = jet[:, 4] - casadi.mtimes(casadi.DM(self.K), xi - xi_d)
        gamma = afl.gamma(x, p)
        E = afl.decoupling(x, p)
        e_diag = casadi.vertcat(E[0, 0], E[1, 1])
        s = casadi.DM(self.sign)
        e_used = s * casadi.fmax(s * e_diag, self.floor)
        u = (nu - gamma) / e_used
        return {"xi": xi, "xi_d": xi_d, "nu": nu, "Gamma": gamma, "E": e_diag, "E_used": e_used, "u": u}

    def decoupling_along(self, t, x):
        """``(E, E_used)``, the diagonal of E(x) and what the law divided by, along a run; each (N, 2).

        Parameters
        ----------
        t : array_like, shape (N,)
            Times [s].
        x : array_like, shape (N, 8)
            Plant states.
        """
        fn = self.__dict__.get("_decoupling_fn")
        if fn is None:
            ts, xs = casadi.SX.sym("t"), casadi.SX.sym("x", 8)
            out = self.law(ts, xs)
            fn = casadi.Function(f"{self.name}_decoupling", [ts, xs], [out["E"], out["E_used"]], ["t", "x"],
                                 ["E", "E_used"])
            self.__dict__["_decoupling_fn"] = fn
        t = np.asarray(t, dtype=float).reshape(-1)
        x = np.asarray(x, dtype=float).reshape(t.size, 8)
        E, E_used = fn.map(t.size)(t.reshape(1, -1), x.T)
        return np.asarray(E, dtype=float).T, np.asarray(E_used, dtype=float).T

    def review(self, result, plant) -> None:
        """Warn (:class:`DecouplingFloorWarning`) if the floor on ``|E_ii|`` acted at any output time of ``result``.

        Where it acts the law divides by the floor instead of E_ii, so u is not the linearizing law of
        eq. (17) and the tracking error does not obey eq. (18). The test is :attr:`Diagnostics.floor_active`'s
        (E_used != E) on the same law, at the output times of the run (not between them). Called by
        :func:`dynagen.simulate.simulate` after every run.
        """
        E, E_used = self.decoupling_along(result.t, result.x)
        active = _floor_active(E, E_used)
        if not active.any():
            return
        k = int(np.argmax(active.any(axis=1)))
        axis = " and ".join(a for a, on in zip(_AXES, active[k]) if on)
        fraction = float(active.any(axis=1).mean())
        per_axis = {a: float(active[:, i].mean()) for i, a in enumerate(_AXES)}
        t = np.asarray(result.t, dtype=float)
        i = _AXES.index(axis.split()[0])
        warnings.warn(DecouplingFloorWarning(
            f"{self.name} on {self.reference.name!r}: the floor on |E_ii| (singular_fraction = "
            f"{self.singular_fraction:g}, floor = {self.floor:.6g} m/(s^2 rad)) acted first at t = {t[k]:.6g} s on "
            f"the {axis} axis (E_{i + 1}{i + 1} = {E[k, i]:.9g} replaced by {E_used[k, i]:.9g}) and at "
            f"{100 * fraction:.3g} % of the {t.size} output times on [{t[0]:g}, {t[-1]:g}] s (x axis "
            f"{100 * per_axis['x']:.3g} %, y axis {100 * per_axis['y']:.3g} %); there u is not the linearizing "
            f"law of eq. (17) and the error dynamics of eq. (18) do not hold",
            float(t[k]), axis, fraction, per_axis, self.floor), stacklevel=3)

    def symbolic(self, t, x, z):
        out = self.law(t, x)
        u = out["u"]
        p = casadi.DM(self.model.params)
        if self.wiring == "acceleration":
            return u, None
        plate_torque = self.model.casadi.plate_torque
        if self.wiring == "torque":
            return plate_torque(x, u, p), None
        theta_r, omega_r = z[0:2], z[2:4]
        tau = self.kp * (theta_r - x[2:4]) + self.kd * (omega_r - x[6:8])
        if self.wiring == "pd+ff":
            tau = tau + plate_torque(x, u, p)
        return tau, casadi.vertcat(omega_r, u)


def _true_plate(plant, ctrl: BallPlateAFL) -> BallPlate:
    """The plate ``plant`` is simulated with: its own model, which holds its parameters.

    A plant without a :class:`BallPlate` (a bare :class:`~dynagen.simulate.Plant`, or one of a plain
    :class:`~dynagen.model.Model`) has no plate of its own; the controller's stands in for it only where the
    two have the same parameters, so that no limit is read from a plate the plant is not.

    Raises
    ------
    TypeError
        If the plant has no plate of its own and its parameters are not those the controller believes.
    """
    model = getattr(plant, "model", None)
    if isinstance(model, BallPlate):
        return model
    if np.array_equal(plant.params, ctrl.model.params):
        return ctrl.model
    raise TypeError(f"plant {plant.name} has no plate of its own (its model is {type(model).__name__}, not a "
                    f"BallPlate) and its parameters {np.asarray(plant.params).tolist()} are not those {ctrl.name} "
                    f"believes {ctrl.model.params.tolist()}: build it as BallPlate(...).plant()")


# --------------------------------------------------------------------------- initial states and diagnostics
def _inverse_newton():
    """Newton step for the plate states (x3, x4, x7, x8) with xi_(3,4,7,8)(x) = targets."""
    fn = _inverse_newton.__dict__.get("fn")
    if fn is None:
        x = casadi.SX.sym("x", 8)
        p = casadi.SX.sym("p", 6)
        target = casadi.SX.sym("target", 4)
        rows, cols = [2, 3, 6, 7], [2, 3, 6, 7]
        xi = load_generated("ballplate_afl", "casadi").coordinates(x, p)
        res = casadi.vertcat(*[xi[k] for k in rows]) - target
        J = casadi.jacobian(res, casadi.vertcat(*[x[k] for k in cols]))
        step = casadi.solve(J, res)
        xn = casadi.SX(x)
        for k, c in enumerate(cols):
            xn[c] = x[c] - step[k]
        fn = casadi.Function("ballplate_afl_inverse_newton", [x, p, target], [xn, casadi.norm_inf(res)])
        _inverse_newton.fn = fn
    return fn


def state_on_reference(reference: Path, t, model: BallPlate | None = None, iterations: int = 30) -> np.ndarray:
    """Plant states with ``xi(x) = xi_d(t)``: the ball on the reference with the plate where eq. (18) needs it.

    ``x1, x2, x5, x6`` are the reference's position and velocity; the plate
    angles and rates solve ``xi_3, xi_4, xi_7, xi_8 = y_d'', y_d'''`` by Newton
    from the small-angle guess.

    Parameters
    ----------
    reference : dynagen.trajectories.Path
    t : float or array_like (N,)
        Times [s].
    model : BallPlate, optional

    Returns
    -------
    ndarray, shape (8,) or (N, 8)
    """
    model = BallPlate() if model is None else model
    p = np.asarray(model.params, dtype=float)
    tt = np.atleast_1d(np.asarray(t, dtype=float))
    jet = jet_values(reference, tt)
    cEg = model.inertia_ratio * model.param("g")
    x = np.zeros((tt.size, 8))
    x[:, 0:2] = jet[:, :, 0]
    x[:, 4:6] = jet[:, :, 1]
    x[:, 2:4] = -jet[:, :, 2] / cEg
    x[:, 6:8] = -jet[:, :, 3] / cEg
    target = np.stack([jet[:, 0, 2], jet[:, 0, 3], jet[:, 1, 2], jet[:, 1, 3]], axis=1)
    fn = _inverse_newton().map(tt.size)
    res = np.inf
    for _ in range(iterations):
        xn, r = fn(x.T, p, target.T)
        x = np.asarray(xn).T
        res = float(np.max(np.asarray(r)))
        if res < 1e-13:
            break
    if not res < 1e-9:
        raise ValueError(f"no plate state realises the reference's acceleration and jerk (residual {res:.3g})")
    return x[0] if np.ndim(t) == 0 else x


@dataclass
class Diagnostics:
    """Signals of a closed-loop run, each an array over the time grid.

    Attributes
    ----------
    xi, xi_d : (N, 8)
        Chain coordinates and their desired values.
    nu, Gamma, E, E_used : (N, 2)
        Outer-loop input, drift, diagonal of E(x) and the value the law divided by.
    u_cmd : (N, 2)
        Plate accelerations the AFL law asks for [rad/s^2].
    u_plate, du_plate : (N, 2)
        Plate accelerations the plant actually has and their rates.
    tau : (N, 2)
        Plate torques [N m].
    psi : (N, 8)
        Neglected terms ``neglected(x, u_plate)``.
    y4_error : (N, 2)
        Exact y'''' along the plant minus the approximate model's Gamma + E u_plate.
    position_error : (N, 2)
        y - y_d [m].
    """

    xi: np.ndarray
    xi_d: np.ndarray
    nu: np.ndarray
    Gamma: np.ndarray
    E: np.ndarray
    E_used: np.ndarray
    u_cmd: np.ndarray
    u_plate: np.ndarray
    du_plate: np.ndarray
    tau: np.ndarray
    psi: np.ndarray
    y4_error: np.ndarray
    position_error: np.ndarray

    @property
    def floor_active(self) -> np.ndarray:
        """(N,) whether the singular-set floor changed E at that sample (on either axis)."""
        return np.any(_floor_active(self.E, self.E_used), axis=1)

    @property
    def det_E(self) -> np.ndarray:
        return self.E[:, 0] * self.E[:, 1]


def _diagnostics_function(plant, ctrl: BallPlateAFL) -> casadi.Function:
    afl = ctrl.model.afl_casadi
    t = casadi.SX.sym("t")
    x = casadi.SX.sym("x", 8)
    z = casadi.SX.sym("z", ctrl.nz)
    out = ctrl.law(t, x)
    v, zdot = ctrl.symbolic(t, x, z)
    zdot = casadi.SX(0, 1) if zdot is None else zdot
    xdot = plant.f_casadi(x, v, casadi.DM(plant.params))
    u_plate = xdot[6:8]
    # d/dt along the closed loop (t, x, z all move)
    du = casadi.jacobian(u_plate, t) + casadi.mtimes(casadi.jacobian(u_plate, x), xdot)
    if ctrl.nz:
        du += casadi.mtimes(casadi.jacobian(u_plate, z), zdot)
    pp = casadi.DM(plant.params)
    psi = afl.neglected(x, u_plate, pp)
    Y = afl.output_derivatives(x, u_plate, du, pp)
    E_true = afl.decoupling(x, pp)
    y4_err = Y[:, 4] - afl.gamma(x, pp) - casadi.mtimes(E_true, u_plate)
    tau = v if ctrl.wiring != "acceleration" else ctrl.model.casadi.plate_torque(x, v, pp)
    names = ["xi", "xi_d", "nu", "Gamma", "E", "E_used", "u_cmd", "u_plate", "du_plate", "tau", "psi", "y4_error"]
    outs = [out["xi"], out["xi_d"], out["nu"], out["Gamma"], out["E"], out["E_used"], out["u"], u_plate, du, tau,
            psi, y4_err]
    return casadi.Function("ballplate_afl_diagnostics", [t, x, z], outs, ["t", "x", "z"], names)


def diagnose(plant, ctrl: BallPlateAFL, result) -> Diagnostics:
    """Evaluate the AFL signals along a :class:`~dynagen.simulate.SimulationResult` of ``plant`` with ``ctrl``."""
    fn = _diagnostics_function(plant, ctrl).map(result.t.size)
    outs = fn(result.t.reshape(1, -1), result.x.T, result.z.T)
    arr = [np.asarray(o, dtype=float).T for o in outs]
    y_d = ctrl.reference.evaluate(result.t, 0)[0]
    return Diagnostics(*arr, position_error=result.x[:, 0:2] - y_d)


def ideal_trajectory(reference: Path, t, model: BallPlate | None = None):
    """States, plate accelerations and neglected terms along the reference itself.

    Returns
    -------
    x : (N, 8)
        :func:`state_on_reference`.
    u : (N, 2)
        ``E^-1 (y_d'''' - Gamma)`` at those states (the law with zero error).
    psi : (N, 8)
        ``neglected(x, u)``.
    """
    model = BallPlate() if model is None else model
    p = model.params
    t = np.asarray(t, dtype=float)
    x = state_on_reference(reference, t, model)
    jet = jet_values(reference, t)
    afl = model.afl_numpy
    E = afl.decoupling(x, p)
    u = (jet[:, :, 4] - afl.gamma(x, p)) / np.stack([E[:, 0, 0], E[:, 1, 1]], axis=1)
    return x, u, afl.neglected(x, u, p)


def error_gain_table(K=None, horizon: float | None = None, samples: int = 20001) -> np.ndarray:
    """``G[i, k] = int_0^inf |C_i exp((A - BK) s) e_k| ds``: L1 gain from psi_k to the position error of axis i.

    ``(A, B)`` are the chains of eq. (18), ``C_i`` picks xi_1 / xi_5. Computed on a
    grid up to ``horizon`` (default: 30 time constants of the slowest pole),
    trapezoidal rule.

    Returns
    -------
    ndarray, shape (2, 8) [m per (unit of psi_k) s]
    """
    K = gain_matrix(DEFAULT_GAINS if K is None else K)
    # Every tracking run bounds its error with the same gains: the table is kept per (K, horizon, samples).
    return _error_gain_table(K.tobytes(), K.shape, None if horizon is None else float(horizon), int(samples)).copy()


@functools.lru_cache(maxsize=32)
def _error_gain_table(K_bytes, K_shape, horizon, samples):
    from scipy.linalg import expm

    K = np.frombuffer(K_bytes, dtype=float).reshape(K_shape)
    A1, B1 = chain_matrices()
    Acl = np.kron(np.eye(2), A1) - np.kron(np.eye(2), B1) @ K
    slow = -np.max(np.linalg.eigvals(Acl).real)
    horizon = 30.0 / slow if horizon is None else horizon
    s = np.linspace(0.0, horizon, samples)
    # exp(Acl s_k) = exp(Acl j h) exp(Acl i m h) for k = i m + j: two short products instead of N.
    h, m = s[1] - s[0], 128
    inner = np.empty((m, 8, 8))
    inner[0] = np.eye(8)
    step = expm(Acl * h)
    for j in range(1, m):
        inner[j] = step @ inner[j - 1]
    outer_step = step @ inner[-1]
    n_outer = -(-samples // m)
    outer = np.empty((n_outer, 8, 8))
    outer[0] = np.eye(8)
    for i in range(1, n_outer):
        outer[i] = outer_step @ outer[i - 1]
    Phi = np.einsum("jab,ibc->ijac", inner, outer).reshape(-1, 8, 8)[:samples]
    rows = np.abs(Phi[:, [0, 4], :])
    return np.trapezoid(rows, s, axis=0)


def tracking_error_bound(psi, K=None) -> np.ndarray:
    """Bound on ``|y_i - y_d,i|`` [m] from a run's (or an ideal trajectory's) neglected terms.

    With the floor inactive, u = E^-1(-Gamma + nu) on the true plant gives
    ``e' = (A - BK) e + psi(t)`` for ``e = xi - xi_d``, hence, from ``e(0) = 0``,
    ``|e_i(t)| <= sum_k G[i, k] sup_s |psi_k(s)|`` with G from :func:`error_gain_table`.
    (With real, distinct poles such as the default -1..-4 every impulse response
    from psi_k to e_i keeps one sign, so G is the DC gain: G[0] = (50, 35, 10, 1)/24.)

    Parameters
    ----------
    psi : array_like (N, 8)
    K : gains, optional

    Returns
    -------
    ndarray (2,)
    """
    sup = np.abs(np.asarray(psi, dtype=float)).max(axis=0)
    return error_gain_table(K) @ sup


# --------------------------------------------------------------------------- figures of a run
def afl_metrics(plant, ctrl: BallPlateAFL, result, diagnostics: Diagnostics | None = None,
                settle: float = 10.0) -> dict:
    """The figures of an AFL tracking run (:func:`dynagen.simulate.track` of ``ctrl`` on ``plant``).

    Returns
    -------
    dict
        ``rms_error_m`` (time average of |y - y_d|^2 over t >= settle, rooted) / ``max_error_m`` (over
        t >= settle), ``max_error_all_m`` (whole run),
        ``max_plate_angle_rad``, ``peak_torque_Nm``, ``min_abs_det_E``, ``floor_active_fraction``,
        ``max_ball_coordinate_m``, ``plate_limit_m``, ``left_plate_at_s`` (nan if never), ``wall_time_s``,
        ``integrator_steps``.
    """
    d = diagnose(plant, ctrl, result) if diagnostics is None else diagnostics
    t = result.t
    err = np.linalg.norm(d.position_error, axis=1)
    window = t >= min(settle, t[-1])
    limit = _true_plate(plant, ctrl).plate_limit(0.0)
    off = np.nonzero(np.abs(result.x[:, 0:2]).max(axis=1) >= limit)[0]
    return {
        # A time average over [settle, end] (trapezoid), not a mean over samples.
        "rms_error_m": time_rms(t, err, (min(settle, t[-2]), t[-1])),
        "max_error_m": float(err[window].max()),
        "max_error_all_m": float(err.max()),
        "max_plate_angle_rad": float(np.abs(result.x[:, 2:4]).max()),
        "peak_torque_Nm": float(np.abs(d.tau).max()),
        "min_abs_det_E": float(np.abs(d.det_E).min()),
        "floor_active_fraction": float(d.floor_active.mean()),
        "max_ball_coordinate_m": float(np.abs(result.x[:, 0:2]).max()),
        "plate_limit_m": limit,
        "left_plate_at_s": float(t[off[0]]) if off.size else float("nan"),
        "wall_time_s": float(result.wall_time),
        "integrator_steps": result.info.get("nsteps"),
    }
