"""Control laws for any generated model: joint-space tracking laws and approximate feedback linearization.

Each law reads the generated functions of a :class:`dynagen.model.Model` by
name and composes them with CasADi, so it runs inside the one-call closed
loop of :func:`dynagen.simulate.simulate`; which slice of the state each
function takes is read from the model's orderings (``x = (q, dq)`` for an
open chain, ``x = (q, qdep, dq)`` for a closed one). A system's own laws
(the Delta's, :mod:`dynagen.systems.delta.control`) are these laws with that
system's model and reference.

Joint-space laws; each needs the generated functions named:

* :class:`PDGravity` (``gravity_vector``): ``tau = K_P e + K_D e' + G(q)``, ``e = q_d - q``.
* :class:`ComputedTorque` (``mass_matrix``, ``coriolis_matrix``,
  ``gravity_vector``): ``tau = M (q''_d + K_D e' + K_P e) + C q' + G``, so that
  the error obeys ``e'' + K_D e' + K_P e = 0`` with the exact model;
  ``form="slides"`` puts the PD terms outside M.
* :class:`Backstepping` (the same three), in Slotine and Li's signs
  ``q~ = q - q_d``, ``q'_r = q'_d - Lambda q~``, ``s = q' - q'_r = q~' + Lambda q~``:
  ``tau = M q''_r + C q'_r + G - K_D s - q~``.
* :class:`SlotineLi` (a regressor), the same signs:
  ``tau = Y(q, q', q'_r, q''_r) theta_hat - K_D s``, ``theta_hat' = -Gamma Y^T s``,
  the estimate being the law's state.

A model with an ``input_matrix`` B (generalized forces ``B u``) gets
``u = B^-1 tau``; without one, its input is the generalized force itself.
Gains are checked by :func:`gain`, the chain gains of a pole set come from
:func:`chain_gains`.

:class:`ApproximateLinearization`: ``u = E(x)^-1 (-Gamma(x) + nu)``,
``nu_i = y_d,i^(r_i) - sum_k K_ik (xi_ik - y_d,i^(k))``, on the functions
``<prefix>_coordinates``, ``<prefix>_gamma``, ``<prefix>_decoupling`` that
:meth:`dynagen.authoring.System.approximate_linearization` emits.

Runtime module: numpy and CasADi only.

Examples
--------
>>> import numpy as np
>>> from dynagen.model import Model
>>> from dynagen.trajectories import sinusoids
>>> arm = Model("twolink")
>>> ref = sinusoids([0.0, 0.5], [[(0.3, 1.0, 0.0)], [(0.2, 2.0, 0.0)]], "swing")
>>> law = ComputedTorque(arm, ref, kp=100.0, kd=20.0)
>>> law.output(0.0, np.zeros(4)).shape
(2,)
>>> SlotineLi(arm, ref, kd=20.0, lam=5.0, gamma=0.1).nz   # the four base parameters of the arm
4
"""

from __future__ import annotations

import casadi
import numpy as np

from .control import Controller
from .limits import check_joint_motion
from .errors import DynagenError
from .trajectories import Path

__all__ = ["GainError", "gain", "chain_gains", "slotine_li_regressor", "PDGravity", "ComputedTorque",
           "Backstepping", "SlotineLi", "ApproximateLinearization"]


class GainError(DynagenError, ValueError):
    """A gain that no law of this module accepts, naming it and what is allowed.

    Attributes
    ----------
    gain : str
        The gain's name as the law's argument spells it (``"kp"``, ``"gamma"``, ``"poles"``).
    """

    def __init__(self, message, gain):
        super().__init__(message)
        self.gain = gain


def gain(value, size: int, name: str) -> np.ndarray:
    """A gain as a symmetric positive-definite ``size x size`` array.

    A scalar means that times the identity, a vector the diagonal. A matrix must be symmetric (to within
    1e-12 of its largest entry, which a matrix computed as symmetric meets) and is used as given. An
    asymmetric gain is refused rather than symmetrized: ``K e`` and ``(K + K^T)/2 e`` are different laws, and
    the Lyapunov arguments of the laws here hold for symmetric gains only.

    Parameters
    ----------
    value : float or array_like, shape (size,) or (size, size)
    size : int
    name : str
        The argument's name, for the error.

    Returns
    -------
    ndarray, shape (size, size)

    Raises
    ------
    GainError
        Naming the gain: wrong shape, not finite, not symmetric, or not positive definite (with its smallest
        eigenvalue).

    Examples
    --------
    >>> gain([1.0, 2.0], 2, "kd").tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    >>> gain([[1.0, 0.5], [0.0, 1.0]], 2, "kp")
    Traceback (most recent call last):
    ...
    dynagen.laws.GainError: kp must be symmetric (it is refused, not symmetrized), got [[1.0, 0.5], [0.0, 1.0]]
    """
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = a * np.eye(size)
    elif a.shape == (size,):
        a = np.diag(a)
    if a.shape != (size, size) or not np.isfinite(a).all():
        raise GainError(f"{name} must be a scalar, a {size}-vector or a {size}x{size} matrix of finite numbers, "
                        f"got {value!r}", name)
    if not np.allclose(a, a.T, rtol=0, atol=1e-12 * np.abs(a).max()):
        raise GainError(f"{name} must be symmetric (it is refused, not symmetrized), got {a.tolist()}", name)
    lo = float(np.linalg.eigvalsh(a).min())
    if lo <= 0:
        raise GainError(f"{name} must be positive definite; smallest eigenvalue {lo:g}", name)
    return a


