"""The course's own material: the slides' paths and the readings this project chose for them.

Nothing below this module (the library, the systems' runtime) imports it. It holds

* the Delta robot's references of the slides' section "Control" as printed (:data:`SLIDE_PATHS`), the
  point-to-point move (:data:`REST_POINT`, :data:`GOAL_POINT`, :func:`point_to_point`), the circle at
  the height used here (:func:`slide_circle_z`, :func:`slide_circle`, with the evidence of
  :func:`slide_path_checks`) and the figure-eight (:func:`slide_figure_eight`);
* the ball-and-plate references the experiments track (:func:`circle_reference`,
  :func:`figure_eight_reference`): the slides show their plots but give no numbers.
"""

from __future__ import annotations

import casadi
import numpy as np

from ..systems.delta.robot import DeltaRobot
from ..trajectories import Path, quintic, sinusoids, step

__all__ = [
    "REST_POINT", "GOAL_POINT", "SLIDE_PATHS", "slide_path_checks", "point_to_point", "slide_circle_z",
    "slide_circle", "slide_figure_eight", "circle_reference", "figure_eight_reference", "CIRCLE_Z", "CIRCLE_READING",
]

#: Rest pose [m]: the platform on the base's axis at z = -0.3, the height of the slides' point-to-point goal and
#: of the figure-eight's centre; q = 0.28890 rad (16.55 deg) on every joint, far from any singularity.
REST_POINT = (0.0, 0.0, -0.3)
#: The slides' point-to-point goal [m] ("PD with gravity compensation").
GOAL_POINT = (0.0, 0.3, -0.3)


# =========================================================================== the Delta robot
def _circle(t, z=-0.03):
    w = 0.23
    return np.stack([0.08 * np.cos(w * t), 0.08 * np.sin(w * t), np.full_like(t, z)], axis=-1)


def _eight(t, ay=0.64, z0=-0.3):
    w = 0.23
    return np.stack([0.08 * np.cos(w * t), ay * np.sin(w * t) * np.cos(w * t), 0.02 * np.cos(20 * t) + z0], axis=-1)


#: The slides' Cartesian references (section "Control"), as printed. Times cover one period of the slow motion.
SLIDE_PATHS = {
    "point-to-point goal": {"formula": "Goal = (0, 0.3, -0.3)", "t": np.array([0.0]),
                            "X": lambda t: np.array([[0.0, 0.3, -0.3]])},
    "circle": {"formula": "(0.08 cos 0.23t, 0.08 sin 0.23t, -0.03)", "t": np.linspace(0, 2 * np.pi / 0.23, 2001),
               "X": _circle},
    "figure-eight": {"formula": "(0.08 cos 0.23t, 0.64 sin 0.23t cos 0.23t, 0.02 cos 20t - 0.3)",
                     "t": np.linspace(0, 2 * np.pi / 0.23, 8001), "X": _eight},
}


def _path_summary(robot, t, X, volume=None):
    """Reachability evidence for a sampled path: worst chain, shortfall, joint span, singularity, alpha-shape."""
    _, margin, _, _ = robot.inverse_kinematics_margins(X)
    reach = robot.reachable(X)
    k = int(np.argmin(margin.min(axis=-1)))
    worst_chain = int(np.argmin(margin[k])) + 1
    out = {
        "samples": int(len(t)),
        "reachable": bool(reach.all()),
        "unreachable_samples": int((~reach).sum()),
        "min_margin_m": float(margin.min()),
        "min_margin_per_chain_m": [float(v) for v in margin.min(axis=0)],
        "worst": {"t": float(t[k]), "X": [float(v) for v in X[k]], "chain": worst_chain,
                  "margin_m": float(margin[k, worst_chain - 1])},
        "failing_chains": sorted({int(c) + 1 for c in np.argwhere(robot.failing_chains(X))[:, 1]}),
    }
    if reach.all():
        q = robot.numpy.inverse_kinematics(X, robot.params)
        s_X, s_q = robot.singularity_measures(q, X)
        out["joint_span_deg"] = [float(np.degrees(q.min())), float(np.degrees(q.max()))]
        out["in_joint_range"] = bool(robot.within_joint_range(q).all())
        out["min_s_X"], out["min_s_q"] = float(s_X.min()), float(s_q.min())
    if volume is not None:
        from dynagen.workspace import check_path

        if len(t) > 1:
            chk = check_path(t, X, volume.shape)
            out["alpha_shape"] = {"ok": chk.ok, "reason": chk.reason, "time": chk.time,
                                  "min_distance_m": chk.min_distance, "message": chk.message()}
        else:
            d = float(volume.shape.distance_to_boundary(X)[0])
            out["alpha_shape"] = {"ok": d >= 0, "reason": None if d >= 0 else "outside", "time": None,
                                  "min_distance_m": d, "message": f"signed distance to the boundary {d:.4g} m"}
        out["in_working_volume_exact"] = bool(robot.in_working_volume(X, volume.joint_range, volume.tol).all())
    return out


