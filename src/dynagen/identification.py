"""Parameter identification for any generated model with a regressor ``tau = Y(q, q', q'') pi``.

The established method (Swevers, Ganseman, Tukel, De Schutter and Van Brussel, "Optimal robot excitation and
identification", IEEE Trans. Robotics and Automation 13(5), 1997; Gautier and Khalil's exciting trajectories,
1992) in four generic pieces; the system-specific constraints (a robot's joint box, reach, singularities,
speed and torque limits) come from the system's runtime (for the Delta: :mod:`dynagen.systems.delta.exciting`).

Periodic trajectories: :class:`FourierTrajectory`
    A finite Fourier series per coordinate with base period ``T`` (``w = 2 pi / T``) and ``N`` harmonics, in
    Swevers' form::

        q_i(t) = q_off,i + sum_{l=1..N} [ a_il / (l w) sin(l w t) - b_il / (l w) cos(l w t) ]

    Position, velocity and acceleration are closed forms (exact, no differentiation). It starts and ends at
    rest at ``q0``: ``q'(0) = q''(0) = 0`` are the linear conditions ``sum_l a_il = 0`` and
    ``sum_l l b_il = 0`` and ``q(0) = q0`` fixes the offset, ``q_off,i = q0_i + sum_l b_il / (l w)``; by
    periodicity the same holds at ``t = T``. The conditions are imposed by elimination (``a_i1`` and ``b_i1``
    follow from the other coefficients), so a designed trajectory satisfies them by construction, and it is
    evaluated in a basis in which every function vanishes with its first two derivatives at ``t = 0``
    (:func:`rest_basis`): ``q(0) = q0``, ``q'(0) = q''(0) = 0`` hold exactly in floating point, not only to
    rounding.

The information matrix: :func:`information_matrix`, :func:`information_summary`
    ``Sigma = int Y^T Y dt`` (trapezoidal rule; for one period of a periodic trajectory on a uniform grid the
    rectangle rule, which converges spectrally), optionally scaled ``D Sigma D`` with ``D = diag(scale)`` so
    that its singular values compare relative parameter errors; singular values, condition, rank at a stated
    tolerance and the singular directions.

Excitation design: :func:`design_excitation`
    The Fourier coefficients that minimise the condition number of the scaled Sigma (criterion
    ``"condition"``), or maximise ``log det`` of it (``"logdet"``, D-optimal), subject to constraints on a
    time grid (:class:`PointConstraint`: any function of ``(q, q', q'')`` with bounds), solved by IPOPT through
    CasADi's ``Opti``. The condition number is not smooth where eigenvalues coincide (which is where its
    minimum tends to lie); it is minimised through its epigraph: variables ``lo, hi`` with
    ``lo I <= Sigma_s / T <= hi I`` (every principal minor of ``Sigma_s / T - lo I`` and of
    ``hi I - Sigma_s / T`` non-negative, which is exactly positive semi-definiteness) and the objective
    ``log hi - log lo``: smooth, and at the optimum ``hi / lo`` is the condition number. The derivatives IPOPT
    needs are assembled from per-sample derivatives (see :func:`design_excitation`), far cheaper than
    differentiating the whole sampled problem.

Least squares and measured data: :func:`least_squares`, :func:`filtered_derivatives`
    (Weighted) least squares on the stacked regressor with the estimate's covariance from the residual,
    standard deviations, 95 % intervals, the numerical column rank at a stated tolerance and the parameter
    combinations it resolves; zero-phase low-pass filtering of measured positions (``scipy.signal.filtfilt``
    of a Butterworth filter, or a Savitzky-Golay filter) and their derivatives.

Runtime module: numpy, scipy and CasADi only.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path as _FilePath

import casadi
import numpy as np

from .errors import DynagenError
from .trajectories import Path

__all__ = [
    "FourierTrajectory", "rest_basis", "information_matrix", "InformationSummary", "information_summary",
    "PointConstraint", "ConstraintViolation", "DesignError", "ExcitationDesign", "ExcitationProblem",
    "excitation_problem", "design_excitation",
    "check_point_constraints", "LeastSquaresResult", "least_squares", "filtered_derivatives", "FORMAT",
]

#: Identifier of the JSON written by :meth:`FourierTrajectory.to_json`.
FORMAT = "dynagen.fourier-trajectory/1"


# ============================================================================================ Fourier trajectories
def _harmonics(harmonics) -> int:
    N = int(harmonics)
    if N != harmonics or N < 2:
        raise ValueError(f"harmonics must be a whole number >= 2 (with one harmonic the rest conditions "
                         f"sum a = sum l b = 0 leave no motion), got {harmonics!r}")
    return N


def _period(period) -> float:
    T = float(period)
    if not (T > 0 and math.isfinite(T)):
        raise ValueError(f"period must be a finite time > 0 s, got {period!r}")
    return T


def rest_basis(t, period: float, harmonics: int):
    """The rest-to-rest Fourier basis and its first two derivatives on the times ``t``.

    Column ``j < N - 1`` belongs to ``a_(j+2)`` and column ``N - 1 + j`` to ``b_(j+2)`` (the free
    coefficients; ``a_1 = -sum_l a_l`` and ``b_1 = -sum_l l b_l`` are eliminated):

    ``phi_l = sin(l w t)/(l w) - sin(w t)/w`` and ``psi_l = (1 - cos(l w t))/(l w) - l (1 - cos(w t))/w``,

    so ``q(t) = q0 + B0(t) theta``, ``q'(t) = B1(t) theta``, ``q''(t) = B2(t) theta``. Every column and its
    first two derivatives vanish at ``t = 0`` in floating point as well (``sin 0 = 0``, ``cos 0 = 1``).

    Parameters
    ----------
    t : array_like, shape (K,)
        Times [s].
    period : float
        Base period T [s].
    harmonics : int
        N >= 2.

    Returns
    -------
    (B0, B1, B2) : ndarrays, each shape (K, 2 (N - 1))
    """
    T, N = _period(period), _harmonics(harmonics)
    t = np.asarray(t, dtype=float).reshape(-1)
    return tuple(np.stack(c, axis=-1) for c in _basis_columns(t, T, N, np.sin, np.cos))


def _basis_columns(t, period, N, sin, cos):
    """The columns of :func:`rest_basis` (three lists: value, first and second derivative), with ``sin`` and
    ``cos`` of the array library at hand (numpy on a grid, CasADi on a symbol)."""
    w = 2 * math.pi / period
    s1, c1 = sin(w * t), cos(w * t)
    cols = ([], [], [])
    for l in range(2, N + 1):
        lw = l * w
        s, c = sin(lw * t), cos(lw * t)
        cols[0].append(s / lw - s1 / w)
        cols[1].append(c - c1)
        cols[2].append(w * s1 - lw * s)
    for l in range(2, N + 1):
        lw = l * w
        s, c = sin(lw * t), cos(lw * t)
        cols[0].append((1 - c) / lw - l * (1 - c1) / w)
        cols[1].append(s - l * s1)
        cols[2].append(lw * (c - c1))
    return cols


def _symbolic_basis(t, period, N):
    """:func:`rest_basis` as CasADi expressions of the scalar ``t`` (three row vectors)."""
    return tuple(casadi.horzcat(*c) for c in _basis_columns(t, period, N, casadi.sin, casadi.cos))


@dataclass(frozen=True)
class FourierTrajectory:
    """A periodic, rest-to-rest trajectory: a finite Fourier series per coordinate (Swevers' form).

    Parameters
    ----------
    period : float
        Base period T [s]; ``w = 2 pi / T``.
    q0 : array_like, shape (n,)
        Start (and end) at rest, ``q(0) = q(T) = q0``.
    a, b : array_like, shape (n, N)
        Swevers' coefficients (column l - 1 is harmonic l), in the units of q' [unit/s]. They must satisfy the
        rest conditions ``sum_l a_il = 0`` and ``sum_l l b_il = 0`` (to rounding); :meth:`from_free` builds
        them so.
    names, units : tuple of str, optional
        The coordinates and their units (for the JSON and CSV).

    Notes
    -----
    Values are computed through the free coefficients ``a_il, b_il`` for ``l >= 2`` in :func:`rest_basis`,
    so the rest conditions hold exactly at ``t = 0``; the Swevers form with ``a_i1, b_i1`` and the offset
    (:attr:`offset`) gives the same trajectory to rounding, which is what another tool reading the JSON uses.

    Examples
    --------
    >>> traj = FourierTrajectory.from_free(2.0, [0.3], [[0.1], [0.0], [0.05], [0.02]])   # N = 3
    >>> q, dq, ddq = traj.evaluate([0.0, 2.0])
    >>> float(q[0, 0]), float(dq[0, 0]), float(ddq[0, 0])
    (0.3, 0.0, 0.0)
    """

    period: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    names: tuple = ()
    units: tuple = ()

    def __post_init__(self):
        T = _period(self.period)
        q0 = np.array(self.q0, dtype=float).reshape(-1)
        a, b = np.array(self.a, dtype=float), np.array(self.b, dtype=float)
        if a.ndim != 2 or a.shape != b.shape or a.shape[0] != q0.size:
            raise ValueError(f"a and b must both have shape (n, N) with n = len(q0) = {q0.size}; got {a.shape} and "
                             f"{b.shape}")
        _harmonics(a.shape[1])
        if not (np.isfinite(q0).all() and np.isfinite(a).all() and np.isfinite(b).all()):
            raise ValueError("q0, a and b must be finite")
        l = np.arange(1, a.shape[1] + 1)
        scale = max(float(np.abs(a).max()), float(np.abs(b * l).max()), 1e-300)
        va, vb = np.abs(a.sum(axis=1)), np.abs((b * l).sum(axis=1))
        if va.max() > 1e-12 * scale * a.shape[1] or vb.max() > 1e-12 * scale * a.shape[1]:
            i = int(np.argmax(np.maximum(va, vb)))
            raise ValueError(f"coordinate {i + 1} does not start at rest: sum_l a_l = {a[i].sum():.3g} (q'(0)) and "
                             f"w sum_l l b_l = {2 * math.pi / T * (b[i] * l).sum():.3g} (q''(0)) must vanish")
        for name, v in (("q0", q0), ("a", a), ("b", b)):
            v.flags.writeable = False
            object.__setattr__(self, name, v)
        object.__setattr__(self, "period", T)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "units", tuple(self.units))

    # -- construction --------------------------------------------------------------------------------------------
    @classmethod
    def from_free(cls, period, q0, free, names=(), units=()) -> "FourierTrajectory":
        """From the free coefficients ``free`` (2 (N - 1), n): rows ``a_2..a_N`` then ``b_2..b_N`` of each
        coordinate (the columns of :func:`rest_basis`); ``a_1``, ``b_1`` follow from the rest conditions."""
        free = np.asarray(free, dtype=float)
        if free.ndim != 2 or free.shape[0] % 2 or free.shape[0] < 2:
            raise ValueError(f"free must have shape (2 (N - 1), n) with N >= 2, got {free.shape}")
        N = free.shape[0] // 2 + 1
        n = free.shape[1]
        a, b = np.zeros((n, N)), np.zeros((n, N))
        a[:, 1:], b[:, 1:] = free[:N - 1].T, free[N - 1:].T
        a[:, 0] = -a[:, 1:].sum(axis=1)
        b[:, 0] = -(b[:, 1:] * np.arange(2, N + 1)).sum(axis=1)
        return cls(period, q0, a, b, names, units)

    @property
    def free(self) -> np.ndarray:
        """The free coefficients, shape (2 (N - 1), n) (see :meth:`from_free`)."""
        return np.concatenate([self.a[:, 1:].T, self.b[:, 1:].T], axis=0)

    @property
    def harmonics(self) -> int:
        return int(self.a.shape[1])

    @property
    def size(self) -> int:
        """Number of coordinates n."""
        return int(self.q0.size)

    @property
    def omega(self) -> float:
        """Base angular frequency w = 2 pi / T [rad/s]."""
        return 2 * math.pi / self.period

    @property
    def offset(self) -> np.ndarray:
        """Swevers' offset ``q_off = q0 + sum_l b_l / (l w)``, shape (n,)."""
        l = np.arange(1, self.harmonics + 1)
        return self.q0 + (self.b / (l * self.omega)).sum(axis=1)

    # -- evaluation ----------------------------------------------------------------------------------------------
    def evaluate(self, t):
        """``(q, q', q'')`` on the times ``t``, each shape (K, n), exact closed forms."""
        B0, B1, B2 = rest_basis(t, self.period, self.harmonics)
        th = self.free
        return self.q0 + B0 @ th, B1 @ th, B2 @ th

    def swevers(self, t):
        """``(q, q', q'')`` from Swevers' form with the offset (what a reader of the JSON computes), (K, n) each."""
        t = np.asarray(t, dtype=float).reshape(-1, 1, 1)
        l = np.arange(1, self.harmonics + 1)
        lw = l * self.omega
        s, c = np.sin(lw * t), np.cos(lw * t)
        q = self.offset + ((self.a * s - self.b * c) / lw).sum(axis=-1)
        dq = (self.a * c + self.b * s).sum(axis=-1)
        ddq = (lw * (self.b * c - self.a * s)).sum(axis=-1)
        return q, dq, ddq

    def symbolic(self, t):
        """``(q, q', q'')`` as CasADi columns (n) of the scalar symbol ``t``, in the rest basis."""
        B0, B1, B2 = _symbolic_basis(t, self.period, self.harmonics)
        th = casadi.DM(self.free)
        return (casadi.DM(self.q0) + casadi.mtimes(B0, th).T, casadi.mtimes(B1, th).T, casadi.mtimes(B2, th).T)

    def path(self, name: str = "fourier", description: str = "") -> Path:
        """The trajectory as a :class:`dynagen.trajectories.Path` (its derivatives by AD equal the closed forms)."""
        return Path(name, lambda t: self.symbolic(t)[0], description or self.describe(), self.period)

    def describe(self) -> str:
        return (f"{self.harmonics}-harmonic Fourier series per coordinate, period {self.period:g} s "
                f"(w = {self.omega:.6g} rad/s), rest to rest at q0 = {np.round(self.q0, 6).tolist()}")

    def rest_residual(self) -> float:
        """Largest of |q(0) - q0|, |q'(0)|, |q''(0)|, |q(T) - q0|, |q'(T)|, |q''(T)| (the start exactly 0)."""
        q, dq, ddq = self.evaluate([0.0, self.period])
        return float(max(np.abs(q - self.q0).max(), np.abs(dq).max(), np.abs(ddq).max()))

    # -- files ---------------------------------------------------------------------------------------------------
    def to_dict(self, **metadata) -> dict:
        """A JSON-ready description: the formula, period, q0, offset, a and b (rows = coordinates), metadata."""
        n = self.size
        names = list(self.names) if len(self.names) == n else [f"q{i + 1}" for i in range(n)]
        units = list(self.units) if len(self.units) == n else [""] * n
        return {
            "format": FORMAT,
            "form": ("q_i(t) = q_offset_i + sum_{l=1..N} [a_il/(l w) sin(l w t) - b_il/(l w) cos(l w t)], "
                     "w = 2 pi / period_s; q'_i(t) = sum_l [a_il cos(l w t) + b_il sin(l w t)]; "
                     "q''_i(t) = sum_l l w [b_il cos(l w t) - a_il sin(l w t)]"),
            "rest_conditions": ("sum_l a_il = 0 and sum_l l b_il = 0 (q' = q'' = 0 at t = 0 and t = period_s), "
                                "q_offset_i = q0_i + sum_l b_il/(l w) (q(0) = q0)"),
            "period_s": self.period, "omega_rad_s": self.omega, "harmonics": self.harmonics,
            "coordinates": names, "units": units,
            "q0": self.q0.tolist(), "q_offset": self.offset.tolist(),
            "a": self.a.tolist(), "b": self.b.tolist(), "coefficient_units": [f"{u}/s" if u else "1/s" for u in units],
            "metadata": metadata,
        }

    def to_json(self, path, **metadata) -> _FilePath:
        """Write :meth:`to_dict` as JSON; returns the path."""
        path = _FilePath(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(**metadata), indent=2) + "\n")
        return path

    @classmethod
    def from_dict(cls, data: dict) -> "FourierTrajectory":
        if data.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} description (format {data.get('format')!r})")
        return cls(data["period_s"], data["q0"], data["a"], data["b"], tuple(data.get("coordinates", ())),
                   tuple(data.get("units", ())))

    @classmethod
    def from_json(cls, path) -> "FourierTrajectory":
        return cls.from_dict(json.loads(_FilePath(path).read_text()))


