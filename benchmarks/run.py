"""``make bench``: time dynagen against its targets and baselines; write BENCHMARKS.md.

Every figure is a median over repeats (the machines are noisy), taken in one
run on one machine, so ratios between rows are meaningful. Sections register
with :func:`section`; each returns rows ``(what, median seconds, target seconds
or None, note)``.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "derivations"))
PY = sys.executable
DYNAGEN = [PY, "-m", "dynagen.cli"]


def derive_cmd(script, out, *extra):
    """``dynagen derive`` of one course script into ``out`` (named as in generated/)."""
    return DYNAGEN + ["derive", str(ROOT / "derivations" / f"{script}.py"), "--out", str(out), "--root", str(ROOT),
                      *extra]

SECTIONS = []


def section(title):
    def deco(fn):
        SECTIONS.append((title, fn))
        return fn
    return deco


def per_call(stmt, number=None, repeat=7):
    """Median seconds per call of ``stmt`` (a zero-argument callable)."""
    if number is None:
        t = timeit.timeit(stmt, number=1)
        number = max(1, int(0.05 / max(t, 1e-9)))
    return statistics.median(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def wall(cmd, repeat=3, env=None):
    """Median wall seconds of a subprocess."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def fmt_time(s):
    if s is None:
        return ""
    if s < 1e-6:
        return f"{s * 1e9:.0f} ns"
    if s < 1e-3:
        return f"{s * 1e6:.2f} µs"
    if s < 1:
        return f"{s * 1e3:.1f} ms"
    return f"{s:.2f} s"


# --------------------------------------------------------------------------- ball and plate pipeline
@section("Ball and plate: derivation and generated code")
def bench_ballplate():
    import casadi
    import sympy as sp

    import dynagen.generated.ballplate_casadi as bpc
    import dynagen.generated.ballplate_numpy as bp
    import ballplate

    rows = []
    env = dict(os.environ, PYTHONHASHSEED="0")
    with tempfile.TemporaryDirectory() as tmp:
        cold = wall(derive_cmd("ballplate", tmp, "--force"), env=env)
        noop = wall(derive_cmd("ballplate", tmp), repeat=5, env=env)
    rows.append(("cold `dynagen derive derivations/ballplate.py` (process wall time)", cold, 10.0,
                 "subprocess, includes Python start"))
    rows.append(("no-op `dynagen derive` (process wall time)", noop, 1.0,
                 "manifest and hash check only, neither sympy nor the script imported"))

    P = bp.DEFAULT_PARAMS
    rng = np.random.default_rng(0)
    x1 = rng.uniform(-0.2, 0.2, 8)
    u1 = rng.normal(size=2)
    xb = rng.uniform(-0.2, 0.2, (100_000, 8))
    ub = rng.normal(size=(100_000, 2))
    t_np1 = per_call(lambda: bp.forward_dynamics(x1, u1, P))
    t_npb = per_call(lambda: bp.forward_dynamics(xb, ub, P), repeat=5)
    rows.append(("numpy `forward_dynamics`, one state", t_np1, 20e-6, ""))
    rows.append(("numpy `forward_dynamics`, batch of 10⁵ states", t_npb, 50e-3, f"{t_npb / 1e5 * 1e9:.0f} ns/state"))

    # The baseline a user would write: sympy's lambdify of the same expressions.
    model = ballplate.derive_model()
    xdot = model.f12 + model.g12 * sp.Matrix([ballplate.tau_alpha, ballplate.tau_beta])
    syms = list(ballplate.STATE) + [ballplate.tau_alpha, ballplate.tau_beta] + [p.symbol for p in ballplate.PARAMETERS]
    lam = sp.lambdify(syms, list(xdot), "numpy", cse=True)
    args1 = list(x1) + list(u1) + list(P)
    argsb = list(xb.T) + list(ub.T) + list(P)
    np.testing.assert_allclose(np.array(lam(*args1)), bp.forward_dynamics(x1, u1, P), rtol=1e-12)
    t_l1 = per_call(lambda: lam(*args1))
    t_lb = per_call(lambda: lam(*argsb), repeat=5)
    rows.append(("baseline: sympy `lambdify(cse=True)`, one state", t_l1, None,
                 f"generated numpy is {t_l1 / t_np1:.2f}× its speed"))
    rows.append(("baseline: sympy `lambdify(cse=True)`, batch of 10⁵", t_lb, None,
                 f"generated numpy is {t_lb / t_npb:.2f}× its speed"))

    # The module's attribute is the checked function (shapes, finiteness, parameters: what a user calls);
    # .unchecked is the plain casadi.Function every graph, map and compiled path uses.
    checked = bpc.forward_dynamics
    f = checked.unchecked
    t_ca = per_call(lambda: f(x1, u1, P))
    dm = [casadi.DM(x1), casadi.DM(u1), casadi.DM(P)]
    t_cadm = per_call(lambda: f(*dm))
    t_chk = per_call(lambda: checked(*dm))
    fm = f.map(100_000)
    t_cab = per_call(lambda: fm(xb.T, ub.T, P), repeat=5)
    rows.append(("CasADi `ballplate_forward_dynamics`, one call with numpy input", t_ca, None, "conversion dominates"))
    rows.append(("CasADi, one call with DM input", t_cadm, None, "the plain `casadi.Function` (`.unchecked`)"))
    rows.append(("CasADi, one checked call with DM input", t_chk, None,
                 f"the module's attribute: shapes, finiteness and parameters checked, {(t_chk - t_cadm) * 1e6:.1f} µs "
                 "more"))
    rows.append(("CasADi `map(10⁵)` (SX virtual machine)", t_cab, None, f"{t_cab / 1e5 * 1e9:.0f} ns/state"))
    return rows


