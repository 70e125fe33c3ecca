"""Robot-arm experiments: the Franka Panda from its URDF (derived by recursive Newton-Euler) on the runtime
the course's systems use. Not from the slides: they show the toolkit on a robot its users own."""

from __future__ import annotations

from pathlib import Path

import casadi
import numpy as np

from ... import plots
from ...laws import ComputedTorque, SlotineLi
from ...limits import LimitError
from ...metrics import time_rms
from ...simulate import simulate_batch, track
from ...systems.arm import Arm
from ...trajectories import Path as TPath
from ..registry import BACKENDS, ExperimentResult, Knob, experiment

#: The Panda's ready pose (Franka's "ready" configuration): the hand above the table, pointing down.
READY = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


def hand_circle(arm: Arm, radius: float, period: float, center_offset=(0.0, 0.0, 0.0), name="hand-circle"):
    """A horizontal circle of the hand's TCP through its ready position, rest to rest once every ``period``.

    ``theta = 2 pi s(u)``, ``s = 10 u^3 - 15 u^4 + 6 u^5`` with ``u = (t mod T) / T``: speed and acceleration
    vanish at the start of every lap, so the laps join smoothly and a tracking run starts at rest.
    """
    p0, _ = arm.pose(READY)
    c = p0 + np.asarray(center_offset, float) - np.array([radius, 0.0, 0.0])

    def expr(t):
        u = casadi.fmod(t, period) / period
        s = 10 * u**3 - 15 * u**4 + 6 * u**5
        th = 2 * np.pi * s
        return casadi.vertcat(c[0] + radius * casadi.cos(th), c[1] + radius * casadi.sin(th), c[2] + 0 * t)

    return TPath(name, expr, f"horizontal circle of radius {radius} m of the hand's TCP about {c.round(4).tolist()} m, "
                 f"rest to rest every {period} s", period)


#: The three Panda experiments run in one worker (``dynagen run --jobs``): they load one model and, at the
#: course's settings, solve the circle's inverse kinematics once.
SHARES = "panda"


def _reference(arm: Arm, radius: float, period: float, duration: float):
    """The hand circle's joint reference; kept per arm (its parameters) and path, as the IK beneath it is."""
    key = (arm.params.tobytes(), radius, period, duration)
    cache = _REFERENCES
    if key not in cache:
        if len(cache) >= 4:
            cache.pop(next(iter(cache)))
        cache[key] = arm.cartesian_reference(hand_circle(arm, radius, period), duration, q0=READY, period=period)
    return cache[key]


_REFERENCES: dict = {}