def chain_gains(poles) -> np.ndarray:
    """Gains ``(k_0, ..., k_{r-1})`` placing the poles of ``e^(r) + k_{r-1} e^(r-1) + ... + k_0 e = 0``.

    They are the coefficients of ``prod (s - p_i)``; complex poles must come in conjugate pairs. The one
    pole-placement helper: the ball and plate's ``place_gains`` lays these out per axis.

    Raises
    ------
    GainError
        (``gain == "poles"``) if no pole is given, one is not in the open left half-plane, or a complex
        pole lacks its conjugate.

    Examples
    --------
    >>> chain_gains([-1, -2, -3, -4]).tolist()
    [24.0, 50.0, 35.0, 10.0]
    """
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.size == 0 or np.any(p.real >= 0):
        raise GainError(f"poles must be given and have negative real parts, got {poles!r}", "poles")
    c = np.poly(p)
    if np.abs(c.imag).max() > 1e-9 * np.abs(c).max():
        raise GainError(f"complex poles must come in conjugate pairs, got {poles!r}", "poles")
    return c.real[1:][::-1].copy()


def slotine_li_regressor(regressor, dq, dqr, ddqr):
    """The Slotine-Li regressor ``Y(q, q', q'_r, q''_r)`` from a regressor ``Y(q, v, a)``, as CasADi expressions.

    ``regressor(v, a)`` (q and the parameters bound) gives ``Y`` with ``Y theta = M(q) a + C(q, v) v + G(q)
    + F(v)``: velocities enter through the quadratic form ``C(q, v) v`` and an odd function ``F`` (viscous and
    Coulomb friction). The result satisfies ``Y theta = M q''_r + C(q, q') q'_r + G + F(q')`` with ``C`` the
    Christoffel matrix, whatever matrix the model emitted: ``C(q, u) w`` is then the symmetric bilinear form
    whose quadratic form is ``C(q, v) v``, the polarization

        ``C(q, u) w = [Q(u + w) - Q(u - w)] / 4``,  ``Q(v) = [Y(v, 0) + Y(-v, 0)] / 2 - Y(0, 0)``,

    and the Christoffel C is the one with ``M' - 2C`` skew-symmetric that the Lyapunov argument of
    :class:`SlotineLi` needs. The odd part ``[Y(q', 0) - Y(-q', 0)] / 2`` is taken at the measured speed,
    which cancels friction exactly. Seven evaluations of the regressor, whose q-only terms CSE shares; a
    generated ``reference_<regressor>`` (as the Delta emits) is used by the laws instead when it exists.

    Parameters
    ----------
    regressor : callable
        ``regressor(v, a)`` -> CasADi matrix (n, p), for CasADi columns ``v`` and ``a`` (n).
    dq, dqr, ddqr : casadi.SX
        q', q'_r, q''_r, columns (n).

    Returns
    -------
    casadi.SX, shape (n, p)
    """
    n = dq.shape[0]
    zero = casadi.SX.zeros(n, 1)
    plus, minus = dq + dqr, dq - dqr
    even = (regressor(plus, zero) + regressor(-plus, zero) - regressor(minus, zero) - regressor(-minus, zero)) / 8
    odd = (regressor(dq, zero) - regressor(-dq, zero)) / 2
    return regressor(zero, ddqr) + even + odd


#: The generated functions of the laws that cancel the dynamics.
_DYNAMICS = ("mass_matrix", "coriolis_matrix", "gravity_vector")


