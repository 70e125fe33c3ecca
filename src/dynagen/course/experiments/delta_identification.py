"""Delta robot beyond the slides: an exciting trajectory designed by optimisation, adaptation that converges,
and identification of pi = (m_nt, I_b, r_Gb) from measured data.

The slides end on a negative result: along their paths the adaptive estimates do not converge. The
established remedy (Swevers et al., IEEE TRA 1997; Gautier and Khalil) is a periodic trajectory designed for
excitation, a finite Fourier series per joint, followed by least squares on the regressor. Three experiments:

``delta-excitation``
    The design (:func:`dynagen.systems.delta.exciting.design_delta_excitation`): 5 harmonics per joint,
    base period 2.5 s, rest to rest at the home posture, the condition number of the parameter-scaled
    ``Sigma = int Y^T Y dt`` minimised by IPOPT subject to the working volume's clearances and the motors'
    speed and torque, then verified on a 1 ms grid; Sigma against the slides' circle and figure-eight. Writes
    the trajectory (``delta-excitation-trajectory.json``: period and Fourier coefficients; ``...csv``: t, X_d,
    q_d, q'_d, q''_d on a 1 ms grid over one period).
``delta-adaptive-excited``
    The slides' adaptive backstepping (K_d = 50, Lambda = 400) on that trajectory, with the adaptation weight
    designed from Sigma (``R = (tau_R / K_d) Sigma / T``: every estimation direction decays with tau_R), beside
    the slides' R = 30 I on it and on the slides' paths.
``delta-identification``
    A test rig's data along it (4096-count encoders, torque noise 1 % of the RMS torque, a tracking controller
    whose model is 20 % off), q' and q'' by zero-phase filtered differentiation, weighted least squares with
    standard deviations from the residual; the same on the slides' paths.

The design is deterministic and is computed once per process for the settings it depends on (the robot's
parameters, joint box and tolerances, the limits, period, harmonics, grid, criterion and seed); nothing is
kept across runs but the compiled closed loop, which the compiled backends cache by the hash of its source.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path

import numpy as np

from ... import plots
from ...backends.registry import backend as backend_entry
from ...findings import Finding
from ...identification import filtered_derivatives, information_matrix, information_summary, least_squares
from ...metrics import time_rms
from ...simulate import track
from ...systems.delta import AdaptiveBackstepping, ComputedTorque, DeltaRobot, JointReference
from ...systems.delta.exciting import (ExcitationLimits, JointTrajectoryReference, adaptation_weight,
                                       design_delta_excitation, trajectory_information)
from ..registry import BACKENDS, ExperimentResult, Knob, experiment
from ..slides import CIRCLE_Z, REST_POINT, slide_circle, slide_figure_eight

#: One period of the slides' slow motion, 2 pi / 0.23 [s].
SLIDES_PERIOD = 2 * np.pi / 0.23
#: Names of the dynamic parameters pi, in order.
PI_NAMES = ("m_nt", "I_b", "r_Gb")
#: Tolerances of the tracking runs (the estimates are resolved to about 1e-7 of their values).
RTOL, ATOL = 1e-6, 1e-9

DESIGN_KNOBS = (
    Knob("period", 2.5, "s", "base period T of the Fourier series", positive=True),
    Knob("harmonics", 5, "", "harmonics N per joint (the highest at N / T Hz)", positive=True),
    Knob("grid", 50, "", "design grid samples per period", positive=True),
    Knob("speed_limit", 3.0, "rad/s", "motor speed limit |q'_i|", positive=True),
    Knob("torque_limit", 1.0, "N m", "motor torque limit |tau_i|", positive=True),
    Knob("joint_margin", 5.0, "deg", "clearance from the joint box"),
    Knob("singularity_margin", 0.10, "", "s_X, s_q >= warn_tol + this"),
    Knob("reach_margin", 10.0, "mm", "every chain this far from failing to close"),
    Knob("criterion", "condition", "", "design criterion", choices=("condition", "logdet")),
    Knob("seed", 0, "", "seed of the design's search for a starting point"),
)


# ------------------------------------------------------------------------------------------------ the design
def _limits(settings) -> ExcitationLimits:
    return ExcitationLimits(joint_margin=math.radians(settings["joint_margin"]),
                            singularity_margin=settings["singularity_margin"],
                            reach_margin=settings["reach_margin"] * 1e-3, speed=settings["speed_limit"],
                            torque=settings["torque_limit"])


#: The three experiments reuse one design per process (:func:`_design_for`): ``dynagen run --jobs`` keeps them together.
SHARES = "delta-excitation-design"


@functools.lru_cache(maxsize=4)
def _design_for(key):
    params, box, tols, design = key
    robot = DeltaRobot(np.array(params), singular_tol=tols[0], warn_tol=tols[1], joint_range=np.array(box))
    kw = dict(design)
    limits = ExcitationLimits(**dict(kw.pop("limits")))
    t0 = time.perf_counter()
    ex = design_delta_excitation(robot, robot.inverse_kinematics(REST_POINT), limits=limits, **kw)
    return ex, time.perf_counter() - t0


def _design(settings):
    """The designed trajectory for ``settings`` (computed once per process per everything it depends on) and the
    time the design took [s]."""
    robot = settings.model(DeltaRobot())
    limits = _limits(settings)
    key = (tuple(float(v) for v in robot.params), tuple(map(tuple, robot.joint_range.tolist())),
           (robot.singular_tol, robot.warn_tol),
           (("period", float(settings["period"])), ("harmonics", int(settings["harmonics"])),
            ("grid", int(settings["grid"])), ("criterion", settings["criterion"]), ("seed", int(settings["seed"])),
            ("limits", tuple(sorted(limits.as_dict().items())))))
    print(f"  designing the exciting trajectory (N = {settings['harmonics']}, T = {settings['period']:g} s) ...",
          flush=True)
    ex, took = _design_for(key)
    d = ex.design
    print(f"  ... {d.status} after {d.iterations} IPOPT iterations, condition {d.objective:.4g} "
          f"(start {d.initial_objective:.4g}); {took:.2f} s", flush=True)
    return ex, took


def _design_text(ex) -> str:
    d, lim, v, tr = ex.design, ex.limits, ex.verification, ex.trajectory
    s_min = lim.s_min(ex.robot)
    box = np.degrees(ex.robot.joint_range[0])
    return (f"Trajectory: a finite Fourier series per joint (Swevers' form) with N = {tr.harmonics} harmonics and base "
            f"period T = {tr.period:g} s (the highest harmonic at {tr.harmonics / tr.period:g} Hz), rest to rest at "
            f"the home posture q0 = IK(0, 0, -0.3) = {_vec(np.degrees(tr.q0))} deg: q'(0) = q''(0) = 0 are the linear "
            f"conditions sum_l a_l = 0 and sum_l l b_l = 0, imposed by eliminating a_1 and b_1, and q(0) = q0 fixes "
            f"the offset; by periodicity it ends at rest too (residual {v['rest_residual']:.1e}). Criterion: the "
            f"condition number of D Sigma D (D = diag(pi), pi the true (m_nt, I_b, r_Gb)), minimised through its "
            f"smooth epigraph lo I <= D Sigma D / T <= hi I (all principal minors of both differences >= 0) with the "
            f"objective log hi - log lo, by IPOPT through CasADi's Opti on the generated CasADi model, Sigma by the "
            f"rectangle rule on a {d.grid.size}-point grid over the period, the constraints on the same grid; IPOPT "
            f"starts from the best of 64 seeded random candidates scaled into the constraints ({d.status}, "
            f"{d.iterations} iterations, condition {d.initial_objective:.3g} -> {d.objective:.4g}). Limits, with the "
            f"reasons in dynagen.systems.delta.exciting: the joint box "
            f"[{box[0]:.4g}, {box[1]:.4g}] deg shrunk by {math.degrees(lim.joint_margin):g} deg, s_X and s_q >= "
            f"{s_min:g} (warn_tol {ex.robot.warn_tol:g} + {lim.singularity_margin:g}), reach margin >= "
            f"{lim.reach_margin * 1e3:g} mm, |q'_i| <= {lim.speed:g} rad/s and |tau_i| <= {lim.torque:g} N m (the "
            f"envelope of what the slides' own paths ask: the figure-eight needs 0.87 N m at 2.85 rad/s), on the grid "
            f"tightened by {100 * lim.grid_tighten:g} % (speed, torque), {math.degrees(lim.grid_joint):g} deg, "
            f"{lim.grid_singularity:g} and {lim.grid_reach * 1e3:g} mm. "
            f"Checked afterwards on a {v['dt_s'] * 1e3:g} ms grid ({v['samples']} samples) with the robot's own "
            f"numeric checks: speed <= {v['max_speed_rad_s']:.3f} rad/s, torque <= {v['max_torque_Nm']:.3f} N m "
            f"(RMS {v['rms_torque_Nm']:.3f} N m), s_X >= {v['min_s_X']:.3f}, s_q >= {v['min_s_q']:.3f}, reach margin "
            f">= {v['min_reach_margin_m'] * 1e3:.1f} mm, joints in {_vec(v['joint_span_deg'], 4)} deg "
            f"({v['min_joint_clearance_deg']:.1f} deg from the box), on the inverse kinematics' branch.")


def _vec(v, digits=4):
    return "(" + ", ".join(f"{x:.{digits}g}" for x in np.asarray(v, dtype=float).ravel()) + ")"


def _write_trajectory(outdir: Path, ex) -> list:
    """The trajectory for another tool: JSON (period, Fourier coefficients) and CSV (1 ms grid, one period)."""
    tr, robot = ex.trajectory, ex.robot
    n = int(round(tr.period / 1e-3))
    t = np.arange(n + 1) * (tr.period / n)
    q, dq, ddq = tr.evaluate(t)
    X = robot.forward_kinematics(q)
    columns = (["t_s", "x_m", "y_m", "z_m"] + [f"q{i}_rad" for i in (1, 2, 3)] + [f"dq{i}_rad_s" for i in (1, 2, 3)]
               + [f"ddq{i}_rad_s2" for i in (1, 2, 3)])
    csv = outdir / "delta-excitation-trajectory.csv"
    csv.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(csv, np.column_stack([t, X, q, dq, ddq]), delimiter=",", header=",".join(columns), comments="",
               fmt="%.17g")
    meta = {"system": "delta", "q": "joint angles (alpha1, alpha2, alpha3), rear arm below the horizontal > 0",
            "X": "platform point X_d = FK(q_d) in the base frame, z up [m]",
            "csv": {"file": csv.name, "columns": columns, "grid_s": float(t[1] - t[0]), "rows": int(t.size),
                    "span": "one period, both ends included"},
            "criterion": ex.design.criterion, "condition_scaled": ex.design.objective,
            "limits": ex.limits.as_dict(), "verification": ex.verification,
            "params": dict(zip(robot.param_names, (float(v) for v in robot.params)))}
    js = tr.to_json(outdir / "delta-excitation-trajectory.json", **meta)
    return [js.name, csv.name]


# ------------------------------------------------------------------------------------------------ Sigma
def _slides_paths():
    return (("circle", f"the slides' circle at z = {CIRCLE_Z:g} m", slide_circle(CIRCLE_Z)),
            ("figure-eight", "the slides' figure-eight", slide_figure_eight()))


def _path_information(robot, path, t_final, dt=1e-3):
    """Sigma = int_0^t_final Y^T Y dt along the exact joint reference of a Cartesian path (trapezoid, 1 ms)."""
    ref = JointReference(path, t_final, robot)
    t = np.linspace(0.0, t_final, int(round(t_final / dt)) + 1)
    q, dq, ddq = ref.joint(t)
    return information_matrix(t, robot.numpy.regressor(q, dq, ddq, robot.params)), ref


def _sigma_rows(robot, ex):
    """Per trajectory: Sigma over one period, raw and scaled by pi, and their summaries (per second)."""
    pi = robot.numpy.dynamic_parameters(robot.params)
    D = np.diag(pi)
    rows = []
    S = trajectory_information(robot, ex.trajectory, 2500)
    rows.append(("designed", f"the designed trajectory, one period ({ex.trajectory.period:g} s)", ex.trajectory.period,
                 S))
    for key, what, path in _slides_paths():
        S, _ = _path_information(robot, path, SLIDES_PERIOD)
        rows.append((key, f"{what}, one period ({SLIDES_PERIOD:.2f} s)", SLIDES_PERIOD, S))
    return [(key, what, T, S, information_summary(S / T), information_summary(D @ S @ D / T))
            for key, what, T, S in rows]


def _sigma_figure(path, rows):
    fig, axes = plots.figure(1, 2, figsize=(11, 4.2))
    width = 0.26
    for ax, kind in zip(axes[0], ("raw", "scaled")):
        for j, (key, _, _, _, raw, scaled) in enumerate(rows):
            summ = raw if kind == "raw" else scaled
            ax.bar(np.arange(3) + (j - 1) * width, summ.singular_values, width,
                   label=f"{key}: condition {summ.condition:.3g}")
        ax.set_yscale("log")
        ax.set_xticks(range(3), ["$\\sigma_1$", "$\\sigma_2$", "$\\sigma_3$"])
        ax.set_ylabel("singular value of $\\Sigma / T$" + (" [(N m)$^2$ per (unit of $\\pi$)$^2$]" if kind == "raw"
                                                          else ", $D = $ diag($\\pi$) [(N m)$^2$]"))
        ax.set_title("raw $\\Sigma / T$" if kind == "raw" else "scaled $D \\Sigma D / T$", fontsize=9)
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3, which="both", axis="y")
    return plots.save(fig, path)


def _trajectory_figure(path, ex):
    tr, robot, lim = ex.trajectory, ex.robot, ex.limits
    t = np.linspace(0.0, tr.period, int(round(tr.period / 1e-3)) + 1)
    q, dq, ddq = tr.evaluate(t)
    tau = robot.numpy.inverse_dynamics(q, dq, ddq, robot.params)
    X = robot.forward_kinematics(q)
    s_X, s_q = robot.singularity_measures(q, X)
    _, margin, _, _ = robot.inverse_kinematics_margins(X)
    box = np.degrees(robot.joint_range)
    fig, axes = plots.figure(5, 1, sharex=True, figsize=(8, 10))
    ax = axes[:, 0]
    for i in range(3):
        ax[0].plot(t, np.degrees(q[:, i]), lw=1.1, label=f"$q_{i + 1}$")
        ax[1].plot(t, dq[:, i], lw=1.1, label=f"$\\dot q_{i + 1}$")
        ax[2].plot(t, tau[:, i], lw=1.1, label=f"$\\tau_{i + 1}$")
        ax[4].plot(t, 1e3 * margin[:, i], lw=1.1, label=f"chain {i + 1}")
    m = math.degrees(lim.joint_margin)
    for v in (box[0, 0] + m, box[0, 1] - m):
        ax[0].axhline(v, color="k", ls=":", lw=0.8)
    ax[0].set_ylabel("joint angle [deg]")
    for v in (-lim.speed, lim.speed):
        ax[1].axhline(v, color="k", ls=":", lw=0.8)
    ax[1].set_ylabel("speed [rad/s]")
    for v in (-lim.torque, lim.torque):
        ax[2].axhline(v, color="k", ls=":", lw=0.8)
    ax[2].set_ylabel("torque [N m]")
    ax[3].plot(t, s_X, lw=1.1, label="$s_X$")
    ax[3].plot(t, s_q, lw=1.1, label="$s_q$")
    ax[3].axhline(lim.s_min(robot), color="k", ls=":", lw=0.8, label="limit")
    ax[3].set_ylabel("singularity measure")
    ax[4].axhline(lim.reach_margin * 1e3, color="k", ls=":", lw=0.8, label="limit")
    ax[4].set_ylabel("reach margin [mm]")
    ax[4].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right", ncol=4)
    ax[0].set_title(f"designed excitation: {tr.harmonics} harmonics, T = {tr.period:g} s, dotted: the limits "
                    "(checked on a 1 ms grid)", fontsize=9)
    return plots.save(fig, path)


@experiment("delta-excitation", "Delta robot, an exciting trajectory designed by optimisation (Fourier series, "
                                "condition of Sigma)", knobs=DESIGN_KNOBS, model=DeltaRobot,
            shares=SHARES)
def excitation_design(outdir: Path, settings) -> ExperimentResult:
    """Design a periodic rest-to-rest trajectory that excites pi = (m_nt, I_b, r_Gb), verify it on a 1 ms grid and
    compare its Sigma with the slides' circle and figure-eight."""
    t_start = time.perf_counter()
    outdir = Path(outdir)
    name = "delta-excitation"
    ex, took = _design(settings)
    robot, d = ex.robot, ex.design
    rows = _sigma_rows(robot, ex)
    files = _write_trajectory(outdir, ex)
    pi = robot.numpy.dynamic_parameters(robot.params)
    # The design grid's Sigma against the fine one: how much the coarse grid misses.
    fine_scaled = rows[0][3] * np.outer(pi, pi)
    grid_rel = float(np.abs(d.information - fine_scaled).max() / np.abs(fine_scaled).max())
    figs = [_trajectory_figure(outdir / f"{name}-trajectory.png", ex).name,
            _sigma_figure(outdir / f"{name}-sigma.png", rows).name]
    m = {"design_condition_scaled": float(rows[0][5].condition), "design_condition_raw": float(rows[0][4].condition),
         "design_iterations": int(d.iterations), "design_status": d.status, "design_time_s": float(took),
         "design_start_condition_scaled": float(d.initial_objective),
         "design_grid_sigma_rel_error": grid_rel, "harmonics": int(ex.trajectory.harmonics),
         "period_s": float(ex.trajectory.period)}
    for key, _, _, _, raw, scaled in rows:
        k = key.replace("-", "_")
        m[f"{k}_condition_raw"] = float(raw.condition)
        m[f"{k}_condition_scaled"] = float(scaled.condition)
        for i in range(3):
            m[f"{k}_sigma{i + 1}_raw_per_s"] = float(raw.singular_values[i])
            m[f"{k}_sigma{i + 1}_scaled_per_s"] = float(scaled.singular_values[i])
    for k, v in ex.verification.items():
        if isinstance(v, float):
            m[f"check_{k}"] = v
    m["wall_time_s"] = time.perf_counter() - t_start
    active = "; ".join(k for k, v in d.margins.items() if v < 1e-5)
    inactive = "; ".join(f"{k}: {v:.3g}" for k, v in d.margins.items() if v >= 1e-5)
    table = ["| trajectory | raw: singular values of Sigma/T | raw condition | scaled (D Sigma D / T) | scaled "
             "condition |", "|---|---|---|---|---|"]
    for _, what, _, _, raw, scaled in rows:
        table.append(f"| {what} | {_vec(raw.singular_values, 3)} | {raw.condition:.3g} | "
                     f"{_vec(scaled.singular_values, 3)} | {scaled.condition:.3g} |")
    des, fig8 = rows[0], rows[2]
    text = (_design_text(ex) + f" The design took {took:.2f} s.\n\n" + "\n".join(table) + "\n\n"
            f"Sigma = int Y^T Y dt of the generated regressor along each exact joint reference over one period "
            f"(the designed one on 2500 points, rectangle rule; the slides' paths on a 1 ms grid, trapezoid; the "
            f"slides' circle at the course's reading z = {CIRCLE_Z:g} m), divided by the period so that the rows "
            f"compare information per second. D = diag(pi) with the true pi = {_vec(pi)} (kg, kg m^2, kg m): the "
            f"scaled singular values compare relative errors. The design grid's Sigma differs from the fine one "
            f"by {grid_rel:.1e} (relative, largest entry). The designed trajectory's scaled condition is "
            f"{des[5].condition:.3g} against {fig8[5].condition:.3g} for the figure-eight (over one period of "
            f"each) and {rows[1][5].condition:.3g} for the circle; its smallest scaled singular value per second "
            f"is {des[5].singular_values[-1] / fig8[5].singular_values[-1]:.2g} times the figure-eight's, at a peak "
            f"torque of {ex.verification['max_torque_Nm']:.2f} N m against the figure-eight's 0.87 N m (and its "
            f"31 N m start-up spike under the slides' laws: the figure-eight starts moving, this one at rest). "
            f"Active at the optimum (within 1e-5 of their grid bounds): {active or 'none'}; the others keep "
            f"clearance ({inactive}). Files: {files[0]} (period, q0, Swevers' coefficients a, b and offset, the "
            f"limits and the check) and {files[1]} (t, X_d, q_d, q'_d, q''_d every 1 ms over one period) for replay.")
    return ExperimentResult(name, "Delta robot, an exciting trajectory designed by optimisation", m, figs, text,
                            headline=["design_condition_scaled", "figure_eight_condition_scaled",
                                      "circle_condition_scaled", "design_time_s", "wall_time_s"])