def _nearest_z(accept, xy_path, z_bad, z_good, iters=60):
    """The z nearest ``z_bad`` (towards ``z_good``) at which ``accept(X).all()`` holds for the horizontal
    path ``xy_path`` (N, 2), by bisection; ``z_good`` must be accepted and ``z_bad`` not."""
    worst = [0]

    def ok(zz):
        X = np.column_stack([xy_path, np.full(len(xy_path), zz)])
        # The point that failed last is the likeliest to fail again: tried alone first, it settles about half
        # of the bisection's steps at the cost of one point; the answer is the same.
        if not np.all(accept(X[worst[0]:worst[0] + 1])):
            return False
        good = np.asarray(accept(X))
        if good.all():
            return True
        worst[0] = int(np.argmin(good))
        return False
    if not ok(z_good) or ok(z_bad):
        raise ValueError(f"bisection needs an accepted z_good={z_good} and a rejected z_bad={z_bad}")
    for _ in range(iters):
        mid = 0.5 * (z_bad + z_good)
        z_bad, z_good = (z_bad, mid) if ok(mid) else (mid, z_good)
    return z_good


def slide_path_checks(robot=None, volume=None) -> list:
    """Are the slides' three references reachable? Evidence per path, and a proposed reading where not.

    Parameters
    ----------
    robot : DeltaRobot, optional
        Default Table 1.
    volume : WorkingVolume, optional
        If given, each path is also checked against the alpha-shape (``check_path``) and the exact
        working-volume test.

    Returns
    -------
    list of dict
        One per path: ``name``, ``formula``, the summary (``reachable``, ``min_margin_m``, ``worst``
        with the chain and time, ``failing_chains``, joint span, singularity measures, alpha-shape check)
        and, for an unreachable path, ``proposals``: readings that make it reachable, each with its own
        summary.
    """
    robot = DeltaRobot() if robot is None else robot
    return [_slide_path_check(robot, name, volume) for name in SLIDE_PATHS]


def _slide_path_check(robot, name, volume=None) -> dict:
    """The entry of :func:`slide_path_checks` for one of the slides' paths."""
    spec = SLIDE_PATHS[name]
    t = spec["t"]
    X = spec["X"](t)
    entry = {"name": name, "formula": spec["formula"], **_path_summary(robot, t, X, volume)}
    if name == "circle" and not entry["reachable"]:
        z_bad = float(X[0, 2])
        z_reach = _nearest_z(robot.reachable, X[:, :2], z_bad, -0.3)
        z_volume = _nearest_z(robot.in_working_volume, X[:, :2], z_bad, -0.3)
        entry["proposals"] = [
            {"reading": "z = -0.3 (a dropped digit: -0.03 for -0.30)",
             "formula": "(0.08 cos 0.23t, 0.08 sin 0.23t, -0.3)",
             "why": "the point-to-point goal and the figure-eight are centred at z = -0.3",
             **_path_summary(robot, t, _circle(t, -0.3), volume)},
            {"reading": f"nearest z inside the working volume, z = {z_volume:.4f} m",
             "formula": f"(0.08 cos 0.23t, 0.08 sin 0.23t, {z_volume:.4f})",
             "why": "the smallest change of z that keeps the circle in the working volume (the robot's joint box "
                    "and singularity threshold warn_tol, as in DeltaRobot.working_volume)",
             **_path_summary(robot, t, _circle(t, z_volume), volume)},
            {"reading": f"nearest reachable z = {z_reach:.4f} m",
             "formula": f"(0.08 cos 0.23t, 0.08 sin 0.23t, {z_reach:.4f})",
             "why": "the smallest change of z that closes every chain; on the boundary of reach (a serial "
                    "singularity), so not usable as a reference",
             **_path_summary(robot, t, _circle(t, z_reach), None)},
        ]
    return entry


def point_to_point(kind: str = "quintic", start=REST_POINT, goal=GOAL_POINT, duration: float = 1.0) -> Path:
    """The slides' point-to-point move to ``goal``: a set-point ``"step"`` or a rest-to-rest ``"quintic"``.

    Parameters
    ----------
    kind : {"step", "quintic"}
    start, goal : array_like, shape (3,)
        Platform points [m]; ``start`` matters only for the quintic (the step starts wherever the robot is).
    duration : float
        Duration of the quintic move [s].
    """
    if kind == "step":
        return step(goal, name="step")
    if kind == "quintic":
        return quintic(start, goal, duration, name="quintic")
    raise ValueError(f"kind must be 'step' or 'quintic', got {kind!r}")


