"""PNG plots for the experiments (matplotlib, Agg backend, imported only when plotting)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["figure", "save", "time_series", "states", "tracking", "DPI"]

#: Resolution of the PNG files [dots per inch].
DPI = 110


def _share_mathtext_cache() -> None:
    """Let every figure reuse the typeset math of the others.

    matplotlib caches typeset math (``$10^{-6}$`` tick labels, ``$q_1 - q_{d,1}$`` legends) per renderer,
    that is per figure, so each figure typesets its labels again, a large share of saving a figure with log
    axes. The typeset result depends only on the output type, the text,
    the dpi, the font and the rendering flags, all in this cache's key; where matplotlib's private method
    is not what this expects, nothing is changed (the figures are the same either way, only slower).
    """
    import inspect
    from collections import OrderedDict

    from matplotlib import mathtext

    method = mathtext.MathTextParser.__dict__.get("_parse_cached")
    plain = getattr(method, "__wrapped__", None)
    if plain is None or getattr(method, "_dynagen_shared", False):
        return
    if list(inspect.signature(plain).parameters) != ["self", "s", "dpi", "prop", "antialiased", "load_glyph_flags"]:
        return

    store = OrderedDict()

    def shared(self, s, dpi, prop, antialiased, load_glyph_flags):
        # The parser instance adds nothing but its output type (its parser proper is a class attribute).
        key = (self._output_type, s, dpi, prop, antialiased, load_glyph_flags)
        if key in store:
            store.move_to_end(key)
            return store[key]
        out = store[key] = plain(self, s, dpi, prop, antialiased, load_glyph_flags)
        if len(store) > 1024:
            store.popitem(last=False)
        return out

    shared._dynagen_shared = True
    mathtext.MathTextParser._parse_cached = shared


def figure(nrows=1, ncols=1, **kw):
    """A matplotlib figure with the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _share_mathtext_cache()

    kw.setdefault("figsize", (4.2 * ncols + 1.5, 2.6 * nrows + 0.8))
    # Drawn at the dpi it is saved at: a save at another dpi lays every text out again at the new one, for the
    # same pixels (tested), and that layout is a sizeable share of saving a figure with mathtext legends.
    kw.setdefault("dpi", DPI)
    return plt.subplots(nrows, ncols, squeeze=False, **kw)


#: Points a plotted line keeps at most (see :func:`_thin`): far more than a 110 dpi figure has pixels across.
MAX_LINE_POINTS = 4000