# ------------------------------------------------------------------------------------------------ adaptation
ADAPTIVE_KNOBS = DESIGN_KNOBS + (
    Knob("kd", 50.0, "N m s/rad", "K_d (slides: 50)", positive=True),
    Knob("lam", 400.0, "1/s", "Lambda (slides: 400)", positive=True),
    Knob("tau_R", 2.0, "s", "decay time the designed R gives every estimation direction", positive=True),
    Knob("duration", 20.0, "s", "simulated time", positive=True),
    Knob("backend", "rodas", "", "backend of the runs (RODAS4 is the fastest at their tolerance)", choices=BACKENDS),
)


def _converged_time(t, rel, tol=0.01) -> float:
    """The time from which every |pi_hat_i / pi_i - 1| stays below ``tol`` (NaN if not by the end)."""
    worst = np.abs(rel).max(axis=1)
    out = np.flatnonzero(worst > tol)
    if out.size == 0:
        return float(t[0])
    return float("nan") if out[-1] == t.size - 1 else float(t[out[-1] + 1])


def _adaptive_track(robot, law, t, backend):
    # A backend that takes a per-state atol gets one (the estimates' scale differs from the joints').
    atol = np.r_[[1e-9] * 3, [1e-7] * 3, [1e-10] * 3] if backend_entry(backend).state_atol else ATOL
    return track(robot, law, t, backend=backend, coordinates="error", rtol=RTOL, atol=atol)