class _ModelLaw(Controller):
    """Slices of the state by ordering, and calls of the model's CasADi functions by argument name."""

    def __init__(self, model):
        self.model = model
        x = tuple(model.orderings["x"])
        self._slices = {}
        for name, entries in model.orderings.items():
            if name != "x" and entries and all(e in x for e in entries):
                self._slices[name] = [x.index(e) for e in entries]
        self.nx = len(x)
        self._p = casadi.DM(model.params)

    def state_part(self, x, name):
        """The entries of the state ``x`` (CasADi column) in the ordering ``name`` (``"q"``, ``"dq"``, ...)."""
        idx = self._slices.get(name)
        if idx is None:
            raise ValueError(f"{self.model.name}'s state holds no ordering {name!r}")
        return casadi.vertcat(*[x[i] for i in idx])

    def evaluate(self, function, x, **given):
        """``model.casadi.<function>`` at the state ``x``, with the law's model parameters.

        Each argument is taken from ``given`` by name, else sliced from ``x`` by its ordering (``params`` is
        the law's parameter vector, ``x`` the state itself).
        """
        args = []
        for a in self.model.arguments(function):
            if a == "params":
                args.append(self._p)
            elif a in given:
                args.append(given[a])
            elif a == "x":
                args.append(x)
            else:
                args.append(self.state_part(x, a))
        return getattr(self.model.casadi, function)(*args)

    def _numpy(self, function, x, params):
        """``model.numpy.<function>`` along states ``x`` (N, nx) with the parameter vector ``params``."""
        x = np.asarray(x, dtype=float)
        args = []
        for a in self.model.arguments(function):
            args.append(params if a == "params" else x if a == "x" else x[:, self._slices[a]])
        return getattr(self.model.numpy, function)(*args)


class _PathReference:
    """A :class:`~dynagen.trajectories.Path` of the coordinates q seen as a joint reference."""

    def __init__(self, path: Path):
        self.path = path

    def symbolic(self, t):
        return tuple(self.path.symbolic(t, 2))

    def joint(self, t):
        return self.path.evaluate(np.asarray(t, dtype=float), 2)


class _JointLaw(_ModelLaw):
    """A joint-space tracking law on a fully actuated model: reference, sizes, the input map, the outputs."""

    def __init__(self, model, reference, needs, suffix):
        super().__init__(model)
        q = tuple(model.orderings["q"])
        n = len(q)
        if isinstance(reference, Path):
            if reference.size != n:
                raise ValueError(f"reference must be a Path of the {n} coordinates {q}, got {reference.size} "
                                 "components")
            self._joint = _PathReference(reference)
        elif callable(getattr(reference, "symbolic", None)) and callable(getattr(reference, "joint", None)):
            self._joint = reference
        else:
            raise ValueError(f"reference must be a Path of the {n} coordinates {q} or a joint reference "
                             f"(symbolic(t) and joint(t) giving q_d, q'_d, q''_d), got {reference!r}")
        missing = [f for f in needs if f not in model.functions]
        if missing:
            raise ValueError(f"{type(self).__name__} needs the generated functions {missing} of {model.name}, "
                             f"which has {sorted(model.functions)}")
        inputs = model.orderings[model.arguments("forward_dynamics")[1]]
        if len(inputs) != n:
            raise ValueError(f"{model.name} is not fully actuated ({n} coordinates, inputs {inputs}): "
                             f"{type(self).__name__} needs one input per coordinate")
        self.reference = reference
        self.n = self.nu = n
        self._input_matrix = "input_matrix" in model.functions
        self.name = f"{model.name}_{suffix}"

    # -- the law's pieces ---------------------------------------------------------------------------------
    def desired(self, t):
        """``(q_d, q'_d, q''_d)`` as CasADi columns of the symbol ``t``."""
        return self._joint.symbolic(t)

    def _input(self, x, tau):
        """The input that applies the generalized force ``tau``: ``B(x)^-1 tau``, or ``tau`` without an input matrix."""
        return casadi.solve(self.evaluate("input_matrix", x), tau) if self._input_matrix else tau

    def _finish(self, tau, zdot=None):
        # Merge the copies of the terms every generated function rebuilds from q (the Delta's J(q), the
        # arm's sines and cosines).
        if zdot is None:
            return casadi.cse(tau), None
        tau, zdot = casadi.cse([tau, zdot])
        return tau, zdot

    # -- tracking -----------------------------------------------------------------------------------------
    def tracked_path(self) -> Path:
        """The reference if it is a Path of q; else a joint reference's ``path`` (what the plant's output follows),
        or None if it has none."""
        return self.reference if isinstance(self.reference, Path) else getattr(self.reference, "path", None)

    def tracked_output(self, x, plant) -> np.ndarray:
        """The coordinates q along the run for a Path of q; else the plant's output map."""
        if isinstance(self.reference, Path):
            return np.asarray(x, dtype=float)[..., self._slices["q"]]
        return plant.output(x)

    def check_tracking(self, t, plant) -> None:
        """Refuse a reference the plant cannot follow: the reference's own check if it has one, else the plant
        model's joint limits (``JOINT_LIMITS``: positions, speeds, and the torques of its inverse dynamics along
        the reference), the first violation named with its time (:func:`dynagen.limits.check_joint_motion`)."""
        check = getattr(self._joint, "check", None)
        if callable(check):
            check(t, plant)
            return
        model = plant.model if getattr(plant, "model", None) is not None else self.model
        if getattr(model.numpy, "JOINT_LIMITS", None) is None:
            return
        t = np.asarray(t, dtype=float)
        q, dq, ddq = self._joint.joint(t)
        tau = model.numpy.inverse_dynamics(q, dq, ddq, model.params) if "inverse_dynamics" in model.functions \
            else None
        check_joint_motion(model, t, q, dq, tau)

    def start_state(self, t0: float, plant) -> np.ndarray:
        """At rest on the reference: ``q = q_d(t0)`` (a closed chain assembled there), ``q' = 0``."""
        q0 = self._joint.joint(np.array([t0]))[0][0]
        model = plant.model if getattr(plant, "model", None) is not None else self.model
        return model.rest_state(q0)

    def reference_state(self, t):
        """``((q_d, q'_d), (q'_d, q''_d))`` for an open chain with ``x = (q, dq)`` (error coordinates); else None."""
        if self._slices.get("q", []) + self._slices.get("dq", []) != list(range(self.nx)):
            return None
        qd, dqd, ddqd = self.desired(t)
        return casadi.vertcat(qd, dqd), casadi.vertcat(dqd, ddqd)

    def tracking_errors(self, t, x):
        """``(e, e') = (q_d - q, q'_d - q')`` [rad, rad/s] on the grid ``t`` (N,) for states ``x`` (N, nx)."""
        qd, dqd, _ = self._joint.joint(t)
        x = np.asarray(x, dtype=float)
        return qd - x[:, self._slices["q"]], dqd - x[:, self._slices["dq"]]


