"""Time averages on a simulation grid: against the integral they approximate, not against a mean over samples."""

from __future__ import annotations

import numpy as np
import pytest

from dynagen.metrics import time_mean, time_rms


def test_rms_of_a_sine_over_whole_periods_is_one_over_root_two():
    t = np.linspace(0.0, 2 * np.pi, 20_001)
    # The trapezoid error on a smooth periodic integrand over whole periods is spectrally small.
    assert time_rms(t, np.sin(t)) == pytest.approx(1 / np.sqrt(2), rel=1e-12)


def test_rms_does_not_depend_on_where_the_grid_is_dense():
    # e(t) = t on [0, 1]: RMS = sqrt(1/3). A grid crowded at the start (as an integrator's output near an
    # initial transient) tilts the mean over samples but not the time average.
    dense = np.concatenate([np.linspace(0.0, 0.1, 5_001), np.linspace(0.1, 1.0, 1_001)[1:]])
    for t in (np.linspace(0.0, 1.0, 6_001), dense):
        assert time_rms(t, t) == pytest.approx(np.sqrt(1 / 3), rel=1e-6)
    assert np.sqrt(np.mean(dense**2)) < 0.5 * np.sqrt(1 / 3)  # what the mean over samples would have said


def test_vector_signal_uses_the_euclidean_norm_and_a_window_between_grid_points():
    t = np.linspace(0.0, 2.0, 2_001)
    e = np.column_stack([np.ones_like(t), 2 * np.ones_like(t)])
    assert time_rms(t, e, (0.25, 1.7505)) == pytest.approx(np.sqrt(5), rel=1e-14)
    # A linear signal is integrated exactly by the trapezoid, also over a window whose ends are off the grid.
    assert time_mean(t, 3 * t, (0.1234, 1.5678)) == pytest.approx(1.5 * (0.1234 + 1.5678), rel=1e-13)


@pytest.mark.parametrize("t, y, window, message", [
    (np.array([0.0, 1.0, 1.0]), np.zeros(3), None, "strictly increasing"),
    (np.array([0.0]), np.zeros(1), None, "strictly increasing"),
    (np.linspace(0, 1, 5), np.zeros(4), None, "y has shape"),
    (np.linspace(0, 1, 5), np.zeros(5), (0.5, 2.0), "must lie within the grid"),
    (np.linspace(0, 1, 5), np.zeros(5), (0.5, 0.5), "lo < hi"),
])
def test_bad_grids_signals_and_windows_are_refused(t, y, window, message):
    with pytest.raises(ValueError, match=message):
        time_mean(t, y, window)


def test_tracking_metrics_are_time_averages():
    from dynagen.simulate import SimulationResult

    t = np.concatenate([np.linspace(0.0, 0.1, 501), np.linspace(0.1, 1.0, 1_001)[1:]])
    # e(t) = t: RMS over [0, 1] is sqrt(1/3), over [0.5, 1] sqrt(7/12).
    res = SimulationResult(t, np.zeros((t.size, 1)), np.zeros((t.size, 1)), np.zeros((t.size, 0)), "casadi", 1.0,
                           {}, y=t[:, None], y_ref=np.zeros((t.size, 1)))
    assert res.metrics()["rms_error"] == pytest.approx(np.sqrt(1 / 3), rel=1e-5)
    assert res.metrics(transient=0.5)["rms_error"] == pytest.approx(np.sqrt(7 / 12), rel=1e-5)
    with pytest.raises(ValueError, match="leaves no window"):
        res.metrics(transient=1.0)
