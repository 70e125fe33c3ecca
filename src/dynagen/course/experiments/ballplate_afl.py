"""Ball-and-plate tracking by approximate feedback linearization (slides: "Control - circular/infinity trajectory").

Every run is on the full 4-DOF Lagrangian plant with torque inputs
(``BallPlate().plant()``), casadi backend, with the controller of
:mod:`dynagen.systems.ballplate`, through the generic
:func:`dynagen.simulate.track`. The slides show the plots but give no
numbers for the ball-and-plate paths; the references used are stated in each
result's text.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ... import plots
from ...findings import Finding
from ...simulate import track
from ...systems import ballplate as bp
from .. import slides
from ..registry import BACKENDS, ExperimentResult, Knob, experiment, sweep

SETTLE = 10.0  # [s] start of the window of the steady tracking metrics
#: Default backend of the ball-and-plate tracking runs and their tolerances.
BACKEND = "rodas"
RTOL, ATOL = 1e-8, 1e-10


def _knobs(duration, pd=False):
    ks = [Knob("gains", tuple(float(v) for v in bp.SLIDES_GAINS[0, :4]), "", "K per axis (k1, k2, k3, k4) of the "
               "chains of eq. (18); the slides' (24, 50, 13, 10)", positive=True)]
    if pd:
        ks += [Knob("kp_plate", bp.SLIDES_PD[0], "N m/rad", "K_P of the plate PD", positive=True),
               Knob("kd_plate", bp.SLIDES_PD[1], "N m s/rad", "K_D of the plate PD", positive=True)]
    ks += [Knob("duration", float(duration), "s", "simulated time (the steady window starts at 10 s)",
                positive=True),
           Knob("backend", BACKEND, "", "simulation backend (rtol 1e-8, atol 1e-10)", choices=BACKENDS)]
    return tuple(ks)


def _finding(fid, where, tag, printed, right, name, evidence, basis="simulation") -> dict:
    return Finding(fid, where, tag, printed, right,
                   f"`make`: [out/report.md, {name}](../out/report.md#{name}): {evidence}", basis).as_dict()


class _Run:
    """One tracking run and what the figures and texts read from it."""

    def __init__(self, reference, t, x0=None, *, wiring="torque", gains=None, model=None, backend=BACKEND,
                 pd=bp.SLIDES_PD):
        self.model = bp.BallPlate() if model is None else model
        self.controller = bp.BallPlateAFL(reference, gains, wiring, model=self.model, kp=pd[0], kd=pd[1], x0=x0)
        self.plant = self.model.plant("forward_dynamics_accel" if wiring == "acceleration" else "forward_dynamics")
        self.result = track(self.plant, self.controller, t, x0, backend=backend, rtol=RTOL, atol=ATOL)
        self.diagnostics = bp.diagnose(self.plant, self.controller, self.result)
        self.metrics = bp.afl_metrics(self.plant, self.controller, self.result, self.diagnostics, SETTLE)


def _path_plot(path: Path, run, title: str, extra=None):
    """Ball path on the plate against the reference, with the plate and the allowed square."""
    fig, axes = plots.figure(1, 1, figsize=(5.0, 5.0))
    ax = axes[0, 0]
    half = run.model.param("l_p") / 2
    lim = run.model.plate_limit()
    ref = run.result.y_ref
    ax.plot([-half, half, half, -half, -half], [-half, -half, half, half, -half], "k-", lw=1.5, label="plate edge")
    ax.plot([-lim, lim, lim, -lim, -lim], [-lim, -lim, lim, lim, -lim], "k:", lw=0.8,
            label="allowed (l_p/2 - r - margin)")
    ax.plot(ref[:, 0], ref[:, 1], "--", color="tab:gray", lw=1.2, label="reference")
    ax.plot(run.result.x[:, 0], run.result.x[:, 1], "-", color="tab:blue", lw=1.2, label="ball")
    if extra is not None:
        ax.plot(extra.result.x[:, 0], extra.result.x[:, 1], "-", color="tab:red", lw=0.8, alpha=0.7,
                label="ball, K from poles (-1, -2, -3, -4)")
    ax.plot(run.result.x[0, 0], run.result.x[0, 1], "o", color="tab:blue", ms=4)
    ax.set_aspect("equal")
    ax.set_xlim(-1.05 * half, 1.05 * half)
    ax.set_ylim(-1.05 * half, 1.05 * half)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    ax.set_title(title, fontsize=9)
    return plots.save(fig, path)


def _signals_plot(path: Path, run, title: str):
    r, d = run.result, run.diagnostics
    return plots.time_series(path, r.t, {
        "error [m]": {"x - x_d": d.position_error[:, 0], "y - y_d": d.position_error[:, 1]},
        "plate [rad]": {"alpha": r.x[:, 2], "beta": r.x[:, 3]},
        "torque [N m]": {"tau_alpha": d.tau[:, 0], "tau_beta": d.tau[:, 1]},
        "|E_ii| [m/(s^2 rad)]": {"|E_11|": np.abs(d.E[:, 0]), "|E_22|": np.abs(d.E[:, 1])},
    }, title=title)


def _steady_error_plot(path: Path, run, title: str):
    r, d = run.result, run.diagnostics
    w = r.t >= SETTLE
    return plots.time_series(path, r.t[w], {
        "error [m]": {"x - x_d": d.position_error[w, 0], "y - y_d": d.position_error[w, 1]},
        "|psi| (neglected)": {"psi_3 (x chain)": np.abs(d.psi[w, 2]), "psi_7 (y chain)": np.abs(d.psi[w, 6])},
    }, title=title)


def _on_reference(reference, t, wiring="torque", **kw):
    """The loop started exactly on the reference (xi(0) = xi_d(0)), with the a-priori error bound."""
    run = _Run(reference, t, bp.state_on_reference(reference, t[0]), wiring=wiring, **kw)
    K = run.controller.K
    prior = bp.tracking_error_bound(bp.ideal_trajectory(reference, t)[2], K)
    post = bp.tracking_error_bound(run.diagnostics.psi, K)
    return run, prior, post


def _tracking(name: str, title: str, reference, t, outdir: Path, wiring: str = "torque", compare_placed=True,
              settings=None):
    kw = {}
    if settings is not None:
        kw = {"gains": settings["gains"], "model": settings.model(bp.BallPlate()), "backend": settings["backend"]}
        if wiring.startswith("pd"):
            kw["pd"] = (settings["kp_plate"], settings["kd_plate"])
    run = _Run(reference, t, wiring=wiring, **kw)
    on, prior, post = _on_reference(reference, t, wiring, **kw)
    placed_kw = {**kw, "gains": bp.PLACED_GAINS}
    placed = _Run(reference, t, wiring=wiring, **placed_kw) if compare_placed else None
    m = dict(run.metrics)
    m["on_reference_max_error_m"] = float(np.abs(on.diagnostics.position_error).max())
    m["error_bound_prior_m"] = float(prior.max())
    m["error_bound_posterior_m"] = float(post.max())
    if placed is not None:
        m["placed_K_max_error_m"] = placed.metrics["max_error_m"]
        m["placed_K_max_ball_coordinate_m"] = placed.metrics["max_ball_coordinate_m"]
        m["placed_K_error_bound_prior_m"] = float(
            bp.tracking_error_bound(bp.ideal_trajectory(reference, t)[2], bp.PLACED_GAINS).max())
    m["real_time_factor"] = float(run.result.real_time_factor)
    f1 = _path_plot(outdir / f"{name}-path.png", run, title, placed)
    f2 = _signals_plot(outdir / f"{name}-signals.png", run, f"{title}: errors, plate angles, torques")
    f3 = _steady_error_plot(outdir / f"{name}-steady.png", run, f"{title}: error for t >= {SETTLE:g} s")
    return run, on, placed, m, [f1.name, f2.name, f3.name]


def _gains_text(run) -> str:
    k = run.controller.K[0, :4]
    poles = bp.closed_loop_poles(run.controller.K)[:4]
    roots = ", ".join(f"{p.real:.3g}" + (f" {'+' if p.imag > 0 else '-'} {abs(p.imag):.3g}j" if abs(p.imag) > 1e-12
                                        else "") for p in poles)
    slides_k = np.allclose(k, bp.SLIDES_GAINS[0, :4])
    return (f"Gains: {'the slides' if slides_k else 'set with --set gains:'} k = ({', '.join(f'{v:g}' for v in k)}) "
            f"per axis (closed-loop roots {roots}).")


def _text(reference, run, on, placed, m, wiring_text):
    x0 = run.result.x[0]
    t = run.result.t
    parts = [
        f"Reference: {reference.description} (the slides give no numbers; chosen to stay inside "
        f"|x|, |y| < {run.model.plate_limit():.2f} m = l_p/2 - r - {bp.PLATE_MARGIN} m). "
        f"Start: ball at rest at ({x0[0]:.2f}, {x0[1]:.2f}) m, plate level. "
        f"{_gains_text(run)} {wiring_text} Simulated {t[-1] - t[0]:.4g} s, output every "
        f"{(t[1] - t[0]) * 1e3:.3g} ms ({t.size} samples), rtol 1e-8, atol 1e-10; the steady figures are "
        f"over t >= {SETTLE:g} s, the RMS a time average.",
        f"After {SETTLE:g} s the tracking error is {m['rms_error_m']:.2e} m RMS, {m['max_error_m']:.2e} m max "
        f"(transient {m['max_error_all_m']:.3f} m); the plate tilts at most {m['max_plate_angle_rad']:.3f} rad, "
        f"the peak torque is {m['peak_torque_Nm']:.3f} N m and min |det E| = {m['min_abs_det_E']:.1f} "
        f"(singular-set floor active {100 * m['floor_active_fraction']:.0f} % of the time). The ball stays within "
        f"{m['max_ball_coordinate_m']:.3f} m of the centre (plate edge minus ball radius: {m['plate_limit_m']:.2f} m).",
        f"Started exactly on the reference (xi(0) = xi_d(0)) the error stays below "
        f"{m['on_reference_max_error_m']:.2e} m, within the bound {m['error_bound_prior_m']:.2e} m derived from "
        "e' = (A - BK) e + psi with the neglected terms psi along the reference (the terms the approximation "
        "drops, evaluated on the ideal trajectory); the error is what the dropped cubic terms cost.",
    ]
    if placed is not None:
        parts.append(
            f"With k = (24, 50, 35, 10) from the poles (-1, -2, -3, -4) (likely what the slides meant: "
            f"(s+1)(s+2)(s+3)(s+4) shares three of their four coefficients) the same start leaves "
            f"{m['placed_K_max_error_m']:.2e} m after {SETTLE:g} s (red in the path plot): the slides' lightly "
            "damped pair is what rings.")
    return "\n\n".join(parts)


TORQUE_TEXT = ("Wiring: the AFL law gives plate accelerations u; the torques are the exact map "
               "tau = plate_torque(x, u) of the change of coordinates to eq. (13).")
PD_TEXT = ("Wiring: the slides' PD loop, tau = K_P (theta_r - theta) + K_D (theta_r' - theta'), K_P = {kp}, "
           "K_D = {kd}, on plate-angle references theta_r obtained by integrating the AFL accelerations u twice "
           "(controller states), no feedforward. Inner-loop poles with I_p + I_b: {poles}: the rate loop is so "
           "stiff that the plate follows u closely; the slow angle mode does not matter because the outer loop "
           "feeds back the measured plate angles.")


def _grid(settings, dt=0.01):
    T = settings["duration"]
    return np.linspace(0.0, T, int(round(T / dt)) + 1)


def _result(name, title, m, figs, text, settings):
    return ExperimentResult(name, title, m, figs, text,
                            headline=["rms_error_m", "max_error_m", "placed_K_max_error_m", "peak_torque_Nm",
                                      "real_time_factor"])


def _gain_findings(res, name, m, path_what):
    """The slides' K against the pole placement, on a simulated path; the path's numbers (the slides give none)."""
    res.findings += [
        _finding(f"ballplate.gains-{name.split('-')[-1]}", f"Ball and plate, gains K ({path_what})",
                 "confirmed with caveat", "$K = (24, 50, 13, 10)$ per axis",
                 f"it stabilises the loop, but the lightly damped pair rings: after {SETTLE:g} s the error is still "
                 f"{m['max_error_m']:.1e} m, against {m['placed_K_max_error_m']:.1e} m with (24, 50, 35, 10), the "
                 "pole placement at (-1, -2, -3, -4) (finding `afl.gains`)", name,
                 f"max error after {SETTLE:g} s: {m['max_error_m']:.2e} m (printed K), {m['placed_K_max_error_m']:.2e} m "
                 "(placed K)"),
    ]


@experiment("ballplate-afl-circle", "Ball and plate, AFL: circle of radius 0.15 m, period 5 s, exact torque map",
            knobs=_knobs(20.0), model=bp.BallPlate)
def circle(outdir: Path, settings) -> ExperimentResult:
    """Ball and plate, AFL: circular trajectory on the 4-DOF torque plant."""
    name = "ballplate-afl-circle"
    ref = slides.circle_reference()
    t = _grid(settings)
    run, on, placed, m, figs = _tracking(name, "AFL, circle", ref, t, outdir, settings=settings)
    res = _result(name, circle.__doc__.splitlines()[0], m, figs, _text(ref, run, on, placed, m, TORQUE_TEXT),
                  settings)
    if settings.is_default:
        _gain_findings(res, name, m, "circle")
        res.findings.append(_finding(
            "ballplate.paths", "Ball and plate, control: circular and infinity trajectories", "ambiguity",
            "the two paths' plots, no radius, size or period",
            "chosen here: a circle of radius 0.15 m in 5 s and a figure-eight 0.2 m x 0.1 m in 8 s, both inside "
            f"|x|, |y| < {m['plate_limit_m'] - bp.PLATE_MARGIN:.2f} m (the plate's edge less the ball's radius and "
            f"{bp.PLATE_MARGIN} m)", name, f"the ball stays within {m['max_ball_coordinate_m']:.3f} m of the centre",
            basis="text"))
    return res


@experiment("ballplate-afl-figure8", "Ball and plate, AFL: figure eight 0.2 m x 0.1 m, period 8 s, exact torque map",
            knobs=_knobs(24.0), model=bp.BallPlate)
def figure8(outdir: Path, settings) -> ExperimentResult:
    """Ball and plate, AFL: figure-eight ("infinity") trajectory on the 4-DOF torque plant (three periods, 24 s)."""
    name = "ballplate-afl-figure8"
    ref = slides.figure_eight_reference()
    t = _grid(settings)
    run, on, placed, m, figs = _tracking(name, "AFL, figure eight", ref, t, outdir, settings=settings)
    res = _result(name, figure8.__doc__.splitlines()[0], m, figs, _text(ref, run, on, placed, m, TORQUE_TEXT),
                  settings)
    if settings.is_default:
        _gain_findings(res, name, m, "figure-eight")
    return res


@experiment("ballplate-pd-circle", "Ball and plate, AFL + the slides' plate PD (K_P = 400, K_D = 1000): circle",
            knobs=_knobs(20.0, pd=True), model=bp.BallPlate)
def pd_circle(outdir: Path, settings) -> ExperimentResult:
    """Ball and plate, AFL with the slides' PD loop on the plate angles: circular trajectory."""
    name = "ballplate-pd-circle"
    ref = slides.circle_reference()
    t = _grid(settings)
    run, on, placed, m, figs = _tracking(name, "AFL + plate PD, circle", ref, t, outdir, wiring="pd",
                                         settings=settings)
    exact = _Run(ref, t, wiring="torque", gains=settings["gains"], model=settings.model(bp.BallPlate()),
                 backend=settings["backend"])
    m["exact_torque_max_error_m"] = exact.metrics["max_error_m"]
    m["max_plate_rate_error_rad_s"] = float(np.abs(run.result.z[:, 2:4] - run.result.x[:, 6:8]).max())
    m["max_plate_angle_error_rad"] = float(np.abs(run.result.z[:, 0:2] - run.result.x[:, 2:4]).max())
    kp, kd = settings["kp_plate"], settings["kd_plate"]
    poles = ", ".join(f"{p:.4g}" for p in bp.pd_inner_loop_poles(kp, kd, settings.model(bp.BallPlate())))
    text = _text(ref, run, on, placed, m, PD_TEXT.format(poles=poles, kp=f"{kp:g}", kd=f"{kd:g}"))
    text += (f"\n\nPlate-angle reference error at most {m['max_plate_angle_error_rad']:.1e} rad, rate error "
             f"{m['max_plate_rate_error_rad_s']:.1e} rad/s; with the exact torque map instead the steady error is "
             f"{m['exact_torque_max_error_m']:.2e} m (this run: {m['max_error_m']:.2e} m).")
    res = _result(name, pd_circle.__doc__.splitlines()[0], m, figs, text, settings)
    res.headline = ["rms_error_m", "max_error_m", "exact_torque_max_error_m", "max_plate_angle_error_rad",
                    "real_time_factor"]
    if settings.is_default:
        res.findings.append(_finding(
            "ballplate.pd", "Ball and plate, control: PD", "ambiguity",
            "$\\tau_{PD} = K_P e + K_D \\dot e$, $K_P = 400$, $K_D = 1000$, without saying what $e$ is or how it "
            "meets the AFL law",
            "read as a PD on the plate angles, tracking references $\\theta_r$ obtained by integrating the AFL's "
            f"plate accelerations twice; the inner loop's poles are {poles} 1/s, so the plate follows closely",
            name, f"steady error {m['max_error_m']:.2e} m with the PD against {m['exact_torque_max_error_m']:.2e} m "
                  "with the exact torque map"))
    return res