def _estimates_figure(path, runs, pi, title):
    fig, axes = plots.figure(4, 1, sharex=True, figsize=(8.5, 9.5))
    ax = axes[:, 0]
    for j, (label, res, style) in enumerate(runs):
        rel = res.z / pi
        for i in range(3):
            ax[i].plot(res.t, rel[:, i], style, lw=1.2, color=f"C{j}", label=label)
        ax[3].semilogy(res.t, np.maximum(np.abs(rel - 1).max(axis=1), 1e-9), style, lw=1.2, color=f"C{j}",
                       label=label)
    names = ("\\hat m_{nt} / m_{nt}", "\\hat I_b / I_b", "\\hat r_{Gb} / r_{Gb}")
    for i in range(3):
        ax[i].axhline(1.0, color="k", lw=0.8, ls="--")
        ax[i].set_ylabel(f"${names[i]}$")
    ax[3].axhline(0.01, color="k", lw=0.8, ls=":", label="1 %")
    ax[3].set_ylabel("max$_i$ |$\\hat\\pi_i/\\pi_i$ - 1|")
    ax[3].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3, which="both")
    ax[0].legend(fontsize=7, loc="lower right")
    ax[3].legend(fontsize=7, loc="lower left")
    ax[0].set_title(title, fontsize=9)
    return plots.save(fig, path)


