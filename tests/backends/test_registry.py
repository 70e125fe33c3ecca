"""The one table of backends: it drives simulate's and the command line's choices, the refusals of options a
backend cannot honour, and the fallback chain where there is no C compiler."""

from __future__ import annotations

import dataclasses
import textwrap
import warnings

import casadi
import numpy as np
import pytest

from dynagen import cli
from dynagen.backends import compiled, registry
from dynagen.backends.compiled import CompilerMissingWarning
from dynagen.backends.registry import BACKENDS, Backend, backend_names
from dynagen.control import Controller
from dynagen.course.registry import backend_choices
from dynagen.simulate import Plant, simulate, simulate_batch


def oscillator(k=4.0):
    """x'' = -k x + u (no model)."""
    x, u, p = casadi.SX.sym("x", 2), casadi.SX.sym("u", 1), casadi.SX.sym("p", 1)
    f = casadi.Function("osc", [x, u, p], [casadi.vertcat(x[1], -p[0] * x[0] + u[0])])
    return Plant("osc", 2, 1, lambda xx, uu, pp: np.array([xx[1], -pp[0] * xx[0] + uu[0]]), f, np.array([k]))


class Damper(Controller):
    """u = -2 x': x'' + 2 x' + 4 x = 0, x = exp(-t) (cos wt + sin(wt) / w), w = sqrt(3), from (1, 0)."""

    nx, nu, name = 2, 1, "registry_damper"

    def symbolic(self, t, x, z):
        return -2.0 * x[1], None


def damped(t):
    w = np.sqrt(3.0)
    return np.exp(-t) * (np.cos(w * t) + np.sin(w * t) / w)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DYNAGEN_CACHE", str(tmp_path / "cache"))
    return tmp_path


@pytest.fixture
def no_compiler(monkeypatch):
    monkeypatch.setattr(compiled, "find_compiler", lambda: None)


# ---------------------------------------------------------------------------------------------- the table
def test_every_entry_names_a_runner_with_what_its_capabilities_promise():
    for entry in BACKENDS.values():
        runner = entry.runner
        assert callable(runner.run), entry.name
        assert callable(getattr(runner, "run_batch", None)) == entry.batches, entry.name
        assert (entry.fallback is not None) == entry.needs_compiler, entry.name
        if entry.fallback is not None:
            assert entry.fallback in BACKENDS, entry.name
    with pytest.raises(ValueError, match="set exactly when needs_compiler"):
        Backend("broken", "nowhere", "needs a compiler and has no fallback", needs_compiler=True)


def test_an_unknown_backend_is_refused_naming_the_tables_entries(monkeypatch):
    plant, t = oscillator(), np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError) as err:
        simulate(plant, [1.0, 0.0], t, Damper(), backend="euler")
    assert str(err.value) == "backend must be 'casadi', 'compiled', 'rodas' or 'scipy', got 'euler'"
    # The message is read from the table, not written out: an entry added to it is named too.
    monkeypatch.setitem(BACKENDS, "toy", Backend("toy", "toy_module", "a backend added to the table"))
    with pytest.raises(ValueError, match=r"'rodas', 'scipy' or 'toy', got 'euler'"):
        simulate(plant, [1.0, 0.0], t, Damper(), backend="euler")
    with pytest.raises(ValueError, match=r"backend must be 'casadi', 'compiled' or 'rodas' for a batch, got 'toy'"):
        simulate_batch(plant, [1.0, 0.0], t, Damper(), backend="toy")
    with pytest.raises(TypeError, match="not backend capabilities"):
        backend_names(fast=True)