def slide_circle_z(robot: DeltaRobot | None = None):
    """The height of the slides' circle as used here, with the reading's name and the evidence.

    The printed z = -0.03 m is out of reach for every chain (by 0.145 m). Among the readings that
    :func:`slide_path_checks` proposes, the one nearest to the printed value that is reachable, inside the
    robot's joint box and at least the robot's ``warn_tol`` from any singularity is used: "nearest z inside
    the working volume", z = -0.2120 m for Table 1 with the default box and tolerances. There the circle
    touches the box's lower bound, -45 deg (an assumption of this project, :data:`dynagen.systems.delta.JOINT_RANGE`), on each
    joint in turn, so another box moves it. (The nearest merely reachable z = -0.1946 m lies on the boundary
    of reach, a serial singularity where J^-1 does not exist; z = -0.3, the dropped-digit reading, is
    farther.)

    Everything the reading depends on (parameters, ``warn_tol``, ``singular_tol``, the joint box) is read
    from ``robot`` itself on every call; nothing is cached, so a caller that needs the reading twice keeps it
    (each call searches the joint box again).

    Returns
    -------
    (z [m], reading : str, evidence : dict)
    """
    robot = DeltaRobot() if robot is None else robot
    circ = _slide_path_check(robot, "circle")
    if circ["reachable"]:
        return float(circ["worst"]["X"][2]), "as printed", circ
    usable = [p for p in circ.get("proposals", [])
              if p["reachable"] and p.get("in_joint_range", False)
              and min(p["min_s_X"], p["min_s_q"]) >= robot.warn_tol]
    if not usable:
        raise ValueError("the slides' circle is out of reach and slide_path_checks proposes no reading that is "
                         f"reachable, inside the joint box {np.degrees(robot.joint_range).round(4).tolist()} deg "
                         f"and at least warn_tol = {robot.warn_tol:g} from a singularity")
    z_printed = -0.03
    best = min(usable, key=lambda p: abs(float(p["worst"]["X"][2]) - z_printed))
    return float(best["worst"]["X"][2]), best["reading"], circ


#: The circle's height the experiments run: the printed -0.03 m read as -0.30 m (a dropped digit).
CIRCLE_Z = -0.3

#: Why (the experiments' texts and the errata quote it).
CIRCLE_READING = (
    "the printed z = -0.03 m read as z = -0.30 m, a dropped digit: the one-character slip that makes the circle "
    "reachable, and the height of the slides' own goal (0, 0.3, -0.3) and of the figure-eight's centre, so the "
    "three paths share one working plane; there the circle keeps 10 cm of reach margin. The other candidate, the "
    "height nearest the printed value inside the working volume, keeps 20 um of clearance to the volume's boundary "
    "and touches the joint box: no height to run four controllers on (the workspace experiment reports it, and "
    "the computed-torque experiment runs there too)"
)


def slide_circle(z: float | None = None, robot: DeltaRobot | None = None) -> Path:
    """The slides' circle (0.08 cos 0.23t, 0.08 sin 0.23t, z); default z from :func:`slide_circle_z`."""
    if z is None:
        z = slide_circle_z(robot)[0]
    z = float(z)
    return Path("circle", lambda t: casadi.vertcat(0.08 * casadi.cos(0.23 * t), 0.08 * casadi.sin(0.23 * t),
                                                   z + 0 * t),
                f"circle of radius 0.08 m at z = {z} m, 0.23 rad/s", 2 * np.pi / 0.23)


def slide_figure_eight() -> Path:
    """The slides' figure-eight (0.08 cos 0.23t, 0.64 sin 0.23t cos 0.23t, 0.02 cos 20t - 0.3), as printed."""
    return Path("figure8", lambda t: casadi.vertcat(0.08 * casadi.cos(0.23 * t),
                                                    0.64 * casadi.sin(0.23 * t) * casadi.cos(0.23 * t),
                                                    0.02 * casadi.cos(20.0 * t) + -0.3),
                "figure-eight (0.08 cos 0.23t, 0.64 sin 0.23t cos 0.23t, 0.02 cos 20.0t + -0.3) m", 2 * np.pi / 0.23)


# =========================================================================== the ball and plate
def circle_reference(radius: float = 0.15, period: float = 5.0, center=(0.0, 0.0)) -> Path:
    """Counter-clockwise circle ``(cx + R cos wt, cy + R sin wt)``, w = 2 pi / period, starting at (cx + R, cy).

    Default radius 0.15 m and period 5 s: the slides give no numbers; this keeps the ball well inside
    ``|x|, |y| < l_p/2 - r - 0.02 m`` = 0.27 m.
    """
    w = 2 * np.pi / period
    return sinusoids((float(center[0]), float(center[1])), [[(radius, w, np.pi / 2)], [(radius, w, 0.0)]],
                     "circle", f"circle of radius {radius:g} m about ({center[0]:g}, {center[1]:g}) m, period "
                               f"{period:g} s", period)


def figure_eight_reference(ax: float = 0.2, ay: float = 0.1, period: float = 8.0, center=(0.0, 0.0)) -> Path:
    """Figure eight (1:2 Lissajous, the slides' "infinity") ``(cx + ax sin wt, cy + ay sin 2wt)``."""
    w = 2 * np.pi / period
    return sinusoids((float(center[0]), float(center[1])), [[(ax, w, 0.0)], [(ay, 2 * w, 0.0)]], "figure-eight",
                     f"figure eight {ax:g} m x {ay:g} m about ({center[0]:g}, {center[1]:g}) m, period {period:g} s",
                     period)