class PDGravity(_JointLaw):
    """PD with gravity compensation: ``tau = K_P e + K_D e' + G(q)``, ``e = q_d - q``.

    For a constant ``q_d``, ``V = 1/2 q'^T M q' + 1/2 e^T K_P e`` has ``V' = -q'^T K_D q'`` and LaSalle gives
    ``q -> q_d`` with zero steady-state error, because G is cancelled exactly (not by an integrator).

    Parameters
    ----------
    model : dynagen.model.Model
        The controller's model (its parameters enter G); needs ``gravity_vector``.
    reference : dynagen.trajectories.Path or joint reference
        ``q_d(t)`` in the ordering ``q``, or an object whose ``symbolic(t)`` and ``joint(t)`` give
        ``(q_d, q'_d, q''_d)`` (CasADi columns of the symbol t; arrays (N, n) on a grid).
    kp, kd : float or array_like
        K_P and K_D (torque gains [N m/rad], [N m s/rad] for revolute joints): scalar, vector or SPD matrix.
    """

    def __init__(self, model, reference, kp, kd):
        super().__init__(model, reference, ("gravity_vector",), "pd")
        self.kp, self.kd = gain(kp, self.n, "kp"), gain(kd, self.n, "kd")

    @property
    def gains(self) -> dict:
        """The law's gains by name (n x n arrays)."""
        return {"K_P": self.kp, "K_D": self.kd}

    def symbolic(self, t, x, z):
        q, dq = self.state_part(x, "q"), self.state_part(x, "dq")
        qd, dqd, _ = self.desired(t)
        e, de = qd - q, dqd - dq
        tau = (casadi.mtimes(casadi.DM(self.kp), e) + casadi.mtimes(casadi.DM(self.kd), de)
               + self.evaluate("gravity_vector", x))
        return self._finish(self._input(x, tau))


class ComputedTorque(_JointLaw):
    """Computed torque, ``e = q_d - q``: ``tau = M (q''_d + K_D e' + K_P e) + C q' + G``.

    With the exact model the error obeys ``e'' + K_D e' + K_P e = 0``. ``form="slides"`` is
    ``tau = M q''_d + C q' + G + K_P e + K_D e'`` (the PD terms outside M, as the course's slides print it):
    then ``M(q) e'' + K_D e' + K_P e = 0``, a PD with feed-forward whose poles move with M(q) and whose
    gains are torque gains.

    Parameters
    ----------
    model : dynagen.model.Model
        The controller's model (its parameters enter M, C, G, B); needs ``mass_matrix``,
        ``coriolis_matrix`` and ``gravity_vector``; ``input_matrix`` if it has one.
    reference : dynagen.trajectories.Path or joint reference
        As for :class:`PDGravity`.
    kp, kd : float or array_like
        K_P [1/s^2] and K_D [1/s] (scalar, vector or SPD matrix); torque gains in the slides' form.
    form : {"textbook", "slides"}
    """

    def __init__(self, model, reference, kp=100.0, kd=20.0, form: str = "textbook"):
        super().__init__(model, reference, _DYNAMICS, "ct")
        if form not in ("textbook", "slides"):
            raise ValueError(f"form must be 'textbook' or 'slides', got {form!r}")
        self.kp, self.kd, self.form = gain(kp, self.n, "kp"), gain(kd, self.n, "kd"), form
        if form == "slides":
            self.name = f"{model.name}_ct_slides"

    @property
    def gains(self) -> dict:
        """The law's gains by name (n x n arrays)."""
        return {"K_P": self.kp, "K_D": self.kd}

    def error_poles(self) -> np.ndarray:
        """Roots of ``det(s^2 I + K_D s + K_P)`` (textbook form, exact model) [1/s], shape (2n,)."""
        n = self.n
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-self.kp, -self.kd]])
        return np.sort_complex(np.linalg.eigvals(A))

    def symbolic(self, t, x, z):
        q, dq = self.state_part(x, "q"), self.state_part(x, "dq")
        qd, dqd, ddqd = self.desired(t)
        e, de = qd - q, dqd - dq
        pd = casadi.mtimes(casadi.DM(self.kp), e) + casadi.mtimes(casadi.DM(self.kd), de)
        M, C, G = (self.evaluate(f, x) for f in ("mass_matrix", "coriolis_matrix", "gravity_vector"))
        if self.form == "textbook":
            tau = casadi.mtimes(M, ddqd + pd) + casadi.mtimes(C, dq) + G
        else:
            tau = casadi.mtimes(M, ddqd) + casadi.mtimes(C, dq) + G + pd
        return self._finish(self._input(x, tau))


