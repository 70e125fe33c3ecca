"""Robot arms through the authoring API: a :class:`~dynagen.authoring.System` built on a kinematic tree.

``TreeSystem.from_urdf(path)`` (or ``TreeSystem(KinematicTree.from_dh(...))``) is a system whose
coordinates are the tree's moving joints, its inputs their forces, its parameters the ten standard
parameters of each body (Pinocchio's order and convention) and gravity.
A script extends it (:meth:`TreeSystem.friction`, :meth:`TreeSystem.armature`,
:meth:`TreeSystem.payload`, :meth:`TreeSystem.frames`, :meth:`TreeSystem.frame_output`), then asks
for :meth:`TreeSystem.dynamics` and :meth:`TreeSystem.regressor` as any system does. Everything is
derived by the recursive Newton-Euler of :mod:`dynagen.symbolic.newton_euler` and emitted as named
steps; the base parameters come from the regressor sampled at random states (Gautier's QR), with
the proof of the result in the report.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import sympy as sp

from ..errors import AuthoringError
from .system import System
from ..codegen.spec import Argument, Assign, FunctionSpec, Output
from ..kinematic_tree import KinematicTree
from ..symbolic.newton_euler import (INERTIA_NAMES, Numeric, Recursion, Symbolic, derivative_of, rigid_body_tree,
                                    tangent)

__all__ = ["TreeSystem", "BaseParameterResult", "numeric_base_parameters", "from_urdf", "from_tree", "urdf_system",
           "LOADERS"]

_PARAM_INFO = {
    "m": ("kg", "mass"), "mx": ("kg m", "first moment m c_x"), "my": ("kg m", "first moment m c_y"),
    "mz": ("kg m", "first moment m c_z"), "Ixx": ("kg m^2", "inertia I_xx about the frame origin"),
    "Ixy": ("kg m^2", "product of inertia I_xy"), "Iyy": ("kg m^2", "inertia I_yy about the frame origin"),
    "Ixz": ("kg m^2", "product of inertia I_xz"), "Iyz": ("kg m^2", "product of inertia I_yz"),
    "Izz": ("kg m^2", "inertia I_zz about the frame origin"),
}


def _prune(steps, outputs) -> tuple:
    """The steps the outputs need, in order (a function computes nothing it does not return)."""
    need = set()
    for o in outputs:
        need |= sp.Matrix(o).free_symbols
    keep = []
    for st in reversed(list(steps)):
        idx = [k for k, t in enumerate(st.targets) if t in need]
        if not idx:
            continue
        targets = tuple(st.targets[k] for k in idx)
        exprs = tuple(st.exprs[k] for k in idx)
        for e in exprs:
            need |= e.free_symbols
        keep.append(Assign(targets, exprs, st.comment))
    return tuple(reversed(keep))


def _ident(name: str) -> str:
    out = re.sub(r"\W", "_", name)
    return out if out and not out[0].isdigit() else f"j_{out}"


class TreeSystem(System):
    """A system whose dynamics is a kinematic tree's (see the module docstring).

    Parameters
    ----------
    tree : dynagen.kinematic_tree.KinematicTree
    name : str, optional
        The system's name (default the tree's, made an identifier).
    title, description : str, optional
    """

    @classmethod
    def from_urdf(cls, path, name: str | None = None, *, locked=None, title: str = "", description: str = ""):
        """A system from a URDF file: its joints, bodies and limits (the file's bytes go into the input hash).

        Parameters
        ----------
        path : str or Path
        name : str, optional
            The system's name (default the robot's, made an identifier).
        locked : dict of str to float, optional
            Joints fixed at a position (a gripper's fingers, a mimic joint).
        """
        s = cls(KinematicTree.from_urdf(path, locked=locked), name, title, description)
        s.input_file(path)
        return s

    def __init__(self, tree: KinematicTree, name: str | None = None, title: str = "", description: str = ""):
        super().__init__(name or _ident(tree.name), title or tree.name,
                         description or f"Kinematic tree {tree.name!r} from {tree.source or 'a description'}.")
        self.tree = tree
        self.rbt = rigid_body_tree(tree)
        bodies = self.rbt.bodies
        names = [_ident(b.joint.name) for b in bodies]
        units = ["rad" if b.revolute else "m" for b in bodies]
        self.coordinates(names, units=units, descriptions=[f"joint {b.joint.name} ({b.joint.kind})" for b in bodies])
        self.inputs([f"tau_{n}" for n in names], units=["N m" if b.revolute else "N" for b in bodies],
                    descriptions=[f"force of joint {b.joint.name}" for b in bodies])
        self.body_names = tuple(_ident(b.joint.child) for b in bodies)
        self.body_params = []
        for b, bn in zip(bodies, self.body_names):
            massive = b.inertia[0] > 0
            syms = []
            for pn, v in zip(INERTIA_NAMES, b.inertia):
                unit, what = _PARAM_INFO[pn]
                positive = massive and pn in ("m", "Ixx", "Iyy", "Izz")
                bounds = (0.0, None) if (not massive and pn in ("m", "Ixx", "Iyy", "Izz")) else None
                syms.append(self.parameter(f"{pn}_{bn}", float(v), unit,
                                           f"{what} of the body of joint {b.joint.name} (links {', '.join(b.links)})",
                                           positive=positive, bounds=bounds))
            self.body_params.append(syms)
        self.g = self.parameter("g", 9.81, "m/s^2", "gravity along -z of the root frame", positive=False,
                                bounds=(0.0, None))
        self._armature = None
        self._viscous = None
        self._coulomb = None
        self._coulomb_speed = None
        self._payload_terms = [list(p) for p in self.body_params]
        self._frames = []
        self._tree_cache = {}
        lim = {"lower": [], "upper": [], "velocity": [], "effort": []}
        for b in bodies:
            for k in lim:
                v = getattr(b.joint, k)
                lim[k].append(None if v is None else float(v))
        self.constant("JOINT_LIMITS", {k: tuple(v) for k, v in lim.items()})
        self.constant("BODY_LINKS", tuple(tuple(b.links) for b in bodies))
        self.constant("MASSLESS_LINKS", tuple(tree.massless))

    # =============================================================== extensions
    def armature(self, defaults=0.0):
        """Rotor inertia reflected to each joint (armature): ``tau += I_a q''``, one parameter per joint."""
        if self._armature is not None:
            raise AuthoringError(f"{self.name}: armature() is declared twice")
        d = self._per_joint(defaults, "armature")
        self._armature = [self.parameter(f"Ia_{n}", v, "kg m^2" if b.revolute else "kg",
                                         f"armature (rotor inertia) of joint {b.joint.name}", positive=False,
                                         bounds=(0.0, None))
                          for n, b, v in zip(self._qnames, self.rbt.bodies, d)]
        return tuple(self._armature)

    def friction(self, *, viscous=0.0, coulomb=None, smoothing: float = 0.01):
        """Joint friction ``tau += F_v q' + F_c tanh(q' / v_s)``, parameters per joint.

        Parameters
        ----------
        viscous : float or sequence, or None
            Default viscous coefficients [N m s/rad]; ``None``: no viscous friction.
        coulomb : float or sequence, or None
            Default Coulomb levels [N m]; ``None``: no Coulomb friction.
        smoothing : float
            v_s [rad/s or m/s]: Coulomb friction is ``F_c tanh(q'/v_s)``, a smooth sign, so the dynamics stay
            differentiable for the integrators; it reaches 0.96 F_c at q' = 2 v_s.
        """
        if self._viscous is not None or self._coulomb is not None:
            raise AuthoringError(f"{self.name}: friction() is declared twice")
        if not smoothing > 0:
            raise AuthoringError(f"friction: smoothing must be > 0 (a speed), got {smoothing!r}")
        if viscous is not None:
            d = self._per_joint(viscous, "viscous friction")
            self._viscous = [self.parameter(f"Fv_{n}", v, "N m s/rad" if b.revolute else "N s/m",
                                            f"viscous friction of joint {b.joint.name}", positive=False,
                                            bounds=(0.0, None))
                             for n, b, v in zip(self._qnames, self.rbt.bodies, d)]
        if coulomb is not None:
            d = self._per_joint(coulomb, "Coulomb friction")
            self._coulomb = [self.parameter(f"Fc_{n}", v, "N m" if b.revolute else "N",
                                            f"Coulomb friction of joint {b.joint.name}", positive=False,
                                            bounds=(0.0, None))
                             for n, b, v in zip(self._qnames, self.rbt.bodies, d)]
            self._coulomb_speed = sp.Rational(repr(float(smoothing)))
            self.constant("COULOMB_SMOOTHING", float(smoothing))

    def payload(self, link: str, mass: float, com=(0.0, 0.0, 0.0), name: str = "m_payload"):
        """A point mass carried at ``com`` in the frame of ``link``; its mass is a parameter.

        It adds ``m_p`` to the body's mass, ``m_p c`` to its first moment and ``m_p (|c|^2 I - c c^T)`` to its
        inertia, so the regressor (in the bodies' parameters) stays the same and ``dynamic_parameters``
        includes the payload.
        """
        fr = self.rbt.frames.get(link)
        if fr is None:
            raise AuthoringError(f"payload: {self.tree.name} has no link {link!r}; links: {sorted(self.rbt.frames)}")
        if fr.body < 0:
            raise AuthoringError(f"payload: link {link!r} is fixed to the base; a payload there does not move")
        mp = self.parameter(name, mass, "kg", f"payload point mass on {link}")
        c = sp.Matrix(fr.p) + fr.R * sp.Matrix([sp.Rational(repr(float(v))) for v in com])
        P = self._payload_terms[fr.body]
        cc = (c.T * c)[0]
        add = [mp, mp * c[0], mp * c[1], mp * c[2], mp * (cc - c[0] ** 2), -mp * c[0] * c[1], mp * (cc - c[1] ** 2),
               -mp * c[0] * c[2], -mp * c[1] * c[2], mp * (cc - c[2] ** 2)]
        self._payload_terms[fr.body] = [p + a for p, a in zip(P, add)]
        return mp

    def frames(self, names) -> None:
        """Emit ``forward_kinematics_<frame>`` (position, rotation) and ``jacobian_<frame>`` of named links."""
        for n in names:
            if n not in self.rbt.frames:
                raise AuthoringError(f"frames: {self.tree.name} has no link {n!r}; links: {sorted(self.rbt.frames)}")
            self._frames.append(n)

    def frame_output(self, link: str) -> None:
        """The output y: the position of ``link``'s origin in the root frame [m]."""
        if link not in self.rbt.frames:
            raise AuthoringError(f"frame_output: no link {link!r}; links: {sorted(self.rbt.frames)}")
        self._tree_cache["output"] = link

    def _add(self, fn: FunctionSpec, *, fixed_shapes: bool = True) -> None:
        if fn.steps:
            fn = FunctionSpec(fn.name, fn.args, fn.outputs, fn.doc, _prune(fn.steps, [o.expr for o in fn.outputs]))
        super()._add(fn, fixed_shapes=fixed_shapes)

    # =============================================================== derivations
    @property
    def _qnames(self):
        return [s.name for s in self.q]

    def _per_joint(self, v, what):
        n = self.rbt.n
        arr = np.broadcast_to(np.asarray(v, dtype=float), (n,)) if np.ndim(v) == 0 else np.asarray(v, dtype=float)
        if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise AuthoringError(f"{what}: give one non-negative number or {n} of them (one per joint), got {v!r}")
        return [float(a) for a in arr]

    def _taken(self):
        return {s.name for s in self._all_symbols()}

    def _effective(self):
        """The ten parameters of each body as the dynamics uses them (payloads included)."""
        return self._payload_terms

    def _joint_terms(self, acc, vel, dq, tanh=sp.tanh, speed=None):
        """The declared joint terms, in the order of their parameters: ``[(parameters, values)]`` with the
        armature's values ``acc``, the viscous friction's ``vel`` and the Coulomb friction's ``tanh(dq / v_s)``.

        One place for what multiplies each coefficient: the forces, the regressor's columns (``acc, vel``
        the accelerations and speeds, or the reference ones) and the float regressor of the base parameters.
        """
        speed = self._coulomb_speed if speed is None else speed
        out = []
        for params, values in ((self._armature, lambda: acc), (self._viscous, lambda: vel),
                               (self._coulomb, lambda: [tanh(v / speed) for v in dq])):
            if params is not None:
                out.append((params, values()))
        return out

    def _joint_extras(self, dq, ddq):
        """Armature and friction forces per joint."""
        out = [sp.Integer(0)] * self.rbt.n
        for params, values in self._joint_terms(ddq, dq, dq):
            out = [o + c * v for o, c, v in zip(out, params, values)]
        return out

    def _joint_columns(self, acc, vel, dq):
        """The regressor's columns of the joint terms, each (n,) with one non-zero entry."""
        n = self.rbt.n
        cols = []
        for _, values in self._joint_terms(acc, vel, dq):
            for k in range(n):
                col = [sp.Integer(0)] * n
                col[k] = values[k]
                cols.append(col)
        return cols

    def _mass_steps(self):
        alg = Symbolic(self._taken())
        M = Recursion(self.rbt, alg, self.q).mass_matrix(self._effective())
        if self._armature is not None:
            for k in range(self.rbt.n):
                M[k][k] = M[k][k] + self._armature[k]
        return alg, M

    def dynamics(self):
        """Derive and emit M, C, G, B, the forward and inverse dynamics and the energy by Newton-Euler.

        The same functions as :meth:`System.dynamics`, computed by the recursion (module docstring); C is
        Christoffel's (``M' - 2 C`` skew-symmetric).

        Returns
        -------
        (M, C, G) : nested lists of expressions in the named steps of their functions
        """
        if "dynamics" in self._tree_cache:
            raise AuthoringError(f"{self.name}: dynamics() is asked for twice")
        n = self.rbt.n
        q, dq, ddq, p, x = (self._q.argument(), self._dq.argument(), self._ddq.argument(), self._p_arg(),
                            self._x_arg())
        u = self._u.argument()
        z = [sp.Integer(0)] * n
        P = self._effective()

        # mass matrix
        alg, M = self._mass_steps()
        self._add(FunctionSpec("mass_matrix", (q, p), (Output("M", sp.Matrix(M), "inertia matrix M(q)"),),
                               "Inertia matrix M(q) by the recursion: column j from a unit acceleration of joint "
                               "j at rest.", tuple(alg.steps)))
        mass_steps = list(alg.steps)

        # gravity
        alg = Symbolic(self._taken())
        G = Recursion(self.rbt, alg, self.q).inverse_dynamics(z, z, self.g, P)
        self._add(FunctionSpec("gravity_vector", (q, p), (Output("G", sp.Matrix(G), "gravity vector G(q)"),),
                               "Gravity vector G(q): the recursion at rest.", tuple(alg.steps)))

        # inverse dynamics
        alg = Symbolic(self._taken())
        tau = Recursion(self.rbt, alg, self.q).inverse_dynamics(self.speeds, self.accelerations, self.g, P)
        extra = self._joint_extras(self.speeds, self.accelerations)
        tau = [t + e for t, e in zip(tau, extra)]
        self._add(FunctionSpec("inverse_dynamics", (q, dq, ddq, p),
                               (Output("forces", sp.Matrix(tau), "joint forces M q'' + C q' + G + friction"),),
                               "Inverse dynamics by recursive Newton-Euler: the joint forces that produce q''.",
                               tuple(alg.steps)))

        # Coriolis matrix from the Christoffel symbols: C_ij = (M'_ij + [dM/dq_j q']_i - [dM/dq_i q']_j) / 2.
        alg = Symbolic(self._taken() | {t.name for st in mass_steps for t in st.targets})
        alg.steps = list(mass_steps)
        derivs = []
        for k, qk in enumerate(self.q):
            d = tangent(mass_steps, {qk: sp.Integer(1)}, alg, f"d{k + 1}_")
            derivs.append([[derivative_of(M[i][j], d) for j in range(n)] for i in range(n)])
        Mdot = [[alg.name(sum(derivs[k][i][j] * self.speeds[k] for k in range(n)), f"Mdot{i + 1}{j + 1}")
                 if j >= i else None for j in range(n)] for i in range(n)]
        Pv = [[alg.name(sum(derivs[jj][i][k] * self.speeds[k] for k in range(n)), f"P{jj + 1}_{i + 1}")
               for i in range(n)] for jj in range(n)]
        C = [[(Mdot[min(i, j)][max(i, j)] + Pv[j][i] - Pv[i][j]) / 2 for j in range(n)] for i in range(n)]
        self._add(FunctionSpec("coriolis_matrix", (q, dq, p),
                               (Output("C", sp.Matrix(C), "Coriolis matrix from the Christoffel symbols (M' - 2C "
                                                          "skew)"),),
                               "Coriolis matrix C(q, q') from the Christoffel symbols of M (derivatives of M's steps "
                               "along each coordinate).", tuple(alg.steps)))

        self._add(FunctionSpec("input_matrix", (q, p), (Output("B", sp.eye(n), "input matrix B = I"),),
                               "Input matrix B: every joint is driven, B = I."))

        # forward dynamics: the articulated-body algorithm, O(n) (M is never formed); friction enters as a force.
        alg = Symbolic(self._taken())
        rec = Recursion(self.rbt, alg, self.q)
        # Armature is a rotor inertia on the joint: it adds to the joint's D, not a force (hence the zero q'').
        extra = self._joint_extras(self.speeds, z)
        tau_net = [ui - ei for ui, ei in zip(self._u.symbols, extra)]
        acc = rec.forward_dynamics(self.speeds, tau_net, self.g, P, armature=self._armature)
        xdot = sp.Matrix(list(self.speeds) + list(acc))
        self._add(FunctionSpec("forward_dynamics", (x, u, p), (Output("xdot", xdot, "state derivative (q', q'')"),),
                               "Forward dynamics x' = (q', M^-1 (tau - C q' - G - friction)) by Featherstone's "
                               "articulated-body algorithm (linear in the number of bodies).", tuple(alg.steps)))

        # energy
        alg = Symbolic(self._taken())
        rec = Recursion(self.rbt, alg, self.q)
        place = rec.placements()
        T, V = rec.energy(self.speeds, self.g, P, place)
        if self._armature is not None:
            T = T + sum(a * v ** 2 for a, v in zip(self._armature, self.speeds)) / 2
        self._add(FunctionSpec("energy", (x, p), (Output("E", sp.Matrix([T + V]), "total energy T + V [J]"),),
                               "Total mechanical energy T + V of the bodies (and rotors).", tuple(alg.steps)))

        for f in self._frames:
            self._emit_frame(f)
        if "output" in self._tree_cache:
            self._emit_output(self._tree_cache["output"])
        self._tree_cache["dynamics"] = True
        self._report.sections.append({"title": "Model", "body": self._tree_text()})
        return M, C, G

    def _emit_frame(self, link):
        q, p = self._q.argument(), self._p_arg()
        fname = _ident(link)
        alg = Symbolic(self._taken())
        rec = Recursion(self.rbt, alg, self.q)
        place = rec.placements()
        R, pos = rec.frame_pose(self.rbt.frames[link], place)
        self._add(FunctionSpec(f"forward_kinematics_{fname}", (q, p),
                               (Output("p", sp.Matrix(pos), f"origin of {link} in the root frame [m]", "vector"),
                                Output("R", sp.Matrix(R), f"rotation of {link} in the root frame", "matrix")),
                               f"Pose of the frame {link} in the root frame.", tuple(alg.steps)), fixed_shapes=False)
        pos = alg.vector(pos, f"pf_{fname}", "the frame's origin")
        J = rec.frame_jacobian(self.rbt.frames[link], place, pos)
        self._add(FunctionSpec(f"jacobian_{fname}", (q, p),
                               (Output("J", sp.Matrix(J), f"geometric Jacobian of {link}: rows (v, omega) in the root "
                                                          "frame", "matrix"),),
                               f"Geometric Jacobian of {link}: linear velocity of its origin and angular velocity, "
                               "both in the root frame.", tuple(alg.steps)), fixed_shapes=False)

    def _emit_output(self, link):
        x, p = self._x_arg(), self._p_arg()
        alg = Symbolic(self._taken())
        rec = Recursion(self.rbt, alg, self.q)
        _, pos = rec.frame_pose(self.rbt.frames[link], rec.placements())
        self._outputs_link = link
        self.constant("OUTPUT_FRAME", link)
        self._add(FunctionSpec("output", (x, p), (Output("y", sp.Matrix(pos), f"position of {link} [m]", "vector"),),
                               f"Output y: the position of {link}'s origin in the root frame.", tuple(alg.steps)),
                  fixed_shapes=False)

    # =============================================================== regressor
    def regressor(self, pi=None, *, base: bool = True, samples: int | None = None, seed: int = 0):
        """Emit Y (``tau = Y pi``), the parameters pi and, with ``base``, the base regressor and parameters.

        Parameters
        ----------
        pi : None
            The bodies' ten parameters each, then the armature, viscous and Coulomb coefficients declared
            (the recursion's own parameters; another choice is not supported).
        base : bool
            Find the base parameters numerically (:func:`numeric_base_parameters`).
        samples : int, optional
            Random states to stack (default: enough for twice as many rows as columns).
        seed : int
            The states' seed (the result is proved on a second, independent draw).
        """
        if pi is not None:
            raise AuthoringError("regressor: a tree system's parameters pi are its bodies' standard parameters "
                                 "(and the friction and armature declared); call regressor() without pi")
        n = self.rbt.n
        q, dq, ddq, p = self._q.argument(), self._dq.argument(), self._ddq.argument(), self._p_arg()
        alg = Symbolic(self._taken())
        Y = Recursion(self.rbt, alg, self.q).regressor(self.speeds, self.accelerations, self.g)
        cols = [s for b in self.body_params for s in b]
        cols += [c for params, _ in self._joint_terms(self.accelerations, self.speeds, self.speeds) for c in params]
        extra_cols = self._joint_columns(self.accelerations, self.speeds, self.speeds)
        Ym = sp.Matrix(n, len(cols), lambda i, j: Y[i][j] if j < 10 * n else extra_cols[j - 10 * n][i])
        pi_eff = [e for b in self._effective() for e in b] + cols[10 * n:]
        self._add(FunctionSpec("regressor", (q, dq, ddq, p),
                               (Output("Y", Ym, "regressor, columns in the order of dynamic_parameters"),),
                               "Regressor Y(q, q', q'') with the joint forces = Y pi, built by the recursion.",
                               tuple(alg.steps)))
        self._add(FunctionSpec("dynamic_parameters", (p,),
                               (Output("pi", sp.Matrix(pi_eff), "dynamic parameters pi: per body (m, mx, my, mz, "
                                                                "Ixx, Ixy, Iyy, Ixz, Iyz, Izz), then armature and "
                                                                "friction"),),
                               "The dynamic parameters pi of the regressor, read from the parameter vector."))
        self.constant("REGRESSOR_COLUMNS", tuple(s.name for s in cols))
        self._tree_cache["regressor_cols"] = cols
        Yr = self._reference_regressor(n, len(cols))
        if not base:
            return Ym
        res = numeric_base_parameters(self, samples=samples, seed=seed)
        Yb = Ym[:, list(res.independent)]
        pi_m = sp.Matrix(pi_eff)
        K = res.K
        pib = []
        for a, i in enumerate(res.independent):
            e = pi_m[i]
            for b, j in enumerate(res.dependent):
                c = K[a, b]
                if c != 0:
                    e = e + sp.Rational(repr(float(c))) * pi_m[j]
            pib.append(e)
        self._add(FunctionSpec("base_regressor", (q, dq, ddq, p),
                               (Output("Y_b", Yb, "regressor of the base parameters (independent columns of Y)"),),
                               "Regressor of the base parameters: Y pi = Y_b pi_b, Y_b of full column rank.",
                               tuple(alg.steps)))
        self._add(FunctionSpec("base_parameters", (p,), (Output("pi_b", sp.Matrix(pib), "base parameters pi_b"),),
                               "Base parameters pi_b = pi_independent + K pi_dependent."))
        self.constant("BASE_COLUMNS", tuple(cols[i].name for i in res.independent))
        fn, (Yr_m, steps, args) = "reference_base_regressor", Yr
        self._add(FunctionSpec(fn, args, (Output("Y_b", Yr_m[:, list(res.independent)], "reference regressor of the "
                                                                                     "base parameters"),),
                               "Reference regressor of the base parameters: Y_r pi = Y_rb pi_b.", steps))
        self._report.sections.append({"title": "Regressor and base parameters", "body": res.summary(cols)})
        self._tree_cache["base"] = res
        return Ym, res

    def _reference_regressor(self, n, ncols):
        """Emit ``reference_regressor(q, dq, dqr, ddqr)``: ``Y_r pi = M q_r'' + C(q, q') q_r' + G + friction``.

        What the Slotine-Li adaptive law needs (Niemeyer and Slotine's recursion; its C has ``M' - 2C``
        skew-symmetric): the friction and armature columns are ``F_v q_r'``, ``F_c tanh(q'/v_s)`` and
        ``I_a q_r''``.
        """
        names = self._qnames
        dqr = self.ordering("dqr", [f"r_d{q}" for q in names], [f"{u}/s" for u in self._q.units],
                            "reference speeds q_r' (Slotine-Li: q_d' + Lambda (q_d - q))")
        ddqr = self.ordering("ddqr", [f"r_dd{q}" for q in names], [f"{u}/s^2" for u in self._q.units],
                             "reference accelerations q_r''")
        alg = Symbolic(self._taken())
        Y = Recursion(self.rbt, alg, self.q).reference_regressor(self.speeds, dqr, ddqr, self.g)
        # Friction at the reference speed for the viscous part (linear: the adaptation cancels it exactly),
        # Coulomb's at the measured speed.
        extra = self._joint_columns(ddqr, dqr, self.speeds)
        Ym = sp.Matrix(n, ncols, lambda i, j: Y[i][j] if j < 10 * n else extra[j - 10 * n][i])
        args = (self._q.argument(), self._dq.argument(), self.argument("dqr"), self.argument("ddqr"), self._p_arg())
        self._add(FunctionSpec("reference_regressor", args, (Output("Y", Ym, "reference regressor, columns in the "
                                                                             "order of dynamic_parameters"),),
                               "Reference regressor Y_r(q, q', q_r', q_r'') of M q_r'' + C(q, q') q_r' + G + friction, "
                               "with M' - 2C skew-symmetric (Slotine-Li).", tuple(alg.steps)))
        return Ym, tuple(alg.steps), args

    # =============================================================== report
    def _tree_text(self) -> str:
        rbt = self.rbt
        lines = [self.description, "",
                 f"{rbt.n} moving joints, {len(self.tree.links)} links, {len(self.tree.joints)} joints "
                 f"({sum(1 for j in self.tree.joints if not j.moving)} fixed, merged into their bodies). Derived by "
                 "recursive Newton-Euler with named intermediates per body (dynagen.symbolic.newton_euler).", "",
                 "| body | joint | type | parent | links merged | mass [kg] | limits (lower, upper, velocity, "
                 "effort) |", "|---|---|---|---|---|---|---|"]
        for b in rbt.bodies:
            j = b.joint
            par = rbt.bodies[b.parent].joint.name if b.parent >= 0 else self.tree.root
            lim = ", ".join("-" if getattr(j, k) is None else f"{float(getattr(j, k)):g}"
                            for k in ("lower", "upper", "velocity", "effort"))
            lines.append(f"| {b.index + 1} | {j.name} | {j.kind} | {par} | {', '.join(b.links)} | "
                         f"{b.inertia[0]:.6g} | {lim} |")
        if self.tree.massless:
            lines += ["", f"Massless links (no inertial, or zero mass and inertia): {', '.join(self.tree.massless)}."]
        if rbt.snapped:
            lines += ["", "Read as exact (within 1e-9 of a multiple of pi/2, or of a basis vector): " + "; ".join(
                f"{j} {what} {v!r} as {exact}" for j, what, v, exact in rbt.snapped) + "."]
        ext = []
        if self._armature is not None:
            ext.append("armature I_a q'' per joint")
        if self._viscous is not None:
            ext.append("viscous friction F_v q'")
        if self._coulomb is not None:
            ext.append(f"Coulomb friction F_c tanh(q'/{float(self._coulomb_speed):g})")
        if ext:
            lines += ["", "Joint terms: " + "; ".join(ext) + "."]
        ops = []
        for f in self._functions:
            ops.append(f"| `{f.name}` | {len(f.steps)} |")
        lines += ["", "| function | named steps |", "|---|---|"] + ops
        return "\n".join(lines)


# ---------------------------------------------------------------------- base parameters


class BaseParameterResult:
    """The base parameters found numerically, and the evidence.

    Attributes
    ----------
    independent, dependent : tuple of int
        Columns of Y kept (naming the base parameters) and merged into them.
    K : numpy.ndarray
        ``Y_dependent = Y_independent K``, so ``pi_b = pi_independent + K pi_dependent``.
    zero : tuple of int
        Columns of Y that vanish at every sampled state (parameters that do not enter the forces).
    diag : numpy.ndarray
        ``|R_kk|`` of the QR of the scaled stacked regressor, in the order the columns were tried.
    gap : (float, float)
        Smallest ``|R_kk|`` kept and largest one dropped (scaled columns): the rank decision's margin.
    check : float
        ``max |W_ind K - W_dep| / max |W|`` on an independent draw of states: the proof of the result.
    rank_svd : int
        Numerical rank of the stacked regressor by its singular values (a second route to the count).
    """

    def __init__(self, independent, dependent, K, zero, diag, gap, check, rank_svd, rows):
        self.independent, self.dependent, self.K, self.zero = independent, dependent, K, zero
        self.diag, self.gap, self.check, self.rank_svd, self.rows = diag, gap, check, rank_svd, rows

    def summary(self, cols) -> str:
        names = [c.name for c in cols]
        lines = [f"{len(self.independent)} base parameters of {len(names)} (numerical rank of the regressor stacked "
                 f"over {self.rows} rows at random states; the singular values give the same rank, "
                 f"{self.rank_svd}).",
                 "",
                 f"Rank decision: columns scaled to unit norm, QR in the order tried; the smallest |R_kk| kept is "
                 f"{self.gap[0]:.3e}, the largest dropped {self.gap[1]:.3e}. Proof on an independent draw of "
                 f"states: max |Y_dep - Y_b K| / max |Y| = {self.check:.2e}.",
                 "", f"Parameters that do not enter the joint forces: "
                     f"{', '.join(names[i] for i in self.zero) or 'none'}.", "",
                 "| base parameter | = |", "|---|---|"]
        for a, i in enumerate(self.independent):
            terms = [names[i]]
            for b, j in enumerate(self.dependent):
                c = self.K[a, b]
                if c != 0:
                    terms.append(f"{c:+.6g} {names[j]}")
            lines.append(f"| {names[i]} | {' '.join(terms)} |")
        return "\n".join(lines)


def _try_order(system: TreeSystem) -> list:
    """Columns in the order the rank search tries them: per body, the inertias and in-plane moments first.

    Kept columns name the base parameters; with this order the merged ones are the masses, the first
    moments along and the inertias about the joint's axis, into the bodies before them (Khalil's
    grouping rules) rather than the other way round.
    """
    pri = {"Ixx": 0, "Ixy": 1, "Ixz": 2, "Iyz": 3, "Izz": 4, "mx": 5, "my": 6, "Iyy": 7, "mz": 8, "m": 9}
    n = system.rbt.n
    order = []
    for k in range(n):
        order += sorted(range(10 * k, 10 * k + 10), key=lambda c: pri[INERTIA_NAMES[c % 10]])
    return order + list(range(10 * n, len(system._tree_cache["regressor_cols"])))


def _numeric_regressor(system: TreeSystem, q, dq, ddq, g) -> np.ndarray:
    rec = Recursion(system.rbt, Numeric(), q)
    Y = np.array(rec.regressor(dq, ddq, g), dtype=float)
    speed = None if system._coulomb_speed is None else float(system._coulomb_speed)
    cols = [Y] + [np.diag(np.asarray(values, dtype=float))
                  for _, values in system._joint_terms(ddq, dq, dq, tanh=np.tanh, speed=speed)]
    return np.hstack(cols)


def _draw(system, rng, count):
    lo, hi = [], []
    for b in system.rbt.bodies:
        j = b.joint
        lo.append(float(j.lower) if j.lower is not None else -math.pi)
        hi.append(float(j.upper) if j.upper is not None else math.pi)
    lo, hi = np.array(lo), np.array(hi)
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.uniform(-2, 2, len(lo)), rng.uniform(-5, 5, len(lo))


def numeric_base_parameters(system: TreeSystem, *, samples=None, seed=0, tol=1e-9) -> BaseParameterResult:
    """Base parameters of a tree system from its regressor sampled at random states (Gautier's QR).

    The regressor Y is evaluated by the recursion with floats at random (q, q', q'') within the joint
    limits and stacked into W. Columns are scaled to unit norm, and the QR of W in the order
    :func:`_try_order` keeps a column when its ``|R_kk|`` exceeds ``tol``; the dependent columns are
    then ``W_dep = W_ind K`` (least squares), which is checked on a second draw of states, and the
    rank on the singular values of W. A check that fails, or a rank decision without a clear margin,
    raises: the result is either proved or refused.
    """
    g = system.parameter_specs[[p.name for p in system.parameter_specs].index("g")].default
    ncols = len(system._tree_cache["regressor_cols"])
    n = system.rbt.n
    samples = samples or max(8, int(math.ceil(2 * ncols / n)))
    rng = np.random.default_rng(seed)
    W = np.vstack([_numeric_regressor(system, q, dq, ddq, g) for q, dq, ddq in _draw(system, rng, samples)])
    norms = np.linalg.norm(W, axis=0)
    scale_ref = norms.max()
    zero = tuple(int(c) for c in np.flatnonzero(norms <= 1e-12 * scale_ref))
    order = [c for c in _try_order(system) if c not in zero]
    Ws = W[:, order] / norms[order]
    _, R = np.linalg.qr(Ws, mode="reduced") if Ws.shape[0] >= Ws.shape[1] else (None, None)
    if R is None:
        raise AuthoringError(f"base parameters: {W.shape[0]} rows for {W.shape[1]} columns; give samples >= "
                             f"{int(math.ceil(W.shape[1] / n))}")
    # Greedy: a column is independent of those kept before it when its residual is not below tol.
    kept, kept_diag, dropped_diag = [], [], []
    diag = []
    for pos, c in enumerate(order):
        col = Ws[:, pos]
        if kept:
            A = Ws[:, [order.index(k) for k in kept]]
            coef, *_ = np.linalg.lstsq(A, col, rcond=None)
            r = np.linalg.norm(col - A @ coef)
        else:
            r = np.linalg.norm(col)
        diag.append(r)
        if r > tol:
            kept.append(c)
            kept_diag.append(r)
        else:
            dropped_diag.append(r)
    gap = (min(kept_diag), max(dropped_diag) if dropped_diag else 0.0)
    if gap[1] > 0 and gap[0] < 1e3 * gap[1]:
        raise AuthoringError(f"base parameters: no clear rank gap (smallest kept {gap[0]:.2e}, largest dropped "
                             f"{gap[1]:.2e}); sample more states (samples=) or check the description")
    independent = tuple(sorted(kept))
    dependent = tuple(sorted(set(order) - set(kept)))
    Wi, Wd = W[:, independent], W[:, dependent]
    K = np.linalg.lstsq(Wi, Wd, rcond=None)[0] if dependent else np.zeros((len(independent), 0))
    # Coefficients below 1e-10 of the largest are rounding of structural zeros.
    if K.size:
        K[np.abs(K) < 1e-10 * max(1.0, np.abs(K).max())] = 0.0
    rng2 = np.random.default_rng(seed + 1)
    W2 = np.vstack([_numeric_regressor(system, q, dq, ddq, g) for q, dq, ddq in _draw(system, rng2, samples)])
    check = float(np.abs(W2[:, dependent] - W2[:, independent] @ K).max() / np.abs(W2).max()) if dependent else 0.0
    if zero:
        check = max(check, float(np.abs(W2[:, list(zero)]).max() / np.abs(W2).max()))
    if check > 1e-9:
        raise AuthoringError(f"base parameters: the dependencies found do not hold on a second draw of states "
                             f"(residual {check:.2e}); sample more states (samples=)")
    live = [c for c in range(W.shape[1]) if c not in zero]
    sv = np.linalg.svd(W[:, live] / norms[live], compute_uv=False)
    rank_svd = int(np.sum(sv > sv[0] * 1e-8))
    if rank_svd != len(independent):
        raise AuthoringError(f"base parameters: QR finds {len(independent)} independent columns, the singular values "
                             f"{rank_svd}; sample more states (samples=)")
    return BaseParameterResult(independent, dependent, K, zero, np.array(diag), gap, check, rank_svd, W.shape[0])


def from_urdf(path, name: str | None = None, *, locked=None, title: str = "", description: str = "") -> TreeSystem:
    """:meth:`TreeSystem.from_urdf`: a system from a URDF file."""
    return TreeSystem.from_urdf(path, name, locked=locked, title=title, description=description)


def from_tree(tree: KinematicTree, name: str | None = None, *, title: str = "", description: str = "") -> TreeSystem:
    """A system from a :class:`dynagen.kinematic_tree.KinematicTree` (a DH table's, say)."""
    return TreeSystem(tree, name, title, description)


def urdf_system(path) -> TreeSystem:
    """What ``dynagen derive robot.urdf`` derives: the dynamics, the regressor with its base parameters, and the
    kinematics of every leaf link that moves (the last one is the output)."""
    name = re.sub(r"\W", "_", Path(path).stem)
    s = TreeSystem.from_urdf(path, name if name.isidentifier() else f"robot_{name}")
    leaves = [link for link in s.tree.leaves() if s.rbt.frames[link].body >= 0]
    s.frames(leaves)
    if leaves:
        s.frame_output(leaves[-1])
    s.dynamics()
    s.regressor()
    return s


#: Descriptions :func:`dynagen.authoring.derive` takes besides scripts: file suffix -> ``path -> system``.
LOADERS = {".urdf": urdf_system}
