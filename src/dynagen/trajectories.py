"""Reference paths with exact derivatives.

A path is written once as a CasADi expression of time, ``position(t)``;
its derivatives up to any order come from CasADi's algorithmic
differentiation, so references are exact (no finite differences) and the
same path drives numeric checks and the closed-loop graphs.

Generic constructors: :func:`sinusoids` (sums of sinusoids per coordinate),
:func:`circle`, :func:`lissajous`, :func:`quintic` (rest to rest),
:func:`step` and :func:`constant`; :class:`Path` takes any expression. The
course's paths (the slides' Delta circle and figure-eight, the ball-and-plate
paths) are built from these in :mod:`dynagen.course.slides`. One path type
serves every system: a controller reads as many derivatives as it needs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi
import numpy as np

__all__ = ["Path", "sinusoids", "circle", "lissajous", "quintic", "step", "constant"]


@dataclass
class Path:
    """A path ``p(t)`` in R^n with exact time derivatives.

    Parameters
    ----------
    name : str
    expr : callable
        ``expr(t)`` -> CasADi column (n) built from the SX symbol ``t`` with
        CasADi operations.
    description : str
        What it is (units, where it comes from).
    t_final : float
        Suggested duration [s].
    """

    name: str
    expr: object
    description: str = ""
    t_final: float = 10.0
    _fns: dict = field(default_factory=dict, repr=False)

    def symbolic(self, t, order: int = 0):
        """``[p, p', ..., p^(order)]`` as CasADi expressions of the symbol ``t``."""
        out = [casadi.vertcat(self.expr(t))]
        for _ in range(order):
            out.append(casadi.jacobian(out[-1], t))
        return out

    @property
    def size(self) -> int:
        return self.symbolic(casadi.SX.sym("t"))[0].size1()

    def function(self, order: int = 2) -> casadi.Function:
        """``casadi.Function`` ``t -> (p, p', ..., p^(order))``."""
        if order not in self._fns:
            t = casadi.SX.sym("t")
            outs = self.symbolic(t, order)
            # CasADi names allow letters, digits and single underscores only: "figure-eight" -> "figure_eight".
            safe = "_".join(filter(None, "".join(c if c.isalnum() else "_" for c in self.name).split("_")))
            self._fns[order] = casadi.Function(f"path_{safe or 'unnamed'}", [t], outs, ["t"],
                                               [f"d{k}" for k in range(order + 1)])
        return self._fns[order]

    def evaluate(self, t, order: int = 2):
        """Numeric ``(p, p', ..., p^(order))`` on a grid ``t`` (N,), each of shape (N, n).

        The path's graph is replayed over the whole grid at once in numpy (:class:`_GridProgram`), much faster
        than CasADi's virtual machine mapped over the grid; a path whose graph uses an
        operation the replay does not know is evaluated by the mapped function instead.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        prog_key = ("grid", order)
        if prog_key not in self._fns:
            self._fns[prog_key] = _GridProgram.of(self.function(order))
        if self._fns[prog_key] is not None:
            return self._fns[prog_key](t)
        # The mapped function of a grid size is kept (a few sizes), as the function of an order is: building it
        # costs as much as evaluating it on a 20,000-point grid.
        key = ("map", order, t.size)
        if key not in self._fns:
            mapped = [k for k in self._fns if isinstance(k, tuple) and k[0] == "map"]
            for k in mapped[:max(0, len(mapped) - 3)]:
                del self._fns[k]
            self._fns[key] = self.function(order).map(t.size)
        outs = self._fns[key](t.reshape(1, -1))
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        # An (n, N) DM holds its entries column by column, i.e. point by point: read as (N, n) without a transpose.
        return tuple(np.array(o.elements()).reshape(t.size, o.size1()) for o in outs)


class _GridProgram:
    """A scalar CasADi ``SXFunction`` of one scalar input replayed on a whole grid of inputs with numpy.

    An ``SXFunction`` is a list of scalar instructions over a work vector; run with each work entry a numpy
    array over the grid, the list evaluates every grid point at once. Build it with :meth:`of`, which returns
    None when the function uses an operation not in :data:`_GRID_OPS` (the caller then uses CasADi itself).
    The operations follow C's semantics as CasADi's do (``fmin``, ``fmod``, ``sign(0) = 0``); results agree
    with the virtual machine to rounding (tested operation by operation).
    """

    def __init__(self, fn, program, sizes, rows):
        self.name = fn.name()
        self._program, self._sizes, self._rows, self._n_w = program, sizes, rows, fn.sz_w()

    @classmethod
    def of(cls, fn: casadi.Function):
        if not fn.is_a("SXFunction") or fn.n_in() != 1 or fn.nnz_in(0) != 1:
            return None
        program = []
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            if op == casadi.OP_CONST:
                program.append((op, None, fn.instruction_output(k)[0], float(fn.instruction_constant(k))))
            elif op == casadi.OP_INPUT:
                program.append((op, None, fn.instruction_output(k)[0], None))
            elif op == casadi.OP_OUTPUT:
                program.append((op, fn.instruction_input(k)[0], tuple(fn.instruction_output(k)), None))
            elif op in _GRID_OPS:
                program.append((op, tuple(fn.instruction_input(k)), fn.instruction_output(k)[0], _GRID_OPS[op]))
            else:
                return None
        sizes = [fn.size1_out(i) * fn.size2_out(i) for i in range(fn.n_out())]
        # Dense position of each structural nonzero (an output's structural zeros stay zero).
        rows = [np.asarray(fn.sparsity_out(i).find(), dtype=int) for i in range(fn.n_out())]
        return cls(fn, program, sizes, rows)

    def __call__(self, t):
        """Outputs on the grid ``t`` (N,), each (N, size)."""
        outs = [np.zeros((t.size, n)) for n in self._sizes]
        w = [None] * self._n_w
        # The grid runs through domains where a branch not taken is undefined (log of a negative in a
        # masked branch, say): CasADi's virtual machine is silent there too, and the result is the same.
        with np.errstate(all="ignore"):
            for op, ins, out, f in self._program:
                if op == casadi.OP_CONST:
                    w[out] = f
                elif op == casadi.OP_INPUT:
                    w[out] = t
                elif op == casadi.OP_OUTPUT:
                    i, nz = out
                    outs[i][:, self._rows[i][nz]] = w[ins]
                elif len(ins) == 1:
                    w[out] = f(w[ins[0]])
                else:
                    w[out] = f(w[ins[0]], w[ins[1]])
        return tuple(outs)


def _if_else_zero(c, x):
    return np.where(np.asarray(c) != 0, x, 0.0)


def _as_float(f):
    return lambda *a: np.asarray(f(*a), dtype=float)


#: CasADi's scalar operations and their numpy equivalents (C semantics, as CasADi evaluates them).
_GRID_OPS = {
    casadi.OP_ADD: np.add, casadi.OP_SUB: np.subtract, casadi.OP_MUL: np.multiply, casadi.OP_DIV: np.divide,
    casadi.OP_NEG: np.negative, casadi.OP_INV: np.reciprocal,
    casadi.OP_SQ: np.square, casadi.OP_SQRT: np.sqrt, casadi.OP_POW: np.power, casadi.OP_CONSTPOW: np.power,
    casadi.OP_EXP: np.exp, casadi.OP_LOG: np.log, casadi.OP_EXPM1: np.expm1, casadi.OP_LOG1P: np.log1p,
    casadi.OP_SIN: np.sin, casadi.OP_COS: np.cos, casadi.OP_TAN: np.tan,
    casadi.OP_ASIN: np.arcsin, casadi.OP_ACOS: np.arccos, casadi.OP_ATAN: np.arctan, casadi.OP_ATAN2: np.arctan2,
    casadi.OP_SINH: np.sinh, casadi.OP_COSH: np.cosh, casadi.OP_TANH: np.tanh,
    casadi.OP_ASINH: np.arcsinh, casadi.OP_ACOSH: np.arccosh, casadi.OP_ATANH: np.arctanh,
    casadi.OP_FABS: np.abs, casadi.OP_SIGN: np.sign, casadi.OP_COPYSIGN: np.copysign,
    casadi.OP_FMIN: np.fmin, casadi.OP_FMAX: np.fmax, casadi.OP_FMOD: np.fmod, casadi.OP_HYPOT: np.hypot,
    casadi.OP_FLOOR: np.floor, casadi.OP_CEIL: np.ceil,
    casadi.OP_LT: _as_float(np.less), casadi.OP_LE: _as_float(np.less_equal), casadi.OP_EQ: _as_float(np.equal),
    casadi.OP_NE: _as_float(np.not_equal), casadi.OP_NOT: _as_float(np.logical_not),
    casadi.OP_AND: _as_float(np.logical_and), casadi.OP_OR: _as_float(np.logical_or),
    casadi.OP_IF_ELSE_ZERO: _if_else_zero,
}


def _center(center):
    c = np.asarray(center, dtype=float).reshape(-1)
    if c.size < 1 or not np.isfinite(c).all():
        raise ValueError(f"center must be a finite point, got {center!r}")
    return c


def sinusoids(center, terms, name: str = "sinusoids", description: str = "", t_final: float = 10.0) -> Path:
    """A sum of sinusoids per coordinate: ``p_c(t) = center_c + sum_j a_cj sin(w_cj t + phi_cj)``.

    Parameters
    ----------
    center : array_like, shape (n,)
        Offset of each coordinate.
    terms : sequence of n sequences of (amplitude, omega [rad/s], phase [rad])
        The harmonics of each coordinate (an empty sequence: constant).
    name, description : str
    t_final : float
        Suggested duration [s].

    Examples
    --------
    >>> p = sinusoids([0.0, 0.0], [[(0.1, 1.0, np.pi / 2)], [(0.1, 1.0, 0.0)]])   # a circle of 0.1
    >>> p.evaluate([0.0], 1)[1].round(6).tolist()
    [[0.0, 0.1]]
    """
    c = _center(center)
    terms = [list(map(tuple, row)) for row in terms]
    if len(terms) != c.size:
        raise ValueError(f"{c.size} coordinates but harmonics for {len(terms)}")
    for row in terms:
        for term in row:
            if len(term) != 3 or not np.isfinite(term).all():
                raise ValueError(f"each harmonic is (amplitude, omega, phase) of finite numbers, got {term!r}")

    def expr(t):
        rows = []
        for k in range(c.size):
            v = casadi.SX(float(c[k])) + 0 * t
            for a, w, ph in terms[k]:
                v = v + float(a) * casadi.sin(float(w) * t + float(ph))
            rows.append(v)
        return casadi.vertcat(*rows)

    return Path(name, expr, description or f"sum of sinusoids about {c.tolist()}", t_final)


def circle(radius: float, omega: float, center=(0.0, 0.0), name: str = "circle") -> Path:
    """Counter-clockwise circle ``(c_x + r cos wt, c_y + r sin wt, c_z ...)`` in the first two coordinates.

    ``center`` has 2 entries (a planar path) or more (the others stay constant: a horizontal circle at
    height ``center[2]``). It starts at ``(c_x + r, c_y)``.
    """
    c = _center(center)
    if c.size < 2:
        raise ValueError(f"a circle needs a center of at least 2 coordinates, got {center!r}")
    terms = [[(radius, omega, np.pi / 2)], [(radius, omega, 0.0)]] + [[] for _ in range(c.size - 2)]
    return sinusoids(c, terms, name, f"circle of radius {radius:g} about {c.tolist()}, {omega:g} rad/s",
                     2 * np.pi / abs(omega) if omega else 10.0)


def lissajous(amplitudes, omegas, phases=None, center=None, name: str = "lissajous") -> Path:
    """``p_c(t) = center_c + a_c sin(w_c t + phi_c)`` per coordinate (a figure eight for w_y = 2 w_x)."""
    a = np.asarray(amplitudes, dtype=float).reshape(-1)
    w = np.broadcast_to(np.asarray(omegas, dtype=float), a.shape)
    ph = np.zeros_like(a) if phases is None else np.broadcast_to(np.asarray(phases, dtype=float), a.shape)
    c = np.zeros_like(a) if center is None else _center(center)
    return sinusoids(c, [[(a[k], w[k], ph[k])] for k in range(a.size)], name,
                     f"Lissajous path, amplitudes {a.tolist()}, {w.tolist()} rad/s, about {c.tolist()}")


def quintic(start, goal, duration: float, name: str = "quintic") -> Path:
    """Rest-to-rest move with the quintic blend ``s = 10 u^3 - 15 u^4 + 6 u^5``, ``u = t / T`` clipped to [0, 1].

    Position, velocity and acceleration are continuous; velocity and
    acceleration vanish at both ends.
    """
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    if duration <= 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")

    def expr(t):
        u = casadi.fmin(casadi.fmax(t / duration, 0), 1)
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        return casadi.DM(start) + casadi.DM(goal - start) * s

    return Path(name, expr, f"quintic rest-to-rest from {start.tolist()} to {goal.tolist()} in {duration} s",
                duration)


def step(goal, name: str = "step") -> Path:
    """Constant reference at ``goal`` (a set-point step from wherever the robot starts)."""
    return constant(goal, name)


def constant(value, name: str = "constant") -> Path:
    """The constant path at ``value``."""
    value = np.asarray(value, float)
    return Path(name, lambda t: casadi.DM(value) + 0 * t, f"constant {value.tolist()}")