class _SlidingLaw(_JointLaw):
    """Slotine and Li's signs: ``q~ = q - q_d``, ``q'_r = q'_d - Lambda q~``, ``q''_r = q''_d - Lambda q~'``,
    ``s = q' - q'_r = q~' + Lambda q~``."""

    _coupled = True  # V holds 1/2 q~^T q~ and tau the term -q~ that cancels its cross term

    def __init__(self, model, reference, kd, lam, needs, suffix):
        super().__init__(model, reference, needs, suffix)
        self.kd, self.lam = gain(kd, self.n, "kd"), gain(lam, self.n, "lam")

    def _surface(self, t, x):
        q, dq = self.state_part(x, "q"), self.state_part(x, "dq")
        qd, dqd, ddqd = self.desired(t)
        L = casadi.DM(self.lam)
        e, de = q - qd, dq - dqd
        dqr = dqd - casadi.mtimes(L, e)
        ddqr = ddqd - casadi.mtimes(L, de)
        return dq, e, dqr, ddqr, dq - dqr

    def coupling_term(self, x, e):
        """The term of tau that couples ``s`` to ``q~ = e`` (CasADi): ``-q~``, which cancels the cross term
        ``s^T q~`` of ``V'``. A subclass may replace it (the Delta keeps its slides' printed term to measure)."""
        return -e

    def sliding_variables(self, t, x):
        """Numeric ``(q~, q~', s)`` on the grid ``t`` (N,) for states ``x`` (N, nx): ``q~ = q - q_d``,
        ``s = q~' + Lambda q~``."""
        qd, dqd, _ = self._joint.joint(t)
        x = np.asarray(x, dtype=float)
        e, de = x[:, self._slices["q"]] - qd, x[:, self._slices["dq"]] - dqd
        return e, de, de + e @ self.lam.T

    def _truth(self, params):
        return None

    def lyapunov(self, t, x, z=None, params=None):
        """``V`` along a run and its dissipation ``W`` (with the true model, ``V' = -W``).

        ``V = 1/2 s^T M s (+ 1/2 q~^T q~) (+ 1/2 theta~^T Gamma^-1 theta~)``, ``W = s^T K_D s (+ q~^T Lambda q~)``:
        the ``q~`` terms for the coupled laws (:class:`Backstepping`, ``SlotineLi(form="backstepping")``), the
        estimate's for :class:`SlotineLi` when ``z`` is given.

        Parameters
        ----------
        t : array_like, shape (N,)
        x : array_like, shape (N, nx)
        z : array_like, shape (N, nz), optional
            The estimates theta_hat along the run.
        params : array_like, optional
            The true model's parameter vector (M and theta); default the controller's model's.

        Returns
        -------
        (V, W) : ndarrays, shape (N,)
        """
        p = self.model.params if params is None else np.asarray(params, dtype=float)
        e, _, s = self.sliding_variables(t, x)
        M = self._numpy("mass_matrix", x, p)
        V = 0.5 * np.einsum("ni,nij,nj->n", s, M, s)
        if self._coupled:
            V = V + 0.5 * np.einsum("ni,ni->n", e, e)
        if z is not None and self.nz:
            pt = np.asarray(z, dtype=float) - self._truth(p)
            V = V + 0.5 * np.einsum("ni,ij,nj->n", pt, self.gamma_inv, pt)
        W = np.einsum("ni,ij,nj->n", s, self.kd, s)
        if self._coupled:
            W = W + np.einsum("ni,ij,nj->n", e, self.lam, e)
        return V, W