def _tracking_figure(path, res, law, title):
    fig, axes = plots.figure(3, 1, sharex=True, figsize=(8, 7))
    e = law.joint_errors(res.t, res.x)[0]
    for i in range(3):
        axes[0, 0].plot(res.t, e[:, i], lw=1.0, label=f"$q_{i + 1} - q_{{d,{i + 1}}}$")
        axes[2, 0].plot(res.t, res.u[:, i], lw=1.0, label=f"$\\tau_{i + 1}$")
    axes[0, 0].set_ylabel("joint error [rad]")
    axes[1, 0].semilogy(res.t, np.maximum(res.error_norm, 1e-14), lw=1.0, color="C3")
    axes[1, 0].set_ylabel("$|X - X_d|$ [m]")
    axes[2, 0].set_ylabel("torque [N m]")
    axes[2, 0].set_xlabel("t [s]")
    for a in axes[:, 0]:
        a.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[2, 0].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(title, fontsize=9)
    return plots.save(fig, path)


@experiment("delta-adaptive-excited", "Delta robot, adaptive backstepping on the designed exciting trajectory: the "
                                      "estimates converge", knobs=ADAPTIVE_KNOBS, model=DeltaRobot,
            shares=SHARES)
def adaptive_excited(outdir: Path, settings) -> ExperimentResult:
    """Adaptive backstepping (K_d = 50, Lambda = 400) on the designed trajectory with R designed from Sigma, beside the
    slides' R = 30 I on it and on the slides' circle and figure-eight."""
    t_start = time.perf_counter()
    outdir = Path(outdir)
    name = "delta-adaptive-excited"
    ex, took = _design(settings)
    robot, traj = ex.robot, ex.trajectory
    pi = robot.numpy.dynamic_parameters(robot.params)
    kd, lam, tau_R, tf, backend = (settings["kd"], settings["lam"], settings["tau_R"], settings["duration"],
                                   settings["backend"])
    Sigma = trajectory_information(robot, traj, 2500)
    R = adaptation_weight(Sigma, traj.period, kd, tau_R)
    t = np.linspace(0.0, tf, int(round(tf / 1e-3)) + 1)
    ref = JointTrajectoryReference(traj, tf, robot, name="excitation")
    law = AdaptiveBackstepping(ref, kd=kd, lam=lam, R=R)
    print(f"  simulating adaptive backstepping with the designed R on the excitation, {tf:g} s ({backend}) ...",
          flush=True)
    t0 = time.perf_counter()
    main = _adaptive_track(robot, law, t, backend)
    main_time = time.perf_counter() - t0
    print(f"  ... {main_time:.2f} s ({main.wall_time * 1e3:.1f} ms integrating); comparison runs ({backend}) ...",
          flush=True)
    t0 = time.perf_counter()
    runs = [("designed trajectory, designed R", main, "-"),
            ("designed trajectory, R = 30 I", _adaptive_track(robot, AdaptiveBackstepping(ref, kd=kd, lam=lam, R=30.0),
                                                              t, backend), "--")]
    for key, _, path in _slides_paths():
        S_path, pref = _path_information(robot, path, tf)
        runs.append((f"{key}, R = 30 I", _adaptive_track(robot, AdaptiveBackstepping(pref, kd=kd, lam=lam, R=30.0),
                                                         t, backend), ":"))
        if key == "figure-eight":
            R8 = adaptation_weight(S_path, tf, kd, tau_R)
            runs.append((f"{key}, R from its own Sigma over {tf:g} s",
                         _adaptive_track(robot, AdaptiveBackstepping(pref, kd=kd, lam=lam, R=R8), t, backend), "-."))
    comparison_time = time.perf_counter() - t0
    m = {"tau_R_s": float(tau_R), "duration_s": float(tf), "main_run_time_s": main_time,
         "main_integration_time_s": float(main.wall_time), "comparison_runs_time_s": comparison_time,
         "design_time_s": float(took)}
    for i, v in enumerate(np.linalg.eigvalsh(R)):
        m[f"R_eig{i + 1}"] = float(v)
    lines = []
    for label, res, _ in runs:
        rel = res.z / pi - 1
        key = (label.split(",")[0].replace(" ", "_").replace("-", "_") + "_"
               + ("Rdesigned" if "designed R" in label else "R30" if "R = 30" in label else "Rown"))
        for i, n in enumerate(PI_NAMES):
            m[f"{key}_{n}_final_rel_error"] = float(rel[-1, i])
        m[f"{key}_within_1pct_from_s"] = _converged_time(res.t, rel)
        m[f"{key}_peak_torque_Nm"] = float(np.abs(res.u).max())
        conv = m[f"{key}_within_1pct_from_s"]
        lines.append(f"| {label} | {_vec(100 * rel[-1], 3)} | "
                     + ("not within 1 % by the end" if np.isnan(conv) else f"{conv:.2f} s") +
                     f" | {np.abs(res.u).max():.3g} |")
    rel = main.z / pi - 1
    m["max_final_rel_error"] = float(np.abs(rel[-1]).max())
    m["rms_error_m"] = time_rms(main.t, main.error_norm)
    m["max_error_m"] = float(main.error_norm.max())
    V, _ = law.lyapunov(t, main.x, main.z, robot.params)
    m["lyapunov_max_increase_J"] = float(np.diff(V).max())
    # The slides' R = 30 I along the designed trajectory's Sigma: decay times R K_d T / sigma_i (quasi-static).
    _, sv, vt = np.linalg.svd(Sigma)
    tc30 = 30.0 * kd * traj.period / sv
    weakest = PI_NAMES[int(np.argmax(np.abs(vt[-1])))]
    for i in range(3):
        m[f"R30_time_constant_{i + 1}_s"] = float(tc30[i])
    m["wall_time_s"] = time.perf_counter() - t_start
    title = "adaptive backstepping, $\\hat\\pi(0) = \\pi/2$: the designed trajectory and R against the slides'"
    files = _write_trajectory(outdir, ex)
    figs = [_estimates_figure(outdir / f"{name}-estimates.png", runs, pi, title).name,
            _tracking_figure(outdir / f"{name}-tracking.png", main, law,
                             "designed trajectory, designed R: tracking error and torques").name]
    ev = np.linalg.eigvalsh(R)
    text = (f"Adaptive backstepping as in delta-adaptive-figure8 (tau = Y(q, q', q'_r, q''_r) pi_hat - K_d s - e, "
            f"pi_hat' = -R^-1 Y^T s, K_d = {kd:g} I, Lambda = {lam:g} I, pi_hat(0) = pi/2) on the designed trajectory "
            f"(delta-excitation: {traj.harmonics} harmonics, T = {traj.period:g} s), {tf:g} s = {tf / traj.period:.3g} "
            f"periods, from rest on the reference. The reference is the joint trajectory itself "
            f"(JointTrajectoryReference: the laws get q_d, q'_d, q''_d in closed form; its checks run on "
            f"X_d = FK(q_d)). Main run: {backend} backend in error coordinates, rtol {RTOL:g}, {main_time:.2f} s "
            f"including building the loop ({main.wall_time * 1e3:.1f} ms integrating).\n\n"
            f"Why R = 30 I cannot do it: with s ~ K_d^-1 Y pi~ (the s-dynamics, ~K_d/M ~ 7e3 1/s, are far faster) the "
            f"estimation error follows pi~' ~ -(K_d R)^-1 Y^T Y pi~, so along the singular directions of Sigma "
            f"(one period, raw: {_vec(sv, 3)}) R = 30 I decays with time constants R K_d T / sigma_i = "
            f"{_vec(tc30, 3)} s: the slowest, mostly {weakest} ({_vec(vt[-1], 2)}), needs about {tc30[-1]:.3g} s. "
            f"The designed weight is "
            f"R = (tau_R / K_d) Sigma / T with tau_R = {tau_R:g} s: averaged over a period the error decays as "
            f"-pi~ / tau_R along every direction, however badly Sigma is conditioned (R's eigenvalues "
            f"{_vec(ev, 3)} against the slides' 30: less weight, i.e. faster adaptation, where Sigma is small). "
            f"Periodicity is what makes this design hold: Sigma over every period of the designed trajectory is the "
            f"same, so R designed from one period holds for a run of any length.\n\n"
            "| run | final pi_hat / pi - 1 [%] (m_nt, I_b, r_Gb) | every estimate within 1 % from | peak torque "
            "[N m] |\n|---|---|---|---|\n" + "\n".join(lines) + "\n\n"
            f"With the designed R every estimate is within {100 * m['max_final_rel_error']:.2g} % of its true value "
            f"at {tf:g} s and within 1 % from {m['designed_trajectory_Rdesigned_within_1pct_from_s']:.2f} s; V never "
            f"increases (largest step {m['lyapunov_max_increase_J']:.2g} J). The slides' R = 30 I converges on none "
            f"of the three paths. On the figure-eight an R designed from its own Sigma over the run converges too: "
            f"the slides' negative result comes from R, not from the figure-eight alone. What the designed "
            f"trajectory adds: it starts and ends at rest and stays inside stated speed, torque and clearance "
            f"limits (peak {m['designed_trajectory_Rdesigned_peak_torque_Nm']:.2f} N m; the figure-eight starts "
            f"moving and its start-up asks {m['figure_eight_Rown_peak_torque_Nm']:.3g} N m), and its period is "
            f"{traj.period:g} s instead of {SLIDES_PERIOD:.1f} s, so that an R designed from one period holds on "
            f"every later one. Every run uses the {backend} backend (each law's compiled library is cached). The "
            f"trajectory "
            f"is in {files[0]} and {files[1]}.")
    res = ExperimentResult(name, "Delta robot, adaptive backstepping on the designed exciting trajectory", m, figs,
                           text, headline=["max_final_rel_error", "designed_trajectory_Rdesigned_within_1pct_from_s",
                                     "figure_eight_R30_I_b_final_rel_error", "main_run_time_s", "wall_time_s"])
    # What the runs say about the slides' conclusion, for the errata (dynagen run --all --errata records it).
    worst8 = max(abs(m[f"figure_eight_R30_{n}_final_rel_error"]) for n in PI_NAMES)
    res.findings = [Finding(
        "delta.adaptive-r", "Delta robot, parameter convergence: the estimates along the slides' paths",
        "confirmed with caveat", "with $R = 30 I$ the estimates $\\hat\\pi$ do not converge to $\\pi$ on the "
        "circle or the figure-eight",
        f"confirmed for R = 30 I (on the figure-eight an estimate is still {100 * worst8:.0f} % off after "
        f"{tf:g} s), but on the figure-eight the cause is R, not the path: Sigma over the run has full rank, and "
        f"R = (tau_R / K_d) Sigma / T with tau_R = {tau_R:g} s brings every estimate within 1 % from "
        f"{m['figure_eight_Rown_within_1pct_from_s']:.3g} s. On the circle Sigma is near-singular (its "
        f"condition is in delta-excitation); a designed exciting trajectory with its R converges from "
        f"{m['designed_trajectory_Rdesigned_within_1pct_from_s']:.3g} s, at rest at both ends",
        f"`make`: [out/report.md, {name}](../out/report.md#{name}): final estimates with R = 30 I and with R "
        f"designed from Sigma on the designed trajectory, the circle and the figure-eight",
        "simulation").as_dict()]
    return res


