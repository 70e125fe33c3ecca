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


_FIGURES = r"""
import hashlib, sys
import numpy as np
from dynagen import plots
if sys.argv[1] == "off":
    plots._share_mathtext_cache = lambda: None
t = np.linspace(0, 20, 2001)
out = []
for r in range(3):
    fig, axes = plots.figure(2, 1, sharex=True)
    for k, ax in enumerate(axes[:, 0]):
        ax.plot(t, np.abs(np.sin(t)) * 10.0 ** (-3 * k - 3) + 1e-14, label=f"$q_{r + 1} - q_{{d,{k + 1}}}$")
        ax.set_yscale("log")
        ax.legend(fontsize=7 + r)
        ax.set_ylabel(r"$\hat\pi$ [1]")
    path = plots.save(fig, sys.argv[2] + f"/f{r}.png")
    out.append(hashlib.sha256(path.read_bytes()).hexdigest())
import matplotlib.mathtext as mt
print(" ".join(out), getattr(mt.MathTextParser._parse_cached, "_dynagen_shared", False))
"""


def test_typeset_math_shared_between_figures_changes_no_pixel(tmp_path):
    """The shared mathtext cache (plots._share_mathtext_cache) gives the same PNG bytes as matplotlib's own
    per-figure cache, figure after figure, in fresh processes."""
    import subprocess
    import sys

    runs = {}
    for mode in ("off", "on"):
        (tmp_path / mode).mkdir()
        out = subprocess.run([sys.executable, "-c", _FIGURES, mode, str(tmp_path / mode)], capture_output=True,
                             text=True, check=True).stdout.split()
        runs[mode] = out
    assert runs["on"][:3] == runs["off"][:3]
    assert runs["on"][3] == "True" and runs["off"][3] == "False"


def test_figures_drawn_at_the_dpi_they_are_saved_at_have_the_pixels_of_the_default_dpi(tmp_path):
    """plots.figure makes its figures at plots.DPI, so the save draws once at that dpi; the PNG is the one of a
    figure made at matplotlib's default dpi and saved at plots.DPI (what the figures were before)."""
    import hashlib

    import matplotlib

    t = np.linspace(0, 20, 2001)
    digests = []
    for dpi in (plots.DPI, matplotlib.rcParamsDefault["figure.dpi"]):
        fig, axes = plots.figure(2, 1, sharex=True, dpi=dpi)
        assert fig.dpi == dpi
        axes[0, 0].plot(t, np.sin(t), label="$q_1 - q_{d,1}$")
        axes[1, 0].semilogy(t, np.abs(np.sin(t)) * 1e-6 + 1e-12, label="$|X - X_d|$")
        for ax in axes[:, 0]:
            ax.legend(fontsize=7)
        axes[0, 0].set_title("a title", fontsize=9)
        digests.append(hashlib.sha256(plots.save(fig, tmp_path / f"f{dpi}.png").read_bytes()).hexdigest())
    import matplotlib.pyplot as plt

    fig, _ = plots.figure()
    assert fig.dpi == plots.DPI
    plt.close(fig)
    assert digests[0] == digests[1]