class Backstepping(_SlidingLaw):
    """Backstepping: ``tau = M q''_r + C(q, q') q'_r + G - K_D s - q~``, ``q~ = q - q_d``, ``s = q~' + Lambda q~``.

    Then ``M s' + (C + K_D) s + q~ = 0`` and ``V = 1/2 s^T M s + 1/2 q~^T q~`` has
    ``V' = -s^T K_D s - q~^T Lambda q~ + 1/2 s^T (M' - 2C) s``, which is ``-s^T K_D s - q~^T Lambda q~`` when the
    model's C makes ``M' - 2C`` skew (the Christoffel C that dynagen emits).

    Parameters
    ----------
    model : dynagen.model.Model
        Needs ``mass_matrix``, ``coriolis_matrix``, ``gravity_vector``.
    reference : dynagen.trajectories.Path or joint reference
        As for :class:`PDGravity`.
    kd : float or array_like
        K_D (a torque gain, [N m s/rad] for revolute joints).
    lam : float or array_like
        Lambda [1/s].
    """

    def __init__(self, model, reference, kd, lam):
        super().__init__(model, reference, kd, lam, _DYNAMICS, "bs")

    @property
    def gains(self) -> dict:
        """The law's gains by name (n x n arrays)."""
        return {"K_D": self.kd, "Lambda": self.lam}

    def symbolic(self, t, x, z):
        dq, e, dqr, ddqr, s = self._surface(t, x)
        M, C, G = (self.evaluate(f, x) for f in _DYNAMICS)
        tau = (casadi.mtimes(M, ddqr) + casadi.mtimes(C, dqr) + G - casadi.mtimes(casadi.DM(self.kd), s)
               + self.coupling_term(x, e))
        return self._finish(self._input(x, tau))


#: The parameter vector each regressor multiplies.
_PARAMETERS = {"base_regressor": "base_parameters", "regressor": "dynamic_parameters"}


