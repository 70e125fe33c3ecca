"""The dynagen console script: list, run one experiment, write the report."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

EXPECTED = ["delta-pd-step", "delta-pd-quintic", "delta-ct-circle", "delta-bs-circle", "delta-adaptive-circle",
            "delta-adaptive-figure8", "delta-workspace", "delta-excitation", "delta-adaptive-excited",
            "delta-identification", "ballplate-openloop", "ballplate-afl-circle",
            "ballplate-afl-figure8", "ballplate-pd-circle", "arm-panda-ct-circle", "arm-panda-adaptive",
            "arm-panda-montecarlo"]


def dynagen(*args, **kw):
    return subprocess.run([sys.executable, "-m", "dynagen.cli", *args], capture_output=True, text=True, **kw)


def test_list_names_every_experiment():
    out = dynagen("list")
    assert out.returncode == 0, out.stderr
    names = [line.split()[0] for line in out.stdout.splitlines() if line.strip()]
    assert names == EXPECTED


def test_run_one_experiment_and_write_the_report(tmp_path):
    out = dynagen("run", "ballplate-openloop", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "results" / "ballplate-openloop.json").read_text())
    assert result["metrics"]["relative_energy_drift"] < 1e-6
    assert (tmp_path / result["figures"][0]).stat().st_size > 1000
    rep = dynagen("report", "--out", str(tmp_path))
    assert rep.returncode == 0, rep.stderr
    text = (tmp_path / "report.md").read_text()
    assert "### ballplate-openloop" in text
    # the derivation summary sits beside it, with the finding the errata list
    assert "| eq. (9) | kinetic energy of the plate | **differs** | `ballplate.eq9` (typo) |" in text


@pytest.mark.parametrize("args, message", [(("run", "no-such-thing"), "unknown experiment"),
                                           (("run",), "name an experiment"),
                                           (("sweep", "no-such-thing"), "no sweep for")])
def test_bad_commands_say_what_is_allowed(args, message, tmp_path):
    out = dynagen(*args, "--out", str(tmp_path))
    assert out.returncode == 2
    assert message in out.stderr


@pytest.mark.parametrize("option", ["--samples", "--chunk"])
@pytest.mark.parametrize("value", ["0", "-3", "ten"])
def test_sweep_counts_below_one_are_usage_errors(option, value, tmp_path):
    """Not a traceback from inside the sweep: argparse's usage error naming the option, exit code 2."""
    out = dynagen("sweep", "ballplate-afl-circle", option, value, "--out", str(tmp_path))
    assert out.returncode == 2, out.stderr
    assert f"argument {option}: must be" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "sweeps").exists()


def test_run_prints_what_it_wrote_and_its_headline_and_updates_the_report(tmp_path):
    out = dynagen("run", "ballplate-openloop", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "results" / "ballplate-openloop.json").read_text())
    assert f"wrote {tmp_path / 'results' / 'ballplate-openloop.json'}" in out.stdout
    for fig in result["figures"]:
        assert f"wrote {tmp_path / fig}" in out.stdout
    for key in result["headline"]:
        assert f"    {key} = " in out.stdout
    assert f"report: {tmp_path / 'report.md'}" in out.stdout
    assert "### ballplate-openloop" in (tmp_path / "report.md").read_text()
    assert result["settings"]["changed"] == {}