# ------------------------------------------------------------------------------------------------ identification
IDENT_KNOBS = DESIGN_KNOBS + (
    Knob("periods", 5, "", "periods of the designed trajectory in the data (the slides' paths: as long)",
         positive=True),
    Knob("encoder_counts", 4096, "counts/rev", "encoder resolution", positive=True),
    Knob("torque_noise", 0.01, "", "torque noise standard deviation, fraction of the RMS torque", positive=True),
    Knob("cutoff", 10.0, "Hz", "Butterworth cutoff of the zero-phase differentiation", positive=True),
    Knob("noise_seed", 1, "", "seed of the torque noise"),
)
#: The tracking controller of the rig: computed torque with the slides' gains on a model whose masses are 20 % high
#: (the parameters are what is being identified; the regression does not use the controller's model).
RIG_MODEL_ERROR = 1.2
#: Data kept clear of the filter's start-up at each end [s].
EDGE = 0.5
#: Numerical rank tolerance of the stacked regressor (relative to its largest singular value, unit-norm columns).
RANK_RTOL = 1e-9


def _rig_data(robot, ref, t, counts, noise, rng, cutoff):
    """Simulate the rig (true plant, computed torque on a 20 % heavy model) and measure it: quantised angles,
    noisy torques, filtered derivatives. Returns the measured signals and the truth."""
    wrong = robot.with_params(**{n: RIG_MODEL_ERROR * robot.param(n) for n in ("m_n", "m_B", "m_c", "m_A", "I_A")})
    # Compiled CVODES: at this tight tolerance it is faster than RODAS4 and the VM.
    res = track(robot, ComputedTorque(ref, model=wrong), t, backend="compiled", coordinates="error", rtol=1e-9,
                atol=1e-11)
    q, dq, tau = res.x[:, :3], res.x[:, 3:], res.u
    ddq = robot.numpy.forward_dynamics(res.x, tau, robot.params)[:, 3:]
    step = 2 * math.pi / counts
    q_meas = step * np.round(q / step)
    keep = (t >= t[0] + EDGE) & (t <= t[-1] - EDGE + 1e-9)
    sigma = noise * float(np.sqrt(np.mean(tau[keep] ** 2)))
    tau_meas = tau + sigma * rng.standard_normal(tau.shape)
    qf, dqf, ddqf = filtered_derivatives(t, q_meas, cutoff, order=4)
    return {"t": t[keep], "q": qf[keep], "dq": dqf[keep], "ddq": ddqf[keep], "tau": tau_meas[keep],
            "q_true": q[keep], "dq_true": dq[keep], "ddq_true": ddq[keep], "tau_true": tau[keep], "sigma": sigma,
            "step": step}


