"""The plots' line thinning: the drawn envelope keeps every extreme and the ends, and nothing else changes."""

from __future__ import annotations

import numpy as np
import pytest

from dynagen import plots


def test_envelope_keeps_each_runs_extremes_the_ends_and_the_order():
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.standard_normal(20_001))
    keep = plots._envelope(y, 1000)
    assert keep[0] == 0 and keep[-1] == y.size - 1 and np.all(np.diff(keep) > 0) and keep.size <= 2002
    # Every run of consecutive samples has its minimum and maximum among the kept points.
    k = -(-y.size // 1000)
    for start in range(0, y.size, k):
        run = y[start:start + k]
        assert start + int(run.argmin()) in keep and start + int(run.argmax()) in keep


def test_thin_redraws_long_lines_and_leaves_the_rest():
    pytest.importorskip("matplotlib")
    t = np.linspace(0.0, 20.0, 20_001)
    y = np.sin(t) + 1e-3 * np.sin(977 * t)
    fig, axes = plots.figure(1, 1)
    ax = axes[0, 0]
    long, = ax.plot(t, y)
    short, = ax.plot(t[:100], y[:100])
    marked, = ax.plot(t, y, ".")
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    path, = ax3.plot(np.cos(t), np.sin(t), 1e-3 * np.sin(977 * t))
    plots._thin(fig, 4000)
    x2, y2 = long.get_data()
    assert x2.size <= 4002 and y2.max() == y.max() and y2.min() == y.min() and x2[-1] == t[-1]
    assert short.get_data()[0].size == 100 and marked.get_data()[0].size == t.size
    xs, ys, zs = path.get_data_3d()
    assert xs.size < 4100 and zs.max() == (1e-3 * np.sin(977 * t)).max() and xs.min() == np.cos(t).min()
    import matplotlib.pyplot as plt

    plt.close(fig)
