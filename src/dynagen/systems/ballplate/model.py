"""The ball and plate at run time: the generated model with the plate's limits.

:class:`BallPlate` is the :class:`dynagen.model.Model` of ``ballplate`` (the
4-DOF Lagrangian plant, torque inputs, and its acceleration-input form of
eq. 13) together with ``ballplate_afl`` (the approximate feedback
linearization, in the same parameter vector). It adds what is the plate's
own: how far the ball may go (:meth:`BallPlate.plate_limit`), the check that
a reference path stays on the plate (:meth:`BallPlate.check_on_plate`), the
inertia ratio calE and the floor the AFL law keeps |E_ii| above
(:meth:`BallPlate.decoupling_floor`). Its output is the ball's position
(x, y) on the plate. The slides' equations behind the generated functions,
and the derivation's checks of them, are in ``generated/ballplate.md`` and
``generated/ballplate_afl.md``.

Runtime module: numpy, CasADi and the generated modules only.
"""

from __future__ import annotations

import numpy as np

from ...errors import DynagenError
from ...model import Model, load_generated

__all__ = ["BallPlate", "ReferenceOffPlate", "PLATE_MARGIN"]

#: Distance [m] kept between the ball's edge and the plate's edge by default.
PLATE_MARGIN = 0.02


class ReferenceOffPlate(DynagenError, ValueError):
    """A reference that would take the ball off the plate; the message names the time and coordinate."""


class BallPlate(Model):
    """The ball and plate: the generated model, its AFL functions and the plate's limits.

    Parameters
    ----------
    params : array_like, shape (6,), optional
        ``(m, r, I_b, I_p, l_p, g)``; default Table 2.
    **overrides : float
        Parameters by name, e.g. ``BallPlate(m=0.02)``.

    Attributes
    ----------
    afl_numpy : module
        ``dynagen.generated.ballplate_afl_numpy`` (coordinates, gamma, decoupling, neglected, ...).
    """

    def __init__(self, params=None, **overrides):
        super().__init__("ballplate", params, **overrides)
        self.afl_numpy = load_generated("ballplate_afl", "numpy")
        if tuple(self.afl_numpy.PARAM_NAMES) != self.param_names:
            raise ImportError("ballplate_afl and ballplate disagree on the parameter vector: run make derive")
        self._afl_casadi = None

    @property
    def afl_casadi(self):
        """``dynagen.generated.ballplate_afl_casadi`` (imported on first use)."""
        if self._afl_casadi is None:
            self._afl_casadi = load_generated("ballplate_afl", "casadi")
        return self._afl_casadi

    def output(self, x) -> np.ndarray:
        """The ball's position (x, y) on the plate [m], shape (..., 2)."""
        return np.asarray(x, dtype=float)[..., 0:2]

    @property
    def inertia_ratio(self) -> float:
        """calE = m r^2 / (m r^2 + I_b) (eq. 13)."""
        m, r, Ib = self.param("m"), self.param("r"), self.param("I_b")
        return m * r**2 / (m * r**2 + Ib)

    def plate_limit(self, margin: float = PLATE_MARGIN) -> float:
        """Largest allowed ``|x|, |y|`` of the ball's centre [m]: ``l_p/2 - r - margin``."""
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0 m, got {margin}")
        return float(self.param("l_p") / 2 - self.param("r") - margin)

    def decoupling_floor(self, fraction: float = 0.25) -> float:
        """Floor on ``|E_ii|``: ``fraction`` of its operating-point value ``calE g`` [m/(s^2 rad)]."""
        if not 0 < fraction < 1:
            raise ValueError(f"fraction must be in (0, 1), got {fraction}")
        return float(fraction * self.inertia_ratio * self.param("g"))

    def check_on_plate(self, path, t, margin: float = PLATE_MARGIN) -> float:
        """Refuse a path of the ball that leaves ``|x|, |y| < l_p/2 - r - margin`` on ``[t[0], t[-1]]``.

        The path is evaluated on ``t`` and on a grid of at least 20 points per second of the horizon,
        so a grid that is too coarse cannot hide an excursion.

        Parameters
        ----------
        path : dynagen.trajectories.Path
            Ball position (x, y) [m].
        t : array_like
            The run's time grid [s].
        margin : float
            Clearance from the plate's edge [m].

        Returns
        -------
        float
            The largest ``|y_d|`` found [m].

        Raises
        ------
        ReferenceOffPlate
            Naming the first time and the coordinate that reach the limit.
        """
        t = np.asarray(t, dtype=float).ravel()
        dense = np.linspace(t[0], t[-1], max(2, int(20 * (t[-1] - t[0])) + 1))
        grid = np.union1d(t, dense)
        pos = path.evaluate(grid, 0)[0]
        if pos.shape[1] != 2:
            raise ValueError(f"a ball-and-plate path has 2 coordinates (x, y), {path.name!r} has {pos.shape[1]}")
        limit = self.plate_limit(margin)
        bad = ~(np.abs(pos) < limit)
        if bad.any():
            k = int(np.argmax(bad.any(axis=1)))
            c = int(np.argmax(bad[k]))
            raise ReferenceOffPlate(
                f"reference {path.name!r} leaves the plate at t = {grid[k]:.3f} s: {'xy'[c]} = {pos[k, c]:+.4f} m, "
                f"beyond the limit |{'xy'[c]}| < {limit:.4f} m (l_p/2 - r - margin, margin {margin:g} m)"
            )
        return float(np.abs(pos).max())