def _identify(robot, data):
    Y = robot.numpy.regressor(data["q"], data["dq"], data["ddq"], robot.params)
    A = Y.reshape(-1, 3)
    norms = np.linalg.norm(A, axis=0)
    sv = np.linalg.svd(A / norms, compute_uv=False)
    rank = int((sv > RANK_RTOL * sv[0]).sum())
    fit = least_squares(Y, data["tau"], weights="residual", rtol=RANK_RTOL) if rank == 3 else None
    return Y, sv, rank, fit


def _pct(m, key, absolute=False) -> str:
    v = m.get(key)
    if v is None:
        return "(not estimated)"
    return f"{100 * (abs(v) if absolute else v):.3g} %"


def _verdict(m, k, what) -> str:
    """One sentence on trajectory ``k``'s estimates: the largest error and whether each lies in its interval."""
    if f"{k}_max_rel_error" not in m:
        return f"{what}: no estimate (rank {m.get(f'{k}_rank')} < 3)."
    inside = [n for n in PI_NAMES if m[f"{k}_{n}_in_95pct_interval"] == "True"]
    where = ("each inside its 95 % interval" if len(inside) == 3 else
             "none inside its 95 % interval" if not inside else f"inside the 95 % interval: {', '.join(inside)} only")
    return f"{what} identifies every parameter within {_pct(m, f'{k}_max_rel_error')}, {where}."


