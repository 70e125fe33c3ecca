"""The public authoring API: declare a mechatronic system, ask for what you need, emit its code.

One :class:`System` per system. A derivation script declares, in order,

1. its coordinates (speeds and accelerations follow, named ``d<q>`` and ``dd<q>``), its parameters
   (name, default, unit, bounds) and its inputs;
2. its energies (:meth:`System.kinetic_energy`, :meth:`System.potential_energy`) or a Lagrangian,
   how the inputs enter (:meth:`System.generalized_forces`), optionally a change of inputs
   (:meth:`System.input_change`, e.g. a torque replaced by the acceleration it produces), its outputs,
   and for a closed chain its loop-closure constraints (:meth:`System.constraint`);
3. what it needs: :meth:`System.dynamics` (M, C, G, the forward and inverse dynamics, the energy),
   :meth:`System.affine_form` (f, g), :meth:`System.regressor` (Y and the base parameters),
   :meth:`System.lie_derivatives`, :meth:`System.lie_brackets`, :meth:`System.structure`
   (observability and accessibility with rank conditions read from symbolic minors),
   :meth:`System.relative_degree`, :meth:`System.approximate_linearization`, or any function of its
   own (:meth:`System.function`);

and returns the system from a function ``build()``. ``dynagen derive script.py --out DIR`` (or
:func:`derive` from Python) writes ``DIR/<name>_numpy.py``, ``DIR/<name>_casadi.py`` and the
derivation report ``DIR/<name>.md``, each stamped with the hash of its inputs, and regenerates only
when an input changed. :class:`dynagen.model.Model` loads the result by name and path.

Every request both returns the symbolic result (for inspection, tests and reports) and records the
generated functions, so the script reads like the derivation. Every expression is checked when it is
declared: a symbol that was never declared, an output that is not a function of the state, forces
that are not affine in the inputs, or a constraint that does not close are refused with the name of
what is wrong.

Example (the ball and beam of Hauser, Sastry and Kokotovic, 1992)::

    import sympy as sp
    from dynagen.authoring import System

    def build():
        s = System("ballbeam", "Ball and beam")
        r, th = s.coordinates("r theta", units=("m", "rad"))
        dr, dth = s.speeds
        M = s.parameter("M", 0.05, "kg", "ball mass")
        R = s.parameter("R", 0.01, "m", "ball radius")
        Jb = s.parameter("J_b", 2e-6, "kg m^2", "ball inertia")
        J = s.parameter("J", 0.02, "kg m^2", "beam inertia")
        g = s.parameter("g", 9.81, "m/s^2", "gravity", positive=False)
        (tau,) = s.inputs("tau", units=("N m",))
        s.kinetic_energy((M + Jb / R**2) * dr**2 / 2 + (J + Jb + M * r**2) * dth**2 / 2)
        s.potential_energy(M * g * r * sp.sin(th))
        s.generalized_forces([0, tau])
        s.output([r])
        s.dynamics()
        return s
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import sympy as sp

from ..codegen.spec import (Argument, Assign, Document, FunctionSpec, Output, Parameter, Solve, SystemSpec,
                           derivation_report)
from ..errors import AuthoringError
from ..symbolic.lagrange import christoffel_coriolis, gravity_from_potential, mass_matrix_from_kinetic, time_derivative
from ..symbolic.lie import as_column, jacobian, lie_bracket, lie_derivative
from ..symbolic.report import latex

__all__ = ["System", "AuthoringError"]


#: Outputs that are matrices whatever their size (an input matrix of one input is still (n, 1)).
_MATRIX_OUTPUTS = {"M", "C", "B", "g", "E", "Y", "Y_b", "L", "Q", "dO"}


def _names(names) -> list:
    if isinstance(names, str):
        names = names.replace(",", " ").split()
    names = [str(n) for n in names]
    for n in names:
        if not n.isidentifier():
            raise AuthoringError(f"{n!r} is not a valid name: use letters, digits and underscores")
    return names


def _per_entry(values, n, what, default=""):
    if values is None:
        return (default,) * n
    if isinstance(values, str):
        return (values,) * n
    values = tuple(values)
    if len(values) != n:
        raise AuthoringError(f"{what}: {len(values)} given for {n} entries")
    return values


def _column(v, what) -> sp.Matrix:
    try:
        return as_column(sp.Matrix(v) if not isinstance(v, sp.MatrixBase) else v)
    except (ValueError, TypeError) as exc:
        raise AuthoringError(f"{what} must be a column of expressions: {exc}") from None


def _cancel(m: sp.Matrix) -> sp.Matrix:
    # Entries are small rational functions of trig atoms: cancel is exact and cheap, unlike simplify.
    return m.applyfunc(lambda e: sp.factor_terms(sp.cancel(e)))


@dataclass
class _Ordering:
    name: str
    symbols: tuple
    units: tuple
    description: str
    shown: bool = False  # listed in the generated docstrings even where no function takes it

    def argument(self) -> Argument:
        return Argument(self.name, self.symbols, self.description, self.units)


@dataclass
class _Closure:
    phi: sp.Matrix
    dependent: tuple
    model: object  # dynagen.symbolic.constrained.ClosedChainModel
    assembled: dict


@dataclass
class _Change:
    new_inputs: tuple
    actuated: tuple
    f: sp.Matrix
    g: sp.Matrix
    torque: sp.Matrix
    suffix: str


@dataclass
class _Report:
    sections: list = field(default_factory=list)
    equations: list = field(default_factory=list)


class System:
    """A system declared for derivation and code generation (see the module docstring).

    Parameters
    ----------
    name : str
        Identifier: the prefix of the generated files and of the CasADi functions (``<name>_<quantity>``).
    title : str, optional
        Human title, used in docstrings and the report.
    description : str, optional
        A paragraph for the report: what the system is and where its model comes from.
    """

    def __init__(self, name: str, title: str = "", description: str = ""):
        if not str(name).isidentifier():
            raise AuthoringError(f"system name {name!r} must be a Python identifier (it names files and functions)")
        self.name = str(name)
        self.title = title or name
        self.description = description
        self._q = _Ordering("q", (), (), "")
        self._dq = _Ordering("dq", (), (), "")
        self._ddq = _Ordering("ddq", (), (), "")
        self._params: list = []
        self._u: _Ordering | None = None
        self._T = None
        self._V = None
        self._Q = None
        self._Q0 = None
        self._outputs: _Ordering | None = None
        self._h = None
        self._closure: _Closure | None = None
        self._change: _Change | None = None
        self._functions: list = []
        self._documents: list = []
        self._constants: dict = {}
        self._report = _Report()
        self._extra_orderings: dict = {}
        self._cache: dict = {}
        self._custom_report = None
        self._x_description = None

    # =============================================================== data files
    def input_file(self, path) -> None:
        """Record a data file the derivation reads (a URDF): its bytes go into the input hash."""
        self._input_files = getattr(self, "_input_files", ()) + (Path(path).resolve(),)

    # =============================================================== declarations
    def coordinates(self, names, units, descriptions=None) -> tuple:
        """Declare the generalized coordinates q; their speeds ``d<q>`` and accelerations ``dd<q>`` follow.

        Parameters
        ----------
        names : str or sequence of str
            ``"r theta"`` or ``["r", "theta"]``, in the system's one ordering.
        units : str or sequence of str
            SI unit of each coordinate (``"m"``, ``"rad"``); the speeds get ``<unit>/s``.
        descriptions : sequence of str, optional

        Returns
        -------
        tuple of sympy.Symbol
            The coordinates (real symbols).
        """
        if self._q.symbols:
            raise AuthoringError(f"{self.name}: coordinates are already declared ({self._q.symbols}); declare all "
                                 "of them in one call, in their one ordering")
        names = _names(names)
        if not names:
            raise AuthoringError("declare at least one coordinate")
        units = _per_entry(units, len(names), "units")
        desc = _per_entry(descriptions, len(names), "descriptions")
        self._declare_names(names + [f"d{n}" for n in names] + [f"dd{n}" for n in names])
        q = tuple(sp.Symbol(n, real=True) for n in names)
        dq = tuple(sp.Symbol(f"d{n}", real=True) for n in names)
        ddq = tuple(sp.Symbol(f"dd{n}", real=True) for n in names)
        text = ", ".join(f"{n} [{u}]" + (f" ({d})" if d else "") for n, u, d in zip(names, units, desc))
        self._q = _Ordering("q", q, units, f"generalized coordinates {text}")
        self._dq = _Ordering("dq", dq, tuple(f"{u}/s" for u in units), "generalized speeds, d/dt of q")
        self._ddq = _Ordering("ddq", ddq, tuple(f"{u}/s^2" for u in units), "generalized accelerations")
        return q

    @property
    def q(self) -> tuple:
        """The coordinates."""
        return self._q.symbols

    @property
    def speeds(self) -> tuple:
        """The speeds ``d<q>``."""
        return self._dq.symbols

    @property
    def accelerations(self) -> tuple:
        """The accelerations ``dd<q>``."""
        return self._ddq.symbols

    def parameter(self, name: str, default=None, unit: str = "", description: str = "", *, positive: bool = True,
                  bounds=None, symbol: sp.Symbol | None = None) -> sp.Symbol:
        """Declare one entry of the parameter vector (in declaration order).

        Parameters
        ----------
        name : str
        default : float
            The value simulations use unless told otherwise (required).
        unit : str
            SI unit (required; ``"1"`` for a dimensionless number).
        description : str
        positive : bool
            Refuse values <= 0 at run time (masses, lengths, inertias). Say ``positive=False`` for a
            parameter that may be zero or negative (gravity along an axis, an offset).
        bounds : (float or None, float or None), optional
            Closed interval enforced at run time as well.
        symbol : sympy.Symbol, optional
            The symbol a derivation already uses for it (its name must be ``name``); default a new one.

        Returns
        -------
        sympy.Symbol
            A positive symbol when ``positive``, else a real one.
        """
        (name,) = _names([name])
        if default is None:
            raise AuthoringError(f"parameter {name!r} has no default: give default=..., the value a simulation "
                                 "uses unless told otherwise")
        try:
            value = float(default)
        except (TypeError, ValueError):
            raise AuthoringError(f"parameter {name!r}: default must be a number, got {default!r}") from None
        if not math.isfinite(value):
            raise AuthoringError(f"parameter {name!r}: default must be finite, got {default!r}")
        if not unit:
            raise AuthoringError(f"parameter {name!r} has no unit: give its SI unit (\"kg\", \"m\", \"1\" if "
                                 "dimensionless)")
        if positive and not value > 0:
            raise AuthoringError(f"parameter {name!r} is declared positive but its default is {value!r}; pass "
                                 "positive=False if it may be zero or negative")
        if bounds is not None:
            lo, hi = bounds
            if (lo is not None and value < lo) or (hi is not None and value > hi):
                raise AuthoringError(f"parameter {name!r}: default {value!r} outside its bounds [{lo}, {hi}]")
            bounds = (None if lo is None else float(lo), None if hi is None else float(hi))
        self._declare_names([name])
        if symbol is None:
            sym = sp.Symbol(name, positive=True) if positive else sp.Symbol(name, real=True)
        elif not isinstance(symbol, sp.Symbol) or symbol.name != name:
            raise AuthoringError(f"parameter {name!r}: symbol must be a sympy Symbol named {name!r}, got {symbol!r}")
        else:
            sym = symbol
        self._params.append(Parameter(name, sym, value, unit, description or name, positive, bounds))
        return sym

    @property
    def parameters(self) -> tuple:
        """The parameter symbols, in order."""
        return tuple(p.symbol for p in self._params)

    def inputs(self, names, units, descriptions=None, *, ordering: str = "tau") -> tuple:
        """Declare the inputs (forces, torques, voltages ...), named ``ordering`` in generated signatures.

        Returns
        -------
        tuple of sympy.Symbol
        """
        if self._u is not None:
            raise AuthoringError(f"{self.name}: inputs are already declared ({self._u.symbols})")
        names = _names(names)
        units = _per_entry(units, len(names), "input units")
        desc = _per_entry(descriptions, len(names), "input descriptions")
        (ordering,) = _names([ordering])
        self._declare_names(names)
        u = tuple(sp.Symbol(n, real=True) for n in names)
        text = ", ".join(f"{n} [{un}]" + (f" ({d})" if d else "") for n, un, d in zip(names, units, desc))
        self._u = _Ordering(ordering, u, units, f"inputs {text}")
        return u

    def kinetic_energy(self, T) -> None:
        """Declare T(q, q'): quadratic in the speeds (checked when M is derived)."""
        self._T = self._expr(T, "the kinetic energy", allow=self._state_symbols())

    def potential_energy(self, V) -> None:
        """Declare V(q)."""
        self._V = self._expr(V, "the potential energy", allow=set(self.q))

    def lagrangian(self, L) -> None:
        """Declare L = T - V at once: T is the part of L quadratic in the speeds, V = -L at zero speeds.

        Raises
        ------
        AuthoringError
            If L has terms linear in the speeds or of another degree (not of the form T - V).
        """
        L = sp.expand(self._expr(L, "the Lagrangian", allow=self._state_symbols()))
        zero = {s: 0 for s in self.speeds}
        V = -L.xreplace(zero)
        T = sp.expand(L + V)
        scale = sp.Symbol("_scale")
        homog = sp.expand(T.xreplace({s: scale * s for s in self.speeds}) - scale**2 * T)
        if homog != 0:
            raise AuthoringError("the Lagrangian is not T - V with T quadratic in the speeds (terms linear in the "
                                 "speeds, gyroscopic or otherwise, are not supported): declare T and V separately")
        self._T, self._V = T, V

    def generalized_forces(self, Q) -> sp.Matrix:
        """Declare the generalized forces Q(q, q', u) = B(q) u + Q0(q, q'), one per coordinate.

        They must be affine in the inputs: B = dQ/du is the input matrix, and Q0 holds the forces that are
        not inputs (viscous friction ``-b q'``, a spring that V does not hold). The dynamics are then
        ``M q'' + C q' + G = B u + Q0``.

        Returns
        -------
        sympy.Matrix, shape (n, m)
            The input matrix B.
        """
        if self._u is None:
            raise AuthoringError("declare the inputs (System.inputs) before the generalized forces")
        Qc = _column(Q, "generalized forces")
        if Qc.rows != len(self.q):
            raise AuthoringError(f"generalized forces: {Qc.rows} entries for {len(self.q)} coordinates {self.q}")
        u = sp.Matrix(self._u.symbols)
        Qc = Qc.applyfunc(lambda e: self._expr(e, "a generalized force",
                                               allow=set(self.q) | set(self.speeds) | set(self._u.symbols)))
        B = Qc.jacobian(u)
        Q0 = (Qc - B * u).applyfunc(sp.expand)
        if B.free_symbols & (set(self._u.symbols) | set(self.speeds)) or Q0.free_symbols & set(self._u.symbols):
            raise AuthoringError(f"generalized forces {list(Qc)} are not affine in the inputs {self._u.symbols} "
                                 "(Q = B(q) u + Q0(q, q') is required for the affine form)")
        self._Q, self._Q0 = B, Q0
        return B

    def constraint(self, phi, dependent, assembled: Mapping, *, tol: float = 1e-9) -> None:
        """Declare holonomic loop-closure constraints Phi(q) = 0 of a closed chain.

        The coordinates split into the independent (actuated) ones and ``dependent``, one per constraint;
        the model is reduced to the independent ones by projection (virtual work,
        :func:`dynagen.symbolic.constrained.reduce_closed_chain`) and the generated state is
        ``x = (q, qdep, dq)``: the independent coordinates, the dependent ones, the independent speeds.

        Parameters
        ----------
        phi : sequence of sympy expressions, one per dependent coordinate
        dependent : sequence of coordinate symbols
        assembled : mapping of every coordinate to a value
            A configuration where the chain closes at the default parameters (it is checked: |Phi| < tol
            and dPhi/dqdep regular there) and from which simulations can start.

        Raises
        ------
        AuthoringError
            If the constraints do not close at ``assembled`` (the residual is named), if dPhi/dqdep is
            singular there, or on a mismatch of counts or symbols.
        """
        from ..symbolic.constrained import reduce_closed_chain

        if self._T is None:
            raise AuthoringError("declare the energies before the constraints")
        phi = _column(phi, "constraints").applyfunc(lambda e: self._expr(e, "a constraint", allow=set(self.q)))
        dependent = tuple(dependent)
        bad = [d for d in dependent if d not in self.q]
        if bad:
            raise AuthoringError(f"dependent coordinates {bad} are not among the coordinates {self.q}")
        if phi.rows != len(dependent):
            raise AuthoringError(f"{phi.rows} constraints for {len(dependent)} dependent coordinates: need one each")
        if len(dependent) >= len(self.q):
            raise AuthoringError("a closed chain needs at least one independent coordinate")
        missing = [s for s in self.q if s not in assembled]
        if missing:
            raise AuthoringError(f"assembled configuration lacks {missing}: give every coordinate's value")
        values = {s: sp.Float(float(assembled[s]), 30) for s in self.q}
        values.update({p.symbol: sp.Float(p.default, 30) for p in self._params})
        residual = [float(sp.N(e.xreplace(values), 20)) for e in phi]
        if max(abs(r) for r in residual) > tol:
            raise AuthoringError(f"the constraints do not close at the assembled configuration {dict(assembled)}: "
                                 f"Phi = {residual} (tolerance {tol:g}); give a configuration where the loop closes")
        indep = tuple(s for s in self.q if s not in dependent)
        dindep = tuple(self.speeds[self.q.index(s)] for s in indep)
        ddep = tuple(self.speeds[self.q.index(s)] for s in dependent)
        ddindep = tuple(self.accelerations[self.q.index(s)] for s in indep)
        # The stacked coordinates of the reduction are (independent, dependent): reorder T accordingly.
        model = reduce_closed_chain(self._T, self._V or 0, indep, dindep, dependent, ddep, phi, ddindep)
        import numpy as np

        Pd = np.array(model.Phi_d.xreplace(values).evalf(20), dtype=float)
        sv = np.linalg.svd(Pd, compute_uv=False)
        # Scale-free: dPhi/dqdep against the size the constraints' gradient has at and around the assembly
        # (the same linkage in micrometres or in metres is equally regular; a 1x1 Phi_dep needs the neighbourhood).
        full = phi.jacobian(sp.Matrix(self.q))
        rng = np.random.default_rng(0)
        scale = 0.0
        for k in range(5):
            shift = {} if k == 0 else {sym: sp.Float(float(v), 30) for sym, v in
                                       zip(self.q, rng.uniform(-1e-2, 1e-2, len(self.q)))}
            pt = {**values, **{sym: values[sym] + shift.get(sym, 0) for sym in self.q}}
            scale = max(scale, np.linalg.svd(np.array(full.xreplace(pt).evalf(20), dtype=float), compute_uv=False)[0])
        if not sv[-1] > 1e-9 * scale:
            raise AuthoringError(f"dPhi/dqdep is singular at the assembled configuration (singular values "
                                 f"{sv.tolist()}, gradient scale {scale:.3g}): the dependent coordinates are not "
                                 "determined there")
        self._closure = _Closure(phi, dependent, model, {s: float(assembled[s]) for s in self.q})

    def input_change(self, accelerations: Mapping, *, ordering: str = "u", units=None, suffix: str | None = None,
                     descriptions=None):
        """Replace the inputs by accelerations they produce: ``{coordinate: new input symbol name}``.

        The actuated coordinates' accelerations become the inputs (the ball and beam's theta'' = u, the
        plate's alpha'' = u_1). The rows of the other coordinates give their accelerations,
        ``q_b'' = -M_bb^-1 (M_ba u + C_b q' + G_b)``; the actuated rows give the exact input map
        ``tau(x, u)`` (emitted as ``input_map``) and its inverse ``u(x, tau)`` (``input_map_inverse``).

        Parameters
        ----------
        accelerations : mapping of coordinate symbol to str
            Which coordinates' accelerations become which new inputs (as many as there are inputs).
        ordering : str
            Name of the new input ordering in signatures (default ``"u"``).
        units : sequence of str, optional
            Units of the new inputs (default: the coordinates' units per s^2).
        suffix : str, optional
            Suffix of the changed-input functions (``forward_dynamics_<suffix>``); default ``ordering``.

        Returns
        -------
        (f, g) : sympy.Matrix
            The affine form x' = f(x) + g(x) u in the new inputs.
        """
        M, C, G = self._mcg()
        if self._closure is not None:
            raise AuthoringError("input_change is implemented for open chains only")
        B = self._require_forces()
        act = tuple(accelerations)
        bad = [a for a in act if a not in self.q]
        if bad:
            raise AuthoringError(f"input_change: {bad} are not coordinates of {self.name} ({self.q})")
        if len(act) != B.shape[1]:
            raise AuthoringError(f"input_change: {len(act)} accelerations for {B.shape[1]} inputs; one each")
        names = _names([accelerations[a] for a in act])
        self._declare_names(names)
        new = tuple(sp.Symbol(n, real=True) for n in names)
        ia = [self.q.index(a) for a in act]
        ib = [k for k in range(len(self.q)) if k not in ia]
        if any(B[k, j] != 0 for k in ib for j in range(B.shape[1])):
            raise AuthoringError(f"input_change: the inputs also act on {[self.q[k] for k in ib]}, whose "
                                 "accelerations would not be free; only coordinates without inputs may stay")
        Ba = B.extract(ia, list(range(B.shape[1])))
        if sp.simplify(Ba.det()) == 0:
            raise AuthoringError(f"input_change: the inputs do not determine the accelerations of {act} (B_a singular)")
        h = C * sp.Matrix(self.speeds) + G - self._Q0
        u = sp.Matrix(new)
        Mbb, Mba = M.extract(ib, ib), M.extract(ib, ia)
        Mab, Maa = M.extract(ia, ib), M.extract(ia, ia)
        ddb = _cancel(-Mbb.LUsolve(Mba * u + h.extract(ib, [0]))) if ib else sp.zeros(0, 1)
        torque = _cancel(Ba.LUsolve(Mab * ddb + Maa * u + h.extract(ia, [0])))
        n = len(self.q)
        acc = sp.zeros(n, 1)
        for k, i in enumerate(ib):
            acc[i] = ddb[k]
        for k, i in enumerate(ia):
            acc[i] = u[k]
        xdot = sp.Matrix.vstack(sp.Matrix(self.speeds), acc).applyfunc(sp.expand)
        g = xdot.jacobian(u)
        f = _cancel(xdot - g * u)
        g = _cancel(g)
        units = _per_entry(units, len(new), "units") if units is not None else tuple(
            f"{self._q.units[i]}/s^2" for i in ia)
        desc = _per_entry(descriptions, len(new), "descriptions")
        text = ", ".join(f"{n_} = {a}'' [{un}]" + (f" ({d})" if d else "") for n_, a, un, d in zip(names, act, units, desc))
        (ordering,) = _names([ordering])
        self._extra_orderings[ordering] = _Ordering(ordering, new, units, f"new inputs: {text}")
        self._change = _Change(new, act, f, g, torque, suffix or ordering)
        return f, g

    def output(self, exprs, *, name: str = "y", units=None, descriptions=None) -> sp.Matrix:
        """Declare the outputs y = h(x), functions of the state only; emitted as ``output(x, params)``.

        Raises
        ------
        AuthoringError
            If an output depends on anything but the state and the parameters (an input, an acceleration,
            an undeclared symbol).
        """
        h = _column(exprs, "outputs")
        allow = set(self.state) | set(self.parameters)
        for k, e in enumerate(h):
            extra = sp.sympify(e).free_symbols - allow
            if extra:
                raise AuthoringError(f"output {k} = {e} is not a function of the state {self.state}: it contains "
                                     f"{sorted(map(str, extra))}")
        (name,) = _names([name])
        units = _per_entry(units, h.rows, "output units")
        desc = _per_entry(descriptions, h.rows, "output descriptions")
        syms = tuple(sp.Symbol(f"{name}{k + 1}") for k in range(h.rows))
        self._outputs = _Ordering(name, syms, units, "outputs " + ", ".join(
            f"{name}{k + 1} = {e} [{u}]" + (f" ({d})" if d else "") for k, (e, u, d) in enumerate(zip(h, units, desc))))
        self._h = h
        if all(e in set(self.state) for e in h):
            # Outputs that are coordinates: a tracking law can start a run on its reference.
            self._constants["OUTPUT_STATES"] = tuple(str(e) for e in h)
        self._add(FunctionSpec("output", (self._x_arg(), self._p_arg()),
                               (Output(name, h, "declared outputs y = h(x)"),), "Declared outputs y = h(x)."))
        return h

    # =============================================================== derived quantities
    @property
    def state(self) -> tuple:
        """The state ordering: (q, dq) for an open chain, (q, qdep, dq) for a closed one."""
        if self._closure is None:
            return self.q + self.speeds
        m = self._closure.model
        return m.qa + m.qd + m.dqa

    def _mcg(self):
        """M, C (Christoffel) and G of the open chain, or of the reduced closed chain (in step symbols)."""
        if "mcg" not in self._cache:
            if self._T is None:
                raise AuthoringError(f"{self.name}: declare the kinetic energy (or a Lagrangian) first")
            if self._closure is not None:
                m = self._closure.model
                self._cache["mcg"] = (m.M, m.C, m.G)
            else:
                try:
                    M = mass_matrix_from_kinetic(self._T, self.speeds)
                except ValueError as exc:
                    raise AuthoringError(f"{self.name}: {exc}") from None
                C = christoffel_coriolis(M, self.q, self.speeds)
                G = gravity_from_potential(self._V or 0, self.q)
                self._cache["mcg"] = (M, C, G)
        return self._cache["mcg"]

    def _require_forces(self) -> sp.Matrix:
        if self._Q is None:
            raise AuthoringError(f"{self.name}: declare how the inputs enter (System.generalized_forces) first")
        return self._Q

    def _reduced_B(self) -> sp.Matrix:
        B = self._require_forces()
        if self._closure is None:
            return B
        return self._closure.model.S.T * B

    def _reduced_Q0(self) -> sp.Matrix:
        """The non-input generalized forces Q0, projected like the rest for a closed chain (S^T Q0)."""
        self._require_forces()
        if self._closure is None:
            return self._Q0
        return self._closure.model.S.T * self._Q0

    def affine_form(self, *, emit: bool = True):
        """The torque-input affine form x' = f(x) + g(x) tau of an open chain (``drift``, ``input_field``).

        Returns
        -------
        (f, g) : sympy.Matrix, shapes (2n, 1) and (2n, m)
        """
        if "affine" not in self._cache:
            if self._closure is not None:
                raise AuthoringError("the explicit affine form needs an open chain; a closed chain's forward "
                                     "dynamics is emitted with linear solves (System.dynamics)")
            M, C, G = self._mcg()
            B = self._require_forces()
            n = len(self.q)
            Minv = _cancel(M.inv(method="LU"))
            f = sp.Matrix.vstack(sp.Matrix(self.speeds),
                                 _cancel(-Minv * (C * sp.Matrix(self.speeds) + G - self._Q0)))
            g = sp.Matrix.vstack(sp.zeros(n, B.shape[1]), _cancel(Minv * B))
            self._cache["affine"] = (f, g)
        f, g = self._cache["affine"]
        if emit and "affine_emitted" not in self._cache:
            self._cache["affine_emitted"] = True
            x, p = self._x_arg(), self._p_arg()
            self._add(FunctionSpec("drift", (x, p), (Output("f", f, "drift vector field f(x)"),),
                                   "Drift f(x) of the torque-input affine form x' = f(x) + g(x) tau."))
            self._add(FunctionSpec("input_field", (x, p), (Output("g", g, "input vector fields g(x), one per column"),),
                                   "Input fields g(x) of the torque-input affine form."))
            if self._change is not None:
                self._emit_change()
            self._equation("f(x)", "drift", f)
            self._equation("g(x)", "input fields", g)
        return f, g

    def dynamics(self):
        """Derive M, C, G and emit the dynamics.

        Emitted: ``mass_matrix``, ``coriolis_matrix`` (Christoffel symbols, so M' - 2C is skew),
        ``gravity_vector``, ``input_matrix``, ``forward_dynamics(x, <inputs>)`` (returns x'),
        ``inverse_dynamics(q, dq, ddq)`` (the generalized forces B u needed), ``energy(x)``; for a closed
        chain also ``constraint``, ``dependent_rates`` and ``dependent_accelerations``; with an input change
        the changed-input functions (see :meth:`input_change`).

        Returns
        -------
        (M, C, G) : sympy.Matrix
        """
        M, C, G = self._mcg()
        B = self._reduced_B()
        p = self._p_arg()
        if self._closure is None:
            q, dq, ddq, x = self._q.argument(), self._dq.argument(), self._ddq.argument(), self._x_arg()
            steps_q = steps_qd = ()
            qargs, qdargs = (q,), (q, dq)
            xdot_steps = ()
        else:
            cl = self._closure.model
            q, qdep, dq = self._qa_arg(), self._qdep_arg(), self._dqa_arg()
            ddq = _Ordering("ddq", cl.ddqa, tuple(self._unit_of(s, "/s^2") for s in cl.qa),
                            "accelerations of the independent coordinates").argument()
            x = self._x_arg()
            steps_q = self._closure_steps(rates=False)
            steps_qd = self._closure_steps(rates=True)
            qargs, qdargs = (q, qdep), (q, qdep, dq)
            xdot_steps = steps_qd
        u = self._u.argument()
        dq_syms = cl.dqa if self._closure is not None else self.speeds
        ddq_syms = tuple(sp.Symbol(f"_{s.name}_acc") for s in (cl.ddqa if self._closure is not None
                                                                 else self.accelerations))
        Q0 = self._reduced_Q0()
        rhs = B * sp.Matrix(self._u.symbols) + Q0 - C * sp.Matrix(dq_syms) - G
        solve = Solve(ddq_syms, M, rhs, "accelerations: M q'' = B u + Q0 - C q' - G")
        if self._closure is None:
            xdot = sp.Matrix.vstack(sp.Matrix(self.speeds), sp.Matrix(ddq_syms))
        else:
            xdot = sp.Matrix.vstack(sp.Matrix(cl.dqa), sp.Matrix(cl.dqd), sp.Matrix(ddq_syms))
        acc_args = ddq
        self._add(FunctionSpec("mass_matrix", qargs + (p,), (Output("M", M, "inertia matrix M(q)"),),
                               "Inertia matrix M(q) of M q'' + C q' + G = B u.", steps_q))
        self._add(FunctionSpec("coriolis_matrix", qdargs + (p,),
                               (Output("C", C, "Coriolis matrix from the Christoffel symbols (M' - 2C skew)"),),
                               "Coriolis matrix C(q, q') from the Christoffel symbols of M.", steps_qd))
        self._add(FunctionSpec("gravity_vector", qargs + (p,), (Output("G", G, "gravity vector dV/dq"),),
                               "Gravity vector G(q).", steps_q))
        self._add(FunctionSpec("input_matrix", qargs + (p,), (Output("B", B, "input matrix B(q)"),),
                               "Input matrix B(q): the generalized forces are B u.", steps_q))
        self._add(FunctionSpec("forward_dynamics", (x, u, p),
                               (Output("xdot", xdot, "state derivative in the order of x"),),
                               "Forward dynamics x' = F(x, u): the accelerations from a linear solve.",
                               xdot_steps + (solve,)))
        lhs = M * sp.Matrix(acc_args.symbols) + C * sp.Matrix(dq_syms) + G - Q0
        self._add(FunctionSpec("inverse_dynamics", qdargs + (acc_args, p),
                               (Output("forces", lhs, "generalized input forces B u = M q'' + C q' + G - Q0"),),
                               "Inverse dynamics: the generalized input forces B u = M q'' + C q' + G - Q0 that "
                               "produce q''.", steps_qd))
        E = self._T + (self._V or 0)
        # The energy and the dependent rates need J and qdep' = J q' only, not J'.
        rate_steps = steps_qd[: len(self._closure.model.qa) + 1] if self._closure is not None else ()
        self._add(FunctionSpec("energy", (x, p), (Output("E", sp.Matrix([E]), "total energy T + V [J]"),),
                               "Total mechanical energy T + V (conserved when the inputs do no work).", rate_steps))
        if self._closure is not None:
            cl = self._closure.model
            self._add(FunctionSpec("constraint", (q, qdep, p),
                                   (Output("Phi", self._closure.phi, "loop-closure residuals Phi(q) (zero when the "
                                                                      "chain is assembled)"),),
                                   "Loop-closure constraints Phi(q, qdep) = 0."))
            self._add(FunctionSpec("dependent_rates", (q, qdep, dq, p),
                                   (Output("dqdep", sp.Matrix(cl.dqd), "dependent rates J q'"),),
                                   "Rates of the dependent coordinates, qdep' = J q' (J from Phi_dep J = -Phi_q).",
                                   rate_steps))
            acc = cl.J * sp.Matrix(ddq.symbols) + cl.Jdot * sp.Matrix(cl.dqa)
            self._add(FunctionSpec("dependent_accelerations", (q, qdep, dq, ddq, p),
                                   (Output("ddqdep", acc, "dependent accelerations J q'' + J' q'"),),
                                   "Accelerations of the dependent coordinates, qdep'' = J q'' + J' q'.", steps_qd))
            # A state where the chain is assembled, at rest: where simulations of the closed chain can start.
            self._constants["ASSEMBLED"] = tuple(self._closure.assembled[s] for s in cl.qa + cl.qd) + (0.0,) * len(cl.dqa)
        if self._change is not None and self._closure is None:
            self._emit_change()
        for name, what, m in (("M(q)", "inertia matrix", M), ("C(q, \\dot q)", "Christoffel Coriolis matrix", C),
                              ("G(q)", "gravity vector", G), ("B", "input matrix", B)):
            self._equation(name, what, m)
        self._report.sections.append({"title": "Model", "body": self._model_text()})
        return M, C, G

    def _emit_change(self):
        if "change_emitted" in self._cache:
            return
        self._cache["change_emitted"] = True
        ch = self._change
        x, p, u = self._x_arg(), self._p_arg(), self._extra_orderings[self._change_ordering()].argument()
        tau = self._u.argument()
        s = ch.suffix
        self._add(FunctionSpec(f"forward_dynamics_{s}", (x, u, p),
                               (Output("xdot", ch.f + ch.g * sp.Matrix(ch.new_inputs), "state derivative"),),
                               f"Forward dynamics with the accelerations of {list(map(str, ch.actuated))} as inputs."))
        self._add(FunctionSpec(f"drift_{s}", (x, p), (Output("f", ch.f, "drift f(x) in the new inputs"),),
                               "Drift of the affine form in the new inputs."))
        self._add(FunctionSpec(f"input_field_{s}", (x, p), (Output("g", ch.g, "input fields g(x) in the new inputs"),),
                               "Input fields of the affine form in the new inputs."))
        self._add(FunctionSpec("input_map", (x, u, p), (Output(self._u.name, ch.torque, "inputs that produce the new "
                                                                                          "inputs' accelerations"),),
                               "Exact input map tau(x, u): the original inputs producing the accelerations u."))
        inv = self._input_map_inverse()
        self._add(FunctionSpec("input_map_inverse", (x, tau, p), (Output(u.name, inv, "accelerations the inputs "
                                                                                         "produce"),),
                               "Inverse of input_map: the accelerations u(x, tau)."))
        self._equation(f"f_{{{s}}}(x)", "drift in the new inputs", ch.f)
        self._equation(f"g_{{{s}}}(x)", "input fields in the new inputs", ch.g)
        self._equation(f"{self._u.name}(x, {u.name})", "exact input map", ch.torque)

    def _change_ordering(self) -> str:
        (name,) = [k for k, o in self._extra_orderings.items() if o.symbols == self._change.new_inputs]
        return name

    def _input_map_inverse(self) -> sp.Matrix:
        ch = self._change
        J = ch.torque.jacobian(sp.Matrix(ch.new_inputs))
        rest = _cancel(ch.torque - J * sp.Matrix(ch.new_inputs))
        return _cancel(J.LUsolve(sp.Matrix(self._u.symbols) - rest))

    def changed_affine_form(self):
        """(f, g) in the new inputs of :meth:`input_change`."""
        if self._change is None:
            raise AuthoringError(f"{self.name}: no input change declared")
        return self._change.f, self._change.g

    # =============================================================== regressor
    def regressor(self, pi: Sequence, *, base: bool = True):
        """Prove M q'' + C q' + G - Q0 = Y(q, q', q'') pi linear in ``pi`` and emit Y (``regressor``).

        Parameters
        ----------
        pi : sequence of parameter symbols
            The parameters in which the dynamics is linear (masses, inertias, first moments); other
            parameters (lengths, g) may appear in Y.
        base : bool
            Also find the base parameters, the identifiable combinations
            (:func:`dynagen.symbolic.regressor.base_parameters`), emit ``base_regressor`` and
            ``base_parameters(params)``, and report which columns were merged.

        Returns
        -------
        Y : sympy.Matrix, or (Y, BaseParameters) with ``base``
        """
        from ..symbolic.regressor import extract_regressor

        pi = tuple(pi)
        unknown = [s for s in pi if s not in self.parameters]
        if unknown:
            raise AuthoringError(f"regressor: {unknown} are not parameters of {self.name} ({self.parameters})")
        if self._closure is not None:
            raise AuthoringError("regressor: supported for open chains (closed chains: reduce first)")
        M, C, G = self._mcg()
        self._require_forces()
        tau = M * sp.Matrix(self.accelerations) + C * sp.Matrix(self.speeds) + G - self._Q0
        try:
            # Cancelled like M and C: the report prints it, and common factors read as in a textbook.
            Y = _cancel(extract_regressor(tau, pi))
        except ValueError as exc:
            raise AuthoringError(f"regressor: {exc}") from None
        q, dq, ddq, p = self._q.argument(), self._dq.argument(), self._ddq.argument(), self._p_arg()
        self._add(FunctionSpec("regressor", (q, dq, ddq, p), (Output("Y", Y, f"regressor, columns in the order "
                                                                             f"{', '.join(map(str, pi))}"),),
                               "Regressor Y(q, q', q'') with M q'' + C q' + G - Q0 = Y pi (= B u)."))
        self._add(FunctionSpec("dynamic_parameters", (p,), (Output("pi", sp.Matrix(pi), "the regressor's "
                                                                                         "parameters pi"),),
                               "The parameters pi of the regressor, read from the parameter vector."))
        self._equation("Y", f"regressor in pi = ({', '.join(map(str, pi))})", Y)
        Yr = self._reference_regressor(M, C, G, pi)
        if not base:
            return Y
        from ..symbolic.regressor import base_parameters

        motion = self.q + self.speeds + self.accelerations
        bp = base_parameters(Y, pi, motion)
        Yb = bp.Y_base
        pib = sp.Matrix(bp.base)
        self._add(FunctionSpec("base_regressor", (q, dq, ddq, p), (Output("Y_b", Yb, "regressor of the base "
                                                                                      "parameters"),),
                               "Regressor of the base parameters: Y pi = Y_b pi_b, Y_b of full column rank."))
        self._add(FunctionSpec("base_parameters", (p,), (Output("pi_b", pib, "base parameters pi_b"),),
                               "Base parameters pi_b: the identifiable combinations of pi."))
        # Y_r pi = Y_r,b pi_b as Y pi = Y_b pi_b: the same columns, kept by name.
        keep = [int(k) for k in bp.independent]
        if keep:
            self._add(FunctionSpec("reference_base_regressor", self._reference_args(),
                                   (Output("Y_b", Yr[:, keep], "reference regressor of the base parameters"),),
                                   "Reference regressor of the base parameters: Y_r pi = Y_rb pi_b."))
        self._report.sections.append({"title": "Regressor and base parameters",
                                      "body": "```\n" + bp.summary() + "\n```"})
        self._equation("\\pi_b", "base parameters", pib)
        return Y, bp

    def _reference_args(self) -> tuple:
        return (self._q.argument(), self._dq.argument(), self.argument("dqr"), self.argument("ddqr"), self._p_arg())

    def _reference_regressor(self, M, C, G, pi) -> sp.Matrix:
        """Emit ``reference_regressor(q, dq, dqr, ddqr)``: Y_r pi = M q_r'' + C(q, q') q_r' + G - Q0.

        What the Slotine-Li adaptive law needs: the dynamics at a reference speed and acceleration, with the
        Christoffel C (so M' - 2C is skew-symmetric); at q_r = q it is the regressor.
        """
        from ..symbolic.regressor import extract_regressor

        units = self._q.units
        dqr = self.ordering("dqr", [f"r_d{q.name}" for q in self.q], [f"{u}/s" for u in units],
                            "reference speeds q_r' (Slotine-Li: q_d' + Lambda (q_d - q))")
        ddqr = self.ordering("ddqr", [f"r_dd{q.name}" for q in self.q], [f"{u}/s^2" for u in units],
                             "reference accelerations q_r''")
        tau_r = M * sp.Matrix(ddqr) + C * sp.Matrix(dqr) + G - self._Q0
        try:
            Yr = _cancel(extract_regressor(tau_r, pi))
        except ValueError as exc:
            raise AuthoringError(f"regressor: {exc}") from None
        self._add(FunctionSpec("reference_regressor", self._reference_args(),
                               (Output("Y", Yr, f"reference regressor, columns in the order "
                                                f"{', '.join(map(str, pi))}"),),
                               "Reference regressor Y_r(q, q', q_r', q_r'') of M q_r'' + C(q, q') q_r' + G - Q0 "
                               "(Christoffel C, M' - 2C skew-symmetric): what the Slotine-Li law needs."))
        return Yr

    # =============================================================== Lie calculus and structure
    def _affine(self, form: str):
        if form == "torque":
            return self.affine_form(emit=False)
        if form == "changed":
            return self.changed_affine_form()
        if form == "auto":
            return self.changed_affine_form() if self._change is not None else self.affine_form(emit=False)
        raise AuthoringError(f"form must be 'torque', 'changed' or 'auto', got {form!r}")

    def _require_output(self) -> sp.Matrix:
        if self._h is None:
            raise AuthoringError(f"{self.name}: declare the outputs (System.output) first")
        return self._h

    def lie_derivatives(self, order: int, *, form: str = "auto") -> sp.Matrix:
        """L_f^k h for k = 0..order of every output, emitted as ``lie_derivatives(x)`` (p, order+1)."""
        f, _ = self._affine(form)
        h = self._require_output()
        cols = [lie_derivative(h, f, self.state, k).applyfunc(sp.expand) for k in range(order + 1)]
        L = sp.Matrix.hstack(*cols)
        self._add(FunctionSpec("lie_derivatives", (self._x_arg(), self._p_arg()),
                               (Output("L", L, "L[i, k] = L_f^k h_i"),), "Lie derivatives of the outputs along f."))
        return L

    def lie_brackets(self, depth: int, *, form: str = "auto") -> sp.Matrix:
        """Q(x) = (g, ad_f g, ..., ad_f^depth g), emitted as ``lie_brackets(x)`` (n, m (depth + 1))."""
        f, g = self._affine(form)
        cols = []
        for j in range(g.shape[1]):
            c = g[:, j]
            for k in range(depth + 1):
                cols.append((k, j, c))
                c = lie_bracket(f, c, self.state).applyfunc(sp.expand)
        cols.sort(key=lambda kc: (kc[0], kc[1]))
        Q = sp.Matrix.hstack(*[c for _, _, c in cols])
        self._add(FunctionSpec("lie_brackets", (self._x_arg(), self._p_arg()),
                               (Output("Q", Q, "columns ad_f^k g_j, ordered by k then j"),),
                               "Accessibility matrix Q(x) = (g, ad_f g, ..., ad_f^depth g)."))
        return Q

    def structure(self, *, depth: int | None = None, form: str = "auto", words: str = "mixed"):
        """Observability (dO) and accessibility (Q, brackets) with rank conditions from symbolic minors.

        Runs :func:`dynagen.symbolic.case_analysis.analyze_structure` on the affine form and the outputs,
        emits ``observability_codistribution(x)`` and ``accessibility_matrix(x)``, and writes the
        verdicts, generic ranks and case trees into the report.

        Returns
        -------
        dynagen.symbolic.case_analysis.StructureAnalysis
        """
        from ..symbolic.case_analysis import analyze_structure

        f, g = self._affine(form)
        h = self._require_output()
        res = analyze_structure(f, g, h, self.state, params=self.parameters, depth=depth, words=words)
        x, p = self._x_arg(), self._p_arg()
        self._add(FunctionSpec("observability_codistribution", (x, p),
                               (Output("dO", res.dO.matrix, "rows: gradients of " + ", ".join(res.dO.labels)),),
                               "Observability codistribution dO(x): gradients of the observation space."))
        self._add(FunctionSpec("accessibility_matrix", (x, p), (Output("Q", res.Q.matrix, "accessibility matrix"),),
                               "Accessibility matrix Q(x) (g_j and their brackets with f)."))
        self._report.sections.append({"title": "Observability and accessibility",
                                      "body": self._structure_text(res)})
        return res

    def relative_degree(self, point: Mapping | None = None, *, form: str = "auto"):
        """Relative degree of the outputs, and whether it is defined at ``point`` (reported).

        Returns
        -------
        dynagen.symbolic.afl.RelativeDegree
        """
        from ..symbolic.afl import relative_degree

        f, g = self._affine(form)
        h = self._require_output()
        pt = None if point is None else self._point(point)
        rd = relative_degree(f, g, h, self.state, point=pt)
        self._report.sections.append({"title": "Relative degree", "body": (
            f"Generic relative degree {rd.degrees}; decoupling matrix ${latex(rd.decoupling_matrix)}$. "
            + (f"At {self._point_text(pt)}: {rd.reason}." if pt is not None else rd.reason + "."))})
        return rd

    def approximate_linearization(self, *, name: str = "afl", point: Mapping | None = None, neglect=None,
                                  form: str = "auto"):
        """Approximate input-output linearization (Hauser, Sastry and Kokotovic), emitted with prefix ``name``.

        Emitted: ``<name>_coordinates(x)`` (xi), ``<name>_gamma(x)`` (Gamma), ``<name>_decoupling(x)`` (E)
        and ``<name>_neglected(x, u)`` (psi, what the approximation drops, in the order of xi), so that
        ``u = E^-1 (-Gamma + nu)`` makes the approximate system a chain of integrators.

        Parameters
        ----------
        name : str
            Prefix of the emitted functions (two approximations need two names).
        point : mapping, optional
            Operating point (default: the origin of the state).
        neglect : sequence of expressions, optional
            Drift terms dropped before differentiating (the first approximation), e.g. a centrifugal term.

        Returns
        -------
        dynagen.symbolic.afl.ApproximateLinearization
        """
        from ..symbolic.afl import approximate_io_linearization, neglected_drift_terms, neglected_input_terms

        (name,) = _names([name])
        f, g = self._affine(form)
        h = self._require_output()
        pt = self._point(point or {})
        res = approximate_io_linearization(f, g, h, self.state, neglect=neglect, operating_point=pt)
        inputs = self._change.new_inputs if (form != "torque" and self._change is not None) else self._u.symbols
        uo = self._extra_orderings[self._change_ordering()] if inputs is not self._u.symbols else self._u
        psi = (neglected_input_terms(res, inputs) + neglected_drift_terms(res)).applyfunc(sp.expand)
        x, p = self._x_arg(), self._p_arg()
        xi_syms = tuple(sp.Symbol(f"xi{k + 1}") for k in range(res.xi.rows))
        self._extra_orderings[f"{name}_xi"] = _Ordering(f"{name}_xi", xi_syms, (), f"chain coordinates of {name}",
                                                        shown=True)
        self._add(FunctionSpec(f"{name}_coordinates", (x, p), (Output("xi", res.xi, "chain coordinates xi(x)"),),
                               f"Chain coordinates xi(x) of the approximate linearization {name}."))
        self._add(FunctionSpec(f"{name}_gamma", (x, p), (Output("Gamma", res.gamma, "drift of the last chain "
                                                                                    "coordinates"),),
                               f"Gamma(x): xi_r' = Gamma + E u along the approximate system ({name})."))
        self._add(FunctionSpec(f"{name}_decoupling", (x, p), (Output("E", res.E, "decoupling matrix E(x)"),),
                               f"Decoupling matrix E(x) of {name}."))
        self._add(FunctionSpec(f"{name}_neglected", (x, uo.argument(), p),
                               (Output("psi", psi, "neglected terms, in the order of xi"),),
                               f"Terms {name} drops: xi' = A xi + B (Gamma + E u) + psi(x, u) on the true system."))
        self._constants[f"{name.upper()}_DEGREES"] = tuple(int(r) for r in res.degrees)
        lines = [f"Operating point {self._point_text(pt)}; approximate relative degrees {res.degrees}."]
        lines += [f"- neglected: {t.describe()}" for t in res.neglected] or ["- nothing neglected"]
        lines += [f"- note: {n}" for n in res.notes]
        self._report.sections.append({"title": f"Approximate linearization `{name}`", "body": "\n".join(lines)})
        self._equation(f"\\xi_{{{name}}}", f"chain coordinates ({name})", res.xi)
        self._equation(f"\\Gamma_{{{name}}}", f"drift of the last derivatives ({name})", res.gamma)
        self._equation(f"E_{{{name}}}", f"decoupling matrix ({name})", res.E)
        return res

    # =============================================================== low level (what the course's derivations use)
    def describe(self, ordering: str, description: str) -> None:
        """Replace the description of an ordering (``"q"``, ``"x"``, the input ordering, ...) in every docstring."""
        for o in self._orderings(all_orderings=True):
            if o.name == ordering:
                o.description = description
                if ordering == "x":
                    self._x_description = description
                return
        raise AuthoringError(f"{self.name} has no ordering {ordering!r}; it has "
                             f"{[o.name for o in self._orderings(all_orderings=True)]}")

    def ordering(self, name: str, symbols, units, description: str) -> tuple:
        """Declare an ordering of symbols that is neither a coordinate, a speed nor an input (the Delta's
        platform point X, the dynamic parameters pi, reference rates): a name the generated functions'
        arguments can take.

        Parameters
        ----------
        symbols : str or sequence of str or of sympy.Symbol
            Names (real symbols are created) or symbols the derivation already has.
        units : str or sequence of str or None
            SI unit of each entry (``None``: not declared).
        description : str

        Returns
        -------
        tuple of sympy.Symbol
        """
        (name,) = _names([name])
        if isinstance(symbols, str) or all(isinstance(v, str) for v in symbols):
            syms = tuple(sp.Symbol(n, real=True) for n in _names(symbols))
        else:
            syms = tuple(symbols)
            if not all(isinstance(v, sp.Symbol) for v in syms):
                raise AuthoringError(f"ordering {name}: give names or sympy Symbols, got {symbols!r}")
        if name in {o.name for o in self._orderings(all_orderings=True)} | {"params"}:
            raise AuthoringError(f"{self.name}: the ordering {name!r} is declared twice")
        # An ordering may gather symbols already declared (a state x = (q, dq)); new names must be new.
        known = set(self._all_symbols())
        self._declare_names([s.name for s in syms if s not in known])
        units = () if units is None else _per_entry(units, len(syms), f"units of {name}")
        self._extra_orderings[name] = _Ordering(name, syms, units, description, shown=True)
        return syms

    def argument(self, name: str) -> Argument:
        """The generated-function argument of an ordering (``"params"`` included), for :meth:`add_function`."""
        table = self._argument_table()
        if name not in table:
            raise AuthoringError(f"{self.name} has no ordering {name!r}; it has {sorted(table)}")
        return table[name]

    def add_function(self, fn: FunctionSpec) -> None:
        """Emit a function written at the code generator's level (:class:`dynagen.codegen.spec.FunctionSpec`):
        its arguments, named steps and outputs as given (see :mod:`dynagen.codegen.spec`)."""
        if not isinstance(fn, FunctionSpec):
            raise AuthoringError(f"add_function takes a dynagen.codegen.spec.FunctionSpec, got {type(fn).__name__}")
        self._add(fn, fixed_shapes=False)

    def add_document(self, document: Document) -> None:
        """Write another document (a report rendered from a template of :mod:`dynagen.codegen`)."""
        if not isinstance(document, Document):
            raise AuthoringError(f"add_document takes a dynagen.codegen.spec.Document, got {type(document).__name__}")
        self._documents.append(document)

    def report(self, document: Document | None) -> None:
        """Replace the generic derivation report ``<name>.md`` by ``document`` (``None``: write none)."""
        if document is not None and not isinstance(document, Document):
            raise AuthoringError(f"report takes a dynagen.codegen.spec.Document or None, got {type(document).__name__}")
        self._custom_report = (document,)

    @property
    def parameter_specs(self) -> tuple:
        """The parameter vector as :class:`dynagen.codegen.spec.Parameter` entries, in order."""
        return tuple(self._params)

    def mass_coriolis_gravity(self):
        """``(M, C, G)`` of ``M q'' + C q' + G = B u`` (C from the Christoffel symbols), nothing emitted."""
        return self._mcg()

    def input_map_expressions(self):
        """``(tau(x, u), u(x, tau))`` of :meth:`input_change`: the exact input map and its inverse."""
        if self._change is None:
            raise AuthoringError(f"{self.name}: no input change declared")
        return self._change.torque, self._input_map_inverse()

    def function(self, name: str, args: Sequence, outputs: Mapping, doc: str, steps: Sequence = ()) -> None:
        """Emit a function of your own.

        Parameters
        ----------
        name : str
        args : sequence of str
            Orderings it takes, by name (``"x"``, ``"q"``, ``"dq"``, the input ordering, ``"params"``).
        outputs : mapping of str to sympy.Matrix (or scalar)
            Name to expression; a column (n, 1) is returned as a vector, a 1x1 as a scalar.
        doc : str
            Its one-line docstring.
        steps : sequence of Assign or Solve, optional
            Named intermediate quantities (see :mod:`dynagen.codegen.spec`).
        """
        table = self._argument_table()
        missing = [a for a in args if a not in table]
        if missing:
            raise AuthoringError(f"function {name}: unknown arguments {missing}; known orderings {sorted(table)}")
        outs = tuple(Output(k, v if isinstance(v, sp.MatrixBase) else sp.Matrix([v]), k) for k, v in outputs.items())
        self._add(FunctionSpec(name, tuple(table[a] for a in args), outs, doc, tuple(steps)), fixed_shapes=False)

    def constant(self, name: str, value) -> None:
        """A plain Python constant written into the generated modules (numbers, strings, tuples of them)."""
        if not name.isupper() or not name.replace("_", "").isalnum():
            raise AuthoringError(f"constant name {name!r} must be UPPER_CASE")
        self._constants[name] = value

    def section(self, title: str, body: str) -> None:
        """A free section (markdown) of the derivation report."""
        self._report.sections.append({"title": title, "body": body})

    def spec(self) -> SystemSpec:
        """The :class:`~dynagen.codegen.spec.SystemSpec` the code generator renders."""
        if self._functions and not self._params:
            raise AuthoringError(f"{self.name}: declare at least one parameter (the generated functions take a "
                                 "parameter vector)")
        if not self._functions and not self._documents:
            raise AuthoringError(f"{self.name}: nothing to generate; ask for dynamics(), regressor(), ... first")
        orderings = {o.name: o.argument() for o in self._orderings()}
        if self._custom_report is not None:
            reports = tuple(d for d in self._custom_report if d is not None)
        else:
            reports = (derivation_report(f"{self.name}.md", title=f"{self.title}: derivation", source=None,
                                         parameter_table=None, parameters=self._params, comparisons=(),
                                         sections=self._report_sections(), equations=self._report.equations),)
        return SystemSpec(self.name, self.title, "", tuple(self._params), orderings, tuple(self._functions),
                          reports + tuple(self._documents), dict(self._constants),
                          tuple(getattr(self, "_input_files", ())))

    def emit(self, outdir, *, script=None):
        """Write this system's modules and report into ``outdir`` (the Python twin of ``dynagen derive``).

        Parameters
        ----------
        outdir : str or Path
        script : str or Path, optional
            The file that declares the system (default: the caller's file); it and the modules of its
            folder it imported are the inputs the hash covers.

        Returns
        -------
        dynagen.codegen.emit.ScriptResult
        """
        from ..codegen.emit import emit_specs

        if script is None:
            caller = inspect.stack()[1].filename
            if not Path(caller).is_file():
                raise AuthoringError("emit() from an interactive session: pass script= the file that declares "
                                     "the system, so that its generated code can be checked for staleness")
            script = caller
        return emit_specs([self.spec()], Path(script), Path(outdir))

    # =============================================================== helpers
    def _declare_names(self, names) -> None:
        taken = {s.name for s in self._all_symbols()}
        clash = sorted(set(names) & taken)
        if clash or len(set(names)) != len(names):
            raise AuthoringError(f"{self.name}: the names {clash or names} are declared twice; every coordinate, "
                                 "speed, parameter and input needs its own name")

    def _all_symbols(self) -> list:
        out = list(self.q) + list(self.speeds) + list(self.accelerations) + list(self.parameters)
        if self._u is not None:
            out += list(self._u.symbols)
        for o in self._extra_orderings.values():
            out += list(o.symbols)
        return out

    def _state_symbols(self) -> set:
        return set(self.q) | set(self.speeds)

    def _expr(self, e, what, allow):
        try:
            e = sp.sympify(e)
        except (sp.SympifyError, TypeError) as exc:
            raise AuthoringError(f"{what} is not a sympy expression: {exc}") from None
        floats = sorted(e.atoms(sp.Float), key=float)
        if floats:
            # Generated code carries exact numbers or parameters, never 15-digit literals.
            raise AuthoringError(f"{self.name}: {what} {e} contains the float(s) {[float(v) for v in floats]}: write "
                                 "exact numbers (sp.Rational(1, 2), sp.pi) or declare a parameter")
        allowed = set(allow) | set(self.parameters)
        extra = e.free_symbols - allowed
        if extra:
            declared = {s.name: s for s in self._all_symbols()}
            undeclared = sorted(s.name for s in extra if s.name not in declared or declared[s.name] != s)
            misplaced = sorted(s.name for s in extra if s.name in declared and declared[s.name] == s)
            parts = []
            if undeclared:
                parts.append(f"undeclared symbols {undeclared} (declare them with coordinates(), parameter() or "
                             "inputs(), and use the symbols those return)")
            if misplaced:
                parts.append(f"symbols {misplaced} that {what} may not depend on")
            raise AuthoringError(f"{self.name}: {what} {e} contains " + " and ".join(parts))
        return e

    def _point(self, point: Mapping) -> dict:
        names = {s.name: s for s in self.state}
        pt = {s: 0 for s in self.state}
        for k, v in point.items():
            s = names.get(k.name if isinstance(k, sp.Symbol) else str(k))
            if s is None:
                raise AuthoringError(f"point: {k} is not a state of {self.name} ({self.state})")
            pt[s] = sp.nsimplify(v)
        return pt

    @staticmethod
    def _point_text(pt) -> str:
        return "(" + ", ".join(f"{s} = {v}" for s, v in pt.items()) + ")"

    def _unit_of(self, s, suffix="") -> str:
        return self._q.units[self.q.index(s)] + suffix

    def _p_arg(self) -> Argument:
        desc = ", ".join(f"{p.name} [{p.unit}]" for p in self._params)
        return Argument("params", self.parameters, f"parameters ({desc})", tuple(p.unit for p in self._params))

    def _x_arg(self) -> Argument:
        if self._closure is None:
            units = self._q.units + self._dq.units
            return Argument("x", self.state, self._x_description or "state (q, dq)", units)
        cl = self._closure.model
        units = tuple(self._unit_of(s) for s in cl.qa + cl.qd) + tuple(self._unit_of(s, "/s") for s in cl.qa)
        return Argument("x", self.state, self._x_description or "state (q, qdep, dq): independent coordinates, "
                                                                "dependent coordinates, independent speeds", units)

    def _qa_arg(self) -> Argument:
        cl = self._closure.model
        return Argument("q", cl.qa, "independent (actuated) coordinates", tuple(self._unit_of(s) for s in cl.qa))

    def _qdep_arg(self) -> Argument:
        cl = self._closure.model
        return Argument("qdep", cl.qd, "dependent coordinates (fixed by the loop closure)",
                        tuple(self._unit_of(s) for s in cl.qd))

    def _dqa_arg(self) -> Argument:
        cl = self._closure.model
        return Argument("dq", cl.dqa, "speeds of the independent coordinates",
                        tuple(self._unit_of(s, "/s") for s in cl.qa))

    def _closure_steps(self, rates: bool) -> tuple:
        cl = self._closure.model
        steps = [Solve(tuple(t), A, b, f"J column {k + 1}: Phi_dep J = -Phi_q")
                 for k, (t, A, b) in enumerate(cl.J_relation.column_solves())]
        if not rates:
            return tuple(steps)
        steps.append(Assign(tuple(cl.dqd), tuple(cl.dqd_expr), "dependent rates qdep' = J q'"))
        steps += [Solve(tuple(t), A, b, f"J' column {k + 1}: Phi_dep J' = -(Phi_dep' J + Phi_q')")
                  for k, (t, A, b) in enumerate(cl.Jdot_relation.column_solves())]
        return tuple(steps)

    def _orderings(self, all_orderings: bool = False) -> list:
        """The orderings of the generated module; those no function takes are left out, unless asked for."""
        out = []
        if not self._q.symbols:
            out = []
        elif self._closure is None:
            out += [self._q, self._dq, self._ddq]
        else:
            a = self._qa_arg()
            out += [_Ordering("q", a.symbols, a.units, a.description)]
            d = self._qdep_arg()
            out += [_Ordering("qdep", d.symbols, d.units, d.description)]
            v = self._dqa_arg()
            out += [_Ordering("dq", v.symbols, v.units, v.description)]
        if self._q.symbols:
            x = self._x_arg()
            out.append(_Ordering("x", x.symbols, x.units, x.description))
        if self._u is not None:
            out.append(self._u)
        out += list(self._extra_orderings.values())
        if self._outputs is not None:
            out.append(self._outputs)
        if all_orderings:
            return out
        used = {a.name for f in self._functions for a in f.args}
        # q, dq, x and the inputs always describe the system; other orderings only where a function takes them.
        return [o for o in out if o.name in used or o.shown or o.name in ("q", "dq", "x") or o is self._u]

    def _argument_table(self) -> dict:
        table = {o.name: o.argument() for o in self._orderings(all_orderings=True)}
        table["params"] = self._p_arg()
        return table

    def _add(self, fn: FunctionSpec, *, fixed_shapes: bool = True) -> None:
        if any(f.name == fn.name for f in self._functions):
            raise AuthoringError(f"{self.name}: the function {fn.name} is asked for twice")
        if fixed_shapes:
            # One shape per quantity, whatever the system's size: B of one input is still (n, 1), M of one
            # coordinate still (1, 1), an output of one entry still a vector.
            outs = []
            for o in fn.outputs:
                if fn.name == "energy":
                    kind = "scalar"
                elif o.name in _MATRIX_OUTPUTS or o.expr.shape[1] != 1:
                    kind = "matrix"
                else:
                    kind = "vector"
                outs.append(Output(o.name, o.expr, o.description, kind))
            fn = FunctionSpec(fn.name, fn.args, tuple(outs), fn.doc, fn.steps)
        self._functions.append(fn)

    def _equation(self, name, what, expr) -> None:
        self._report.equations.append({"name": name, "what": what, "latex": latex(expr)})

    def _model_text(self) -> str:
        parts = [self.description] if self.description else []
        parts.append(f"State x = ({', '.join(map(str, self.state))}), inputs "
                     f"{self._u.name} = ({', '.join(map(str, self._u.symbols))}).")
        parts.append(f"Kinetic energy $T = {latex(self._T)}$, potential energy $V = {latex(self._V or 0)}$.")
        if self._closure is not None:
            cl = self._closure
            parts.append(f"Closed chain: constraints $\\Phi = {latex(cl.phi)} = 0$ with dependent coordinates "
                         f"{', '.join(map(str, cl.dependent))}, reduced by projection onto the independent ones "
                         "(M = S^T M_full S, C = S^T (M_full S' + C_full S), G = S^T G_full, S = [I; J]).")
        if self._change is not None:
            parts.append(f"Input change: the accelerations of {', '.join(map(str, self._change.actuated))} become the "
                         f"inputs {', '.join(map(str, self._change.new_inputs))}.")
        return "\n\n".join(parts)

    def _structure_text(self, res) -> str:
        n = len(self.state)
        lines = [f"dO: {res.dO.shape[0]} x {n}, generic rank {res.dO_rank.rank} (n = {n}).",
                 f"Q: {res.Q.shape[0]} x {res.Q.shape[1]}, generic rank {res.Q_rank.rank}; accessibility "
                 f"distribution generic rank {res.distribution.rank}.",
                 "", "Case tree of dO's minors:", "```", res.dO_tree.summary(), "```",
                 "Case tree of the brackets' minors:", "```", res.access_tree.summary(), "```"]
        return "\n".join(lines)

    def _report_sections(self) -> list:
        intro = {"title": "Orderings", "body": "\n".join(
            f"- `{o.name}` = ({', '.join(map(str, o.symbols))})" + (f" [{', '.join(o.units)}]" if o.units else "")
            + f": {o.description}" for o in self._orderings())}
        return [intro] + self._report.sections