class SlotineLi(_SlidingLaw):
    """The Slotine-Li adaptive law on a regressor; the estimate ``z = theta_hat`` is the law's state.

    In Slotine and Li's signs, ``q~ = q - q_d``, ``q'_r = q'_d - Lambda q~``, ``s = q' - q'_r = q~' + Lambda q~``::

        tau = Y(q, q', q'_r, q''_r) theta_hat - K_D s,      theta_hat' = -Gamma Y^T s

    with ``Y theta = M q''_r + C(q, q') q'_r + G`` (:func:`slotine_li_regressor`). (With ``e = q_d - q`` and
    ``s_e = e' + Lambda e = -s`` this is ``tau = Y theta_hat + K_D s_e``, ``theta_hat' = Gamma Y^T s_e``.) Then
    ``M s' + (C + K_D) s = Y theta~`` (``theta~ = theta_hat - theta``), and with ``M' - 2C`` skew
    ``V = 1/2 s^T M s + 1/2 theta~^T Gamma^-1 theta~`` has ``V' = -s^T K_D s <= 0``: theta_hat stays bounded
    and ``s, q~ -> 0`` (Barbalat); theta_hat converges to theta only on a persistently exciting path.
    ``form="backstepping"`` adds the coupling term ``-q~`` to tau and ``1/2 q~^T q~`` to V (the adaptive
    backstepping of the course's slides), making ``V' = -s^T K_D s - q~^T Lambda q~``.

    The regressor is the model's ``base_regressor`` with ``base_parameters`` as the true values when it has
    them (a full-rank regressor, so the estimate can converge), else ``regressor`` with
    ``dynamic_parameters``; ``Y`` at ``(q, q', q'_r, q''_r)`` is the generated ``reference_<regressor>``
    (arguments ``q, dq, dqr, ddqr, params``) if the model emits one (the Delta does), else built from the
    regressor by :func:`slotine_li_regressor`, which costs seven evaluations of it in the law's graph.

    Parameters
    ----------
    model : dynagen.model.Model
        The controller's model: kinematics (and g) of the regressor, ``mass_matrix`` for :meth:`lyapunov`, and
        through its parameters the default initial estimate.
    reference : dynagen.trajectories.Path or joint reference
        As for :class:`PDGravity`.
    kd : float or array_like
        K_D (a torque gain).
    lam : float or array_like
        Lambda [1/s].
    gamma : float or array_like
        The adaptation gain Gamma (p x p SPD; scalar times the identity, vector the diagonal).
    theta0 : array_like, shape (p,), optional
        Initial estimate; default the model's own values of the regressor's parameters.
    weight : float or array_like, optional
        Instead of ``gamma``: the weight ``Gamma^-1`` of theta~ in V (the course's slides give R = Gamma^-1).
        It is kept as given for :meth:`lyapunov` and inverted once for the update.
    regressor : {"base_regressor", "regressor"}, optional
        Which generated regressor; default as above.
    form : {"slotine-li", "backstepping"}
    adapt : bool
        False freezes theta_hat at theta0 (the same law with a fixed model).

    Attributes
    ----------
    parameters : str
        The generated function that gives the true values of theta from a parameter vector.
    gamma : ndarray (p, p)
        The adaptation gain.
    gamma_inv : ndarray (p, p)
        The weight of theta~ in V (``weight`` itself if given).
    """

    def __init__(self, model, reference, kd, lam, gamma=None, theta0=None, *, weight=None,
                 regressor: str | None = None, form: str = "slotine-li", adapt: bool = True):
        if (gamma is None) == (weight is None):
            raise GainError("give the adaptation gain as gamma or as its inverse, weight (one of the two)", "gamma")
        if regressor is None:
            regressor = next((r for r, p in _PARAMETERS.items() if r in model.functions and p in model.functions),
                             None)
            if regressor is None:
                raise ValueError(f"{model.name} has no regressor with its parameters (base_regressor with "
                                 "base_parameters, or regressor with dynamic_parameters); emit one in its "
                                 "derivation")
        elif regressor not in _PARAMETERS:
            raise ValueError(f"regressor must be one of {tuple(_PARAMETERS)}, got {regressor!r}")
        super().__init__(model, reference, kd, lam, ("mass_matrix", regressor, _PARAMETERS[regressor]), "sl")
        if form not in ("slotine-li", "backstepping"):
            raise ValueError(f"form must be 'slotine-li' or 'backstepping', got {form!r}")
        self.form, self._coupled = form, form == "backstepping"
        self.regressor, self.parameters = regressor, _PARAMETERS[regressor]
        twin = f"reference_{regressor}"
        self._twin = twin if twin in model.functions else None
        truth = self._truth(model.params)
        self.nz = truth.size
        if weight is None:
            self.gamma = gain(gamma, self.nz, "gamma")
            self.gamma_inv = np.linalg.inv(self.gamma)
        else:
            self.gamma_inv = gain(weight, self.nz, "weight")
            self.gamma = np.linalg.inv(self.gamma_inv)
        if theta0 is None:
            self.theta0 = truth
        else:
            self.theta0 = np.asarray(theta0, dtype=float).reshape(-1)
            if self.theta0.shape != (self.nz,) or not np.isfinite(self.theta0).all():
                raise ValueError(f"theta0 must be {self.nz} finite numbers ({model.name}'s {self.parameters}), "
                                 f"got {theta0!r}")
        self.adapt = bool(adapt)
        self.name = f"{model.name}_{'abs' if self._coupled else 'sl'}" + ("" if adapt else "_frozen")

    @property
    def gains(self) -> dict:
        """The law's gains by name (arrays)."""
        return {"K_D": self.kd, "Lambda": self.lam, "Gamma": self.gamma}

    def initial_state(self) -> np.ndarray:
        return self.theta0.copy()

    def _truth(self, params):
        return np.asarray(getattr(self.model.numpy, self.parameters)(params), dtype=float)

    def _Y(self, x, dq, dqr, ddqr):
        if self._twin is not None:
            return self.evaluate(self._twin, x, dqr=dqr, ddqr=ddqr)
        return slotine_li_regressor(lambda v, a: self.evaluate(self.regressor, x, dq=v, ddq=a), dq, dqr, ddqr)

    def estimate_rate(self, Y, s):
        """``theta_hat' = -Gamma Y^T s`` (CasADi): the update that cancels ``s^T Y theta~`` in ``V'``. A subclass may
        replace it (the Delta keeps its slides' printed sign to measure)."""
        return -casadi.mtimes(casadi.DM(self.gamma), casadi.mtimes(Y.T, s))

    def symbolic(self, t, x, z):
        dq, e, dqr, ddqr, s = self._surface(t, x)
        Y = self._Y(x, dq, dqr, ddqr)
        tau = casadi.mtimes(Y, z) - casadi.mtimes(casadi.DM(self.kd), s)
        if self._coupled:
            tau = tau + self.coupling_term(x, e)
        zdot = self.estimate_rate(Y, s) if self.adapt else casadi.DM.zeros(self.nz, 1)
        return self._finish(self._input(x, tau), zdot)

    def regressor_along(self, t, x) -> np.ndarray:
        """The ``Y(q, q', q'_r, q''_r)`` the law used along a run (the controller's model), shape (N, n, p)."""
        qd, dqd, ddqd = self._joint.joint(t)
        x = np.asarray(x, dtype=float)
        q, dq = x[:, self._slices["q"]], x[:, self._slices["dq"]]
        e, de = q - qd, dq - dqd
        dqr, ddqr = dqd - e @ self.lam.T, ddqd - de @ self.lam.T
        if self._twin is not None:
            extra = {"dqr": dqr, "ddqr": ddqr}
            args = [self.model.params if a == "params" else extra[a] if a in extra else x[:, self._slices[a]]
                    for a in self.model.arguments(self._twin)]
            return np.asarray(getattr(self.model.numpy, self._twin)(*args), dtype=float)
        fn = self.__dict__.get("_regressor_fn")
        if fn is None:
            xs, r, rr = (casadi.SX.sym(k, m) for k, m in (("x", self.nx), ("dqr", self.n), ("ddqr", self.n)))
            fn = casadi.Function(f"{self.name}_regressor", [xs, r, rr],
                                 [self._Y(xs, self.state_part(xs, "dq"), r, rr)])
            self.__dict__["_regressor_fn"] = fn
        Y = fn.map(x.shape[0])(x.T, dqr.T, ddqr.T)
        return np.asarray(Y, dtype=float).reshape(self.n, x.shape[0], self.nz).transpose(1, 0, 2)


