"""The Panda's experiments in `make`: what they report is what their runs show."""

from __future__ import annotations

import json
import subprocess
import sys

from dynagen.course.registry import registry


def test_the_computed_torque_circle_reports_its_run_and_the_refused_fast_circle(tmp_path):
    out = subprocess.run([sys.executable, "-m", "dynagen.cli", "run", "arm-panda-ct-circle", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "results" / "arm-panda-ct-circle.json").read_text())["metrics"]
    # The reference is inside the limits with the 5 % margin; the run's own torques and speeds stay below them.
    assert 0 < m["peak_torque_fraction"] < 1 and 0 < m["peak_speed_fraction"] < 1
    assert m["ik_fit_error_m"] < 1e-6
    # A 20 % heavier hand under computed torque on the nominal model: millimetres, not centimetres, not zero.
    assert 1e-4 < m["rms_hand_error_m"] <= m["max_hand_error_m"] < 1e-2
    assert "panda_joint6 leaves its velocity limit" in m["fast_circle_refused"]


def test_the_adaptive_law_lowers_the_error_and_predicts_the_forces(tmp_path):
    out = subprocess.run([sys.executable, "-m", "dynagen.cli", "run", "arm-panda-adaptive", "--out", str(tmp_path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "results" / "arm-panda-adaptive.json").read_text())["metrics"]
    assert m["rms_hand_error_last_lap_m"] < 0.5 * m["rms_hand_error_first_lap_m"]
    assert m["force_error_of_estimates_last_lap_Nm"] < 0.1 * m["force_error_of_nominal_Nm"]
    assert m["base_parameters"] == 62


def test_every_knob_of_the_arm_experiments_is_used():
    """A knob the run ignores would be a setting that silently does nothing."""
    import inspect

    for name in ("arm-panda-ct-circle", "arm-panda-adaptive", "arm-panda-montecarlo"):
        exp = registry()[name]
        src = inspect.getsource(exp.fn)
        unused = [k.name for k in exp.knobs if f'settings["{k.name}"]' not in src]
        assert not unused, (name, unused)