@section("Ball and plate: structural analysis (observability, accessibility)")
def bench_structure():
    import re

    env = dict(os.environ, PYTHONHASHSEED="0")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = subprocess.run(derive_cmd("ballplate_structure", tmp, "--force"), check=True, capture_output=True,
                             text=True, env=env)
        total = time.perf_counter() - t0
    rows.append(("cold `dynagen derive derivations/ballplate_structure.py` (process wall time)", total, 20.0,
                 "one run"))
    for label, secs in re.findall(r"^\s*\.\. (.*) \(([0-9.]+) s\)$", out.stdout, flags=re.M):
        rows.append((f"stage: {label}", float(secs), None, ""))
    return rows


# --------------------------------------------------------------------------- Delta robot
@section("Delta robot: derivation, kinematics, dynamics")
def bench_delta():
    import dynagen.generated.delta_casadi as dc
    import dynagen.generated.delta_numpy as dn
    from dynagen.backends.compiled import BufferedFunction, compile_batch, compile_functions

    rows = []
    env = dict(os.environ, PYTHONHASHSEED="0")
    with tempfile.TemporaryDirectory() as tmp:
        cold = wall(derive_cmd("delta", tmp, "--force"), repeat=1, env=env)
    rows.append(("cold `dynagen derive derivations/delta.py` (kinematics + dynamics, process wall time)", cold, 20.0,
                 "one run"))
    P = dn.DEFAULT_PARAMS
    rng = np.random.default_rng(0)
    q = rng.uniform(0.0, 0.8, (1_000_000, 3))
    X = dn.forward_kinematics(q, P)
    t_fk = per_call(lambda: dn.forward_kinematics(q, P), number=1, repeat=3)
    t_ik = per_call(lambda: dn.inverse_kinematics(X, P), number=1, repeat=3)
    assert np.abs(dn.inverse_kinematics(X, P) - q).max() < 1e-9
    rows.append(("numpy `forward_kinematics`, batch of 10⁶", t_fk, 1.0, ""))
    rows.append(("numpy `inverse_kinematics`, batch of 10⁶", t_ik, 1.0, ""))
    x1 = np.r_[0.3, 0.35, 0.4, 0.1, -0.2, 0.3]
    tau1 = np.array([0.1, 0.2, 0.3])
    xb = np.hstack([q[:100_000], rng.normal(size=(100_000, 3))])
    tb = rng.normal(size=(100_000, 3))
    t1 = per_call(lambda: dn.forward_dynamics(x1, tau1, P))
    tb_ = per_call(lambda: dn.forward_dynamics(xb, tb, P), number=1, repeat=5)
    rows.append(("numpy `forward_dynamics`, one state", t1, 30e-6, ""))
    rows.append(("numpy `forward_dynamics`, batch of 10⁵", tb_, 100e-3, f"{tb_ / 1e5 * 1e9:.0f} ns/state"))
    f = dc.forward_dynamics.unchecked
    rows.append(("CasADi `delta_forward_dynamics`, one call with numpy input", per_call(lambda: f(x1, tau1, P)),
                 None, "the plain `casadi.Function` (`.unchecked`)"))
    with tempfile.TemporaryDirectory() as tmp:
        lib = compile_functions([f], "delta_fd", directory=tmp)
        fc = lib["delta_forward_dynamics"]
        call = BufferedFunction(fc, fixed={2: P})
        np.testing.assert_allclose(call(x1, tau1), dn.forward_dynamics(x1, tau1, P), rtol=1e-12)
        fast = call.call
        rows.append(("compiled, through the runtime wrapper `BufferedFunction.call(x, tau)`",
                     per_call(lambda: fast(x1, tau1)), 1e-6, "two input copies + the call"))
        call.inputs[0][:] = x1
        call.inputs[1][:] = tau1
        rows.append(("compiled, `trigger()` on inputs written in place", per_call(call.trigger), None,
                     "the zero-copy path"))
        n = 100_000
        lib_m = compile_functions([f.map(n)], "delta_fd_map", directory=tmp, with_jacobians=False)
        fm = BufferedFunction(lib_m[f.map(n).name()], fixed={2: np.tile(P, n)})
        xbT, tbT = np.asfortranarray(xb.T).ravel(order="F"), np.asfortranarray(tb.T).ravel(order="F")
        out = fm(xbT, tbT)
        np.testing.assert_allclose(out.reshape(6, n, order="F").T[:3], dn.forward_dynamics(xb[:3], tb[:3], P),
                                   rtol=1e-11)
        t_map = per_call(lambda: fm(xbT, tbT), number=1, repeat=5)
        rows.append(("compiled CasADi `map(10⁵)` as one C function, 1 thread", t_map, None,
                     f"{t_map / n * 1e9:.0f} ns/state"))
        # The fast path: the same compiled function in a C loop split across the cores (OpenMP), reading
        # the (n, 6) and (n, 3) arrays in place and sharing one parameter vector.
        fb = compile_batch(f, directory=tmp)
        out_b = fb(xb, tb, P)
        ref_b = dn.forward_dynamics(xb, tb, P)
        assert np.abs(out_b - ref_b).max() <= 1e-12 * np.abs(ref_b).max()
        t_b = per_call(lambda: fb(xb, tb, P), number=1, repeat=21)
        rows.append(("compiled `map(10⁵)`, `compile_batch` on every core (OpenMP)", t_b, 0.1e-6 * n,
                     f"{t_b / n * 1e9:.0f} ns/state, {fb.threads} threads"))
    return rows