# ============================================================================================ information matrix
def information_matrix(t, Y, scale=None, periodic: bool = False) -> np.ndarray:
    """``Sigma = int Y^T Y dt`` of regressor samples, optionally scaled ``D Sigma D``, ``D = diag(scale)``.

    Parameters
    ----------
    t : array_like, shape (K,)
        Increasing sample times [s].
    Y : array_like, shape (K, n, p)
        Regressor samples.
    scale : array_like, shape (p,), optional
        Parameter scale D (e.g. the true parameters, so that Sigma compares relative errors).
    periodic : bool
        ``t`` is a uniform grid over one period *without* its end point (``t_k = k T / K``): the rectangle
        rule ``(T / K) sum Y^T Y``, exact for trigonometric polynomials of degree < K and spectrally
        accurate for smooth periodic ``Y``. Otherwise the trapezoidal rule over ``[t_0, t_(K-1)]``.

    Returns
    -------
    ndarray, shape (p, p)
        Symmetric.
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    Y = np.asarray(Y, dtype=float)
    if Y.ndim != 3 or Y.shape[0] != t.size:
        raise ValueError(f"Y must have shape ({t.size}, n, p), got {Y.shape}")
    if t.size < 2 or not np.all(np.diff(t) > 0):
        raise ValueError("t must be an increasing grid of at least 2 times")
    if scale is not None:
        Y = Y * np.asarray(scale, dtype=float).reshape(1, 1, -1)
    YtY = np.einsum("kni,knj->kij", Y, Y)
    if periodic:
        dt = np.diff(t)
        if not np.allclose(dt, dt[0], rtol=1e-9, atol=0):
            raise ValueError("periodic=True needs a uniform grid t_k = k T / K")
        S = YtY.sum(axis=0) * dt[0]
    else:
        S = np.einsum("k,kij->ij", np.diff(t), 0.5 * (YtY[1:] + YtY[:-1]))
    return 0.5 * (S + S.T)


@dataclass(frozen=True)
class InformationSummary:
    """Singular values, condition, rank and directions of an information matrix.

    Attributes
    ----------
    singular_values : ndarray, shape (p,)
        Descending.
    condition : float
        sigma_max / sigma_min (inf if sigma_min = 0).
    rank : int
        Singular values above ``rtol * sigma_max``.
    rtol : float
    directions : ndarray, shape (p, p)
        Right singular vectors (columns), strongest first.
    """

    singular_values: np.ndarray
    condition: float
    rank: int
    rtol: float
    directions: np.ndarray

    def as_dict(self) -> dict:
        return {"singular_values": [float(v) for v in self.singular_values], "condition": float(self.condition),
                "rank": int(self.rank), "rank_rtol": float(self.rtol)}


def information_summary(Sigma, rtol: float = 1e-3) -> InformationSummary:
    """:class:`InformationSummary` of ``Sigma`` (p, p) with the numerical rank at ``rtol`` relative to sigma_max."""
    S = np.asarray(Sigma, dtype=float)
    _, sv, vt = np.linalg.svd(0.5 * (S + S.T))
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    return InformationSummary(sv, cond, int((sv > rtol * sv[0]).sum()), float(rtol), vt.T)


# ============================================================================================ excitation design
@dataclass(frozen=True)
class PointConstraint:
    """``lower <= f(q, q', q'') <= upper`` at every time of a design grid (and of the check afterwards).

    Attributes
    ----------
    name : str
        What it is, with its limit ("joint speed |q'_i| <= 3 rad/s"); error messages quote it.
    function : casadi.Function
        ``(q (n), dq (n), ddq (n)) -> values (k)``, built from SX.
    lower, upper : ndarray, shape (k,)
        Bounds (``-inf`` / ``inf`` for a one-sided constraint).
    tighten : ndarray, shape (k,)
        How much tighter (>= 0, units of the values) the bounds are on the design grid: the grid only samples
        the trajectory, and the values between the samples may go a little further.
    unit : str
    labels : tuple of str
        One per component ("joint 1", "chain 2", ...).
    """

    name: str
    function: object
    lower: np.ndarray
    upper: np.ndarray
    tighten: np.ndarray
    unit: str = ""
    labels: tuple = ()

    def __post_init__(self):
        k = int(self.function.size1_out(0))
        for attr in ("lower", "upper", "tighten"):
            v = np.broadcast_to(np.asarray(getattr(self, attr), dtype=float), (k,)).copy()
            v.flags.writeable = False
            object.__setattr__(self, attr, v)
        if np.isnan(self.lower).any() or np.isnan(self.upper).any() or not (self.lower <= self.upper).all():
            raise ValueError(f"constraint {self.name!r}: need lower <= upper, got {self.lower} and {self.upper}")
        if not (np.isfinite(self.tighten).all() and (self.tighten >= 0).all()):
            raise ValueError(f"constraint {self.name!r}: tighten must be finite and >= 0, got {self.tighten}")
        labels = tuple(self.labels) if len(self.labels) == k else tuple(f"[{j}]" for j in range(k))
        object.__setattr__(self, "labels", labels)

    @property
    def size(self) -> int:
        return self.lower.size

    def grid_bounds(self):
        """The bounds imposed on the design grid (tightened), shape (k,) each."""
        return self.lower + self.tighten, self.upper - self.tighten


class ConstraintViolation(DynagenError, ValueError):
    """A trajectory violates a constraint; names it, where and by how much.

    Attributes
    ----------
    constraint : str
    label : str
        The component ("joint 2").
    time : float
        Where it is worst [s].
    value, bound : float
    excess : float
        By how much the bound is passed (> 0), in the constraint's unit.
    """

    def __init__(self, message, constraint, label, time, value, bound, excess):
        super().__init__(message)
        self.constraint, self.label, self.time = constraint, label, time
        self.value, self.bound, self.excess = value, bound, excess


class DesignError(DynagenError, ValueError):
    """The excitation design is impossible or failed: names the constraint or the solver's status."""


def _worst(name, label_of, t, values, lower, upper, unit, what="", cls=ConstraintViolation):
    """Raise ``cls`` for the largest bound excess of ``values`` (K, k) (None if every value is inside)."""
    over = np.maximum(values - upper, lower - values)
    if not (over > 0).any():
        return None
    k, j = np.unravel_index(int(np.argmax(over)), over.shape)
    v = float(values[k, j])
    bound = float(upper[j]) if v > upper[j] else float(lower[j])
    excess = float(over[k, j])
    count = int((over > 0).any(axis=1).sum())
    raise cls(f"constraint {name!r} violated{what}: {label_of(j)} = {v:.6g} {unit} at t = {t[k]:.6g} s against the "
              f"bound {bound:.6g} {unit} (by {excess:.3g} {unit}; {count} of {len(t)} samples outside)",
              name, label_of(j), float(t[k]), v, bound, excess)


def check_point_constraints(trajectory: FourierTrajectory, constraints, dt: float = 1e-3, tightened=False) -> dict:
    """Evaluate ``constraints`` on a uniform grid of step ``dt`` over one period; raise on the worst violation.

    Parameters
    ----------
    trajectory : FourierTrajectory
    constraints : sequence of PointConstraint
    dt : float
        Grid step [s].
    tightened : bool
        Check the design grid's tightened bounds instead of the nominal ones.

    Returns
    -------
    dict
        Per constraint name: the smallest distance to its bounds over the grid (>= 0), in its unit.

    Raises
    ------
    ConstraintViolation
        Naming the constraint, the component, the time, the value and the bound.
    """
    n = int(math.ceil(trajectory.period / dt))
    t = np.arange(n + 1) * (trajectory.period / n)
    q, dq, ddq = trajectory.evaluate(t)
    out = {}
    for c in constraints:
        vals = np.asarray(c.function.map(t.size)(q.T, dq.T, ddq.T)).T.reshape(t.size, c.size)
        lo, hi = c.grid_bounds() if tightened else (c.lower, c.upper)
        _worst(c.name, lambda j, c=c: c.labels[j], t, vals, lo, hi, c.unit)
        out[c.name] = float(np.minimum(vals - lo, hi - vals).min())
    return out


@dataclass
class ExcitationDesign:
    """The result of :func:`design_excitation`.

    Attributes
    ----------
    trajectory : FourierTrajectory
    criterion : str
        ``"condition"`` or ``"logdet"``.
    grid : ndarray, shape (K,)
        The design grid [s] (one period, uniform, without its end point).
    information : ndarray, shape (p, p)
        Scaled ``D Sigma D`` over one period on the design grid (rectangle rule).
    scale : ndarray, shape (p,)
    objective : float
        Condition number (``hi / lo`` at the optimum) or ``log det`` of ``information / T``.
    status : str
        IPOPT's return status.
    iterations : int
    solve_time : float
        Wall time of the solve, including building the solver [s].
    initial : ndarray
        The free coefficients the solver started from (after scaling into the constraints).
    initial_objective : float
        The criterion there (condition number, or -log det).
    margins : dict
        Per constraint: smallest distance to its tightened bounds on the design grid.
    """

    trajectory: FourierTrajectory
    criterion: str
    grid: np.ndarray
    information: np.ndarray
    scale: np.ndarray
    objective: float
    status: str
    iterations: int
    solve_time: float
    initial: np.ndarray
    initial_objective: float = math.nan
    margins: dict = field(default_factory=dict)


def _principal_minors(M, p):
    """Every principal minor of the symmetric p x p SX matrix M (2^p - 1 of them)."""
    out = []
    for size in range(1, p + 1):
        for idx in itertools.combinations(range(p), size):
            sub = M[list(idx), list(idx)]
            out.append(casadi.det(sub) if size > 1 else sub[0, 0])
    return casadi.vertcat(*out)


@dataclass
class ExcitationProblem:
    """The nonlinear program of an excitation design (:func:`excitation_problem`).

    Attributes
    ----------
    opti : casadi.Opti
        The problem as Opti holds it (``opti.f``, ``opti.g``, ``opti.x`` in the order theta (column-major), then
        ``log lo, log hi`` for the criterion ``"condition"``).
    theta : casadi.MX
        The free coefficients, an Opti variable (2 (N - 1), n).
    extra : list of casadi.MX
        ``[log lo, log hi]`` (``"condition"``) or ``[]``.
    jac_g : casadi.Function
        ``(x, p) -> (g, dg/dx)`` assembled from per-sample Jacobians.
    hess_lag : casadi.Function
        ``(x, p, lam_f, lam_g) -> triu(d^2 (lam_f f + lam_g^T g) / dx^2)`` assembled from per-sample Hessians.
    x0 : ndarray
        The start point.
    theta0 : ndarray, shape (2 (N - 1), n)
    objective0 : float
        The criterion at the start.
    evaluate : callable
        ``theta -> (D Sigma D / T on the grid, constraint values (grid, m))``.
    label : callable
        Constraint column j -> (name, component label, unit).
    score : callable
        ``D Sigma D / T -> criterion`` (condition number, or -log det).
    lower, upper : ndarray, shape (m,)
        The tightened bounds of one grid sample's constraints.
    grid : ndarray, shape (K,)
    period, harmonics, q0, scale, criterion, constraints :
        As given.
    """

    opti: object
    theta: object
    extra: list
    jac_g: object
    hess_lag: object
    x0: np.ndarray
    theta0: np.ndarray
    objective0: float
    evaluate: object
    label: object
    score: object
    lower: np.ndarray
    upper: np.ndarray
    grid: np.ndarray
    period: float
    harmonics: int
    q0: np.ndarray
    scale: np.ndarray
    criterion: str
    constraints: list


def excitation_problem(regressor, q0, period: float, harmonics: int, constraints, *, scale=None, grid: int = 64,
                       criterion: str = "condition", initial=None, presearch: int = 64,
                       seed: int = 0) -> "ExcitationProblem":
    """The excitation design's nonlinear program, built but not solved (:func:`design_excitation` solves it).

    Parameters are those of :func:`design_excitation`. The start point (``x0``) is found here: the best of the
    seeded random candidates, or ``initial``, scaled into the constraints.

    Returns
    -------
    ExcitationProblem
    """
    T, N = _period(period), _harmonics(harmonics)
    q0 = np.asarray(q0, dtype=float).reshape(-1)
    n = q0.size
    nf = 2 * (N - 1)
    grid = int(grid)
    if grid < 4 * N:
        raise DesignError(f"grid = {grid} samples over the period are too few for {N} harmonics: need at least "
                          f"4 N = {4 * N} (4 samples per period of the highest harmonic)")
    if criterion not in ("condition", "logdet"):
        raise ValueError(f"criterion must be 'condition' or 'logdet', got {criterion!r}")
    constraints = list(constraints)
    qs, dqs, ddqs = casadi.SX.sym("q", n), casadi.SX.sym("dq", n), casadi.SX.sym("ddq", n)
    z = casadi.vertcat(qs, dqs, ddqs)
    Y = regressor(qs, dqs, ddqs)
    if Y.shape[0] != n:
        raise ValueError(f"the regressor gives {Y.shape[0]} rows for {n} coordinates")
    p = Y.shape[1]
    if criterion == "condition" and p > 6:
        raise ValueError(f"criterion 'condition' takes 2^p - 1 principal minors per bound; p = {p} > 6: use 'logdet'")
    D = np.ones(p) if scale is None else np.asarray(scale, dtype=float).reshape(p)
    Ys = casadi.mtimes(Y, casadi.DM(np.diag(D)))
    h = casadi.reshape(casadi.mtimes(Ys.T, Ys), p * p, 1)
    cvals = [c.function(qs, dqs, ddqs) for c in constraints]
    m = int(sum(c.size for c in constraints))
    lbc = np.concatenate([c.grid_bounds()[0] for c in constraints]) if constraints else np.zeros(0)
    ubc = np.concatenate([c.grid_bounds()[1] for c in constraints]) if constraints else np.zeros(0)
    out = casadi.cse(casadi.vertcat(h, *cvals))
    n_out = p * p + m
    point = casadi.Function("design_point", [z], [out])
    point_jac = casadi.Function("design_point_jac", [z], [casadi.jacobian(out, z)])
    lam_pt = casadi.SX.sym("lam", n_out)
    point_hess = casadi.Function("design_point_hess", [z, lam_pt], [casadi.hessian(casadi.dot(lam_pt, out), z)[0]])

    tk = np.arange(grid) * (T / grid)
    B = rest_basis(tk, T, N)

    def samples(th):
        return np.concatenate([q0[:, None] + (B[0] @ th).T, (B[1] @ th).T, (B[2] @ th).T], axis=0)

    pmap = point.map(grid)
    names_of = [(c, j) for c in constraints for j in range(c.size)]

    def evaluate(th):
        vals = np.asarray(pmap(samples(th)))
        return vals[:p * p].mean(axis=1).reshape(p, p), vals[p * p:].T

    def label(j):
        c, jj = names_of[j]
        return c.name, c.labels[jj], c.unit

    # The rest configuration must satisfy every constraint: otherwise no trajectory starting there can.
    _, crest = evaluate(np.zeros((nf, n)))
    over = np.maximum(crest[0] - ubc, lbc - crest[0])
    if (over > 0).any():
        j = int(np.argmax(over))
        cname, clabel, cunit = label(j)
        upper = crest[0, j] > ubc[j]
        bound = ubc[j] if upper else lbc[j]
        nominal = (np.concatenate([c.upper for c in constraints]) if upper else
                   np.concatenate([c.lower for c in constraints]))[j]
        raise DesignError(f"constraint {cname!r} is violated at rest at q0 = {np.round(q0, 6).tolist()}: {clabel} = "
                          f"{crest[0, j]:.6g} {cunit} against the design bound {bound:.6g} {cunit} (the limit "
                          f"{nominal:.6g} {cunit} tightened by the grid margin); no trajectory from there satisfies it")

    def feasible_scale(th, shrink=0.8, tries=40):
        """``th`` shrunk geometrically until every tightened grid constraint holds, with Sigma; None if never."""
        for _ in range(tries):
            S, c = evaluate(th)
            if ((c >= lbc) & (c <= ubc)).all():
                return th, S
            th = shrink * th
        return None

    def score(S):
        ev = np.linalg.eigvalsh(S)
        if not ev[0] > 0:
            return math.inf
        return float(ev[-1] / ev[0]) if criterion == "condition" else -float(np.sum(np.log(ev)))

    if initial is None:
        # A seeded random search for a start in a good basin (the problem has several local optima): candidates
        # with the coefficients of harmonic l of order 1/l (so q's harmonics fall off as 1/l^2), each scaled into
        # the constraints, scored by the criterion; IPOPT starts from the best.
        rng = np.random.default_rng(int(seed))
        decay = 1.0 / np.concatenate([np.arange(2, N + 1), np.arange(2, N + 1)])[:, None]
        best = None
        for _ in range(int(presearch)):
            cand = feasible_scale(rng.standard_normal((nf, n)) * decay)
            if cand is not None and (best is None or score(cand[1]) < score(best[1])):
                best = cand
        if best is None:
            raise DesignError(f"none of {presearch} random starts, scaled down, satisfies the grid constraints")
        th0, S0 = best
    else:
        start = feasible_scale(np.array(initial, dtype=float).reshape(nf, n), 0.7, 60)
        if start is None:
            raise DesignError("no scaled-down initial guess satisfies the grid constraints (60 reductions by 0.7)")
        th0, S0 = start
    ev0 = np.linalg.eigvalsh(S0)
    if not ev0[0] > 0:
        raise DesignError(f"the initial guess does not excite every parameter (smallest eigenvalue of D Sigma D / T "
                          f"{ev0[0]:.3g}); give an initial guess with more motion")
    s_ref = float(ev0[-1])

    opti = casadi.Opti()
    th = opti.variable(nf, n)
    extra = []
    if criterion == "condition":
        extra = [opti.variable(), opti.variable()]      # log lo, log hi
    # The model of the problem in terms of one symbol per decision vector, for the derivative functions.
    nx = nf * n + len(extra)
    X = casadi.MX.sym("x", nx)
    thX = casadi.reshape(X[:nf * n], nf, n)
    Z = casadi.vertcat(casadi.repmat(casadi.DM(q0), 1, grid) + casadi.mtimes(thX.T, casadi.DM(B[0].T)),
                       casadi.mtimes(thX.T, casadi.DM(B[1].T)), casadi.mtimes(thX.T, casadi.DM(B[2].T)))
    OUT = pmap(Z)
    S_vec = casadi.sum2(OUT[:p * p, :]) / (grid * s_ref)
    C_vec = casadi.vec(OUT[p * p:, :])
    # The information part Phi(S, e): objective f and the bounds P >= 0 (condition), or f alone (logdet).
    Ssym = casadi.SX.sym("S", p * p)
    esym = casadi.SX.sym("e", len(extra))
    Smat = 0.5 * (casadi.reshape(Ssym, p, p) + casadi.reshape(Ssym, p, p).T)
    if criterion == "condition":
        # e = (log lo, log hi): the bounds stay positive at every trial point and the objective is linear.
        f_sym = esym[1] - esym[0]
        P_sym = casadi.vertcat(_principal_minors(Smat - casadi.exp(esym[0]) * casadi.SX.eye(p), p),
                               _principal_minors(casadi.exp(esym[1]) * casadi.SX.eye(p) - Smat, p))
    else:
        f_sym = -casadi.log(casadi.det(Smat))
        P_sym = casadi.SX(0, 1)
    nP = P_sym.shape[0]
    SE = casadi.vertcat(Ssym, esym)
    sig_f = casadi.SX.sym("sigma_f")
    lamP = casadi.SX.sym("lam_P", nP)
    phi = sig_f * f_sym + casadi.dot(lamP, P_sym)
    info_f = casadi.Function("info_f", [Ssym, esym], [f_sym])
    info_P = casadi.Function("info_P", [Ssym, esym], [P_sym, casadi.jacobian(P_sym, SE)])
    info_H = casadi.Function("info_H", [Ssym, esym, sig_f, lamP],
                             [casadi.gradient(phi, Ssym), casadi.hessian(phi, SE)[0]])
    E = X[nf * n:]
    g_expr = casadi.vertcat(C_vec, info_P(S_vec, E)[0])

    # Opti's problem, in the same terms: the variables are th (vec, column-major), then lo, hi.
    Zo = casadi.vertcat(casadi.repmat(casadi.DM(q0), 1, grid) + casadi.mtimes(th.T, casadi.DM(B[0].T)),
                        casadi.mtimes(th.T, casadi.DM(B[1].T)), casadi.mtimes(th.T, casadi.DM(B[2].T)))
    OUTo = pmap(Zo)
    So = casadi.sum2(OUTo[:p * p, :]) / (grid * s_ref)
    Eo = casadi.vertcat(*extra) if extra else casadi.MX(0, 1)
    Po = info_P(So, Eo)[0]
    opti.subject_to(opti.bounded(np.concatenate([np.tile(lbc, grid), np.zeros(nP)]),
                                 casadi.vertcat(casadi.vec(OUTo[p * p:, :]), Po),
                                 np.concatenate([np.tile(ubc, grid), np.full(nP, np.inf)])))
    opti.minimize(info_f(So, Eo))
    opti.set_initial(th, th0)
    e0 = [math.log(0.95 * ev0[0] / s_ref), math.log(1.05 * ev0[-1] / s_ref)][:len(extra)]
    for var, v in zip(extra, e0):
        opti.set_initial(var, v)

    # Jacobian of g: per-sample Jacobians (n_out x 3n, mapped) times the basis rows.
    JZ = point_jac.map(grid)(Z)                           # n_out x (3n grid)
    Kron = [casadi.DM(np.repeat(B[o], m, axis=0)) for o in range(3)]
    dC, dS = [], []
    for i in range(n):
        blockC = casadi.MX(m * grid, nf)
        blockS = casadi.MX(p * p, nf)
        for o in range(3):
            W = JZ[:, o * n + i::3 * n]                   # n_out x grid: column (o, i) of each sample's Jacobian
            if m:
                blockC = blockC + casadi.repmat(casadi.vec(W[p * p:, :]), 1, nf) * Kron[o]
            blockS = blockS + casadi.mtimes(W[:p * p, :], casadi.DM(B[o]))
        dC.append(blockC)
        dS.append(blockS / (grid * s_ref))
    dC = casadi.horzcat(*dC)
    dS = casadi.horzcat(*dS)
    JP = info_P(S_vec, E)[1]
    ne = len(extra)
    J = casadi.vertcat(casadi.horzcat(dC, casadi.MX(m * grid, ne)),
                       casadi.horzcat(casadi.mtimes(JP[:, :p * p], dS), JP[:, p * p:]))
    Pempty = casadi.MX.sym("p", 0, 1)
    jac_g = casadi.Function("nlp_jac_g", [X, Pempty], [g_expr, J], ["x", "p"], ["g", "jac_g_x"])

    # Hessian of the Lagrangian.
    LF = casadi.MX.sym("lam_f")
    LG = casadi.MX.sym("lam_g", m * grid + nP)
    muS, HPhi = info_H(S_vec, E, LF, LG[m * grid:])
    Omega = casadi.vertcat(casadi.repmat(muS / (grid * s_ref), 1, grid), casadi.reshape(LG[:m * grid], m, grid))
    HZ = point_hess.map(grid)(Z, Omega)                   # 3n x (3n grid)
    Hth = [[None] * n for _ in range(n)]
    for i in range(n):
        for i2 in range(i, n):
            blk = casadi.MX(nf, nf)
            for o in range(3):
                for o2 in range(3):
                    v = HZ[o * n + i, o2 * n + i2::3 * n].T   # grid x 1: that entry of each sample's Hessian
                    blk = blk + casadi.mtimes(casadi.DM(B[o].T), casadi.repmat(v, 1, nf) * casadi.DM(B[o2]))
            Hth[i][i2] = blk
            if i2 != i:
                Hth[i2][i] = blk.T
    Htt = casadi.vertcat(*[casadi.horzcat(*row) for row in Hth])
    Htt = Htt + casadi.mtimes([dS.T, HPhi[:p * p, :p * p], dS])
    if ne:
        Hte = casadi.mtimes(dS.T, HPhi[:p * p, p * p:])
        H = casadi.vertcat(casadi.horzcat(Htt, Hte), casadi.horzcat(Hte.T, HPhi[p * p:, p * p:]))
    else:
        H = Htt
    hess = casadi.Function("nlp_hess_l", [X, Pempty, LF, LG], [casadi.triu(H)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    # The two descriptions must be the same problem: a cheap check at the start point.
    x0 = np.concatenate([th0.T.ravel(), e0])
    g_opti = casadi.Function("g_opti", [th, *extra], [opti.g])
    if not np.allclose(np.asarray(g_opti(th0, *e0)).ravel(), np.asarray(jac_g(x0, casadi.DM(0, 1))[0]).ravel(),
                       rtol=1e-12, atol=1e-12):
        raise RuntimeError("internal: the constraint vector of Opti and of the derivative functions differ")
    return ExcitationProblem(opti, th, extra, jac_g, hess, x0, th0, score(S0), evaluate, label, score, lbc, ubc, tk,
                             T, N, q0, D, criterion, constraints)


def design_excitation(regressor, q0, period: float, harmonics: int, constraints, *, scale=None, grid: int = 64,
                      criterion: str = "condition", initial=None, max_iter: int = 300, tol: float = 1e-6,
                      presearch: int = 64, seed: int = 0, names=(), units=(), verbose: bool = False,
                      options=None, derivatives: str = "structured") -> ExcitationDesign:
    """The rest-to-rest Fourier trajectory whose scaled information matrix is best conditioned.

    Parameters
    ----------
    regressor : casadi.Function
        ``(q (n), dq (n), ddq (n)) -> Y (n, p)`` with the model's other parameters fixed (SX).
    q0 : array_like, shape (n,)
        Start and end at rest.
    period : float
        Base period T [s].
    harmonics : int
        N >= 2 per coordinate (2 (N - 1) free coefficients each).
    constraints : sequence of PointConstraint
        Imposed at every grid time, with their tightened bounds.
    scale : array_like, shape (p,), optional
        D of ``D Sigma D`` (default ones): the true (or nominal) parameters make Sigma's singular values
        compare relative errors.
    grid : int
        Design grid points over one period, uniform, ``t_k = k T / grid``; at least 4 N (4 samples per period of
        the highest harmonic). Sigma on it by the rectangle rule (exact for trigonometric polynomials of
        degree < grid).
    criterion : {"condition", "logdet"}
        ``"condition"``: minimise cond(D Sigma D) through its smooth epigraph (see the module docstring), for
        p <= 6 (2^p - 1 principal minors per bound). Where the limits let Sigma become a multiple of the
        identity (condition 1) the bounds degenerate (``lo = hi``: every minor of size >= 2 vanishes with its
        gradient) and IPOPT may not converge; physical limits (gravity, bounded speeds and torques) keep the
        optimum away from it, and the error says when it happens. ``"logdet"``: maximise log det(D Sigma D / T),
        D-optimal.
    initial : array_like, shape (2 (N - 1), n), optional
        Starting free coefficients, scaled down (by 0.7 at a time) until they satisfy every tightened grid
        constraint, so that IPOPT starts from a feasible point. Default: the best of ``presearch`` seeded random
        candidates (each scaled into the constraints likewise), scored by the criterion.
    presearch, seed : int
        Number of random candidates (64) and the generator's seed (0): the design is deterministic.
    max_iter, tol : IPOPT's iteration limit and tolerance.
    names, units : tuple of str
        For the trajectory.
    verbose : bool
        Print IPOPT's iterations.
    options : dict, optional
        More IPOPT options (``{"ipopt.<name>": value}``), e.g. for a study of the solver's settings.
    derivatives : {"structured", "casadi"}
        ``"structured"``: the Jacobian and Hessian assembled from per-sample derivatives (see Notes);
        ``"casadi"``: CasADi differentiates the whole problem (slower; the same problem, for checking).

    Returns
    -------
    ExcitationDesign

    Raises
    ------
    DesignError
        If a constraint is violated at rest at ``q0`` (no trajectory from there can satisfy it), if no scaled
        initial guess satisfies the constraints, or if IPOPT does not converge (with the worst constraint at its
        last iterate).

    Notes
    -----
    Derivatives. The decision variables are the free coefficients theta (2 (N - 1) x n) (and ``lo, hi``). Each
    grid sample's constraints and its contribution ``D Y^T Y D`` are functions of that sample's
    ``z_k = (q_k, q'_k, q''_k)`` only, and ``z_k`` is linear in theta (``q_k = q0 + B0[k] theta`` and so on).
    The constraint Jacobian is therefore ``dc_k/dz_k`` (a 3n-column Jacobian per sample, mapped over the grid)
    times the basis rows, and the Hessian of the Lagrangian is
    ``sum_k B[k]^T (d^2/dz_k^2 of lambda_k^T [h_k; c_k]) B[k] + (dS/dtheta)^T (d^2 Phi/dS^2) (dS/dtheta)``, with
    ``Phi(S, lo, hi)`` the objective and the bounds on Sigma. IPOPT gets these (``jac_g``, ``hess_lag``)
    instead of CasADi differentiating the whole sampled problem with respect to every coefficient: the
    per-sample derivatives have 3n directions instead of 2 n (N - 1) + 2.
    """
    t_start = time.perf_counter()
    P = excitation_problem(regressor, q0, period, harmonics, constraints, scale=scale, grid=grid, criterion=criterion,
                           initial=initial, presearch=presearch, seed=seed)
    if derivatives not in ("structured", "casadi"):
        raise ValueError(f"derivatives must be 'structured' or 'casadi', got {derivatives!r}")
    opti, th, T, q0 = P.opti, P.theta, P.period, P.q0
    nf, n = P.theta0.shape
    lbc, ubc, tk = P.lower, P.upper, P.grid
    opts = {"print_time": False,
            "ipopt.print_level": 5 if verbose else 0, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": float(tol), "ipopt.mu_strategy": "monotone",
            # The start satisfies every constraint (scaled into them): a small initial barrier parameter and
            # slacks close to their bounds take it from there instead of pushing it into the interior first.
            "ipopt.mu_init": 1e-3, "ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6, **dict(options or {})}
    if derivatives == "structured":
        opts.update({"jac_g": P.jac_g, "hess_lag": P.hess_lag})
    opti.solver("ipopt", opts)
    try:
        sol = opti.solve()
        value, stats = sol.value, sol.stats()
    except RuntimeError:
        value, stats = opti.debug.value, opti.stats()
    th_opt = np.asarray(value(th), dtype=float).reshape(nf, n)
    status = str(stats.get("return_status", "unknown"))
    S_opt, c_opt = P.evaluate(th_opt)
    if not stats.get("success", False):
        over = np.maximum(c_opt - ubc, lbc - c_opt)
        k, j = np.unravel_index(int(np.argmax(over)), over.shape)
        cname, clabel, cunit = P.label(j)
        worst = (f"; at its last iterate the worst constraint is {cname!r}: {clabel} = {c_opt[k, j]:.6g} {cunit} at "
                 f"t = {tk[k]:.4g} s ({'violated' if over[k, j] > 0 else 'satisfied'}, by {abs(over[k, j]):.3g})")
        hint = ""
        ev_last = np.linalg.eigvalsh(S_opt)
        if P.criterion == "condition" and ev_last[0] > 0 and ev_last[-1] / ev_last[0] < 1.1:
            hint = (f"; its condition number is {ev_last[-1] / ev_last[0]:.4g}: the optimum is (near) a multiple of "
                    "the identity, where the epigraph's bounds degenerate (lo = hi); the limits leave more excitation "
                    "than needed, use criterion='logdet' or tighter limits")
        raise DesignError(f"IPOPT did not converge ({status}, {stats.get('iter_count')} iterations){worst}{hint}")
    info = S_opt * T
    ev = np.linalg.eigvalsh(S_opt)
    objective = float(ev[-1] / ev[0]) if P.criterion == "condition" else float(np.log(np.linalg.det(S_opt)))
    margins = {}
    col = 0
    for c in P.constraints:
        lo_c, hi_c = c.grid_bounds()
        vals = c_opt[:, col:col + c.size]
        margins[c.name] = float(np.minimum(vals - lo_c, hi_c - vals).min())
        col += c.size
    traj = FourierTrajectory.from_free(T, q0, th_opt, names, units)
    return ExcitationDesign(traj, P.criterion, tk, info, P.scale, objective, status, int(stats.get("iter_count", -1)),
                            time.perf_counter() - t_start, P.theta0, P.objective0, margins)


# ============================================================================================ least squares
@dataclass(frozen=True)
class LeastSquaresResult:
    """A (weighted) least-squares estimate ``pi`` of ``tau = Y pi + noise``.

    Attributes
    ----------
    estimate : ndarray, shape (p,)
    std : ndarray, shape (p,)
        Standard deviations from the residual: ``sqrt(diag(s^2 (W^T W)^-1))``, ``s^2 = |r|^2 / (rows - p)``
        (weighted rows).
    covariance : ndarray, shape (p, p)
    residual_std : float
        s, in the weighted rows' units (the torque's for unit weights).
    dof : int
        rows - p.
    rank : int
        Numerical column rank of the (column-normalised) stacked regressor at ``rtol``.
    rtol : float
    singular_values : ndarray, shape (p,)
        Of the stacked regressor with unit-norm columns, descending.
    directions : ndarray, shape (p, p)
        Right singular vectors (columns) in the normalised parameters: the combinations the data resolve,
        best first (those beyond ``rank`` are not identifiable).
    weights : ndarray, shape (n,)
        The per-coordinate weights used (1 / the noise standard deviation for the weighted estimate).
    """

    estimate: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    residual_std: float
    dof: int
    rank: int
    rtol: float
    singular_values: np.ndarray
    directions: np.ndarray
    weights: np.ndarray

    @property
    def condition(self) -> float:
        """Condition number of the column-normalised stacked regressor."""
        sv = self.singular_values
        return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf

    def interval(self, level: float = 0.95):
        """Two-sided ``level`` confidence intervals (Student t with ``dof``), ``(lower, upper)`` each (p,)."""
        from scipy.stats import t as student

        half = float(student.ppf(0.5 + level / 2, self.dof)) * self.std
        return self.estimate - half, self.estimate + half


def least_squares(Y, tau, weights=None, rtol: float = 1e-9) -> LeastSquaresResult:
    """Least squares ``min |W (Y pi - tau)|`` over stacked samples, with standard deviations from the residual.

    Parameters
    ----------
    Y : array_like, shape (K, n, p)
        Regressor samples.
    tau : array_like, shape (K, n)
        Measured torques (or forces).
    weights : None, array_like of shape (n,), or "residual"
        Row weights per coordinate (1 / noise standard deviation). ``"residual"``: two-step weighted least
        squares (Gautier's): an ordinary estimate first, then each coordinate weighted by 1 / its residual
        standard deviation.
    rtol : float
        Numerical rank tolerance relative to the largest singular value of the stacked regressor with unit-norm
        columns; a parameter combination below it is reported as not identifiable and the estimate is refused.

    Returns
    -------
    LeastSquaresResult

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite data, or a rank-deficient regressor (naming the unresolved
        combination).
    """
    Y = np.asarray(Y, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if Y.ndim != 3 or tau.shape != Y.shape[:2]:
        raise ValueError(f"Y must be (K, n, p) and tau (K, n); got {Y.shape} and {tau.shape}")
    if not (np.isfinite(Y).all() and np.isfinite(tau).all()):
        raise ValueError("Y and tau must be finite")
    K, n, p = Y.shape
    if K * n <= p:
        raise ValueError(f"{K * n} equations for {p} parameters: need more samples")
    if isinstance(weights, str):
        if weights != "residual":
            raise ValueError(f"weights must be None, an array of shape ({n},) or 'residual', got {weights!r}")
        first = least_squares(Y, tau, None, rtol)
        r = tau - np.einsum("knp,p->kn", Y, first.estimate)
        s = np.sqrt((r ** 2).sum(axis=0) / max(K - p / n, 1.0))
        if not (s > 0).all():
            raise ValueError("a coordinate's residual is exactly zero: weights from the residual are undefined")
        return least_squares(Y, tau, 1.0 / s, rtol)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float).reshape(n)
    if not (np.isfinite(w).all() and (w > 0).all()):
        raise ValueError(f"weights must be finite and > 0, got {w}")
    A = (Y * w[None, :, None]).reshape(K * n, p)
    y = (tau * w[None, :]).reshape(K * n)
    norms = np.linalg.norm(A, axis=0)
    if not (norms > 0).all():
        raise ValueError(f"regressor column(s) {np.flatnonzero(norms == 0).tolist()} vanish on every sample: those "
                         "parameters do not enter the data")
    An = A / norms
    U, sv, Vt = np.linalg.svd(An, full_matrices=False)
    rank = int((sv > rtol * sv[0]).sum())
    if rank < p:
        v = Vt[-1] / norms
        v = v / np.abs(v).max()
        raise ValueError(f"the stacked regressor has numerical rank {rank} < {p} at rtol = {rtol:g} (smallest singular "
                         f"value {sv[-1] / sv[0]:.3g} of the largest): the combination {np.round(v, 6).tolist()} of "
                         "the parameters is not identifiable from these data")
    xn = Vt.T @ ((U.T @ y) / sv)
    est = xn / norms
    r = y - A @ est
    dof = K * n - p
    s2 = float(r @ r) / dof
    cov_n = (Vt.T / sv ** 2) @ Vt
    cov = s2 * cov_n / np.outer(norms, norms)
    return LeastSquaresResult(est, np.sqrt(np.diag(cov)), cov, math.sqrt(s2), dof, rank, float(rtol), sv, Vt.T, w)


# ============================================================================================ measured data
def filtered_derivatives(t, y, cutoff: float, order: int = 4, method: str = "butterworth", window: float = None):
    """Zero-phase low-pass filtering of uniformly sampled signals and their first two derivatives.

    Parameters
    ----------
    t : array_like, shape (K,)
        Uniform sample times [s].
    y : array_like, shape (K, ...)
        Samples (e.g. quantised joint angles), time along the first axis.
    cutoff : float
        ``"butterworth"``: the -3 dB frequency of the Butterworth filter [Hz] (filtered forwards and backwards by
        ``scipy.signal.filtfilt``: zero phase, the magnitude squared, -6 dB at ``cutoff``); ``"savgol"``:
        ignored (the window sets the bandwidth).
    order : int
        Butterworth order (the forward-backward pass doubles it), or the Savitzky-Golay polynomial order.
    method : {"butterworth", "savgol"}
        ``"butterworth"``: filter y, then differentiate the filtered signal by second-order central differences
        (``numpy.gradient``, twice). ``"savgol"``: ``scipy.signal.savgol_filter`` with ``deriv`` = 0, 1, 2 (a
        symmetric window: zero phase too).
    window : float, optional
        Savitzky-Golay window length [s] (rounded to an odd number of samples).

    Returns
    -------
    (y_f, dy, ddy) : ndarrays, shapes like ``y``
        The first and last few filter lengths carry the filter's start-up transient: discard them.
    """
    from scipy.signal import butter, filtfilt, savgol_filter

    t = np.asarray(t, dtype=float).reshape(-1)
    y = np.asarray(y, dtype=float)
    if y.shape[0] != t.size or t.size < 16:
        raise ValueError(f"y must have {t.size} samples along its first axis (at least 16), got shape {y.shape}")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-9, atol=0) or not dt[0] > 0:
        raise ValueError("t must be a uniform increasing grid")
    h = float(dt[0])
    fs = 1.0 / h
    if method == "butterworth":
        if not 0 < cutoff < fs / 2:
            raise ValueError(f"cutoff must be in (0, {fs / 2:g}) Hz (the Nyquist frequency), got {cutoff}")
        b, a = butter(int(order), cutoff / (fs / 2))
        yf = filtfilt(b, a, y, axis=0)
        dy = np.gradient(yf, h, axis=0)
        return yf, dy, np.gradient(dy, h, axis=0)
    if method == "savgol":
        if window is None or not window > 0:
            raise ValueError("method 'savgol' needs window > 0 [s]")
        nwin = int(round(window / h)) // 2 * 2 + 1
        if nwin <= order + 2:
            raise ValueError(f"the window ({nwin} samples) must be longer than order + 2 = {order + 2}")
        return tuple(savgol_filter(y, nwin, int(order), deriv=d, delta=h, axis=0) for d in (0, 1, 2))
    raise ValueError(f"method must be 'butterworth' or 'savgol', got {method!r}")
