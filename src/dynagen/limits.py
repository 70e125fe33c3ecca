"""Joint limits of a model and the check of a motion against them.

A model derived from a robot description carries ``JOINT_LIMITS`` in its generated module (position,
velocity and effort per joint, ``None`` where the description gives none). :func:`check_joint_motion`
refuses a motion that leaves them, naming the first violation in time; the joint-space laws call it
on their reference before a run (:meth:`dynagen.control.Controller.check_tracking`), so a path outside
the plant's limits is refused rather than simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import DynagenError

__all__ = ["LimitError", "JointLimits", "MotionCheck", "joint_limits", "check_joint_motion"]


class LimitError(DynagenError, ValueError):
    """A motion that leaves a model's joint position, velocity or effort limits (the first violation named)."""


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits; ``nan`` where the description gives none.

    Attributes
    ----------
    lower, upper : ndarray (n,)
        Position limits [rad] or [m].
    velocity : ndarray (n,)
        Speed limits [rad/s] or [m/s].
    effort : ndarray (n,)
        Torque or force limits [N m] or [N].
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class MotionCheck:
    """How close a motion comes to the limits: the largest fraction of each range used, per joint.

    ``position`` is the largest ``|q - centre| / half-range``, ``velocity`` and ``effort`` the largest
    ``|value| / limit`` (1 at a limit; ``nan`` where there is none or it was not checked).
    """

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def worst(self) -> float:
        """The largest fraction of any range used."""
        vals = np.concatenate([self.position, self.velocity, self.effort])
        return float(np.nanmax(vals)) if np.isfinite(vals).any() else float("nan")


def _none_to_nan(v) -> np.ndarray:
    return np.array([np.nan if x is None else float(x) for x in v])


def joint_limits(model) -> JointLimits | None:
    """The limits a model's generated module carries, or ``None`` if it carries none."""
    lim = getattr(model.numpy, "JOINT_LIMITS", None)
    if lim is None:
        return None
    return JointLimits(*(_none_to_nan(lim[k]) for k in ("lower", "upper", "velocity", "effort")))


def check_joint_motion(model, t, q, dq=None, tau=None, *, margin: float = 0.0) -> MotionCheck:
    """Refuse a motion that leaves ``model``'s joint limits; return how much of each range it uses.

    Parameters
    ----------
    model : dynagen.model.Model
        With ``JOINT_LIMITS`` in its generated module.
    t : array_like (N,)
    q, dq, tau : array_like (N, n)
        Positions, speeds and joint forces along the motion (``dq``, ``tau`` optional).
    margin : float
        Fraction of each range kept free (0.05: the motion may use 95 % of each).

    Raises
    ------
    LimitError
        Naming the first violation in time: the joint, the kind of limit, the time, the value and the
        allowed range.
    """
    L = joint_limits(model)
    if L is None:
        raise ValueError(f"{model.name} declares no joint limits (JOINT_LIMITS): derive it from a robot description")
    if not 0 <= margin < 1:
        raise ValueError(f"margin must be in [0, 1), got {margin!r}")
    t = np.asarray(t, float)
    names = model.orderings["q"]
    n = len(names)
    q = np.asarray(q, float)
    centre, half = (L.upper + L.lower) / 2, (L.upper - L.lower) / 2
    with np.errstate(invalid="ignore", divide="ignore"):
        pos = np.abs(q - centre) / half
    checks = [("position", pos, q, lambda j: f"[{L.lower[j] + margin * half[j]:.6g}, "
                                              f"{L.upper[j] - margin * half[j]:.6g}]")]
    used = {"position": np.nanmax(pos, axis=0) if len(q) else np.full(n, np.nan)}
    for kind, v, lim in (("velocity", dq, L.velocity), ("effort", tau, L.effort)):
        if v is None:
            used[kind] = np.full(n, np.nan)
            continue
        v = np.asarray(v, float)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.abs(v) / lim
        used[kind] = np.nanmax(frac, axis=0)
        checks.append((kind, frac, v, lambda j, lim=lim: f"|.| <= {(1 - margin) * lim[j]:.6g}"))
    first = None
    for kind, frac, v, allowed in checks:
        # A value that is not finite is past any limit: it is named as a violation, not skipped.
        bad = np.argwhere((np.nan_to_num(frac, nan=0.0) > 1 - margin + 1e-12) | ~np.isfinite(v))
        if bad.size:
            k, j = bad[np.argmin(bad[:, 0])]
            if first is None or t[k] < first[0]:
                first = (t[k], kind, j, v[k, j], allowed(j))
    if first is not None:
        tk, kind, j, val, allowed = first
        unit = model.units["q"][j] + ("/s" if kind == "velocity" else "")
        if kind == "effort":
            unit = "N m" if model.units["q"][j] == "rad" else "N"
        raise LimitError(f"{model.name}: joint {names[j]} leaves its {kind} limit at t = {tk:.4g} s: {val:.6g} {unit}, "
                         f"allowed {allowed}" + (f" ({margin:.0%} of each range kept free)" if margin else ""))
    return MotionCheck(used["position"], used["velocity"], used["effort"])
