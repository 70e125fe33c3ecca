"""What a simulation gives back, whichever backend ran it: one result type for a run, one for a batch.

Every runner of :mod:`dynagen.backends.registry` returns these; :mod:`dynagen.simulate` re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DynagenError
from ..metrics import time_rms
from .registry import DEFAULT

__all__ = ["SimulationError", "SimulationResult", "BatchResult", "settling_time"]


class SimulationError(DynagenError, RuntimeError):
    """The simulation diverged or the integrator failed; the message names the time."""


@dataclass
class SimulationResult:
    """A simulated trajectory.

    Attributes
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (N, nx)
        Plant states.
    u : ndarray, shape (N, nu)
        Inputs applied, evaluated on the grid.
    z : ndarray, shape (N, nz)
        Controller states (empty columns for static laws).
    backend : str
        The entry of :data:`dynagen.backends.registry.BACKENDS` that ran it (the fallback's, when the one
        asked for could not run here).
    wall_time : float
        Seconds spent integrating (excluding graph construction).
    info : dict
        Integrator statistics.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    z: np.ndarray
    backend: str
    wall_time: float
    info: dict = field(default_factory=dict)
    y: np.ndarray | None = None
    y_ref: np.ndarray | None = None

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return float(self.t[-1] - self.t[0]) / max(self.wall_time, 1e-12)

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``y - y_ref`` (N, ny) of a :func:`~dynagen.simulate.track` run."""
        if self.y is None or self.y_ref is None:
            raise AttributeError("this result has no tracked output: it comes from simulate(), not track()")
        return self.y - self.y_ref

    @property
    def error_norm(self) -> np.ndarray:
        """``|y - y_ref|`` (N,) of a :func:`~dynagen.simulate.track` run."""
        return np.linalg.norm(self.error, axis=1)

    def metrics(self, *, transient: float = 0.0, settle_tol: float | None = None) -> dict:
        """Tracking figures of a :func:`~dynagen.simulate.track` run, in the output's units.

        Parameters
        ----------
        transient : float
            RMS and max are taken over ``t >= t[0] + transient`` [s]; the RMS is a time average over that
            window (trapezoid on the grid, :func:`dynagen.metrics.time_rms`), not a mean over samples.
        settle_tol : float, optional
            Also the settling time: the last time ``|y - y_ref|`` exceeds it [s] (NaN if not settled).

        Returns
        -------
        dict
            ``rms_error``, ``max_error``, ``final_error``, ``peak_input`` (max |u|), ``real_time_factor``
            and, with ``settle_tol``, ``settling_time``.
        """
        err = self.error_norm
        keep = self.t >= self.t[0] + transient
        t0 = self.t[0] + transient
        if not t0 < self.t[-1]:
            raise ValueError(f"transient {transient:g} s leaves no window of the run [{self.t[0]:g}, {self.t[-1]:g}] s")
        out = {"rms_error": time_rms(self.t, err, (t0, self.t[-1])), "max_error": float(err[keep].max()),
               "final_error": float(err[-1]), "peak_input": float(np.abs(self.u).max()) if self.u.size else 0.0,
               "real_time_factor": self.real_time_factor}
        if settle_tol is not None:
            out["settling_time"] = settling_time(self.t, err, settle_tol)
        return out


def settling_time(t, err, tol) -> float:
    """Last time ``err`` exceeds ``tol`` (the time from which it stays within), ``t[0]`` if never; NaN if it
    has not settled by the end."""
    t, err = np.asarray(t), np.asarray(err)
    out = np.flatnonzero(err > tol)
    if out.size == 0:
        return float(t[0])
    if out[-1] == t.size - 1:
        return float("nan")
    return float(t[out[-1] + 1])


@dataclass
class BatchResult:
    """Many closed-loop runs on one time grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
    x : ndarray, shape (B, N, nx)
        Plant states of each run.
    z : ndarray, shape (B, N, nz)
        Controller states of each run.
    params : ndarray, shape (B, n_params)
        The plant parameters each run used.
    ok : ndarray of bool, shape (B,)
        Runs that stayed finite and below ``max_state``.
    wall_time : float
    u : ndarray, shape (B, N, nu), or None
        The controller's input along each run, where the backend computes it with the run (RODAS4); None
        for the CVODES backends.
    backend : str
        The entry of :data:`dynagen.backends.registry.BACKENDS` that ran it.
    """

    t: np.ndarray
    x: np.ndarray
    z: np.ndarray
    params: np.ndarray
    ok: np.ndarray
    wall_time: float
    u: np.ndarray | None = None
    backend: str = DEFAULT
