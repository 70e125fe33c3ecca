"""The one registry of the course's experiments and of the Monte Carlo sweeps attached to them.

An experiment is a function ``run(outdir: Path, settings: Settings) -> ExperimentResult``
that simulates, writes its PNG plots into ``outdir`` and returns a row of
metrics for the report; register it with :func:`experiment`, naming the knobs
a user may turn (:class:`Knob`: gains, the path's height, the duration, the
backend) and the model whose parameters ``--set name=value`` may change. A
sweep is declared beside its experiment with :func:`sweep`: a factory of the
parts of a :class:`dynagen.sweep.SweepSpec`, called on first use only. The
modules in ``MODULES`` are imported by :func:`registry`, in report order. The
generic engine (:mod:`dynagen.sweep`) knows nothing of this registry: it gets
a spec and, for remote workers, the spec's locator (:func:`sweep_spec` by name).
"""

from __future__ import annotations

import importlib
import inspect
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from ..backends.registry import backend_choices
from ..errors import DynagenError

__all__ = ["Experiment", "ExperimentResult", "Knob", "Settings", "SettingsError", "experiment", "sweep", "registry",
           "sweep_names", "sweep_spec", "MODULES", "BACKENDS", "backend_choices"]



#: :func:`backend_choices` when the experiments declare their knobs.
BACKENDS = backend_choices()

# Experiment modules, in report order.
MODULES = (
    "dynagen.course.experiments.delta",
    "dynagen.course.experiments.delta_identification",
    "dynagen.course.experiments.ballplate",
    "dynagen.course.experiments.ballplate_afl",
    # Not the slides': the Franka Panda from its URDF, on the same runtime.
    "dynagen.course.experiments.arm",
)


@dataclass
class ExperimentResult:
    """What an experiment reports.

    Attributes
    ----------
    name, title : str
    metrics : dict of str to float or str
        One row of the report's metrics table (units in the key, e.g. ``"rms_error_m"``).
    figures : list of str
        PNG files, relative to the output folder.
    text : str
        Markdown paragraphs: what was run, with which parameters, what it shows.
    headline : list of str
        The metrics ``dynagen run`` prints (keys of ``metrics``).
    findings : list of dict
        What the run shows about the slides (:class:`dynagen.findings.Finding` as dicts), for the errata.
    settings : dict
        What the run was set to: ``{"changed": {...}, "knobs": {...}, "params": {...}}`` (:meth:`Settings.record`).
    resolution : dict of str to float
        For a metric whose small values the integrator cannot resolve, the floor below which the report says
        so instead of quoting the number as physics.
    """

    name: str
    title: str
    metrics: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)
    text: str = ""
    headline: list = field(default_factory=list)
    findings: list = field(default_factory=list)
    settings: dict = field(default_factory=dict)
    resolution: dict = field(default_factory=dict)

    def to_json(self, path: Path):
        Path(path).write_text(json.dumps(asdict(self), indent=2, sort_keys=True) + "\n")

    @classmethod
    def from_json(cls, path: Path) -> "ExperimentResult":
        data = json.loads(Path(path).read_text())
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in data.items() if k in known})


class SettingsError(DynagenError, ValueError):
    """A ``--set`` name that is neither a knob nor a model parameter, or a value a knob does not take."""