@section("Working volume")
def bench_workspace():
    from dynagen.systems.delta import DeltaRobot
    from dynagen.workspace import AlphaShape

    robot = DeltaRobot()
    t0 = time.perf_counter()
    wv = robot.working_volume(samples=100_000, seed=0)
    t_build = time.perf_counter() - t0
    pts = np.random.default_rng(1).uniform([-0.4, -0.4, -0.6], [0.4, 0.4, 0.0], (1_000_000, 3))
    t_contains = per_call(lambda: wv.shape.contains(pts), number=1, repeat=3)
    t_alpha = per_call(lambda: AlphaShape(wv.points, 0.2), number=1, repeat=3)
    return [("sample 10⁵ joint configurations + FK + alpha-shape (r_α = 0.2)", t_build, 10.0,
             f"{wv.points.shape[0]} samples kept"),
            ("alpha-shape alone from those samples", t_alpha, None, ""),
            ("`contains` on 10⁶ points", t_contains, 1.0, "")]


# --------------------------------------------------------------------------- closed loops
@section("Closed loops: real-time factor per controller and backend")
def bench_closed_loops():
    import warnings

    from dynagen.course.slides import slide_circle, slide_figure_eight
    from dynagen.simulate import Plant, rodas_integrator, simulate
    from dynagen.systems import delta as dc
    from dynagen.systems.delta import DeltaRobot

    robot = DeltaRobot()
    plant = Plant.from_model(robot)
    rows = []
    T = 20.0
    t = np.linspace(0.0, T, 2001)
    eight = dc.JointReference(slide_figure_eight(), T)
    circle = dc.JointReference(slide_circle(), T)
    laws = {
        "PD + gravity, circle": dc.PDGravity(circle),
        "computed torque, circle": dc.ComputedTorque(circle),
        "backstepping, circle": dc.Backstepping(circle),
        "adaptive backstepping, figure-eight": dc.AdaptiveBackstepping(eight),
    }
    workload = laws["adaptive backstepping, figure-eight"]
    qd0, _, _ = eight.joint(t[:1])
    x0_eight = np.concatenate([qd0[0] + 0.01, np.zeros(3)])  # +0.01 rad offset, as in the workload
    tight = simulate(plant, x0_eight, t, workload, rtol=1e-11, atol=1e-13)

    def timed(ctrl, x0, repeat=7, **kw):
        """Median seconds around the user's call (and of its integration alone), after a first call that
        builds (and caches) the graph or library."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            simulate(plant, x0, t, ctrl, **kw)
            calls, runs = [], []
            for _ in range(repeat):
                t0 = time.perf_counter()
                runs.append(simulate(plant, x0, t, ctrl, **kw))
                calls.append(time.perf_counter() - t0)
        return runs[0], statistics.median(calls), statistics.median(r.wall_time for r in runs)

    for label, ctrl in laws.items():
        x0 = x0_eight if ctrl is workload else None
        if x0 is None:
            q0, _, _ = ctrl.reference.joint(t[:1])
            x0 = np.concatenate([q0[0] + 0.01, np.zeros(3)])
        for backend in ("casadi", "compiled"):
            r, call, integ = timed(ctrl, x0, repeat=5, backend=backend, rtol=1e-6, atol=1e-9)
            note = f"RTF {T / call:.0f}× around the call, integration alone {fmt_time(integ)}, {r.info['nsteps']} steps"
            if ctrl is workload:
                note += f", max |q − q_tight| = {np.abs(r.x[:, :3] - tight.x[:, :3]).max():.1e} rad"
            rows.append((f"20 s {label}, {backend} (CVODES rtol 1e-6), the whole `simulate` call", call, None, note))
    # The workload in error coordinates (the integrators resolve q - q_d, not the 20 rad/s reference it
    # follows). The headline: RODAS4 with absolute tolerances on q - q_d of 1e-7 rad (q' 1e-5 rad/s, pi_hat
    # 1e-6), a tenth of the accuracy criterion, the settings of the last run of this table.
    r, w_cvodes, i_cvodes = timed(workload, x0_eight, backend="compiled", coordinates="error", rtol=1e-3, atol=1e-7)
    err = np.abs(r.x[:, :3] - tight.x[:, :3]).max()
    rows.append(("20 s adaptive backstepping, figure-eight, compiled (CVODES), error coordinates, rtol 1e-3, atol 1e-7, "
                 "the whole call", w_cvodes, None,
                 f"RTF {T / w_cvodes:.0f}×, integration alone {fmt_time(i_cvodes)}, {r.info['nsteps']} steps, "
                 f"max |q − q_tight| = {err:.1e} rad"))
    head_kw = dict(backend="rodas", coordinates="error", rtol=1e-3, atol=np.r_[[1e-7] * 3, [1e-5] * 3, [1e-6] * 3])
    r, call, integ = timed(workload, x0_eight, repeat=21, **head_kw)
    err = np.abs(r.x[:, :3] - tight.x[:, :3]).max()
    ratio = call / integ
    rows.append(("**headline**: 20 s adaptive backstepping, figure-eight, `simulate(..., backend=\"rodas\", "
                 "coordinates=\"error\")`, rtol 1e-3, atol q 1e-7 rad, q' 1e-5 rad/s, π̂ 1e-6: the whole call", call,
                 T / 3000, f"RTF {T / call:.0f}× end to end (target ≥ 3000×; before this change 20.8 ms around the "
                           f"call on this machine, RTF 960×); {r.info['nsteps']} steps, {r.info['nreject']} rejected; "
                           f"max |q − q_tight| = {err:.1e} rad ({'within' if err <= 1e-6 else '**outside**'} 1e-6)"))
    rows.append(("headline: its integration alone (`wall_time`, timed in C by the integrating thread)", integ, None,
                 f"the whole call is {ratio:.2f}× its integration (target ≤ 1.3×: "
                 f"{'met' if ratio <= 1.3 else f'**missed by {100 * (ratio / 1.3 - 1):.0f} %**'}; before this change "
                 f"6.4×: 20.8 ms around 3.2 ms). The grid outputs (x with the reference added back, u at the 2001 points) are "
                 f"computed by a helper thread while the integration runs; the rest is the state check and the "
                 f"call's own validation"))
    # The same loop with the outputs after the integration, on one thread (what the call costs on one core).
    from dynagen.backends.loop import initial_state

    integ_c, x_ref = rodas_integrator(plant, workload, "error")
    s0 = initial_state(plant, workload, x0_eight, t, x_ref)
    serial = per_call(lambda: integ_c.integrate_outputs(s0, plant.params, t, threads=1, rtol=1e-3,
                                                        atol=head_kw["atol"]), repeat=11)
    traj_c, _ = integ_c.integrate(s0, plant.params, t, rtol=1e-3, atol=head_kw["atol"])
    outputs_alone = per_call(lambda: integ_c.outputs(t, traj_c, plant.params), repeat=11)
    rows.append(("headline on one core: integration, then the grid outputs on the same thread (one C call)", serial,
                 None, f"{serial / integ:.2f}× the integration timed in the whole call above; the grid outputs "
                       f"alone (`RodasIntegrator.outputs`, one thread) cost {fmt_time(outputs_alone)} over the "
                       f"{t.size} points, what a call pays for them when they cannot overlap"))
    loose = dict(head_kw, atol=np.r_[[3e-7] * 3, [3e-5] * 3, [3e-6] * 3])
    r_l, call_l, integ_l = timed(workload, x0_eight, repeat=11, **loose)
    rows.append(("the same call with atol q 3e-7 rad, q' 3e-5, π̂ 3e-6", call_l, None,
                 f"integration {fmt_time(integ_l)}, {r_l.info['nsteps']} steps, {r_l.info['nreject']} rejected; max "
                 f"|q − q_tight| = {np.abs(r_l.x[:, :3] - tight.x[:, :3]).max():.1e} rad: fewer steps, more of them "
                 f"rejected, little gained"))
    # The floor: steps x cost per step, each part of a step timed in C at a state of the run.
    k = t.size // 2
    s_mid = np.r_[r.x[k] - np.asarray(x_ref(t[k])).ravel(), r.z[k]]
    parts = [integ_c.step_costs(t[k], s_mid, plant.params) for _ in range(3)]
    cost = {key: statistics.median(p[key] for p in parts) for key in parts[0]}
    n_try, n_acc = r.info["nsteps"] + r.info["nreject"], r.info["nsteps"]
    # A step: 5 evaluations of f (the first stage reuses the f the Jacobian call returns), an LU, 6 solves;
    # an accepted one also the Jacobian at its end.
    per_try = 5 * cost["f_ns"] + cost["lu_ns"] + 6 * cost["solve_ns"]
    model = (n_try * per_try + (n_acc + 1) * cost["jacobian_ns"]) * 1e-9
    rows.append(("headline floor: steps × cost per step, from the parts timed in C", model, None,
                 f"{n_try} step attempts × (5 f at {cost['f_ns']:.0f} ns + LU {cost['lu_ns']:.0f} ns + 6 solves at "
                 f"{cost['solve_ns']:.0f} ns) + {n_acc + 1} Jacobians [∂f/∂x, ∂f/∂t] at {cost['jacobian_ns']:.0f} ns; "
                 f"the measured integration is {integ / model:.2f}× this (the rest: stage vectors, error norm, "
                 f"dense output). The Jacobian is {cost['jacobian_ns'] / cost['f_ns']:.1f} f and "
                 f"{100 * (n_acc + 1) * cost['jacobian_ns'] * 1e-9 / model:.0f} % of the floor"))
    # What a user would write by hand: solve_ivp with the generated numpy plant and the law as a callback,
    # over the same 20 s, timed around the call (one run each: they take seconds).
    for method in ("LSODA", "BDF"):
        t0 = time.perf_counter()
        rs = simulate(plant, x0_eight, t, workload, backend="scipy", method=method, rtol=1e-6, atol=1e-9)
        w = time.perf_counter() - t0
        err = np.abs(rs.x[:, :3] - tight.x[:, :3]).max()
        speedup = w / call
        verdict = "met" if speedup >= 5000 else (
            f"**not met**, short by {100 * (1 - speedup / 5000):.0f} %: 5000× needs the whole call in "
            f"{fmt_time(w / 5000)}, {w / 5000 / integ:.2f}× the integration alone, so no saving outside the "
            f"integrator reaches it; the integration itself would have to come down toward the floor above")
        rows.append((f"baseline: 20 s adaptive figure-eight, `solve_ivp` {method} (numpy plant RHS, law callback), "
                     "rtol 1e-6, the whole call", w, None,
                     f"one run; max |q − q_tight| = {err:.1e} rad; the headline call is {speedup:.0f}× faster "
                     f"(target 5000×: {verdict})"))
    return rows


@section("Ball and plate: tracking and Monte Carlo")
def bench_ballplate_loops():
    from dynagen.course.registry import sweep_spec
    from dynagen.course.slides import circle_reference
    from dynagen.simulate import track
    from dynagen.sweep import run_sweep
    from dynagen.systems import ballplate as bp

    t = np.linspace(0.0, 10.0, 1001)
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        model = bp.BallPlate()
        plant, ctrl = model.plant(), bp.BallPlateAFL(circle_reference(), model=model)
        run = track(plant, ctrl, t)
        bp.afl_metrics(plant, ctrl, run)
        walls.append(time.perf_counter() - t0)
    rows = [("10 s of the AFL circle (reference check, graph, CVODES, diagnostics)", statistics.median(walls), 1.0,
             f"integration alone {run.wall_time * 1e3:.1f} ms")]
    spec = sweep_spec("ballplate-afl-circle")
    old = run_sweep(spec, 1000, seed=0, chunk=250, progress=False, options={"backend": "casadi", "rtol": 1e-8,
                                                                             "atol": 1e-10})
    r = run_sweep(spec, 1000, seed=0, chunk=250, progress=False)
    diff = np.nanmax(np.abs(r.values / old.values - 1))
    rows.append(("1,000 Monte Carlo runs of 10 s of the circle (parameter ±20 %, offsets), RODAS4 batch", r.wall_time,
                 min(5.0, old.wall_time), f"converged {100 * r.converged.mean():.0f} %; the mapped-CVODES baseline "
                                          f"below is {old.wall_time / r.wall_time:.1f}× slower; metric within "
                                          f"{diff:.1e} (relative) of it"))
    rows.append(("baseline: the same 1,000 runs as one mapped CVODES call per chunk (rtol 1e-8)", old.wall_time, None,
                 f"converged {100 * old.converged.mean():.0f} %"))
    old = run_sweep(spec, 10_000, seed=1, chunk=1000, progress=False, options={"backend": "casadi", "rtol": 1e-8,
                                                                               "atol": 1e-10})
    r = run_sweep(spec, 10_000, seed=1, chunk=1000, progress=False)
    rows.append(("10⁴ closed-loop runs from random initial states, RODAS4 batch", r.wall_time, min(60.0, old.wall_time),
                 f"converged (error < 5 mm after 8 s) {100 * r.converged.mean():.1f} %; mapped CVODES "
                 f"{old.wall_time / r.wall_time:.1f}× slower"))
    rows.append(("baseline: the same 10⁴ runs on mapped CVODES", old.wall_time, None,
                 f"converged {100 * old.converged.mean():.1f} %"))
    return rows


@section("Delta robot: Monte Carlo on every core")
def bench_delta_sweep():
    from dynagen.course.experiments.delta import delta_sweep
    from dynagen.course.slides import slide_figure_eight
    from dynagen.simulate import simulate_batch
    from dynagen.sweep import SweepSpec, run_sweep
    from dynagen.systems.delta import AdaptiveBackstepping

    # The course's adaptive figure-eight sweep (plant masses within +-20 %, joints offset up to 0.01 rad)
    # over 20 s, on the output grid of the course's sweeps (10 ms).
    parts = delta_sweep(AdaptiveBackstepping, slide_figure_eight, 20.0, 1e-3)
    spec = SweepSpec("delta-adaptive-figure8-20s", parts["build"], parts["sample"], parts["metric"],
                     "rms_error_after_1s_m", parts["success"])
    # The sweep's own tolerances (rtol 1e-4, atol q 1e-8 rad, q' 1e-6 rad/s, pi_hat 1e-6): its metric (the
    # RMS Cartesian error after 1 s, about 2e-6 m) against tight runs is checked below on 8 runs.
    opts = parts["options"]
    plant, ctrl, t = spec.build()
    x0, P = spec.sample(np.random.default_rng(0), 8, plant)
    tight = simulate_batch(plant, x0, t, ctrl, params=P, rtol=1e-11, atol=1e-13)
    m_tight = parts["metric"](tight, plant, ctrl)
    rows = []
    for label, o in (("the sweep's tolerances (rtol 1e-4, atol q 1e-8 rad, q' 1e-6 rad/s, π̂ 1e-6)", opts),
                     ("the engine's default tolerances (rtol 1e-6, atol 1e-8)", None)):
        tol = {"rtol": 1e-6, "atol": 1e-8} if o is None else {"rtol": o["rtol"], "atol": np.array(o["atol"])}
        b = simulate_batch(plant, x0, t, ctrl, params=P, backend="rodas", coordinates="error", **tol)
        m_err = np.abs(parts["metric"](b, plant, ctrl) / m_tight - 1).max()
        q_err = np.abs(b.x[..., :3] - tight.x[..., :3]).max()
        run_sweep(spec, 4, seed=9, chunk=4, progress=False, options=o)  # builds the library first
        r = run_sweep(spec, 1000, seed=0, chunk=250, progress=False, options=o)
        rows.append((f"1,000 runs × 20 s of the adaptive figure-eight, masses ±20 %, RODAS4 batch on "
                     f"2 threads, {label}", r.wall_time, 5.0 if o else None,
                     f"{1000 * 20 / r.wall_time:.0f} simulated s per s; metric within {m_err:.1e} (relative) and q "
                     f"within {q_err:.1e} rad of tight runs (8 runs); converged {100 * r.converged.mean():.0f} %"))
    return rows


def _make_split(out) -> dict:
    """Seconds of one in-process ``dynagen run --all`` spent in ``simulate`` and in ``plots.save``."""
    import contextlib
    import importlib
    import io

    from dynagen import plots

    # The module, whose global track() calls: `dynagen.simulate` is the front door's function of that name.
    sim = importlib.import_module("dynagen.simulate")
    from dynagen.cli import main as cli

    spent = {"simulate": 0.0, "plots": 0.0}
    originals = {(sim, "simulate"): sim.simulate, (plots, "save"): plots.save}

    def timed(fn, key):
        def wrapper(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[key] += time.perf_counter() - t0
        return wrapper

    sim.simulate = timed(originals[(sim, "simulate")], "simulate")  # track() calls it through the module
    plots.save = timed(originals[(plots, "save")], "plots")
    try:
        t0 = time.perf_counter()
        with contextlib.redirect_stdout(io.StringIO()):
            # One process: the split is of CPU seconds (the timed runs above use every core).
            cli(["run", "--all", "--jobs", "1", "--out", str(out)])
        spent["total"] = time.perf_counter() - t0
    finally:
        for (mod, name), fn in originals.items():
            setattr(mod, name, fn)
    return spent


@section("The course: `make`")
def bench_make():
    """``make`` is ``make derive`` (a no-op here) and ``dynagen run --all`` (every experiment, the report)."""
    from dynagen.cli import default_jobs

    env = dict(os.environ, PYTHONHASHSEED="0")
    with tempfile.TemporaryDirectory() as tmp:
        # A first run builds (or loads) every experiment's compiled libraries into the cache, as the first
        # `make` on a machine does; the timed runs are the ones after it.
        t0 = time.perf_counter()
        subprocess.run(DYNAGEN + ["run", "--all", "--out", tmp], check=True, capture_output=True, env=env)
        first = time.perf_counter() - t0
        probe = speed_probe()
        t_run = wall(DYNAGEN + ["run", "--all", "--out", tmp], repeat=2, env=env)
        probe = (probe + speed_probe()) / 2
        out = subprocess.run(DYNAGEN + ["run", "--all", "--out", tmp], check=True, capture_output=True, text=True,
                             env=env).stdout
        split = _make_split(tmp)
    t_derive = wall([PY, "-m", "dynagen.cli", "derive", "derivations", "derivations/examples", "derivations/arms",
                     "--out", "generated",
                     "--root", str(ROOT)], repeat=3, env=env)
    import re

    per = sorted(((float(s), n) for n, s in re.findall(r"\] (\S+) done in ([0-9.]+) s", out)), reverse=True)
    top = ", ".join(f"{n} {s:.1f} s" for s, n in per[:4])
    total = t_run + t_derive
    verdict = "met" if total <= 15.0 else f"**missed by {total - 15.0:.1f} s**"
    return [("`make` on a warm cache: no-op derive + `dynagen run --all` (every experiment, the report)", total, 15.0,
             f"{verdict} (speed probe beside it {probe:.2f} s against {QUIET_PROBE_S:.2f} s quiet); "
             f"the experiments run on {default_jobs()} worker processes (`--jobs`, default the usable cores) "
             f"and their own times add up to {sum(s for s, _ in per):.1f} s, the largest {top}. "
             f"Of one run in one process (`--jobs 1`, {split['total']:.1f} s): {split['simulate']:.1f} s in `simulate` (graphs, code generation, "
             f"integration, outputs), {split['plots']:.1f} s saving the PNG figures (`plots.save`: layout and "
             f"rendering), {split['total'] - split['simulate'] - split['plots']:.1f} s the rest (the working volume's "
             f"alpha-shape, excitation, identification, diagnostics, figure building)"),
            ("no-op `dynagen derive` of every script", t_derive, None, ""),
            ("the first `dynagen run --all` in this process's cache state", first, None,
             "builds the compiled libraries it does not find in the cache")]


def speed_probe() -> float:
    """Seconds of a fixed pure-Python loop (10^7 additions), median of 3: how fast the machine runs right now.

    The machines here change speed by up to 2x within an hour with none of our load (neighbours on the host);
    the probe, taken beside a timing, tells which speed a figure was taken at.
    """
    # At module level (names looked up in a dict), as `python3 -c` runs it: the form its quiet figure was taken in.
    code = compile("s = 0\nfor i in range(10_000_000):\n    s += i\n", "<speed probe>", "exec")
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        exec(code, {})
        times.append(time.perf_counter() - t0)
    return sorted(times)[1]


#: The probe on this machine when it is quiet (its fastest seen).
QUIET_PROBE_S = 0.87


def machine():
    import casadi
    import scipy

    return (f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores; Python {platform.python_version()}, "
            f"numpy {np.__version__}, scipy {scipy.__version__}, casadi {casadi.__version__}")


# The robot arms' sections (benchmarks/arms.py), after the course's.
from arms import register as _register_arms  # noqa: E402

_register_arms(section, per_call)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--output", type=Path, default=ROOT / "BENCHMARKS.md")
    ap.add_argument("--only", help="run the sections whose title contains this text")
    args = ap.parse_args(argv)
    probe_start = speed_probe()
    lines = ["# Benchmarks", "",
             "Written by `make bench` (`benchmarks/run.py`). Each figure is the **median** over repeats "
             "(`timeit.repeat`, 5–7 repeats, each long enough to last ≥ 50 ms; subprocess rows: 3–5 runs), "
             "all taken in one run on one machine, so the ratios between rows are the meaningful part.", "",
             f"Machine: {machine()}.", "", "<!-- speed -->", ""]
    for title, fn in SECTIONS:
        if args.only and args.only not in title:
            continue
        print(f"== {title}", flush=True)
        rows = fn()
        lines += [f"## {title}", "", "| what | median | target | met | note |", "|---|---|---|---|---|"]
        for what, t, target, note in rows:
            met = "" if target is None else ("yes" if t <= target else "**no**")
            lines.append(f"| {what} | {fmt_time(t)} | {fmt_time(target)} | {met} | {note} |")
            print(f"  {what}: {fmt_time(t)} {note}", flush=True)
        lines.append("")
    probe_end = speed_probe()
    lines[lines.index("<!-- speed -->")] = (
        f"Machine speed: a pure-Python loop of 10⁷ additions took {probe_start:.2f} s before the run and "
        f"{probe_end:.2f} s after it ({QUIET_PROBE_S:.2f} s when this machine is quiet); every figure here was "
        "taken at a speed in between, and the `make` row gives the probe taken beside it.")
    args.output.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