def test_the_command_line_offers_the_backends_the_table_gives_the_course(monkeypatch, capsys):
    assert backend_choices() == ("casadi", "compiled", "rodas")  # scipy runs no batch: not for every experiment
    with pytest.raises(SystemExit) as exit_:
        cli.main(["run", "ballplate-openloop", "--backend", "matlab"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "argument --backend: invalid choice: 'matlab' (choose from 'casadi', 'compiled', 'rodas')" in err
    monkeypatch.setitem(BACKENDS, "toy", Backend("toy", "toy_module", "a backend added to the table", batches=True,
                                                 error_coordinates=True))
    with pytest.raises(SystemExit):
        cli.main(["run", "ballplate-openloop", "--backend", "matlab"])
    assert "(choose from 'casadi', 'compiled', 'rodas', 'toy')" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        cli.main(["run", "--help"])
    assert exit_.value.code == 0
    # argparse wraps the help; the summaries are read from the table.
    text = " ".join(capsys.readouterr().out.split())
    for name in ("casadi", "compiled", "rodas", "toy"):
        assert f"{name}: {' '.join(BACKENDS[name].summary.split())}" in text


def test_options_a_backend_cannot_honour_are_refused_naming_those_that_can():
    plant, t = oscillator(), np.linspace(0.0, 1.0, 5)
    with pytest.raises(ValueError, match=r"coordinates='error' needs a CasADi-traced loop: use backend 'casadi', "
                                         r"'compiled' or 'rodas'"):
        simulate(plant, [1.0, 0.0], t, Damper(), backend="scipy", coordinates="error")
    with pytest.raises(ValueError, match=r"a per-state atol \(shape \(2,\)\) needs backend='rodas'; 'compiled' takes"):
        simulate(plant, [1.0, 0.0], t, Damper(), backend="compiled", atol=[1e-9, 1e-9])
    with pytest.raises(TypeError, match=r"the compiled backend needs a dynagen.control.Controller .* or use "
                                        r"backend='scipy'"):
        simulate(plant, [1.0, 0.0], t, lambda tk, x: [0.0], backend="compiled")
    with pytest.raises(ValueError, match=r"coordinates='error' in a batch needs backend='rodas', got backend='casadi'"):
        simulate_batch(plant, [1.0, 0.0], t, Damper(), coordinates="error")


# ---------------------------------------------------------------------------------------------- fallback
def test_without_a_compiler_rodas_falls_back_to_compiled_then_to_the_virtual_machine(cache, no_compiler):
    plant, t = oscillator(), np.linspace(0.0, 3.0, 61)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = simulate(plant, [1.0, 0.0], t, Damper(), backend="rodas", rtol=1e-10, atol=1e-12)
    missing = [str(w.message) for w in caught if issubclass(w.category, CompilerMissingWarning)]
    # One warning per step of the chain: RODAS4 cannot be built, nor the compiled loop.
    assert len(missing) == 2 and "cannot use RODAS4" in missing[0] and "virtual machine" in missing[1], missing
    assert r.backend == "casadi"
    np.testing.assert_allclose(r.x[:, 0], damped(t), atol=1e-8)
    direct = simulate(plant, [1.0, 0.0], t, Damper(), backend="casadi", rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(r.x, direct.x)
    np.testing.assert_array_equal(r.u, direct.u)
    assert not list((cache / "cache").glob("**/*.so")), "nothing is compiled without a compiler"


def test_without_a_compiler_a_batch_falls_back_the_same_way(cache, no_compiler):
    plant, t = oscillator(), np.linspace(0.0, 3.0, 31)
    k = np.array([[1.0], [4.0], [9.0]])
    with pytest.warns(CompilerMissingWarning):
        b = simulate_batch(plant, [1.0, 0.0], t, Damper(), params=k, backend="rodas", rtol=1e-10, atol=1e-12)
    assert b.backend == "casadi" and b.ok.all() and b.u is None
    ref = simulate_batch(plant, [1.0, 0.0], t, Damper(), params=k, backend="casadi", rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(b.x, ref.x)
    # x'' + 2 x' + k x = 0 from (1, 0), k = 9: x = exp(-t) (cos wt + sin(wt) / w), w = sqrt(8).
    w = np.sqrt(8.0)
    np.testing.assert_allclose(b.x[2, :, 0], np.exp(-t) * (np.cos(w * t) + np.sin(w * t) / w), atol=1e-8)


def test_the_fallback_chain_is_read_from_the_table(cache, no_compiler, monkeypatch):
    """Pointing RODAS4's entry at scipy makes scipy run where there is no compiler: no chain is written in code."""
    monkeypatch.setitem(BACKENDS, "rodas", dataclasses.replace(BACKENDS["rodas"], fallback="scipy"))
    t = np.linspace(0.0, 3.0, 61)
    with pytest.warns(CompilerMissingWarning):
        r = simulate(oscillator(), [1.0, 0.0], t, Damper(), backend="rodas", rtol=1e-10, atol=1e-12)
    assert r.backend == "scipy" and "nfev" in r.info
    np.testing.assert_allclose(r.x[:, 0], damped(t), atol=1e-7)


def test_a_fallback_that_cannot_honour_a_per_state_atol_says_so(cache, no_compiler):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CompilerMissingWarning)
        with pytest.raises(ValueError, match=r"backend 'rodas' cannot run here \(no C compiler\), and its fallback "
                                             r"'compiled' takes a scalar atol"):
            simulate(oscillator(), [1.0, 0.0], np.linspace(0.0, 1.0, 5), Damper(), backend="rodas",
                     atol=[1e-9, 1e-9])


# ---------------------------------------------------------------------------------------------- a new backend
TOY = '''
"""A fixed-step RK4 runner: a backend added as one file and one table entry."""

import numpy as np

from dynagen.backends.results import SimulationResult


def run(backend, plant, x0, t, ctrl, options):
    f = ctrl.casadi_function()

    def rhs(tk, x):
        u = np.asarray(f(tk, x, np.zeros(0))[0], dtype=float).ravel()
        return np.asarray(plant.f_casadi(x, u, plant.params), dtype=float).ravel(), u

    x = np.empty((t.size, plant.nx))
    u = np.empty((t.size, plant.nu))
    x[0] = x0
    for k in range(t.size - 1):
        h = (t[k + 1] - t[k]) / 20
        xk, tk = x[k].copy(), t[k]
        for _ in range(20):
            k1 = rhs(tk, xk)[0]
            k2 = rhs(tk + h / 2, xk + h / 2 * k1)[0]
            k3 = rhs(tk + h / 2, xk + h / 2 * k2)[0]
            k4 = rhs(tk + h, xk + h * k3)[0]
            xk, tk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), tk + h
        x[k + 1] = xk
    for k in range(t.size):
        u[k] = rhs(t[k], x[k])[1]
    return SimulationResult(t, x, u, np.zeros((t.size, 0)), backend.name, 0.0, {"steps": 20 * (t.size - 1)})
'''


def test_a_backend_is_one_module_and_one_table_entry(tmp_path, monkeypatch):
    (tmp_path / "toy_rk4.py").write_text(textwrap.dedent(TOY))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(BACKENDS, "rk4", Backend("rk4", "toy_rk4", "fixed-step RK4 (a test's backend)"))
    t = np.linspace(0.0, 3.0, 31)
    r = simulate(oscillator(), [1.0, 0.0], t, Damper(), backend="rk4")
    assert r.backend == "rk4" and r.info["steps"] == 600
    np.testing.assert_allclose(r.x[:, 0], damped(t), atol=1e-7)
    np.testing.assert_allclose(r.u[:, 0], -2.0 * r.x[:, 1], atol=1e-12)
    # Its entry promises neither error coordinates nor batches, and the call holds it to that.
    with pytest.raises(ValueError, match="coordinates='error' needs"):
        simulate(oscillator(), [1.0, 0.0], t, Damper(), backend="rk4", coordinates="error")
    with pytest.raises(ValueError, match="for a batch, got 'rk4'"):
        simulate_batch(oscillator(), [1.0, 0.0], t, Damper(), backend="rk4")
    assert registry.backend("rk4").runner.__name__ == "toy_rk4"