# --------------------------------------------------------------------------- Monte Carlo sweep
def _circle_sweep_parts():
    """Circle tracking with the default (slides') K under plant-parameter error and initial offsets.

    Draws: the true m, I_b, I_p each uniform within +-20 % of Table 2 (the
    controller keeps the nominal model), the ball started within +-1 cm and
    +-1 cm/s of the state on the reference (``state_on_reference``). Metric: the
    largest tracking error over the last 2 s of 10 s; a run converges when it is
    below 5 mm (the slides' K decays like exp(-0.17 t), so offsets ring for a while).
    """
    T = np.linspace(0.0, 10.0, 501)
    ref = slides.circle_reference()

    def build():
        return bp.BallPlate().plant(), bp.BallPlateAFL(ref), T

    def sample(rng, n, plant):
        p = np.tile(plant.params, (n, 1))
        for name in ("m", "I_b", "I_p"):
            k = plant.model.index(name)
            p[:, k] *= rng.uniform(0.8, 1.2, n)
        x0 = np.tile(bp.state_on_reference(ref, T[0]), (n, 1))
        x0[:, 0:2] += rng.uniform(-0.01, 0.01, (n, 2))
        x0[:, 4:6] += rng.uniform(-0.01, 0.01, (n, 2))
        return x0, p

    def metric(batch, plant, ctrl):
        target = ctrl.reference.evaluate(batch.t, 0)[0]
        err = np.linalg.norm(batch.x[:, :, 0:2] - target[None], axis=2)
        return err[:, batch.t >= batch.t[-1] - 2.0].max(axis=1)

    # The metric reads the ball's position alone: the runs skip the plate torques along the grid.
    return {"build": build, "sample": sample, "metric": metric, "success": lambda v: v < 0.005,
            "options": {"inputs": False}}


sweep("ballplate-afl-circle", "max_error_last_2s_m", _circle_sweep_parts.__doc__)(_circle_sweep_parts)
