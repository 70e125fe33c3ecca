"""``make bench``: the robot arms (URDF, recursive Newton-Euler) against Pinocchio, their targets and growth.

Registered into ``benchmarks/run.py``'s sections by :func:`register`. Pinocchio (``pin``, a dev
dependency) runs in the same process as dynagen's compiled functions, each called on the same state
through the cheapest path it offers (Pinocchio's bound C++ functions; dynagen's
``BufferedFunction.call`` on the CasADi C code, the parameters fixed in the buffer).
"""

from __future__ import annotations

import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ARMS = ROOT / "derivations" / "arms"
PY = sys.executable

#: name -> (URDF, joints Pinocchio locks)
ROBOTS = {"panda": (ARMS / "robots" / "panda.urdf", ("panda_finger_joint1", "panda_finger_joint2")),
          "ur5": (ARMS / "robots" / "ur5.urdf", ())}

_GROWTH_SCRIPT = '''
from dynagen.authoring import TreeSystem
LOCK = {lock!r}

def build():
    s = TreeSystem.from_urdf({urdf!r}, "panda{n}", locked=LOCK)
    s.dynamics()
    return s
'''


def _pin_model(name):
    import pinocchio as pin

    urdf, locked = ROBOTS[name]
    m = pin.buildModelFromUrdf(str(urdf))
    if locked:
        m = pin.buildReducedModel(m, [m.getJointId(j) for j in locked], pin.neutral(m))
    return m


def _derive_seconds(script: Path, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([PY, "-m", "dynagen.cli", "derive", str(script), "--out", tmp, "--force"], check=True,
                           capture_output=True)
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def register(section, per_call):
    @section("Robot arms: cold derivation from URDF")
    def bench_arm_derive():
        rows = []
        for name, target in (("panda", 60.0), ("ur5", 30.0)):
            t = _derive_seconds(ARMS / f"{name}.py", 3)
            n = len(_pin_model(name).names) - 1
            rows.append((f"cold `dynagen derive derivations/arms/{name}.py` ({n} DOF: dynamics, C, regressor, "
                         "reference regressor, base parameters, frames)", t, target,
                         "a fresh process and output folder (`--force`), median of 3"))
        return rows

    @section("Robot arms: per call against Pinocchio (same process)")
    def bench_arm_calls():
        import pinocchio as pin

        from dynagen.backends.compiled import BufferedFunction, compile_functions
        from dynagen.model import Model

        rows = []
        for name in ROBOTS:
            model = Model(name)
            P = model.params
            n = len(model.orderings["q"])
            pm = _pin_model(name)
            pd = pm.createData()
            rng = np.random.default_rng(0)
            q, v, a, tau = (rng.uniform(-1, 1, n) for _ in range(4))
            x = np.concatenate([q, v])
            c = model.casadi
            fns = compile_functions([c.forward_dynamics, c.inverse_dynamics, c.mass_matrix, c.regressor],
                                    f"{name}_bench", with_jacobians=False)
            # The BufferedFunction objects own the buffers their call closures write into: keep them alive.
            bufs = {k: BufferedFunction(fns[f"{name}_{k}"], fixed={fns[f"{name}_{k}"].n_in() - 1: P})
                    for k in ("forward_dynamics", "inverse_dynamics", "mass_matrix", "regressor")}
            fd, idn, Mf, Yf = (bufs[k].call for k in ("forward_dynamics", "inverse_dynamics", "mass_matrix",
                                                       "regressor"))
            assert np.abs(fd(x, tau)[n:] - pin.aba(pm, pd, q, v, tau)).max() < 1e-8
            pairs = [("forward dynamics", lambda: fd(x, tau), "pin.aba", lambda: pin.aba(pm, pd, q, v, tau)),
                     ("inverse dynamics", lambda: idn(q, v, a), "pin.rnea", lambda: pin.rnea(pm, pd, q, v, a)),
                     ("mass matrix", lambda: Mf(q), "pin.crba", lambda: pin.crba(pm, pd, q)),
                     ("regressor", lambda: Yf(q, v, a), "pin.computeJointTorqueRegressor",
                      lambda: pin.computeJointTorqueRegressor(pm, pd, q, v, a))]
            for what, ours, ref_name, ref in pairs:
                # Interleaved: each side measured five times, alternately, so a change of machine speed (which moves
                # single figures here by a third) hits both; the median of each side.
                t_ours, t_ref = [], []
                for _ in range(5):
                    t_ours.append(per_call(ours, repeat=5))
                    t_ref.append(per_call(ref, repeat=5))
                to, tr = statistics.median(t_ours), statistics.median(t_ref)
                rows.append((f"{name} ({n} DOF) compiled {what}", to, tr,
                             f"{ref_name} {tr * 1e6:.2f} µs: ratio {to / tr:.2f} (target: no slower than Pinocchio)"))
            X = rng.uniform(-1, 1, (100_000, 2 * n))
            U = rng.uniform(-5, 5, (100_000, n))
            tb = per_call(lambda: model.numpy.forward_dynamics(X, U, P), number=1, repeat=5)
            rows.append((f"{name} numpy forward dynamics, batch of 10⁵ states, per state", tb / 1e5,
                         2e-6 if name == "panda" else None, f"the whole batch {tb:.2f} s"))
            tp = per_call(lambda: model.numpy.forward_dynamics(x, tau, P))
            rows.append((f"{name} numpy forward dynamics, one state (plain-float path)", tp, None, ""))
        return rows

    @section("Robot arms: growth of the generated code with the number of links")
    def bench_arm_growth():
        rows = []
        joints = [f"panda_joint{k}" for k in range(1, 8)]
        for n in (2, 3, 4, 6, 7):
            lock = {j: 0.0 for j in joints[n:]}
            lock.update({"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
            with tempfile.TemporaryDirectory() as tmp:
                script = Path(tmp) / f"panda{n}.py"
                # The URDF beside the script: a derivation's inputs lie under its root folder.
                urdf = Path(tmp) / "panda.urdf"
                urdf.write_bytes(ROBOTS["panda"][0].read_bytes())
                script.write_text(_GROWTH_SCRIPT.format(lock=lock, urdf=str(urdf), n=n))
                t0 = time.perf_counter()
                subprocess.run([PY, "-m", "dynagen.cli", "derive", str(script), "--out", str(Path(tmp) / "out")],
                               check=True, capture_output=True)
                t = time.perf_counter() - t0
                text = (Path(tmp) / "out" / f"panda{n}_numpy.py").read_text()
            ops = {m.group(1): int(m.group(2)) for m in re.finditer(
                r"``panda\d_(\w+)``\. Operation count after CSE: (\d+)", text)}
            point = re.search(r"def _forward_dynamics_point\(.*?(?=\ndef )", text, re.S).group(0)
            lines = point.count("\n")
            rows.append((f"Panda's first {n} joints (the rest locked): derive the dynamics", t, None,
                         f"forward dynamics {ops['forward_dynamics']} operations, {lines} lines of one-point code "
                         f"({ops['forward_dynamics'] / n:.0f} operations per joint); inverse dynamics "
                         f"{ops['inverse_dynamics']} ({ops['inverse_dynamics'] / n:.0f} per joint), mass matrix "
                         f"{ops['mass_matrix']}"))
        return rows
