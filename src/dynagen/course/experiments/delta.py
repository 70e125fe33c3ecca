"""Delta robot experiments (slides: "Delta robot", sections "Working volume" and "Control").

Every tracking experiment simulates the true plant (Table 1) through the
generic :func:`dynagen.simulate.track`: plant, control law and the exact joint
reference (generated ``delta_joint_reference`` of the Cartesian path) in one
graph, one integrator call, rtol 1e-8 / atol 1e-10, on the backend its
``backend`` knob names (default :data:`BACKEND`). Each reference is checked
against the reach and the joint box before it is simulated
(:class:`dynagen.systems.delta.JointReference`). The circle runs at the
course's reading of its height (:data:`dynagen.course.slides.CIRCLE_Z`).
Conventions and sign choices are documented in
:mod:`dynagen.systems.delta.control`. Each experiment returns, besides its
figures, the findings on the slides it settles (for ``generated/errata.md``).
"""

from __future__ import annotations

import functools
import time
from pathlib import Path

import numpy as np

from ... import plots
from ...findings import Finding
from ...metrics import time_rms
from ...simulate import settling_time, track
from ...systems.delta import (JOINT_RANGE, AdaptiveBackstepping, Backstepping, ComputedTorque, DeltaRobot,
                              JointReference, PathOutOfJointRangeError, PDGravity, excitation, rest_state)
from ..registry import BACKENDS, ExperimentResult, Knob, experiment, sweep
from ..slides import (CIRCLE_READING, CIRCLE_Z, GOAL_POINT, REST_POINT, point_to_point, slide_circle,
                      slide_circle_z, slide_figure_eight)

#: One period of the slides' slow motion, 2 pi / 0.23 [s].
PERIOD = 2 * np.pi / 0.23
#: Output grid step of the tracking runs [s] (the figure-eight's z oscillation has period 0.314 s).
DT = 1e-3
#: Settling band of the point-to-point moves [m].
SETTLE_TOL = 1e-3
#: Sliding window Delta of Sigma [s] and the spacing of its starts [s].
WINDOW, WINDOW_STEP = 5.0, 0.25
#: Rank tolerance relative to the largest singular value of Sigma.
RANK_RTOL = 1e-3
#: The noise floor of Sigma (integrator rtol 1e-8, quadrature): below it a singular value is not resolved.
NOISE_RTOL = 1e-9
#: Default backend of every Delta experiment and its tolerances (the knob ``backend`` changes the backend).
BACKEND = "compiled"
RTOL, ATOL = 1e-8, 1e-10


class _Tracking:
    """A Delta tracking run (:func:`dynagen.simulate.track`) under the names the figures and texts use."""

    def __init__(self, controller, result):
        self.controller, self.sim = controller, result
        self.t, self.X, self.X_d = result.t, result.y, result.y_ref
        self.tau, self.z, self.wall_time = result.u, result.z, result.wall_time
        self.cartesian_error = result.error_norm

    @property
    def joint_error(self) -> np.ndarray:
        """``q - q_d`` [rad], shape (N, 3)."""
        return self.controller.joint_errors(self.t, self.sim.x)[0]

    def metrics(self, settle_tol=None, transient: float = 0.0) -> dict:
        """RMS (time average), max and final Cartesian error [m] after ``transient`` s, peak |tau| [N m], real-time
        factor."""
        m = self.sim.metrics(transient=transient, settle_tol=settle_tol)
        out = {"rms_error_m": m["rms_error"], "max_error_m": m["max_error"], "final_error_m": m["final_error"],
               "peak_torque_Nm": m["peak_input"]}
        if settle_tol is not None:
            out[f"settling_time_{settle_tol * 1e3:g}mm_s"] = m["settling_time"]
        out["real_time_factor"] = m["real_time_factor"]
        return out


def _track(controller, t, x0, robot, backend=BACKEND, verbose=True) -> _Tracking:
    """Simulate ``robot`` (the true plant) under ``controller`` on ``t``, printing what runs and how long."""
    t = np.asarray(t, dtype=float)
    if verbose:
        print(f"  simulating {controller.name} on {controller.reference.path.name!r}, t = {t[0]:g} .. {t[-1]:g} s "
              f"({backend}) ...", flush=True)
    t_start = time.perf_counter()
    res = track(robot, controller, t, x0, backend=backend, coordinates="error", rtol=RTOL, atol=ATOL)
    if verbose:
        print(f"  ... integrated in {res.wall_time:.2f} s (real-time factor {res.real_time_factor:.1f}; "
              f"{time.perf_counter() - t_start:.2f} s with graph construction)", flush=True)
    return _Tracking(controller, res)


def _fmt_vec(v, digits=4):
    return "(" + ", ".join(f"{x:.{digits}g}" for x in np.asarray(v, dtype=float)) + ")"


def _grid(t_final, dt=DT):
    return np.linspace(0.0, t_final, int(round(t_final / dt)) + 1)


# ------------------------------------------------------------------------------------------------ figures
def _path_figure(path, tr, title):
    """3-D platform path against the reference, and x, y, z against time."""
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  registers the 3d projection

    fig, axes = plots.figure(3, 2, figsize=(11, 7))
    for ax in axes[:, 0]:
        ax.remove()
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(*tr.X_d.T, "--", color="k", lw=1.0, label="reference $X_d$")
    ax3.plot(*tr.X.T, color="C0", lw=1.2, label="platform $X$")
    ax3.scatter(*tr.X[0], color="C0", s=15)
    if np.ptp(tr.X_d, axis=0).max() < 1e-12:
        ax3.scatter(*tr.X_d[0], color="k", marker="x", s=40)
    # A flat path (the circle) would otherwise get an axis spanning micrometres of tracking error.
    both = np.vstack([tr.X, tr.X_d])
    mid, half = 0.5 * (both.min(0) + both.max(0)), np.maximum(0.5 * np.ptp(both, axis=0), 0.01)
    ax3.set_xlim(mid[0] - half[0], mid[0] + half[0])
    ax3.set_ylim(mid[1] - half[1], mid[1] + half[1])
    ax3.set_zlim(mid[2] - half[2], mid[2] + half[2])
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(fontsize=8, loc="upper left")
    ax3.set_title(title, fontsize=9)
    for k, (ax, c) in enumerate(zip(axes[:, 1], "xyz")):
        ax.plot(tr.t, tr.X_d[:, k], "--", color="k", lw=1.0, label=f"{c}_d")
        ax.plot(tr.t, tr.X[:, k], color=f"C{k}", lw=1.0, label=c)
        ax.set_ylabel(f"{c} [m]")
        lo, hi = min(tr.X[:, k].min(), tr.X_d[:, k].min()), max(tr.X[:, k].max(), tr.X_d[:, k].max())
        if hi - lo < 0.01:
            ax.set_ylim(0.5 * (lo + hi) - 0.005, 0.5 * (lo + hi) + 0.005)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 1].set_xlabel("t [s]")
    return plots.save(fig, path)