class ApproximateLinearization(_ModelLaw):
    """Tracking by approximate input-output linearization on a generated model's ``<prefix>_*`` functions.

    ``u = E(x)^-1 (-Gamma(x) + nu)``, ``nu_i = y_d,i^(r_i) - sum_k K_ik (xi_ik - y_d,i^(k))`` with
    ``xi = <prefix>_coordinates(x)``: on the approximate system each output error obeys
    ``e^(r) + k_{r-1} e^(r-1) + ... + k_0 e = 0``; on the true one the neglected terms come back.

    Parameters
    ----------
    model : dynagen.model.Model
        Emitted with :meth:`dynagen.authoring.System.approximate_linearization` (``name=prefix``).
    reference : dynagen.trajectories.Path
        ``y_d(t)`` for the declared outputs.
    prefix : str
        The approximation's name (``"afl"``).
    poles : sequence of float
        Poles of each output's error chain (as many as its approximate relative degree).
    wiring : {"direct", "input_map"}
        ``"direct"``: the law outputs u (the new inputs of ``System.input_change``; simulate the plant
        ``forward_dynamics_<suffix>``); ``"input_map"``: the law outputs ``input_map(x, u)``, the original
        inputs, for the plant ``forward_dynamics``.
    """

    def __init__(self, model, reference: Path, *, prefix: str = "afl", poles=(-1.0, -2.0, -3.0, -4.0),
                 wiring: str = "direct"):
        super().__init__(model)
        if wiring not in ("direct", "input_map"):
            raise ValueError(f"wiring must be 'direct' or 'input_map', got {wiring!r}")
        key = f"{prefix.upper()}_DEGREES"
        if not hasattr(model.numpy, key):
            raise ValueError(f"{model.name} has no approximate linearization {prefix!r} (no {key}); emit it with "
                             f"System.approximate_linearization(name={prefix!r})")
        self.degrees = tuple(int(r) for r in getattr(model.numpy, key))
        p = len(self.degrees)
        if not isinstance(reference, Path) or reference.size != p:
            raise ValueError(f"reference must be a Path of the {p} outputs")
        poles = np.asarray(poles, dtype=complex)
        if poles.size != max(self.degrees) or len(set(self.degrees)) != 1:
            raise ValueError(f"give {self.degrees[0]} poles per output (relative degrees {self.degrees})")
        self.gains = chain_gains(poles)
        self.reference, self.prefix, self.wiring = reference, prefix, wiring
        if wiring == "direct":
            self.nu = model.casadi.function(f"{prefix}_decoupling").size2_out(0)
        else:
            self.nu = len(model.orderings[model.arguments("forward_dynamics")[1]])
        self.name = f"{model.name}_{prefix}"

    def tracked_path(self) -> Path:
        return self.reference

    def start_state(self, t0: float, plant) -> np.ndarray:
        """At rest with each output on ``y_d(t0)``: for outputs that are coordinates (``OUTPUT_STATES``)."""
        states = getattr(self.model.numpy, "OUTPUT_STATES", None)
        if states is None:
            raise TypeError(f"{self.model.name}'s outputs are not plain coordinates: pass x0")
        x0 = np.zeros(self.nx)
        y0 = self.reference.evaluate([t0], 0)[0][0]
        names = tuple(self.model.orderings["x"])
        for k, e in enumerate(states):
            x0[names.index(e)] = y0[k]
        return x0

    def symbolic(self, t, x, z):
        r = self.degrees[0]
        jet = self.reference.symbolic(t, r)
        xi = self.evaluate(f"{self.prefix}_coordinates", x)
        gamma = self.evaluate(f"{self.prefix}_gamma", x)
        E = self.evaluate(f"{self.prefix}_decoupling", x)
        nu = []
        for i in range(len(self.degrees)):
            acc = jet[r][i]
            for k in range(r):
                acc = acc - float(self.gains[k]) * (xi[i * r + k] - jet[k][i])
            nu.append(acc)
        u = casadi.solve(E, casadi.vertcat(*nu) - gamma)
        if self.wiring == "input_map":
            u = self.evaluate("input_map", x, **{self.model.arguments("input_map")[1]: u})
        return casadi.cse(u), None