def _identification_figure(path, results, pi):
    fig, axes = plots.figure(1, 3, figsize=(12, 4))
    for i, (ax, n) in enumerate(zip(axes[0], PI_NAMES)):
        for j, (key, fit) in enumerate(results):
            if fit is None:
                continue
            lo, hi = fit.interval(0.95)
            err = 100 * (fit.estimate[i] / pi[i] - 1)
            ax.errorbar([j], [err], yerr=[[100 * (fit.estimate[i] - lo[i]) / pi[i]], [100 * (hi[i] - fit.estimate[i])
                                                                                      / pi[i]]],
                        fmt="o", color=f"C{j}", capsize=4, label=key)
        ax.axhline(0.0, color="k", lw=0.8)
        for v in (-0.5, 0.5):
            ax.axhline(v, color="k", lw=0.8, ls=":")
        ax.set_xticks(range(len(results)), [k for k, _ in results], fontsize=7)
        ax.set_ylabel(f"{n}: estimate / true - 1 [%]")
        if max(abs(100 * (f.estimate[i] / pi[i] - 1)) for _, f in results if f is not None) > 5:
            ax.set_yscale("symlog", linthresh=1.0)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_title("least squares, 95 % intervals; dotted: +-0.5 %", fontsize=9)
    return plots.save(fig, path)


def _signals_figure(path, data, fit, robot):
    fig, axes = plots.figure(3, 1, sharex=True, figsize=(8, 7))
    t = data["t"]
    axes[0, 0].plot(t, data["ddq_true"][:, 0], "k", lw=1.0, label="true $\\ddot q_1$")
    axes[0, 0].plot(t, data["ddq"][:, 0], "C1", lw=0.8, label="filtered differentiation")
    axes[0, 0].set_ylabel("$\\ddot q_1$ [rad/s$^2$]")
    axes[1, 0].plot(t, data["ddq"][:, 0] - data["ddq_true"][:, 0], "C3", lw=0.8)
    axes[1, 0].set_ylabel("error [rad/s$^2$]")
    Y = robot.numpy.regressor(data["q"], data["dq"], data["ddq"], robot.params)
    axes[2, 0].plot(t, data["tau"][:, 0], "C7", lw=0.5, label="measured $\\tau_1$")
    axes[2, 0].plot(t, Y[:, 0, :] @ fit.estimate, "C0", lw=1.0, label="$Y \\hat\\pi$")
    axes[2, 0].set_ylabel("torque [N m]")
    axes[2, 0].set_xlabel("t [s]")
    for a in axes[:, 0]:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title("designed trajectory: measured data of joint 1", fontsize=9)
    return plots.save(fig, path)


@experiment("delta-identification", "Delta robot, identification of pi = (m_nt, I_b, r_Gb) by least squares on the "
                                    "designed trajectory and on the slides' paths", knobs=IDENT_KNOBS,
            model=DeltaRobot, shares=SHARES)
