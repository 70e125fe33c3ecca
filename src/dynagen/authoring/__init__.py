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

from pathlib import Path

from ..errors import AuthoringError
from .system import System
from .tree import LOADERS, TreeSystem, from_tree, from_urdf, urdf_system

__all__ = ["System", "TreeSystem", "AuthoringError", "derive", "from_urdf", "from_tree", "urdf_system", "LOADERS"]


def derive(scripts, out, *, force: bool = False, check: bool = False):
    """Derive scripts into ``out`` (the Python twin of ``dynagen derive SCRIPT... --out OUT``).

    Returns
    -------
    list of dynagen.codegen.emit.ScriptResult
    """
    from ..codegen.emit import derive_scripts

    if isinstance(scripts, (str, Path)):
        scripts = [scripts]
    return derive_scripts(scripts, out, force=force, check=check, loaders=LOADERS)