@dataclass(frozen=True)
class Knob:
    """One setting of an experiment a user may change (``dynagen run NAME --set name=value``).

    Attributes
    ----------
    name : str
    default : float, int, str or tuple of float
    unit : str
    description : str
    choices : tuple, optional
        The values allowed (a string knob such as ``backend``).
    positive : bool
        Refuse values <= 0 (a gain, a duration).
    """

    name: str
    default: object
    unit: str
    description: str
    choices: tuple = ()
    positive: bool = False

    def parse(self, text):
        """The value of ``text`` (str from the command line, or already a value), checked."""
        d = self.default
        try:
            if isinstance(d, str):
                value = str(text)
            elif isinstance(d, tuple):
                items = text if isinstance(text, (tuple, list)) else str(text).split(",")
                value = tuple(float(v) for v in items)
                if len(value) != len(d):
                    raise ValueError(f"takes {len(d)} comma-separated numbers")
            elif isinstance(d, bool):
                raise TypeError("no boolean knobs")
            elif isinstance(d, int):
                value = int(text)
            else:
                value = float(text)
        except (TypeError, ValueError) as exc:
            raise SettingsError(f"{self.name}={text!r}: not a valid value ({exc}); the default is "
                                f"{self.format(d)} {self.unit}".rstrip()) from None
        if self.choices and value not in self.choices:
            raise SettingsError(f"{self.name}={value!r}: allowed values are {list(self.choices)}")
        numbers = value if isinstance(value, tuple) else ((value,) if isinstance(value, (int, float)) else ())
        if any(v != v or v in (float("inf"), float("-inf")) for v in numbers):
            raise SettingsError(f"{self.name}={text!r}: must be finite")
        if self.positive and any(v <= 0 for v in numbers):
            raise SettingsError(f"{self.name}={text!r}: must be > 0")
        return value

    @staticmethod
    def format(value) -> str:
        if isinstance(value, tuple):
            return ",".join(f"{v:g}" for v in value)
        return f"{value:g}" if isinstance(value, float) else str(value)


class Settings:
    """The values one run of an experiment uses: its knobs and the model parameters changed.

    Parameters
    ----------
    experiment : Experiment
    changes : mapping of str to str or value, optional
        ``{name: value}`` from ``--set``: a knob of the experiment, or a parameter of its model (both the true
        plant and the model the controller is built on: a different robot, not a model error).

    Raises
    ------
    SettingsError
        A name that is neither, naming what is allowed; a value a knob refuses.
    """

    def __init__(self, experiment: "Experiment", changes=None):
        self.experiment = experiment
        knobs = {k.name: k for k in experiment.knobs}
        params = experiment.param_names()
        self.values = {k.name: k.default for k in experiment.knobs}
        self.params = {}
        self.changed = {}
        for name, text in dict(changes or {}).items():
            if name in knobs:
                self.values[name] = knobs[name].parse(text)
                self.changed[name] = Knob.format(self.values[name])
            elif name in params:
                try:
                    value = float(text)
                except (TypeError, ValueError):
                    raise SettingsError(f"{name}={text!r}: a model parameter takes a number") from None
                self.params[name] = value
                self.changed[name] = f"{value:g}"
            else:
                raise SettingsError(
                    f"{experiment.name} has no setting {name!r}; its knobs are "
                    f"{sorted(knobs) or 'none'} and its model's parameters {list(params) or 'none'}")
        if self.params:
            # A negative mass or a zero length is refused by the model, with its own message.
            try:
                self.model(experiment.model())
            except ValueError as exc:
                raise SettingsError(f"{experiment.name}: {exc}") from None

    def __getitem__(self, name):
        return self.values[name]

    @property
    def is_default(self) -> bool:
        """True when nothing differs from the course's settings."""
        return not self.changed

    def model(self, model):
        """``model`` with the parameters this run changes (``model.with_params``)."""
        return model.with_params(**self.params) if self.params else model

    def record(self) -> dict:
        """What :class:`ExperimentResult` stores: the changes, every knob's value and the changed parameters."""
        return {"changed": dict(self.changed), "knobs": {k: Knob.format(v) for k, v in self.values.items()},
                "params": dict(self.params)}

    def slug(self) -> str:
        """A folder name for a non-default run: the changes, sorted (``kp=800,m_n=0.5``)."""
        safe = "".join(ch if (ch.isalnum() or ch in "=.,_-+") else "_"
                       for ch in ",".join(f"{k}={v}" for k, v in sorted(self.changed.items())))
        return safe[:120]