def _envelope(y, bins: int) -> np.ndarray:
    """Indices of the minimum and maximum of ``y`` in each of ``bins`` consecutive runs, first and last kept."""
    n = y.size
    k = -(-n // bins)
    padded = np.concatenate([y, np.full(bins * k - n, y[-1])]).reshape(bins, k)
    base = np.arange(bins) * k
    idx = np.concatenate([[0, n - 1], base + padded.argmin(axis=1), base + padded.argmax(axis=1)])
    return np.unique(np.minimum(idx, n - 1))


def _thin(fig, max_points: int = MAX_LINE_POINTS) -> None:
    """Replace each long line of ``fig`` by its min-max envelope over runs of consecutive samples.

    A 20 s run on a 1 ms grid is 20,001 points per line, about 30 per pixel column: drawing them, and the
    legend's search for a free corner, cost most of a figure's time. The envelope keeps every run's
    extremes (of y on a 2-D line, of each coordinate on a 3-D one; so every peak and the axis limits) and
    the line's ends, in their order, so the picture is the same; the results and metrics never see it.
    2-D lines that are not monotone in x, lines with non-finite values and lines drawn with markers (every
    point is meant) are left as they are.
    """
    for ax in fig.axes:
        for line in ax.get_lines():
            if line.get_marker() not in ("", "None", None, " "):
                continue
            three_d = hasattr(line, "get_data_3d")
            data = [np.asarray(v, dtype=float) for v in (line.get_data_3d() if three_d else line.get_data(orig=True))]
            n = data[0].size
            if n <= max_points or any(v.shape != (n,) or not np.isfinite(v).all() for v in data):
                continue
            if three_d:
                keep = np.unique(np.concatenate([_envelope(v, max_points // 6) for v in data]))
                line.set_data_3d(*(v[keep] for v in data))
            elif np.all(np.diff(data[0]) >= 0):
                keep = _envelope(data[1], max_points // 2)
                line.set_data(data[0][keep], data[1][keep])


def _layout(fig) -> None:
    """Margins and gaps fixed in inches: room for tick labels and an axis label on the left and below, a
    title above, and between the panels of a grid.

    ``tight_layout`` measures every text on the figure first, which makes a save far slower; these figures
    share one style, so fixed room serves them.
    """
    axes = [ax for ax in fig.axes if hasattr(ax, "get_subplotspec") and ax.get_subplotspec() is not None]
    if not axes:
        return
    grid = axes[0].get_subplotspec().get_gridspec()
    nrows, ncols = grid.nrows, grid.ncols
    w, h = fig.get_size_inches()
    left, right, bottom, top = 0.95, 0.3, 0.6, 0.45
    # Between rows: the x tick labels (and a title) of the row above, unless the rows share x.
    shared = all(len(ax.get_shared_x_axes().get_siblings(ax)) > 1 for ax in axes) and nrows > 1
    vgap, hgap = (0.35 if shared else 0.75), 1.05
    cell_h = (h - bottom - top - (nrows - 1) * vgap) / nrows
    cell_w = (w - left - right - (ncols - 1) * hgap) / ncols
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        hspace=vgap / cell_h if nrows > 1 else 0.2, wspace=hgap / cell_w if ncols > 1 else 0.2)


def save(fig, path: Path):
    """Write ``fig`` to ``path`` (PNG) and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _thin(fig)
    _layout(fig)
    # Compression level 1: a third of the encoding time of the default 6, for files about 1.3 times larger.
    fig.savefig(path, dpi=DPI, metadata={"Software": None}, pil_kwargs={"compress_level": 1})
    plt.close(fig)
    return path


def time_series(path: Path, t, panels, title: str = "", xlabel: str = "t [s]"):
    """One panel per entry of ``panels``: ``{ylabel: {label: values (N,)}}``; writes ``path``."""
    fig, axes = figure(len(panels), 1, sharex=True)
    for ax, (ylabel, series) in zip(axes[:, 0], panels.items()):
        for label, values in series.items():
            style = "--" if label.startswith("ref") else "-"
            ax.plot(t, np.asarray(values), style, label=label, lw=1.2)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if len(series) > 1:
            ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel(xlabel)
    if title:
        axes[0, 0].set_title(title)
    return save(fig, path)


def _labels(model, ordering: str, n: int) -> list:
    """``"name [unit]"`` for each entry of ``model``'s ordering (plain indices without a model)."""
    if model is None:
        return [f"{ordering}[{k}]" for k in range(n)]
    names = model.orderings.get(ordering, ())
    units = model.units.get(ordering, ("",) * len(names))
    if len(names) != n:
        return [f"{ordering}[{k}]" for k in range(n)]
    return [f"{a} [{u}]" if u else a for a, u in zip(names, units)]


def states(path: Path, result, model=None, title: str = ""):
    """The states of a :class:`~dynagen.simulate.SimulationResult`, one panel each, named and in units from
    the model's orderings (any generated :class:`~dynagen.model.Model`); writes ``path``."""
    labels = _labels(model, "x", result.x.shape[1])
    panels = {lab: {lab.split(" [")[0]: result.x[:, k]} for k, lab in enumerate(labels)}
    return time_series(path, result.t, panels, title=title)


def tracking(path: Path, result, model=None, title: str = ""):
    """The tracked output of a :func:`dynagen.simulate.track` run against its reference, and the error."""
    if result.y is None:
        raise ValueError("the result has no tracked output: it comes from simulate(), not track()")
    ny = result.y.shape[1]
    names = list(model.orderings.get("y", ())) if model is not None else []
    names = names if len(names) == ny else [f"y{k + 1}" for k in range(ny)]
    panels = {n: {n: result.y[:, k], f"ref {n}": result.y_ref[:, k]} for k, n in enumerate(names)}
    panels["|y - y_ref|"] = {"error": result.error_norm}
    return time_series(path, result.t, panels, title=title)