def test_set_changes_the_run_is_recorded_and_goes_elsewhere(tmp_path):
    """--set m=... changes the ball; the same run through the API (a second route) gives the same physics."""
    import numpy as np

    from dynagen.simulate import simulate
    from dynagen.systems.ballplate import BallPlate

    out = dynagen("run", "ballplate-openloop", "--set", "m=0.05", "--set", "duration=2.5", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert not (tmp_path / "results").exists(), "a changed run must not land among the course's results"
    folder = tmp_path / "custom" / "ballplate-openloop--duration=2.5,m=0.05"
    result = json.loads((folder / "results" / "ballplate-openloop.json").read_text())
    assert result["settings"]["changed"] == {"m": "0.05", "duration": "2.5"}
    assert result["settings"]["params"] == {"m": 0.05}
    assert "Not the course's settings" in (folder / "report.md").read_text()
    model = BallPlate().with_params(m=0.05)
    t = np.linspace(0.0, 2.5, 501)
    x0 = np.array([0.05, -0.03, 0, 0, 0, 0, 0, 0])
    res = simulate(model.plant(), x0, t, backend="casadi", rtol=1e-10, atol=1e-12)
    off = np.nonzero(np.abs(res.x[:, :2]).max(axis=1) > model.param("l_p") / 2)[0]
    expected = float(t[off[0]]) if off.size else float("nan")
    assert result["metrics"]["ball_leaves_plate_at_s"] == pytest.approx(expected, abs=1e-12)
    default = dynagen("run", "ballplate-openloop", "--out", str(tmp_path / "d"))
    base = json.loads((tmp_path / "d" / "results" / "ballplate-openloop.json").read_text())
    assert base["metrics"]["ball_leaves_plate_at_s"] != result["metrics"]["ball_leaves_plate_at_s"]


@pytest.mark.parametrize("args, message", [
    (("--set", "kp=800"), "ballplate-openloop has no setting 'kp'; its knobs are ['backend', 'duration'] and its "
                          "model's parameters"),
    (("--set", "duration=-1"), "duration='-1': must be > 0"),
    (("--set", "duration=soon"), "duration='soon': not a valid value"),
    (("--set", "backend=matlab"), "backend='matlab': allowed values are ['casadi', 'compiled', 'rodas']"),
    (("--set", "m=-0.1"), "ballplate-openloop: "),
    (("--set", "m"), "--set takes NAME=VALUE"),
    (("--set", "m=1", "--set", "m=2"), "--set m given twice"),
    (("--errata", "gen"), "--errata records the course's findings: only with --all"),
])
def test_a_bad_setting_is_refused_before_anything_runs(args, message, tmp_path):
    out = dynagen("run", "ballplate-openloop", *args, "--out", str(tmp_path))
    assert out.returncode == 2, out.stdout
    assert message in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "results").exists() and not (tmp_path / "custom").exists()


def test_a_negative_mass_is_refused_with_the_models_reason(tmp_path):
    out = dynagen("run", "ballplate-openloop", "--set", "m=-0.1", "--out", str(tmp_path))
    assert out.returncode == 2
    assert "m" in out.stderr and "-0.1" in out.stderr


@pytest.mark.parametrize("how", [("run", "delta-ct-circle", "--help"), ("show", "delta-ct-circle")])
def test_run_name_help_describes_the_experiment(how):
    out = dynagen(*how)
    assert out.returncode == 0, out.stderr
    for piece in ("delta-ct-circle", "knobs (--set NAME=VALUE):", "circle_z", "default -0.3 m", "kp",
                  "model parameters", "m_n", "one of casadi, compiled, rodas", "custom/"):
        assert piece in out.stdout, piece


def test_runs_on_worker_processes_give_the_results_of_one_process(tmp_path):
    names = ["delta-pd-quintic", "ballplate-openloop"]
    one = dynagen("run", *names, "--jobs", "1", "--out", str(tmp_path / "one"))
    two = dynagen("run", *names, "--jobs", "2", "--out", str(tmp_path / "two"))
    assert one.returncode == 0, one.stderr
    assert two.returncode == 0, two.stderr
    timing = ("real_time_factor", "wall_time_s")
    for name in names:
        a, b = (json.loads((tmp_path / d / "results" / f"{name}.json").read_text()) for d in ("one", "two"))
        assert {k: v for k, v in a["metrics"].items() if k not in timing} == \
               {k: v for k, v in b["metrics"].items() if k not in timing}
        assert a["figures"] == b["figures"] and a["text"].split("real-time")[0] == b["text"].split("real-time")[0]
        # What a worker printed reaches the console, under its experiment's heading.
        assert f"{name} done in" in two.stdout
    durations = json.loads((tmp_path / "two" / ".durations.json").read_text())
    assert sorted(durations) == sorted(names) and all(v > 0 for v in durations.values())