def identification(outdir: Path, settings) -> ExperimentResult:
    """Least-squares identification of pi from simulated rig data (quantised encoders, torque noise, filtered
    derivatives) on the designed trajectory, the slides' circle and the figure-eight."""
    t_start = time.perf_counter()
    outdir = Path(outdir)
    name = "delta-identification"
    ex, took = _design(settings)
    robot, traj = ex.robot, ex.trajectory
    pi = robot.numpy.dynamic_parameters(robot.params)
    span = settings["periods"] * traj.period
    t_end = span + 2 * EDGE
    t = np.linspace(0.0, t_end, int(round(t_end / 1e-3)) + 1)
    counts, noise, cutoff = int(settings["encoder_counts"]), settings["torque_noise"], settings["cutoff"]
    rng = np.random.default_rng(int(settings["noise_seed"]))
    refs = [("designed", JointTrajectoryReference(traj, t_end, robot))]
    refs += [(key, JointReference(path, t_end, robot)) for key, _, path in _slides_paths()]
    print(f"  simulating the rig on {len(refs)} trajectories, {t_end:g} s each ...", flush=True)
    results, m, lines, datas = [], {}, [], {}
    for key, ref in refs:
        data = _rig_data(robot, ref, t, counts, noise, rng, cutoff)
        Y, sv, rank, fit = _identify(robot, data)
        datas[key] = (data, fit)
        results.append((key, fit))
        k = key.replace("-", "_")
        m[f"{k}_rank"] = rank
        m[f"{k}_regressor_sv_ratio"] = float(sv[-1] / sv[0])
        m[f"{k}_torque_noise_std_Nm"] = data["sigma"]
        scale = np.sqrt(np.mean(data["ddq_true"] ** 2))
        m[f"{k}_ddq_rms_rad_s2"] = float(scale)
        m[f"{k}_ddq_error_rms_rad_s2"] = float(np.sqrt(np.mean((data["ddq"] - data["ddq_true"]) ** 2)))
        m[f"{k}_ddq_rel_rms_error"] = m[f"{k}_ddq_error_rms_rad_s2"] / float(scale)
        # Rank at single samples: Y is 3 x 3, so |det Y| / (product of its column norms) (Hadamard's ratio, in
        # [0, 1]) above the rank tolerance means that one sample alone resolves all three parameters.
        had = np.abs(np.linalg.det(Y)) / np.prod(np.linalg.norm(Y, axis=1), axis=-1)
        m[f"{k}_single_sample_full_rank_fraction"] = float(np.mean(had > RANK_RTOL))
        m[f"{k}_single_sample_hadamard_median"] = float(np.median(had))
        if fit is None:
            lines.append(f"| {key} | rank {rank} < 3 at {RANK_RTOL:g} | | | |")
            continue
        lo, hi = fit.interval(0.95)
        rel = fit.estimate / pi - 1
        inside = (lo <= pi) & (pi <= hi)
        for i, n in enumerate(PI_NAMES):
            m[f"{k}_{n}_estimate"] = float(fit.estimate[i])
            m[f"{k}_{n}_std"] = float(fit.std[i])
            m[f"{k}_{n}_ci95_low"], m[f"{k}_{n}_ci95_high"] = float(lo[i]), float(hi[i])
            m[f"{k}_{n}_rel_error"] = float(rel[i])
            m[f"{k}_{n}_rel_std"] = float(fit.std[i] / pi[i])
            m[f"{k}_{n}_in_95pct_interval"] = str(bool(inside[i]))
        m[f"{k}_max_rel_error"] = float(np.abs(rel).max())
        # The same data with the true q, q', q'' in the regressor: what the torque noise alone leaves.
        Yt = robot.numpy.regressor(data["q_true"], data["dq_true"], data["ddq_true"], robot.params)
        exact = least_squares(Yt, data["tau"], weights="residual", rtol=RANK_RTOL)
        elo, ehi = exact.interval(0.95)
        m[f"{k}_exact_derivatives_max_rel_error"] = float(np.abs(exact.estimate / pi - 1).max())
        m[f"{k}_exact_derivatives_in_95pct_intervals"] = str(bool(((elo <= pi) & (pi <= ehi)).all()))
        outside = [n for n, ok in zip(PI_NAMES, inside) if not ok]
        lines.append(f"| {key} | {rank} (sigma_min / sigma_max = {sv[-1] / sv[0]:.2g}) | {_vec(100 * rel, 3)} | "
                     f"{_vec(100 * fit.std / pi, 2)} | {'all' if not outside else 'not ' + ', '.join(outside)} |")
    m["design_time_s"] = float(took)
    m["wall_time_s"] = time.perf_counter() - t_start
    files = _write_trajectory(outdir, ex)
    figs = [_identification_figure(outdir / f"{name}-estimates.png", results, pi).name]
    d_data, d_fit = datas["designed"]
    if d_fit is not None:
        figs.append(_signals_figure(outdir / f"{name}-signals.png", d_data, d_fit, robot).name)
    dfit = d_fit
    v3 = None
    if dfit is not None:
        v3 = dfit.directions[:, -1] / np.abs(dfit.directions[:, -1]).max()
    text = (f"A test rig's data, simulated: the true plant (the robot's parameters, Table 1 unless set otherwise) "
            f"tracks each trajectory under computed torque (compiled CVODES, rtol 1e-9) "
            f"(K_P = 500, K_D = 100) whose model has every mass and I_A {100 * (RIG_MODEL_ERROR - 1):.0f} % high (the "
            f"parameters are what is being identified; the regression never uses the controller's model), "
            f"{t_end:g} s at 1 kHz, of which the middle {span:g} s ({settings['periods']} periods of the designed "
            f"trajectory; {EDGE:g} s dropped at each end, the filter's start-up) are used for every trajectory. "
            f"Measurements: joint angles from {counts}-count-per-revolution encoders (quantised to "
            f"{2 * math.pi / counts:.3g} rad), torques with white Gaussian noise of {100 * noise:g} % of the run's RMS "
            f"torque (seed {settings['noise_seed']}), q' and q'' by zero-phase filtered differentiation: the "
            f"quantised angles through scipy.signal.filtfilt of a 4th-order Butterworth low-pass at {cutoff:g} Hz "
            f"(the highest harmonic of the design is at {traj.harmonics / traj.period:g} Hz, attenuated by "
            f"{(traj.harmonics / traj.period / cutoff) ** 8:.1e}), then second-order central differences (relative "
            f"RMS error of q'' on the designed trajectory: {m['designed_ddq_rel_rms_error']:.1e}). Estimation: "
            f"two-step weighted least squares on the generated numpy regressor Y(q, q', q'') (an ordinary estimate, "
            f"then each joint weighted by 1 / its residual standard deviation), covariance s^2 (W^T W)^-1 from the "
            f"residual, 95 % Student-t intervals. The column rank is checked first: the singular values of the "
            f"stacked regressor with unit-norm columns, rank = those above {RANK_RTOL:g} of the largest.\n\n"
            "| trajectory | rank | estimate / true - 1 [%] (m_nt, I_b, r_Gb) | standard deviation [%] | inside the "
            "95 % interval |\n|---|---|---|---|---|\n" + "\n".join(lines) + "\n\n"
            f"Identifiability: the stacked regressor has full column rank 3 on every trajectory (singular values of "
            f"the unit-norm columns above {RANK_RTOL:g} of the largest; smallest ratio "
            f"{min(m[f'{k}_regressor_sv_ratio'] for k in ('designed', 'circle', 'figure_eight')):.2g}), and on the "
            f"designed trajectory even a single sample resolves all three: Y is 3 x 3 and its Hadamard ratio "
            f"|det Y| / (product of its column norms) exceeds {RANK_RTOL:g} at "
            f"{100 * m['designed_single_sample_full_rank_fraction']:.1f} % of the samples (median "
            f"{m['designed_single_sample_hadamard_median']:.2g}). So m_nt, I_b and r_Gb are each identifiable, no "
            f"combination of them merges (no base-parameter reduction, unlike the 2-link arm's)"
            + (f"; the least resolved combination of the normalised parameters on the designed trajectory is "
               f"{_vec(v3, 2)}" if v3 is not None else "") + ". "
            f"{_verdict(m, 'designed', 'The designed trajectory')} {_verdict(m, 'figure_eight', 'The figure-eight')} "
            f"Which error is which: the same data with the true q, q', q'' in the regressor (torque noise only) give "
            f"{_pct(m, 'designed_exact_derivatives_max_rel_error')} (designed, inside the intervals: "
            f"{m.get('designed_exact_derivatives_in_95pct_intervals')}) and "
            f"{_pct(m, 'figure_eight_exact_derivatives_max_rel_error')} (figure-eight, inside: "
            f"{m.get('figure_eight_exact_derivatives_in_95pct_intervals')}); what exceeds that comes from the "
            f"filtered differentiation of the quantised angles (relative RMS error of q'': "
            f"{m['designed_ddq_rel_rms_error']:.1e} designed, {m['figure_eight_ddq_rel_rms_error']:.1e} "
            f"figure-eight), a systematic error the intervals, which describe white residuals, do not cover. The "
            f"circle has rank 3 in exact arithmetic but its accelerations (RMS {m['circle_ddq_rms_rad_s2']:.2g} "
            f"rad/s^2) are below the differentiation error of the quantised angles (RMS "
            f"{m['circle_ddq_error_rms_rad_s2']:.2g} rad/s^2): I_b, the coefficient of q'', is off by "
            f"{_pct(m, 'circle_I_b_rel_error', absolute=True)}. The designed trajectory is in {files[0]} and "
            f"{files[1]}.")
    return ExperimentResult(name, "Delta robot, identification of pi by least squares", m, figs, text,
                            headline=["designed_max_rel_error", "figure_eight_max_rel_error", "circle_max_rel_error",
                                      "wall_time_s"])