@dataclass(frozen=True)
class Experiment:
    """A registered experiment (and its sweep, if it has one).

    Attributes
    ----------
    name, title, group : str
    fn : callable
        ``fn(outdir, settings) -> ExperimentResult``.
    description : str
        What it runs and the reading it uses (``dynagen show NAME``).
    knobs : tuple of Knob
    model : callable or None
        Returns the default model whose parameters ``--set`` may change.
    shares : str
        Experiments with the same non-empty ``shares`` reuse one in-process result (the Delta's designed
        exciting trajectory): ``dynagen run --jobs`` runs them in one process, in registry order.
    """

    name: str
    title: str
    fn: Callable
    group: str
    description: str = ""
    knobs: tuple = ()
    model: Callable | None = None
    shares: str = ""

    def param_names(self) -> tuple:
        """The model's parameter names (empty without a model)."""
        return tuple(self.model().param_names) if self.model is not None else ()

    def settings(self, changes=None) -> Settings:
        return Settings(self, changes)

    def run(self, outdir, settings: Settings | None = None) -> ExperimentResult:
        """Run at ``settings`` (default: the course's) and stamp the result with them."""
        settings = self.settings() if settings is None else settings
        if len(inspect.signature(self.fn).parameters) == 1:
            # An experiment without knobs: ``fn(outdir)``; Settings has refused any change it cannot take
            # except the model's parameters, which such a function does not read.
            if settings.params:
                raise SettingsError(f"{self.name} does not take model parameters (it declares no model)")
            result = self.fn(Path(outdir))
        else:
            result = self.fn(Path(outdir), settings)
        result.settings = settings.record()
        return result


_EXPERIMENTS: dict = {}
_SWEEPS: dict = {}      # name -> (parts factory, metric name, description)
_SPECS: dict = {}       # name -> SweepSpec, built on first use


def experiment(name: str, title: str, group: str = "", *, knobs=(), model=None, description: str = "",
               shares: str = ""):
    """Register ``fn(outdir, settings) -> ExperimentResult`` under ``name``.

    Parameters
    ----------
    name, title, group : str
    knobs : sequence of Knob
        What ``--set`` may change besides the model's parameters.
    model : callable, optional
        Returns the default model (``DeltaRobot``, ``BallPlate``).
    description : str
        Default: the function's docstring.
    shares : str
        See :class:`Experiment`.
    """

    def deco(fn):
        if name in _EXPERIMENTS:
            raise ValueError(f"experiment {name!r} registered twice")
        names = [k.name for k in knobs]
        if len(set(names)) != len(names):
            raise ValueError(f"experiment {name!r}: a knob is declared twice in {names}")
        _EXPERIMENTS[name] = Experiment(name, title, fn, group or name.split("-")[0],
                                        description or inspect.cleandoc(fn.__doc__ or ""), tuple(knobs), model,
                                        shares)
        return fn

    return deco


def sweep(name: str, metric_name: str, description: str = ""):
    """Register the sweep of experiment ``name``: decorate ``def parts() -> dict(build=..., sample=..., metric=...,
    success=...)`` (see :class:`dynagen.sweep.SweepSpec`); ``parts`` is called on first use only."""

    def deco(fn):
        if name in _SWEEPS:
            raise ValueError(f"sweep {name!r} registered twice")
        _SWEEPS[name] = (fn, metric_name, description or (fn.__doc__ or "").strip())
        return fn

    return deco


def registry() -> dict:
    """All experiments by name, in report order (importing the experiment modules on first use)."""
    for mod in MODULES:
        importlib.import_module(mod)
    return dict(_EXPERIMENTS)


def sweep_names() -> list:
    """Names of the experiments that have a sweep, sorted."""
    registry()
    return sorted(_SWEEPS)


def sweep_spec(name: str):
    """The :class:`dynagen.sweep.SweepSpec` of experiment ``name``, built on first use.

    Raises
    ------
    KeyError
        Naming the sweeps that exist.
    """
    from ..sweep import SweepSpec

    names = sweep_names()
    if name not in names:
        raise KeyError(f"no sweep for {name!r}; sweeps exist for {names}")
    if name not in _SPECS:
        fn, metric_name, description = _SWEEPS[name]
        parts = fn()
        _SPECS[name] = SweepSpec(name, parts["build"], parts["sample"], parts["metric"], metric_name,
                                 parts["success"], description, locator=(__name__, "sweep_spec", (name,)),
                                 options=parts.get("options"))
    return _SPECS[name]