def _heavier_hand(arm: Arm, extra: float) -> Arm:
    """The arm whose last body (hand and fingers) weighs ``1 + extra`` times its nominal, inertia scaled alike."""
    b = "panda_link7"
    names = [f"{k}_{b}" for k in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")]
    return arm.with_params(**{n: arm.param(n) * (1 + extra) for n in names})


def _common_knobs(period, duration, hand_error=True):
    knobs = (Knob("radius", 0.1, "m", "radius of the hand's circle", positive=True),
             Knob("period", period, "s", "time of one lap (rest to rest)", positive=True),
             Knob("duration", duration, "s", "simulated time", positive=True))
    if hand_error:
        knobs += (Knob("hand_error", 0.2, "1", "the plant's last body is this fraction heavier than the model's"),)
    return knobs


@experiment("arm-panda-ct-circle", "Franka Panda (URDF, 7 DOF): computed torque along a circle of its hand",
            knobs=_common_knobs(4.0, 4.0) + (
                Knob("kp", 400.0, "1/s^2", "proportional gain K_P = kp I", positive=True),
                Knob("kd", 40.0, "1/s", "derivative gain K_D = kd I", positive=True),
                Knob("backend", "casadi", "", "simulation backend (rtol 1e-8, atol 1e-10)", choices=BACKENDS)),
            model=Arm, shares=SHARES)
def panda_ct(outdir: Path, settings) -> ExperimentResult:
    """The hand's TCP along a 10 cm circle in 4 s by computed torque, inside the URDF's joint, speed and torque
    limits; the same circle in 1 s is refused, naming the limit it would break."""
    arm = settings.model(Arm("panda"))
    T, r, dur = settings["period"], settings["radius"], settings["duration"]
    ref = _reference(arm, r, T, dur)
    plant = _heavier_hand(arm, settings["hand_error"])
    t = np.linspace(0.0, dur, int(round(dur / 0.005)) + 1)
    law = ComputedTorque(arm, ref, kp=settings["kp"], kd=settings["kd"])
    res = track(plant, law, t, backend=settings["backend"], rtol=1e-8, atol=1e-10)
    err = np.linalg.norm(res.y - res.y_ref, axis=1)
    lim = arm.limits
    used = arm.check_motion(t, res.x[:, :7], res.x[:, 7:14], res.u)
    fast = 1.0
    try:
        arm.cartesian_reference(hand_circle(arm, r, fast), fast, q0=READY, period=fast)
        refused = "not refused"
    except LimitError as exc:
        refused = str(exc)
    name = "arm-panda-ct-circle"
    f1 = plots.time_series(outdir / f"{name}.png", t, {
        "hand error [mm]": {"|p - p_d|": 1e3 * err},
        "torque / limit": {f"joint {k + 1}": res.u[:, k] / lim.effort[k] for k in range(7)},
        "speed / limit": {f"joint {k + 1}": res.x[:, 7 + k] / lim.velocity[k] for k in range(7)},
    }, title="Panda, computed torque, hand circle")
    rms = time_rms(t, err)
    return ExperimentResult(
        name, panda_ct.__doc__.splitlines()[0],
        metrics={"rms_hand_error_m": rms, "max_hand_error_m": float(err.max()), "final_hand_error_m": float(err[-1]),
                 "ik_fit_error_m": ref.fit_error, "peak_torque_fraction": float(np.nanmax(used.effort)),
                 "peak_speed_fraction": float(np.nanmax(used.velocity)),
                 "peak_position_fraction": float(np.nanmax(used.position)), "fast_circle_refused": refused,
                 "real_time_factor": res.real_time_factor},
        figures=[f1.name],
        headline=["rms_hand_error_m", "max_hand_error_m", "peak_torque_fraction", "real_time_factor"],
        text=(f"The Panda of example-robot-data's URDF (fingers locked), derived by recursive Newton-Euler "
              f"(`derivations/arms/panda.py`, checked against Pinocchio). Path: a horizontal circle of radius {r:g} m "
              f"of the hand's TCP through its position in the ready pose, rest to rest in {T:g} s. The joint "
              f"reference is the inverse kinematics of the path on 801 points (position only, nearest the ready "
              f"pose), fitted by 24 harmonics per joint: the fit puts the TCP within {ref.fit_error:.1e} m of the "
              f"path. Before the run, the reference's positions, speeds and inverse-dynamics torques are checked "
              f"against the URDF's limits with 5 % of each range kept free. Law: computed torque with the nominal "
              f"model, K_P = {settings['kp']:g} I, K_D = {settings['kd']:g} I; plant: the last body "
              f"{100 * settings['hand_error']:.0f} % heavier. Simulated {dur:g} s, output every 5 ms, "
              f"{settings['backend']} backend, rtol 1e-8, atol 1e-10. The hand stays within {err.max() * 1e3:.2f} mm "
              f"of the circle (RMS {rms * 1e3:.2f} mm over the run); the motion uses at most "
              f"{100 * np.nanmax(used.effort):.0f} % of a torque limit and {100 * np.nanmax(used.velocity):.0f} % of a "
              f"speed limit. The same circle in {fast:g} s is refused: {refused}"),
    )


@experiment("arm-panda-adaptive", "Franka Panda: the Slotine-Li adaptive law on its base regressor",
            knobs=_common_knobs(4.0, 12.0) + (
                Knob("kd", 40.0, "N m s/rad", "K_D = kd I on the sliding variable", positive=True),
                Knob("lam", 10.0, "1/s", "Lambda = lam I", positive=True),
                Knob("gamma", 2.0, "1", "adaptation gain Gamma = gamma I", positive=True),
                Knob("backend", "casadi", "", "simulation backend (rtol 1e-8, atol 1e-10)", choices=BACKENDS)),
            model=Arm, shares=SHARES)
def panda_adaptive(outdir: Path, settings) -> ExperimentResult:
    """Three laps of the hand's circle with the Slotine-Li law adapting the Panda's base parameters from the
    nominal ones: the tracking error of the last lap against the first."""
    arm = settings.model(Arm("panda"))
    T, r, dur = settings["period"], settings["radius"], settings["duration"]
    ref = _reference(arm, r, T, dur)
    plant = _heavier_hand(arm, settings["hand_error"])
    t = np.linspace(0.0, dur, int(round(dur / 0.01)) + 1)
    law = SlotineLi(arm, ref, kd=settings["kd"], lam=settings["lam"], gamma=settings["gamma"])
    res = track(plant, law, t, backend=settings["backend"], rtol=1e-8, atol=1e-10)
    err = np.linalg.norm(res.y - res.y_ref, axis=1)
    nb = len(arm.numpy.BASE_COLUMNS)
    theta = res.z[:, :nb]
    true = plant.numpy.base_parameters(plant.params)
    nominal = arm.numpy.base_parameters(arm.params)
    # What the estimates predict: the joint forces Y_b theta_hat against the plant's along the last lap.
    qd, dqd, ddqd = ref.joint(t)
    Yb = arm.numpy.base_regressor(qd, dqd, ddqd, arm.params)
    pred = np.linalg.norm(np.einsum("kij,kj->ki", Yb, theta - true), axis=1)
    pred0 = np.linalg.norm(Yb @ (nominal - true), axis=1)
    laps = [(t >= k * T) & (t <= (k + 1) * T) for k in range(int(round(dur / T)))]
    first, last = (time_rms(t[m], err[m]) for m in (laps[0], laps[-1]))
    name = "arm-panda-adaptive"
    f1 = plots.time_series(outdir / f"{name}.png", t, {
        "hand error [mm]": {"|p - p_d|": 1e3 * err},
        "force error of the estimates [N m]": {"|Y_b (theta_hat - theta)|": pred, "nominal model": pred0},
    }, title="Panda, Slotine-Li on the base regressor")
    return ExperimentResult(
        name, panda_adaptive.__doc__.splitlines()[0],
        metrics={"rms_hand_error_first_lap_m": first, "rms_hand_error_last_lap_m": last,
                 "force_error_of_estimates_last_lap_Nm": time_rms(t[laps[-1]], pred[laps[-1]]),
                 "force_error_of_nominal_Nm": time_rms(t[laps[-1]], pred0[laps[-1]]),
                 "base_parameters": nb, "real_time_factor": res.real_time_factor},
        figures=[f1.name],
        headline=["rms_hand_error_first_lap_m", "rms_hand_error_last_lap_m", "force_error_of_estimates_last_lap_Nm"],
        text=(f"The hand's circle of `arm-panda-ct-circle` ({r:g} m, {T:g} s a lap), {dur / T:.0f} laps. Law: "
              f"Slotine and Li's, tau = Y_b(q, q', q_r', q_r'') theta_hat - K_D s, theta_hat' = -Gamma Y_b^T s, on "
              f"the Panda's {nb} base parameters (`reference_base_regressor`, its C Christoffel's), estimates "
              f"starting at the nominal model's; K_D = {settings['kd']:g} I, Lambda = {settings['lam']:g} I, "
              f"Gamma = {settings['gamma']:g} I. Plant: the last body {100 * settings['hand_error']:.0f} % heavier. "
              f"{settings['backend']} backend, rtol 1e-8, atol 1e-10, output every 10 ms. The RMS hand error drops "
              f"from {first * 1e3:.3f} mm in the first lap to {last * 1e3:.3f} mm in the last. The estimates need not "
              f"converge to the true base parameters (one circle does not excite them all); what they predict of the "
              f"joint forces along the path does: their force error is {time_rms(t[laps[-1]], pred[laps[-1]]):.3g} N m "
              f"RMS in the last lap against {time_rms(t[laps[-1]], pred0[laps[-1]]):.3g} N m for the nominal model."),
    )


@experiment("arm-panda-montecarlo", "Franka Panda: Monte Carlo of computed torque with model errors (RODAS4 batch)",
            knobs=_common_knobs(4.0, 4.0, hand_error=False) + (
                Knob("runs", 32, "", "plants drawn", positive=True),
                Knob("spread", 0.2, "1", "each body's parameters scaled by a factor uniform in 1 +- spread",
                     positive=True),
                Knob("backend", "rodas", "", "batch backend (rtol 1e-6, atol 1e-9)", choices=BACKENDS)),
            model=Arm, shares=SHARES)
def panda_montecarlo(outdir: Path, settings) -> ExperimentResult:
    """Computed torque on the nominal model, plants whose every body is scaled by a random factor: the spread of
    the hand's error along the circle, integrated as one RODAS4 batch."""
    arm = settings.model(Arm("panda"))
    T, r, dur = settings["period"], settings["radius"], settings["duration"]
    ref = _reference(arm, r, T, dur)
    t = np.linspace(0.0, dur, int(round(dur / 0.01)) + 1)
    law = ComputedTorque(arm, ref, kp=400.0, kd=40.0)
    n_runs, spread = settings["runs"], settings["spread"]
    rng = np.random.default_rng(20261222)
    params = np.tile(arm.params, (n_runs, 1))
    for b in arm.numpy.BODY_LINKS:
        link = b[0]
        idx = [arm.index(f"{k}_{link}") for k in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")]
        # One factor per body keeps each drawn body a rigid body (its pseudo-inertia scaled, still positive).
        params[:, idx] *= rng.uniform(1 - spread, 1 + spread, (n_runs, 1))
    x0 = law.start_state(0.0, arm)
    batch = simulate_batch(arm.plant(), np.tile(x0, (n_runs, 1)), t, law, params=params, backend=settings["backend"],
                           rtol=1e-6, atol=1e-9)
    y = arm.numpy.output(batch.x, arm.params)
    y_ref = ref.path.evaluate(t, 0)[0]
    err = np.linalg.norm(y - y_ref[None], axis=2)
    rms = np.array([time_rms(t, e) for e in err])
    name = "arm-panda-montecarlo"
    f1 = plots.time_series(outdir / f"{name}.png", t, {
        "hand error [mm]": {"median over the runs": 1e3 * np.median(err, axis=0),
                            "largest over the runs": 1e3 * err.max(axis=0)},
    }, title=f"Panda, computed torque, {n_runs} plants within +-{100 * spread:.0f} %")
    return ExperimentResult(
        name, panda_montecarlo.__doc__.splitlines()[0],
        metrics={"runs": int(n_runs), "ok_runs": int(batch.ok.sum()), "median_rms_hand_error_m": float(np.median(rms)),
                 "p95_rms_hand_error_m": float(np.percentile(rms, 95)), "worst_rms_hand_error_m": float(rms.max()),
                 "batch_backend": batch.backend, "wall_time_s": float(batch.wall_time)},
        figures=[f1.name],
        headline=["median_rms_hand_error_m", "p95_rms_hand_error_m", "worst_rms_hand_error_m"],
        text=(f"The circle of `arm-panda-ct-circle`, computed torque on the nominal model (K_P = 400 I, K_D = 40 I). "
              f"{n_runs} plants: each body's ten parameters scaled by one factor uniform in [{1 - spread:g}, "
              f"{1 + spread:g}] (seed 20261222), integrated together by the {batch.backend} batch backend, rtol 1e-6, "
              f"atol 1e-9, output every 10 ms. {int(batch.ok.sum())} of {n_runs} runs finished. RMS hand error: median "
              f"{np.median(rms) * 1e3:.3f} mm, 95th percentile {np.percentile(rms, 95) * 1e3:.3f} mm, worst "
              f"{rms.max() * 1e3:.3f} mm."),
    )