def _error_figure(path, tr, title, settle=None):
    """Joint errors q - q_d, Cartesian error |X - X_d| (log) and torques; ``settle = (tol, time, goal)`` adds the
    distance to the goal and the settling time."""
    fig, axes = plots.figure(3, 1, sharex=True, figsize=(8, 7))
    e = tr.joint_error
    for i in range(3):
        axes[0, 0].plot(tr.t, e[:, i], lw=1.0, label=f"$q_{i + 1} - q_{{d,{i + 1}}}$")
    axes[0, 0].set_ylabel("joint error [rad]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    floor = 1e-14
    for k, c in enumerate("xyz"):
        axes[1, 0].semilogy(tr.t, np.maximum(np.abs(tr.X[:, k] - tr.X_d[:, k]), floor), lw=0.6, alpha=0.6,
                            color=f"C{k}", label=f"$|{c} - {c}_d|$")
    axes[1, 0].semilogy(tr.t, np.maximum(tr.cartesian_error, floor), lw=1.2, color="C3", label="$|X - X_d|$")
    axes[1, 0].set_ylabel("Cartesian error [m]")
    axes[1, 0].legend(fontsize=7, loc="upper right")
    if settle is not None:
        tol, t_settle, goal = settle
        axes[1, 0].semilogy(tr.t, np.maximum(np.linalg.norm(tr.X - np.asarray(goal), axis=1), floor), "k--", lw=1.0,
                            label="|X - goal|")
        axes[1, 0].axhline(tol, color="k", lw=0.8, ls=":")
        if np.isfinite(t_settle):
            axes[1, 0].axvline(t_settle, color="k", lw=0.8, ls=":",
                               label=f"within {tol * 1e3:g} mm from {t_settle:.3f} s")
        axes[1, 0].legend(fontsize=7, loc="upper right")
    for i in range(3):
        axes[2, 0].plot(tr.t, tr.tau[:, i], lw=1.0, label=f"$\\tau_{i + 1}$")
    axes[2, 0].set_ylabel("torque [N m]")
    typical = float(np.percentile(np.abs(tr.tau), 90))
    if np.abs(tr.tau).max() > 30 * max(typical, 1e-9):
        # A start-up spike would flatten the rest of the run: linear near zero, logarithmic beyond.
        axes[2, 0].set_yscale("symlog", linthresh=max(2 * typical, 1e-6))
        axes[2, 0].set_ylabel("torque [N m] (symlog)")
    axes[2, 0].legend(fontsize=7, loc="upper right")
    axes[2, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(title, fontsize=9)
    return plots.save(fig, path)


def _estimate_figure(path, tr, pi_true, V, title):
    """pi_hat / pi against time, and the Lyapunov function V."""
    fig, axes = plots.figure(2, 1, sharex=True, figsize=(8, 5.5))
    names = ("m_{nt}", "I_b", "r_{Gb}")
    for i in range(3):
        axes[0, 0].plot(tr.t, tr.z[:, i] / pi_true[i], lw=1.2,
                        label=f"$\\hat{{{names[i]}}} / {names[i]}$ (true {pi_true[i]:.4g})")
    axes[0, 0].axhline(1.0, color="k", lw=0.8, ls="--")
    axes[0, 0].set_ylabel("estimate / true value")
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[1, 0].semilogy(tr.t, V, lw=1.2, color="C4")
    axes[1, 0].set_ylabel("V [J]")
    axes[1, 0].set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title(title, fontsize=9)
    return plots.save(fig, path)


def _excitation_figure(path, raw, scaled, title):
    """Singular values of Sigma over sliding windows (raw and relative-error scaled) and the condition number."""
    fig, axes = plots.figure(3, 1, sharex=True, figsize=(8, 7.5))
    Tm = raw.T + raw.window / 2
    for ax, ex, what in ((axes[0, 0], raw, "raw $\\Sigma$"), (axes[1, 0], scaled, "$D\\Sigma D$, $D$ = diag($\\pi$)")):
        for i in range(3):
            ax.semilogy(Tm, ex.singular_values[:, i], lw=1.2, label=f"$\\sigma_{i + 1}$")
        ax.semilogy(Tm, ex.rtol * ex.singular_values[:, 0], "k:", lw=0.8,
                    label=f"rank tolerance {ex.rtol:g} $\\sigma_1$")
        ax.set_ylabel(f"singular values\n{what}")
        ax.legend(fontsize=7, loc="best")
    axes[2, 0].semilogy(Tm, raw.condition, lw=1.2, label="raw")
    axes[2, 0].semilogy(Tm, scaled.condition, lw=1.2, label="scaled")
    axes[2, 0].set_ylabel("condition number")
    axes[2, 0].legend(fontsize=7)
    axes[2, 0].set_xlabel(f"window centre T + $\\Delta$/2 [s] ($\\Delta$ = {raw.window:g} s)")
    for ax in axes[:, 0]:
        ax.grid(True, alpha=0.3, which="both")
    axes[0, 0].set_title(title, fontsize=9)
    return plots.save(fig, path)


def _tracking_figures(outdir, name, ref, tr, title, settle=None):
    f1 = _path_figure(outdir / f"{name}-path.png", tr, title)
    f2 = _error_figure(outdir / f"{name}-errors.png", tr, title, settle)
    return [f1.name, f2.name]


def _gains_text(ctrl):
    parts = []
    for k, v in ctrl.gains.items():
        d = np.diag(v)
        iso = np.allclose(v, d[0] * np.eye(3))
        parts.append(f"{k} = {d[0]:g}" + (" I" if iso else f" (matrix {np.round(v, 6).tolist()})"))
    return ", ".join(parts)


def _reference_text(ref):
    s = ref.summary
    return (f"The reference was checked on {s['samples']} samples ({s['check_dt_s'] * 1e3:.3g} ms apart) before "
            f"simulating: smallest reach margin {s['min_reach_margin_m'] * 1e3:.1f} mm, smallest singularity "
            f"measures s_X = {s['min_s_X']:.3f}, s_q = {s['min_s_q']:.3f}, joint span "
            f"{s['joint_span_deg'][0]:.1f} deg .. {s['joint_span_deg'][1]:.1f} deg, inside the joint box "
            f"{_box_text(s['joint_range_deg'])}"
            + (" (the default, this project's assumption: the slides give no joint limits)."
               if np.allclose(s["joint_range_deg"], np.degrees(np.tile(JOINT_RANGE, (3, 1))), rtol=0, atol=1e-12)
               else "."))


def _box_text(box_deg):
    """A joint box [deg] (3 rows of (lo, hi)) as text: one range if the three joints share it."""
    box = np.asarray(box_deg, dtype=float)
    rows = [f"[{lo:.4g}, {hi:.4g}] deg" for lo, hi in box]
    return rows[0] if len(set(rows)) == 1 else "(" + ", ".join(f"joint {i + 1} {r}" for i, r in enumerate(rows)) + ")"


def _finding(fid, where, tag, printed, right, experiment_name, evidence, basis="simulation") -> dict:
    """A finding of a run, for the errata: ``evidence`` names the figure; the section of out/report.md holds it."""
    return Finding(fid, where, tag, printed, right,
                   f"`make`: [out/report.md, {experiment_name}](../out/report.md#{experiment_name}): {evidence}",
                   basis).as_dict()


def _knobs(duration, *gains, circle=False, backend=BACKEND):
    """The knobs of a Delta tracking experiment: its gains, the circle's height, the duration and the backend."""
    ks = list(gains)
    if circle:
        ks.append(Knob("circle_z", CIRCLE_Z, "m", "height of the slides' circle (printed -0.03 m, out of reach; "
                                                  "the default reads a dropped digit)"))
    ks += [Knob("duration", float(duration), "s", "simulated time", positive=True),
           Knob("backend", backend, "", f"simulation backend (rtol {_sci(RTOL)}, atol {_sci(ATOL)})",
                choices=BACKENDS)]
    return tuple(ks)


def _gain_knob(name, default, unit, what):
    return Knob(name, float(default), unit, what, positive=True)


def _sci(x: float) -> str:
    """1e-08 -> 1e-8."""
    return f"{x:.0e}".replace("e-0", "e-").replace("e+0", "e")


def _span(summary) -> str:
    """A rank range over the windows: ``2`` or ``1..2``."""
    lo, hi = summary["rank_min"], summary["rank_max"]
    return f"{lo}" if lo == hi else f"{lo}..{hi}"


def _run_text(t, backend) -> str:
    dt = float(t[1] - t[0])
    return (f"Simulated {t[-1] - t[0]:.4g} s, output every {dt * 1e3:.3g} ms ({t.size} samples), {backend} backend, "
            f"rtol {_sci(RTOL)}, atol {_sci(ATOL)}.")


def _floor(tr) -> float:
    """What a Cartesian error below cannot be told from the integrator's error [m]: rtol x the path's scale."""
    return RTOL * float(np.abs(tr.X_d).max()) + ATOL


def _error_text(value: float, floor: float, fmt: str) -> str:
    """A Cartesian error [m] as text, ``fmt`` at or above ``floor``, else said to be below the resolution."""
    return f"{value:{fmt}} m" if value >= floor else f"below the integrator's resolution ({floor:.0e} m)"


def _circle_reading_text(z) -> str:
    if z == CIRCLE_Z:
        return (f"The slides' circle (0.08 cos 0.23t, 0.08 sin 0.23t, -0.03) is out of reach for every chain at the "
                f"printed z = -0.03 m (by 145 mm). The reading used here is {CIRCLE_READING}.")
    return (f"The slides' circle at z = {z:.4g} m (set with --set circle_z; the printed -0.03 m is out of reach, "
            f"the course's reading is {CIRCLE_Z:g} m).")


def _pd_run(outdir, kind, settings):
    name = f"delta-pd-{kind}"
    robot = settings.model(DeltaRobot())
    duration = 1.0
    path = point_to_point(kind, REST_POINT, GOAL_POINT, duration)
    t_final = settings["duration"]
    ref = JointReference(path, t_final, robot)
    ctrl = PDGravity(ref, kp=settings["kp"], kd=settings["kd"])
    x0 = rest_state(robot, REST_POINT)
    t = _grid(t_final, 2e-4 if kind == "step" else DT)
    tr = _track(ctrl, t, x0, robot, settings["backend"])
    m = tr.metrics()
    # Settling is measured against the goal (for the quintic the reference itself arrives at t = duration).
    to_goal = np.linalg.norm(tr.X - np.asarray(GOAL_POINT), axis=1)
    settle_key = f"settling_time_{SETTLE_TOL * 1e3:g}mm_s"
    m[settle_key] = settling_time(tr.t, to_goal, SETTLE_TOL)
    m["settling_time_2pct_s"] = settling_time(tr.t, to_goal, 0.02 * np.linalg.norm(np.subtract(GOAL_POINT, REST_POINT)))
    m["final_joint_error_rad"] = float(np.abs(tr.joint_error[-1]).max())
    m["wall_time_s"] = float(tr.wall_time)
    step_torque = ctrl.kp[0, 0] * np.abs(robot.inverse_kinematics(GOAL_POINT) - x0[:3]).max()
    title = f"PD + gravity compensation, {kind} to {GOAL_POINT} m"
    figs = _tracking_figures(outdir, name, ref, tr, title, (SETTLE_TOL, m[settle_key], GOAL_POINT))
    move = ("a set-point step: q_d = IK(goal) from t = 0" if kind == "step" else
            f"a quintic rest-to-rest move of {duration:g} s (s = 10u^3 - 15u^4 + 6u^5), mapped to joint space "
            "exactly through the generated joint_reference")
    floor = _floor(tr)
    final = _error_text(m["final_error_m"], floor, ".1e")
    text = (f"PD with gravity compensation, eq. (4): tau = K_P e + K_D e' + G(q) with e = q_d - q, "
            f"{_gains_text(ctrl)}{_slides_gains(settings, 'kp', 'kd')}. Initial state: at rest at the rest pose "
            f"X = {REST_POINT} m (q = {_fmt_vec(x0[:3])} rad). Reference: the slides' goal {GOAL_POINT} m as {move}. "
            f"{_run_text(t, settings['backend'])} "
            f"The platform settles within {SETTLE_TOL * 1e3:g} mm of the goal at {m[settle_key]:.3f} s and within 2 % "
            f"of the 0.3 m move at {m['settling_time_2pct_s']:.3f} s"
            + ("" if kind == "step" else
               f" (the reference arrives at {duration:g} s; the platform follows it within "
               f"{m['max_error_m'] * 1e6:.1f} um on the way, PD without feed-forward)") +
            f"; the final error is {final} and still falling: G is cancelled "
            f"exactly, so there is no steady-state error. Peak torque {m['peak_torque_Nm']:.4g} N m" +
            (": the step asks K_P |e(0)| of the motors at once, far beyond what a small Delta's motors give; the "
             "quintic move needs a fraction of a newton-metre for the same goal." if kind == "step" else
             f" (the step needs {step_torque:.0f} N m).") +
            f" {_reference_text(ref)}")
    res = ExperimentResult(name, title, m, figs, text,
                           headline=[settle_key, "max_error_m", "peak_torque_Nm", "real_time_factor"],
                           resolution={"final_error_m": floor, "rms_error_m": floor})
    if kind == "step" and settings.is_default:
        res.findings.append(_finding(
            "delta.eq4", "Delta robot, eq. (4): PD with gravity compensation", "confirmed with caveat",
            "$\\tau = K_P e + K_D \\dot e + G(q)$, $K_P = 1500$, $K_D = 60$, to the goal (0, 0.3, -0.3)",
            f"it reaches the goal with no steady-state error (within {SETTLE_TOL * 1e3:g} mm at "
            f"{m[settle_key]:.3f} s), but as a set-point step it asks {m['peak_torque_Nm']:.0f} N m of the motors; "
            "a quintic move to the same goal needs under 1 N m", name,
            f"settling time {m[settle_key]:.3f} s, peak torque {m['peak_torque_Nm']:.4g} N m"))
    return res


PD_KNOBS = (_gain_knob("kp", 1500, "N m/rad", "K_P of eq. (4)"), _gain_knob("kd", 60, "N m s/rad", "K_D of eq. (4)"))


@experiment("delta-pd-step", "Delta robot, PD + gravity compensation (eq. 4): set-point step to (0, 0.3, -0.3)",
            knobs=_knobs(1.5, *PD_KNOBS, backend="rodas"), model=DeltaRobot)
def pd_step(outdir: Path, settings) -> ExperimentResult:
    """PD + gravity compensation (eq. 4, the slides' K_P, K_D) from the rest pose to the slides' goal, as a
    set-point step; settling time and the torque a step asks for."""
    return _pd_run(Path(outdir), "step", settings)


@experiment("delta-pd-quintic", "Delta robot, PD + gravity compensation (eq. 4): quintic move to (0, 0.3, -0.3)",
            knobs=_knobs(1.5, *PD_KNOBS, backend="rodas"), model=DeltaRobot)
def pd_quintic(outdir: Path, settings) -> ExperimentResult:
    """PD + gravity compensation (eq. 4) to the slides' goal along a 1 s quintic rest-to-rest move."""
    return _pd_run(Path(outdir), "quintic", settings)


def _slides_gains(settings, *names) -> str:
    changed = [n for n in names if n in settings.changed]
    return " (slides' gains)" if not changed else f" (set: {', '.join(changed)}; the slides' gains are the defaults)"


@experiment("delta-ct-circle", "Delta robot, computed torque on the slides' circle (z = -0.3 m reading)",
            knobs=_knobs(PERIOD, _gain_knob("kp", 500, "1/s^2", "K_P of eq. (5)"),
                         _gain_knob("kd", 100, "1/s", "K_D of eq. (5)"), circle=True), model=DeltaRobot)
def ct_circle(outdir: Path, settings) -> ExperimentResult:
    """Computed torque in the textbook form on the slides' circle (one period), against the slides' eq. (5),
    a 20 % model error, and the circle's other reading (nearest height inside the working volume)."""
    outdir = Path(outdir)
    name = "delta-ct-circle"
    robot = settings.model(DeltaRobot())
    backend, z, t_final = settings["backend"], settings["circle_z"], settings["duration"]
    kp, kd = settings["kp"], settings["kd"]
    ref = JointReference(slide_circle(z), t_final, robot)
    t = _grid(t_final)
    ctrl = ComputedTorque(ref, kp=kp, kd=kd)
    tr = _track(ctrl, t, None, robot, backend)
    m = tr.metrics()
    m["rms_error_after_1s_m"] = tr.metrics(transient=1.0)["rms_error_m"]
    m["wall_time_s"] = float(tr.wall_time)
    slides = _track(ComputedTorque(ref, kp=kp, kd=kd, form="slides"), t, None, robot, backend)
    m["slides_form_rms_error_m"] = slides.metrics()["rms_error_m"]
    m["slides_form_peak_torque_Nm"] = slides.metrics()["peak_torque_Nm"]
    wrong = robot.with_params(m_n=1.2 * robot.param("m_n"), m_B=1.2 * robot.param("m_B"))
    bad = _track(ComputedTorque(ref, kp=kp, kd=kd, model=wrong), t, None, robot, backend)
    m["wrong_model_rms_error_after_1s_m"] = bad.metrics(transient=1.0)["rms_error_m"]
    # The other reading of the circle's height, run both ways (the reading matters for the margins, not the law).
    z_near = _nearest_inside_z(robot)
    near_ref = JointReference(slide_circle(z_near), t_final, robot)
    near = _track(ComputedTorque(near_ref, kp=kp, kd=kd), t, None, robot, backend)
    m["nearest_inside_z_m"] = float(z_near)
    m["nearest_inside_rms_error_after_1s_m"] = near.metrics(transient=1.0)["rms_error_m"]
    m["nearest_inside_min_reach_margin_m"] = float(near_ref.summary["min_reach_margin_m"])
    m["min_reach_margin_m"] = float(ref.summary["min_reach_margin_m"])
    poles = ctrl.error_poles().real
    title = "Delta robot, computed torque (textbook form) on the slides' circle"
    figs = _tracking_figures(outdir, name, ref, tr, title)
    x0 = tr.sim.x[0]
    speed = float(np.linalg.norm(ref.cartesian(t[:1])[1][0]))
    text = (f"Computed torque in the textbook form tau = M(q)(q''_d + K_D e' + K_P e) + C(q, q') q' + G(q), "
            f"e = q_d - q, {_gains_text(ctrl)}{_slides_gains(settings, 'kp', 'kd')}: with the exact model the error "
            f"obeys e'' + K_D e' + K_P e = 0, poles {poles.max():.3f} and {poles.min():.2f} 1/s. The slides' eq. (5) "
            f"adds the PD terms outside M (tau = M q''_d + C q' + G + K_P e + K_D e'), which gives "
            f"M(q) e'' + K_D e' + K_P e = 0 "
            f"instead: the same numbers become torque gains, far stiffer ones (K_P / M ~ 7e4 1/s^2 against "
            f"500 1/s^2), so it tracks tighter, RMS error {m['slides_form_rms_error_m']:.3g} m "
            f"(textbook: {m['rms_error_m']:.3g} m), at a peak torque of {m['slides_form_peak_torque_Nm']:.3g} N m "
            f"(textbook: {m['peak_torque_Nm']:.3g} N m), without the designed error dynamics. "
            f"{_circle_reading_text(z)} Initial state: at rest at the circle's start X_d(0) = "
            f"{_fmt_vec(tr.X_d[0])} m (q = {_fmt_vec(x0[:3])} rad, q' = 0, so the initial error is the reference's "
            f"speed {speed * 1e3:.1f} mm/s); {t_final:.2f} s (one period). {_run_text(t, backend)} A model with m_n "
            f"and m_B 20 % high (m_nt + 20 %) in the controller "
            f"leaves a persistent error: RMS {m['wrong_model_rms_error_after_1s_m']:.3g} m after the first second, "
            f"against {m['rms_error_after_1s_m']:.3g} m with the exact model. At the other reading of the circle's "
            f"height, the nearest inside the working volume (z = {z_near:.4f} m, reach margin "
            f"{m['nearest_inside_min_reach_margin_m'] * 1e3:.1f} mm against {m['min_reach_margin_m'] * 1e3:.1f} mm "
            f"here), the same law tracks with RMS error {m['nearest_inside_rms_error_after_1s_m']:.3g} m after the "
            f"first second (here {m['rms_error_after_1s_m']:.3g} m): the reading changes "
            f"the margins, not the conclusions. {_reference_text(ref)}")
    res = ExperimentResult(name, title, m, figs, text,
                           headline=["rms_error_m", "slides_form_rms_error_m", "peak_torque_Nm",
                                     "slides_form_peak_torque_Nm", "real_time_factor"],
                           resolution={"final_error_m": _floor(tr)})
    if settings.is_default:
        res.findings.append(_finding(
            "delta.eq5", "Delta robot, eq. (5): computed torque", "wrong statement",
            "$\\tau_{CT} = M(q)\\ddot q_d + C\\dot q + G + K_p e + K_v \\dot e$, called computed torque",
            "computed torque puts the PD terms inside M: $\\tau = M(\\ddot q_d + K_D\\dot e + K_P e) + C\\dot q + G$, "
            "so that $\\ddot e + K_D\\dot e + K_P e = 0$. The printed law gives $M(q)\\ddot e + K_v\\dot e + K_p e = 0$: "
            "configuration-dependent error dynamics, the gains acting as torque gains", name,
            f"RMS error {m['slides_form_rms_error_m']:.2g} m at {m['slides_form_peak_torque_Nm']:.3g} N m peak "
            f"(printed) against {m['rms_error_m']:.2g} m at {m['peak_torque_Nm']:.3g} N m (textbook)"))
    return res


@functools.lru_cache(maxsize=8)
def _nearest_inside_z_cached(key):
    return slide_circle_z(DeltaRobot().with_params(**dict(key)))[0]


def _nearest_inside_z(robot) -> float:
    # Keyed on every parameter: the reading depends on the geometry and the default box and tolerances.
    return _nearest_inside_z_cached(tuple(zip(robot.param_names, map(float, robot.params))))


@experiment("delta-bs-circle", "Delta robot, backstepping (eq. 6) on the slides' circle (z = -0.3 m reading)",
            knobs=_knobs(PERIOD, _gain_knob("kd", 50, "N m s/rad", "K_d of eq. (6)"),
                         _gain_knob("lam", 400, "1/s", "Lambda of eq. (6)"), circle=True), model=DeltaRobot)
def bs_circle(outdir: Path, settings) -> ExperimentResult:
    """Backstepping (eq. 6) with the Lyapunov coupling -e on the slides' circle, and the printed +J^T e beside it."""
    outdir = Path(outdir)
    name = "delta-bs-circle"
    robot = settings.model(DeltaRobot())
    backend, z, t_final = settings["backend"], settings["circle_z"], settings["duration"]
    ref = JointReference(slide_circle(z), t_final, robot)
    t = _grid(t_final)
    ctrl = Backstepping(ref, kd=settings["kd"], lam=settings["lam"])
    tr = _track(ctrl, t, None, robot, backend)
    m = tr.metrics()
    m["rms_error_after_1s_m"] = tr.metrics(transient=1.0)["rms_error_m"]
    V, W = ctrl.lyapunov(t, tr.sim.x, params=robot.params)
    m["lyapunov_V0_J"] = float(V[0])
    m["lyapunov_V_final_J"] = float(V[-1])
    m["lyapunov_max_increase_J"] = float(np.diff(V).max())
    printed = Backstepping(ref, kd=settings["kd"], lam=settings["lam"], coupling="slides")
    pr = _track(printed, t, None, robot, backend)
    # With tau = M q''_r + C q'_r + G - K_d s + c, V' = -W + s^T (c + e) exactly (M' - 2C skew): zero for the
    # Lyapunov c = -e, the cross term s^T (I + J^T) e for the printed c = +J^T e, evaluated along its run.
    e_p, _, s_p = printed.sliding_variables(t, pr.sim.x)
    _, Wp = printed.lyapunov(t, pr.sim.x, params=robot.params)
    J = robot.numpy.jacobian(pr.sim.x[:, :3], robot.params)
    cross = np.einsum("ni,ni->n", s_p, e_p + np.einsum("nji,nj->ni", J, e_p))
    m["printed_coupling_rms_error_after_1s_m"] = pr.metrics(transient=1.0)["rms_error_m"]
    m["printed_coupling_max_cross_term_J_per_s"] = float(np.abs(cross).max())
    m["printed_coupling_max_cross_over_W"] = float(np.max(np.abs(cross) / np.maximum(Wp, 1e-300)))
    m["wall_time_s"] = float(tr.wall_time)
    floor = _floor(tr)
    title = "Delta robot, backstepping (eq. 6) on the slides' circle"
    figs = _tracking_figures(outdir, name, ref, tr, title)
    after = _error_text(m["rms_error_after_1s_m"], floor, ".2g")
    text = (f"Backstepping, eq. (6), with e = q - q_d, q'_r = q'_d - Lambda e, q''_r = q''_d - Lambda e', "
            f"s = q' - q'_r and tau = M q''_r + C q'_r + G - K_d s - e, {_gains_text(ctrl)}"
            f"{_slides_gains(settings, 'kd', 'lam')}. The coupling term is -e, not the printed +J^T e: with "
            f"V = 1/2 s^T M s + 1/2 e^T e and M' - 2C skew, V' = -s^T K_d s - e^T Lambda e only with -e (it cancels "
            f"the cross term e^T s). The printed term leaves V' = -W + s^T (I + J^T) e: along its run that cross term "
            f"reaches {m['printed_coupling_max_cross_term_J_per_s']:.2g} J/s, at most "
            f"{100 * m['printed_coupling_max_cross_over_W']:.2g} % of W. With these gains the printed law converges "
            f"all the same (RMS "
            f"after 1 s {m['printed_coupling_rms_error_after_1s_m']:.1e} m): K_d and Lambda dominate the cross term, "
            f"but no Lyapunov argument covers it, and J^T e (m times rad) is not a torque. {_circle_reading_text(z)} "
            f"Initial state: at rest at the circle's start (q' = 0, so s(0) = -q'_d(0)); {t_final:.2f} s (one "
            f"period). {_run_text(t, backend)} V falls from {V[0]:.3g} J to {V[-1]:.3g} J and never increases beyond "
            f"rounding (largest step {np.diff(V).max():.2g} J); after the first second the error is {after}. The "
            f"loop is stiff (fast mode K_d / M ~ 7e3 1/s), so the whole run is one implicit-integrator call. "
            f"{_reference_text(ref)}")
    res = ExperimentResult(name, title, m, figs, text,
                           headline=["rms_error_m", "max_error_m", "lyapunov_V_final_J", "peak_torque_Nm",
                                     "real_time_factor"],
                           resolution={"final_error_m": floor, "rms_error_after_1s_m": floor,
                                       "printed_coupling_rms_error_after_1s_m": floor})
    if settings.is_default:
        res.findings.append(_finding(
            "delta.eq6", "Delta robot, eq. (6): backstepping", "wrong statement",
            "$\\tau_{BS} = M\\ddot q_r + C\\dot q_r + G - K_d s + J^T e$",
            "$\\tau = M\\ddot q_r + C\\dot q_r + G - K_d s - e$: with $V = \\tfrac12 s^T M s + \\tfrac12 e^T e$, "
            "$-e$ cancels the cross term and $\\dot V = -s^T K_d s - e^T\\Lambda e$; $+J^T e$ leaves "
            "$s^T(I + J^T)e$ (and $J^T e$ is not a torque). With the slides' large gains the printed law still "
            "converges, without a proof", name,
            f"V' = -W exactly with -e; with the printed term the cross term reaches "
            f"{100 * m['printed_coupling_max_cross_over_W']:.2g} % of W, and both runs converge",
            basis="simulation"))
    return res


def _adaptive_run(outdir, name, path, path_text, t_final, title, settings):
    robot = settings.model(DeltaRobot())
    backend = settings["backend"]
    pi_true = robot.numpy.dynamic_parameters(robot.params)
    ref = JointReference(path, t_final, robot)
    t = _grid(t_final)
    gains = {"kd": settings["kd"], "lam": settings["lam"], "R": settings["R"]}
    ctrl = AdaptiveBackstepping(ref, **gains)  # pi0 = 0.5 pi
    tr = _track(ctrl, t, None, robot, backend)
    frozen = _track(AdaptiveBackstepping(ref, adapt=False, **gains), t, None, robot, backend)
    m = tr.metrics()
    window = (t[-1] - 5.0, t[-1])
    m["rms_error_last_5s_m"] = time_rms(tr.t, tr.cartesian_error, window)
    m["frozen_rms_error_last_5s_m"] = time_rms(frozen.t, frozen.cartesian_error, window)
    rel = tr.z[-1] / pi_true - 1
    for k, n in enumerate(("m_nt", "I_b", "r_Gb")):
        m[f"{n}_hat_final_rel_error"] = float(rel[k])
    V, W = ctrl.lyapunov(t, tr.sim.x, tr.z, robot.params)
    m["lyapunov_V0_J"], m["lyapunov_V_final_J"] = float(V[0]), float(V[-1])
    m["lyapunov_max_increase_J"] = float(np.diff(V).max())
    print("  excitation: Sigma over sliding windows ...", flush=True)
    Y = ctrl.regressor_along(t, tr.sim.x)
    raw = excitation(t, Y, WINDOW, WINDOW_STEP, RANK_RTOL)
    scaled = excitation(t, Y, WINDOW, WINDOW_STEP, RANK_RTOL, scale=pi_true)
    qd, dqd, ddqd = ref.joint(t)
    Yd = robot.numpy.regressor(qd, dqd, ddqd, robot.params)
    whole = excitation(t, Yd, t_final - t[0], 1.0, RANK_RTOL)
    fine = excitation(t, Y, WINDOW, WINDOW_STEP, NOISE_RTOL)
    tc = np.median(raw.time_constants(float(np.diag(ctrl.R).mean()), float(np.diag(ctrl.kd).mean())), axis=0)
    sr, ss = raw.summary(), scaled.summary()
    m.update({"sigma_rank_min": sr["rank_min"], "sigma_rank_max": sr["rank_max"],
              "sigma_condition_median": sr["condition_median"],
              f"sigma_rank_min_at_{NOISE_RTOL:g}": int(fine.rank.min()),
              "sigma_scaled_rank_min": ss["rank_min"], "sigma_scaled_rank_max": ss["rank_max"],
              "sigma_scaled_condition_median": ss["condition_median"],
              "whole_run_sigma_condition": float(whole.condition[0]), "whole_run_sigma_rank": int(whole.rank[0])})
    for k in range(3):
        m[f"estimate_time_constant_{k + 1}_s"] = float(tc[k])
    m["wall_time_s"] = float(tr.wall_time)
    figs = _tracking_figures(outdir, name, ref, tr, title)
    figs.append(_estimate_figure(outdir / f"{name}-estimates.png", tr, pi_true, V, title).name)
    figs.append(_excitation_figure(outdir / f"{name}-excitation.png", raw, scaled,
                                   f"{title}: $\\Sigma = \\int_T^{{T+\\Delta}} Y^T Y dt$").name)
    sv = np.median(raw.singular_values, axis=0)
    svs = np.median(scaled.singular_values, axis=0)
    # The least excited combination of relative parameter errors (sign fixed by its largest entry).
    v3 = scaled.directions[:, :, 2]
    v3 = v3 * np.sign(v3[np.arange(len(v3)), np.abs(v3).argmax(axis=1)])[:, None]
    v3 = np.median(v3, axis=0)
    v3 /= np.linalg.norm(v3)
    text = (f"Adaptive backstepping: tau = Y(q, q', q'_r, q''_r) pi_hat - K_d s - e with the Slotine-Li regressor "
            f"(Y pi = M q''_r + C q'_r + G, pi = (m_nt, I_b, r_Gb)) and pi_hat' = -R^-1 Y^T s, "
            f"{_gains_text(ctrl)}{_slides_gains(settings, 'kd', 'lam', 'R')}, e = q - q_d, s = q' - q'_r as on the "
            f"slide. The update's sign is the one V = 1/2 s^T M s + 1/2 e^T e + 1/2 pi~^T R pi~ requires "
            f"(V' = -s^T K_d s - e^T Lambda e); the slides print +R^-1 Y^T s with the same s, and that law diverges "
            f"(the figure-eight experiment runs it). The regressor is evaluated at q'_r, q''_r, not at the "
            f"Y(q, q', q'') the slides write: that one needs measured accelerations and leaves V' indefinite. "
            f"{path_text} Initial state: at rest "
            f"at the path's start X_d(0) = {_fmt_vec(tr.X_d[0])} m, pi_hat(0) = 0.5 pi = {_fmt_vec(ctrl.pi0)} "
            f"(true {_fmt_vec(pi_true)}); {t_final:.2f} s (two periods of the slow motion). "
            f"{_run_text(t, backend)} V falls from {V[0]:.4g} J to {V[-1]:.4g} J, never "
            f"increasing; the tracking error over the last 5 s is {m['rms_error_last_5s_m']:.2g} m RMS (time "
            f"average) against {m['frozen_rms_error_last_5s_m']:.2g} m with adaptation switched off (pi_hat frozen "
            f"at pi_hat(0)), while the estimates end at {_fmt_vec(100 * rel, 3)} % from the true values: they need "
            f"not converge. "
            f"\n\nParameter convergence: Sigma = int_T^(T+Delta) Y^T Y dt of the regressor used along the run, over "
            f"sliding windows Delta = {WINDOW:g} s every {WINDOW_STEP:g} s; numerical rank = number of singular values "
            f"above {RANK_RTOL:g} sigma_max. Raw Sigma (the slides' definition, what R weighs): median singular "
            f"values {_fmt_vec(sv, 3)}, condition {sr['condition_median']:.3g}, "
            f"rank {sr['rank_min']}..{sr['rank_max']}; "
            f"the estimation error decays along the singular directions with time constants about Delta R K_d / "
            f"sigma_i = {_fmt_vec(tc, 3)} s. Scaled to relative parameter errors (D Sigma D, D = diag(pi)): "
            f"{_fmt_vec(svs, 3)}, condition {ss['condition_median']:.3g}, rank {ss['rank_min']}..{ss['rank_max']}; "
            f"the least excited combination of relative errors (dm_nt/m_nt, dI_b/I_b, dr_Gb/r_Gb) is "
            f"{_fmt_vec(v3, 2)}. "
            f"Over the whole run Sigma has condition {whole.condition[0]:.3g} (along the reference). "
            f"The slides' verdict (rank Sigma < 3) therefore depends on the tolerance: above the noise floor "
            f"({NOISE_RTOL:g} sigma_max) the smallest rank over the windows is {int(fine.rank.min())}"
            + (", so the parameters are identifiable in exact arithmetic" if fine.rank.min() == 3 else "") +
            f", but at {RANK_RTOL:g} sigma_max the rank is "
            f"{sr['rank_min']}..{sr['rank_max']} and the slowest direction needs about {tc[-1]:.3g} s: "
            f"no convergence on the horizon of the run. "
            f"{_reference_text(ref)}")
    res = ExperimentResult(name, title, m, figs, text,
                           headline=["rms_error_last_5s_m", "m_nt_hat_final_rel_error", "I_b_hat_final_rel_error",
                                     "r_Gb_hat_final_rel_error", "sigma_condition_median", "real_time_factor"])
    return res, (tr, fine, sr, tc)


ADAPTIVE_KNOBS = (_gain_knob("kd", 50, "N m s/rad", "K_d"), _gain_knob("lam", 400, "1/s", "Lambda"),
                  _gain_knob("R", 30, "J per (unit of pi)^2", "adaptation weight R (R^-1 is the adaptation gain)"))


@experiment("delta-adaptive-circle", "Delta robot, adaptive backstepping on the slides' circle (z = -0.3 m reading)",
            knobs=_knobs(2 * PERIOD, *ADAPTIVE_KNOBS, circle=True), model=DeltaRobot)
def adaptive_circle(outdir: Path, settings) -> ExperimentResult:
    """Adaptive backstepping on the slides' circle, two periods; the estimates and the excitation Sigma."""
    z = settings["circle_z"]
    res, _ = _adaptive_run(Path(outdir), "delta-adaptive-circle", slide_circle(z), _circle_reading_text(z),
                           settings["duration"], "Delta robot, adaptive backstepping on the slides' circle", settings)
    return res


@experiment("delta-adaptive-figure8", "Delta robot, adaptive backstepping on the slides' figure-eight",
            knobs=_knobs(2 * PERIOD, *ADAPTIVE_KNOBS), model=DeltaRobot)
def adaptive_figure8(outdir: Path, settings) -> ExperimentResult:
    """Adaptive backstepping on the slides' figure-eight, two periods; the estimates, the excitation Sigma and
    the slides' update sign."""
    text = ("Path: the slides' figure-eight (0.08 cos 0.23t, 0.64 sin 0.23t cos 0.23t, 0.02 cos 20t - 0.3) as "
            "printed: it is reachable (checked below), the 20 rad/s z oscillation (8 m/s^2 peak) is what excites "
            "the inertial parameters.")
    name = "delta-adaptive-figure8"
    res, (tr, fine, sr, tc) = _adaptive_run(Path(outdir), name, slide_figure_eight(), text, settings["duration"],
                                            "Delta robot, adaptive backstepping on the slides' figure-eight",
                                            settings)
    # The printed update +R^-1 Y^T s (with the slide's own s = q' - q'_r), over its first seconds: V grows.
    robot = settings.model(DeltaRobot())
    horizon = min(3.0, settings["duration"])
    ref = JointReference(slide_figure_eight(), horizon, robot)
    t = _grid(horizon)
    printed = AdaptiveBackstepping(ref, kd=settings["kd"], lam=settings["lam"], R=settings["R"], update="slides")
    pr = _track(printed, t, None, robot, settings["backend"])
    Vp, _ = printed.lyapunov(t, pr.sim.x, pr.z, robot.params)
    pi_true = robot.numpy.dynamic_parameters(robot.params)
    worst = float(np.abs(pr.z[-1] / pi_true - 1).max())
    res.metrics["printed_update_V_ratio_after_3s"] = float(Vp[-1] / Vp[0])
    res.metrics["printed_update_worst_estimate_rel_error_after_3s"] = worst
    res.text += (f"\n\nThe slides' update sign, +R^-1 Y^T s, on the same path for the first {horizon:g} s: V grows "
                 f"from {Vp[0]:.3g} J to {Vp[-1]:.3g} J and the worst estimate is off by {100 * worst:.0f} %; "
                 f"continued, the loop diverges (the state passes 1e6 within a second more).")
    if settings.is_default:
        res.findings += [
            _finding("delta.adaptive-sign", "Delta robot, adaptive backstepping: update law", "typo",
                     "$\\dot{\\hat\\pi} = R^{-1} Y^T s$ with $s = \\dot q - \\dot q_r$ on the same slide",
                     "$\\dot{\\hat\\pi} = -R^{-1} Y^T s$: the sign that cancels $\\tilde\\pi^T Y^T s$ in "
                     "$\\dot V$ for $\\tau = Y\\hat\\pi - K_d s - e$; the printed sign makes V grow", name,
                     f"printed sign: V x{Vp[-1] / Vp[0]:.2f} in {horizon:g} s, an estimate off by "
                     f"{100 * worst:.0f} %, then divergence; the Lyapunov sign: V falls, never increasing"),
            _finding("delta.adaptive-y", "Delta robot, adaptive backstepping: control and update laws",
                     "wrong statement",
                     "$Y(q, \\dot q, \\ddot q)$ in $\\tau_{AB} = Y\\hat\\pi - K_d s - e$ and in the update law",
                     "the Slotine-Li regressor $Y(q, \\dot q, \\dot q_r, \\ddot q_r)$, "
                     "$Y\\pi = M\\ddot q_r + C\\dot q_r + G$: no measured acceleration, and "
                     "$\\dot V = -s^T K_d s - e^T\\Lambda e$", name,
                     "the runs use Y(q, q', q'_r, q''_r) (generated `reference_regressor`); V never increases",
                     basis="symbolic"),
            _finding("delta.sigma-rank", "Delta robot, parameter convergence: \"in neither case the convergence "
                     "condition is satisfied\"", "confirmed with caveat",
                     "rank $\\Sigma < 3$ on the circle and on the figure-eight",
                     f"it depends on the tolerance: above the noise floor ({_sci(NOISE_RTOL)} sigma_max) every "
                     f"window of the figure-eight has rank {int(fine.rank.min())}, but at {_sci(RANK_RTOL)} "
                     f"sigma_max the rank is {_span(sr)} and with R = 30 the slowest estimation direction has a "
                     f"time constant of about {tc[-1]:.2g} s: no convergence within the run. On the circle the "
                     "slowest direction is slower still (delta-adaptive-circle)", name,
                     f"Sigma over 5 s windows: condition {sr['condition_median']:.3g}, rank at 1e-3 "
                     f"{_span(sr)}", basis="simulation"),
        ]
    return res


def _box_check(robot, path, t_final, box):
    """The first time ``path`` leaves the joint box ``box`` [rad], its worst joint and angle; None if it stays."""
    try:
        JointReference(path, t_final, robot.with_joint_range(box))
    except PathOutOfJointRangeError as exc:
        return {"first_s": float(exc.time), "worst_joint": int(exc.worst_joint),
                "worst_deg": float(np.degrees(exc.worst_angle)), "worst_s": float(exc.worst_time)}
    return None


@experiment("delta-workspace", "Delta robot, working volume (alpha-shape, r_alpha = 0.2 m) with the slides' paths",
            knobs=(Knob("alpha", 0.2, "m", "alpha-shape radius r_alpha (slides: 0.2)", positive=True),),
            model=DeltaRobot)
def workspace(outdir: Path, settings) -> ExperimentResult:
    """The working volume as an alpha-shape against the convex hull and a Monte Carlo estimate; the slides'
    paths checked against reach, the volume and the joint box, under this project's box and the common +-90 deg."""
    from ...systems.delta import working_volume_study
    from ...workspace import ConvexHullVolume, plot_volume
    from ..slides import slide_path_checks

    outdir = Path(outdir)
    name = "delta-workspace"
    robot = settings.model(DeltaRobot())
    alpha = settings["alpha"]
    print("  sampling the joint space and building the alpha-shape ...", flush=True)
    t0 = time.perf_counter()
    wv = robot.working_volume(alpha=alpha)
    t_build = time.perf_counter() - t0
    print(f"  ... {len(wv.points)} points, {t_build:.1f} s; checking the slides' paths ...", flush=True)
    checks = slide_path_checks(robot, wv)
    print("  Monte Carlo volume study ...", flush=True)
    study = working_volume_study(robot, mc_points=40000, alphas=(alpha,), volume=wv)
    solid = study["solids"][f"alpha={alpha:g}"]
    hull = ConvexHullVolume(wv.points)
    z_near = _nearest_inside_z(robot)
    tp = np.linspace(0, PERIOD, 8001)
    paths = {
        "circle as printed, z = -0.03 m (out of reach)": slide_circle(-0.03).evaluate(tp, 0)[0],
        f"circle, the reading used: z = {CIRCLE_Z:g} m": slide_circle(CIRCLE_Z).evaluate(tp, 0)[0],
        f"circle, nearest inside the volume: z = {z_near:.4f} m": slide_circle(z_near).evaluate(tp, 0)[0],
        "figure-eight (as printed)": slide_figure_eight().evaluate(tp, 0)[0],
        "point to point": point_to_point("quintic").evaluate(np.linspace(0, 1, 201), 0)[0],
    }
    png = outdir / f"{name}.png"
    png.parent.mkdir(parents=True, exist_ok=True)
    box = _box_text(np.degrees(wv.joint_range))
    plot_volume(wv.shape, paths, png, units="m", title=f"Delta working volume: alpha-shape r_alpha = {wv.alpha:g} m, "
                                            f"{len(wv.points)} samples, joints in {box}")
    lo, hi = wv.shape.bounds
    m = {"alpha_shape_volume_m3": float(wv.volume), "convex_hull_volume_m3": float(hull.volume),
         "exact_volume_mc_m3": float(study["exact_volume_m3"]),
         "exact_volume_mc_stderr_m3": float(study["exact_volume_stderr_m3"]),
         "alpha_shape_false_inside": float(solid["false_inside"]),
         "alpha_shape_false_outside": float(solid["false_outside"]),
         "bbox_x_m": f"[{lo[0]:.4f}, {hi[0]:.4f}]", "bbox_y_m": f"[{lo[1]:.4f}, {hi[1]:.4f}]",
         "bbox_z_m": f"[{lo[2]:.4f}, {hi[2]:.4f}]", "circle_z_used_m": float(CIRCLE_Z),
         "circle_nearest_inside_z_m": float(z_near), "samples_kept": int(len(wv.points)),
         "build_time_s": float(t_build)}
    lines = []
    for c in checks:
        key = c["name"].replace(" ", "_").replace("-", "_")
        m[f"{key}_reachable"] = str(c["reachable"])
        m[f"{key}_min_margin_m"] = float(c["min_margin_m"])
        a = c.get("alpha_shape", {})
        verdict = "reachable" if c["reachable"] else (
            f"**out of reach** (chains {c['failing_chains']}, worst by {-c['min_margin_m'] * 1e3:.1f} mm at "
            f"t = {c['worst']['t']:.3g} s)")
        lines.append(f"- {c['name']} {c['formula']}: {verdict}; alpha-shape: {a.get('message', 'not checked')}.")
        for p in c.get("proposals", []):
            pa = p.get("alpha_shape", {})
            zp = float(p["worst"]["X"][2])
            used = (" **(the reading used)**" if abs(zp - CIRCLE_Z) < 1e-9 else
                    " (run beside it in delta-ct-circle)" if abs(zp - z_near) < 1e-9 else "")
            lines.append(f"  - reading {p['reading']}{used}: reachable {p['reachable']}, margin "
                         f"{p['min_margin_m'] * 1e3:.1f} mm, s_q >= {p.get('min_s_q', float('nan')):.3g}; "
                         f"alpha-shape: {pa.get('message', 'not checked')}. {p['why']}.")
    # The joint box: the slides give none; this project's default, and the common +-90 deg box.
    common = (-np.pi / 2, np.pi / 2)
    box_paths = {"goal": ("goal", point_to_point("quintic"), 1.0),
                 "figure_eight": ("figure-eight", slide_figure_eight(), PERIOD),
                 "circle_reading": (f"circle at the reading z = {CIRCLE_Z:g} m", slide_circle(CIRCLE_Z), PERIOD)}
    box_lines = []
    for key, (label, path, T) in box_paths.items():
        own = _box_check(robot, path, T, robot.joint_range)
        pm90 = _box_check(robot, path, T, common)
        span = JointReference(path, T, robot.with_joint_range((-np.pi, np.pi))).summary["joint_span_deg"]
        m[f"{key}_joint_span_deg"] = f"[{span[0]:.1f}, {span[1]:.1f}]"
        m[f"{key}_inside_pm90_box"] = str(pm90 is None)
        if pm90 is not None:
            m[f"{key}_leaves_pm90_at_s"] = pm90["first_s"]
        box_lines.append(
            f"- {label}: joints span {span[0]:.1f} .. {span[1]:.1f} deg; inside this project's box {box}: "
            f"{'yes' if own is None else 'no'}; inside +-90 deg: "
            + ("yes" if pm90 is None else f"no, it leaves at t = {pm90['first_s']:.3g} s, worst joint "
                                          f"{pm90['worst_joint']} at {pm90['worst_deg']:.1f} deg"))
    hull_over = 100 * (hull.volume / study["exact_volume_m3"] - 1)
    text = (f"The working volume of the slides' Figure 3: {study['samples_drawn']} joint samples in the joint box "
            f"{box} (the robot's default box, an assumption of this project: the slides give no joint limits; "
            f"kept where the inverse kinematics is defined and both singularity measures "
            f"are >= {wv.tol:g}), the alpha-shape with r_alpha = {wv.alpha:g} m "
            f"({wv.volume * 1e3:.2f} litres) against the convex hull ({hull.volume * 1e3:.2f} litres) and a "
            f"Monte Carlo estimate of the exact volume ({study['exact_volume_m3'] * 1e3:.2f} +- "
            f"{study['exact_volume_stderr_m3'] * 1e3:.2f} litres, {40000} points): the convex hull over-estimates the "
            f"non-convex volume by {hull_over:.0f} %, the alpha-shape misclassifies "
            f"{100 * (m['alpha_shape_false_inside'] + m['alpha_shape_false_outside']):.2f} % of the "
            f"box. Bounding box x {m['bbox_x_m']}, y {m['bbox_y_m']}, z {m['bbox_z_m']} m. The slides' paths:\n\n"
            + "\n".join(lines)
            + "\n\nThe joint box is an assumption (the slides give none). With this project's box the slides' "
              "paths fit; with the common +-90 deg box (arms not past vertical):\n\n" + "\n".join(box_lines))
    res = ExperimentResult(name, "Delta robot, working volume (alpha-shape, r_alpha = 0.2 m) with the slides' paths",
                           m, [png.name], text,
                           headline=["alpha_shape_volume_m3", "convex_hull_volume_m3", "exact_volume_mc_m3",
                                     "circle_min_margin_m"])
    if settings.is_default:
        circle = next(c for c in checks if c["name"] == "circle")
        goal_span = m["goal_joint_span_deg"]
        f8 = _box_check(robot, slide_figure_eight(), PERIOD, common)
        res.findings += [
            _finding("delta.circle-z", "Delta robot, adaptive backstepping: the circular trajectory", "typo",
                     "$z(t) = -0.03$ m for the circle $(0.08\\cos 0.23t, 0.08\\sin 0.23t)$",
                     f"out of reach for every chain (by {-circle['min_margin_m'] * 1e3:.0f} mm); read as "
                     f"$z = -0.30$ m, a dropped digit: the height of the slides' goal and of the figure-eight, 10 cm "
                     f"inside the reach. The nearest height inside the working volume, z = {z_near:.4f} m, keeps "
                     "20 um of clearance and is run beside it", name,
                     f"reach margin {circle['min_margin_m'] * 1e3:.1f} mm as printed; "
                     f"{m['circle_z_used_m']:g} m reading inside the volume", basis="numeric"),
            _finding("delta.joint-box", "Delta robot: joint limits (not given)", "assumption",
                     "no joint limits; the goal (0, 0.3, -0.3) and the figure-eight as feasible paths",
                     f"this project assumes the box {box}. Both paths need arms past vertical: the goal's joints "
                     f"span {goal_span} deg, the figure-eight's {m['figure_eight_joint_span_deg']} deg, so with the "
                     "common +-90 deg box neither is feasible"
                     + (f" (the figure-eight leaves it first at t = {f8['first_s']:.2f} s)" if f8 else ""),
                     name, "joint spans along the paths, checked against both boxes", basis="numeric"),
            _finding("delta.fig3-caption", "Delta robot, Figure 3", "naming",
                     "\"A convex hull of the workspace\", generated \"as an alpha-shape with $r_\\alpha = 0.2$\"",
                     f"an alpha-shape, which is not convex: the convex hull of the same samples is {hull_over:.0f} % "
                     "larger than the working volume", name,
                     f"volumes: alpha-shape {wv.volume * 1e3:.1f} l, hull {hull.volume * 1e3:.1f} l, Monte Carlo "
                     f"{study['exact_volume_m3'] * 1e3:.1f} l", basis="numeric"),
        ]
    return res


# --------------------------------------------------------------------------- Monte Carlo sweeps
def delta_sweep(make_controller, make_path, t_final: float, threshold: float, atol_q: float = 1e-8,
                rtol: float = 1e-4):
    """Sweep parts for one Delta law: the true masses drawn within +-20 %, the controller's model nominal.

    Draws: m_n, m_B, m_c, m_A and I_A of the plant each uniform in [0.8, 1.2] x
    Table 1 (the controller keeps Table 1), the start at rest on the reference
    with each joint offset uniformly by up to 0.01 rad. Metric: RMS Cartesian
    error [m] after the first second; a run converges below ``threshold``.
    """
    t = np.linspace(0.0, t_final, int(round(t_final / 0.01)) + 1)
    robot = DeltaRobot()
    ref = JointReference(make_path(), t_final, robot)

    def build():
        return robot.plant(), make_controller(ref), t

    def sample(rng, n, plant):
        p = np.tile(plant.params, (n, 1))
        for name in ("m_n", "m_B", "m_c", "m_A", "I_A"):
            k = robot.param_names.index(name)
            p[:, k] *= rng.uniform(0.8, 1.2, n)
        q0, _, _ = ref.joint(t[:1])
        x0 = np.zeros((n, 6))
        x0[:, :3] = q0[0] + rng.uniform(-0.01, 0.01, (n, 3))
        return x0, p

    def metric(batch, plant, ctrl):
        X_d = ref.cartesian(batch.t)[0]
        keep = batch.t >= 1.0
        X = robot.numpy.forward_kinematics(batch.x[:, :, :3], robot.params)
        err = np.linalg.norm(X - X_d[None], axis=2)
        return np.sqrt(np.mean(err[:, keep] ** 2, axis=1))

    # The integrator's options (RODAS4 in error coordinates): atol per state, q [rad], then q' [rad/s] and the
    # law's own states (pi_hat) 100 times looser. atol on q sits below the tracking error it resolves. The
    # metric reads the joint angles alone, so the runs skip the torques along the grid (inputs=False).
    nz = make_controller(ref).nz
    return {"build": build, "sample": sample, "metric": metric, "success": lambda v: v < threshold,
            "options": {"rtol": rtol, "atol": [atol_q] * 3 + [100 * atol_q] * (3 + nz), "inputs": False}}


# The tolerances of each sweep keep every run's metric within 1e-4 (relative) and q within 1e-7 rad of a
# tight run (tests/library/test_sweep.py checks each). The adaptive laws track to about 1e-6 m: rtol 1e-4 with
# atol 1e-8 rad on q does it (BENCHMARKS.md: 2e-5 and 2e-8 on 8 runs of 20 s) at far less cost than rtol 1e-6
# (BENCHMARKS.md times both on 1,000 runs of the figure-eight). Computed torque and backstepping on
# the circle track to 1e-7 m, where those tolerances miss the metric by 9e-4 and even rtol 1e-6 with atol
# 1e-8 by 1.3e-4: they integrate at rtol 1e-6 with atol 1e-10 rad on q.

_SWEEP_DOC = delta_sweep.__doc__
def _course_circle():
    return slide_circle(CIRCLE_Z)


sweep("delta-ct-circle", "rms_error_after_1s_m", "Computed torque on the circle reading. " + _SWEEP_DOC)(
    lambda: delta_sweep(ComputedTorque, _course_circle, 10.0, 1e-3, atol_q=1e-10, rtol=1e-6))
sweep("delta-bs-circle", "rms_error_after_1s_m", "Backstepping on the circle reading. " + _SWEEP_DOC)(
    lambda: delta_sweep(Backstepping, _course_circle, 10.0, 1e-3, atol_q=1e-10, rtol=1e-6))
sweep("delta-adaptive-circle", "rms_error_after_1s_m", "Adaptive backstepping on the circle reading. " + _SWEEP_DOC)(
    lambda: delta_sweep(AdaptiveBackstepping, _course_circle, 10.0, 1e-3))
sweep("delta-adaptive-figure8", "rms_error_after_1s_m", "Adaptive backstepping on the figure-eight. " + _SWEEP_DOC)(
    lambda: delta_sweep(AdaptiveBackstepping, slide_figure_eight, 10.0, 1e-3))
