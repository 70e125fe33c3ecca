"""Property tests: every generated function of every generated module, and ``simulate``, against bad input.

Hypothesis throws malformed shapes, non-real and non-finite values, wrong parameter vectors and out-of-range
configurations at each function a module lists in ``FUNCTIONS`` (argument sizes from ``ORDERINGS``), on the numpy
single-point path, the numpy batch path and the CasADi twin. A call must give a correct result (finite where the
inputs are valid and in range; the same on every path) or raise a clear error: ValueError or TypeError, with a
message naming the argument. Out of range the paths agree on every NaN and inf, and the Delta's kinematics are
NaN exactly where their docstrings say (where a margins function finds a chain that cannot close).

Runs are derandomized (the same examples every run) and keep no example database.
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from datetime import timedelta

import casadi
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import dynagen.generated as generated
from dynagen.model import Model
from dynagen.simulate import Plant, SimulationError, simulate

#: Every system with generated modules (ballplate_structure writes documents only).
SYSTEMS = sorted(m.name[: -len("_numpy")] for m in pkgutil.iter_modules(generated.__path__)
                 if m.name.endswith("_numpy"))
#: Systems whose forward_dynamics is a plant x' = F(x, u, params) for simulate.
PLANTS = [s for s in SYSTEMS if "forward_dynamics" in importlib.import_module(f"dynagen.generated.{s}_numpy").FUNCTIONS]

#: Deterministic, no example database; the deadline only catches a pathologically slow call.
FAST = settings(max_examples=150, deadline=timedelta(seconds=2), derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
SLOW = settings(FAST, max_examples=10, deadline=timedelta(seconds=20))

# Point vs batch evaluate the same program (libm against numpy's kernels: last bits); numpy vs CasADi the same
# expressions after different eliminations. Relative to the output's largest entry, as the backend tests do.
POINT_BATCH_TOL = 1e-12
CASADI_TOL = 1e-10


def _modules(system):
    return (importlib.import_module(f"dynagen.generated.{system}_numpy"),
            importlib.import_module(f"dynagen.generated.{system}_casadi"))


def _size(npm, arg):
    return len(npm.ORDERINGS[arg])


def _outputs(value):
    return value if isinstance(value, tuple) else (value,)


def _casadi_outputs(cam, fname, values, like):
    out = _outputs(getattr(cam, fname)(*values))
    return [np.asarray(c, dtype=float).reshape(np.shape(s)) for c, s in zip(out, like)]


def _close(a, b, tol):
    """``b`` equals ``a``: the same NaN and inf entries, the rest within ``tol`` of a's largest finite entry."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_array_equal(np.isposinf(a), np.isposinf(b))
    np.testing.assert_array_equal(np.isneginf(a), np.isneginf(b))
    fin = np.isfinite(a)
    if fin.any():
        scale = max(1.0, float(np.abs(a[fin]).max()))
        assert float(np.abs(a[fin] - b[fin]).max()) <= tol * scale, (a, b)


def _reals(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def _params(data, npm):
    """A valid parameter vector near the defaults (each entry scaled by 0.8 ... 1.25)."""
    factors = data.draw(st.lists(_reals(0.8, 1.25), min_size=len(npm.PARAM_NAMES), max_size=len(npm.PARAM_NAMES)))
    return npm.check_params(np.asarray(npm.DEFAULT_PARAMS) * factors)


def _entries(data, npm, args, reals):
    """One value per entry name of the arguments, so that overlapping orderings agree (x holds q's entries)."""
    values = {}
    for a in args:
        for e in npm.ORDERINGS[a] if a != "params" else ():
            if e not in values:
                values[e] = data.draw(reals, label=f"{a}.{e}")
    return values


def _assemble(npm, args, values, p):
    return [p if a == "params" else np.array([values[e] for e in npm.ORDERINGS[a]]) for a in args]


def _in_range(data, system, npm, fname, p):
    """The arguments of ``fname`` at one valid configuration, in range: states and inputs in [-1, 1], the
    Delta's platform point where its chains close (X = forward_kinematics(q)), the four-bar's dependent
    coordinates on its assembly branch."""
    args = npm.FUNCTIONS[fname]
    need = set(args) | ({"q"} if system == "delta" else set()) | ({"q", "qdep"} if system == "fourbar" else set())
    values = _entries(data, npm, [a for a in npm.ORDERINGS if a in need], _reals(-1.0, 1.0))
    if system == "delta":
        q = np.array([values[e] for e in npm.ORDERINGS["q"]])
        assume(np.all(npm.forward_kinematics_margins(q, p)[0] >= 0))
        values.update(zip(npm.ORDERINGS["X"], npm.forward_kinematics(q, p)))
    if system == "fourbar":
        theta = np.array([values[e] for e in npm.ORDERINGS["q"]])
        try:
            x = Model("fourbar", p).rest_state(theta)
        except ValueError:
            assume(False)
        names = npm.ORDERINGS["x"]
        values.update({e: x[names.index(e)] for e in npm.ORDERINGS["q"] + npm.ORDERINGS["qdep"]})
    return _assemble(npm, args, values, p)


# ------------------------------------------------------------------------------- coverage
def test_every_generated_module_is_covered():
    assert {"ballplate", "ballplate_afl", "delta", "ballbeam", "fourbar", "twolink"} <= set(SYSTEMS)
    for system in SYSTEMS:
        npm, cam = _modules(system)
        assert set(npm.FUNCTIONS) == set(cam.FUNCTION_NAMES)
        for fname, args in npm.FUNCTIONS.items():
            assert set(args) <= set(npm.ORDERINGS), (system, fname)
            fn = getattr(cam, fname)
            assert [fn.name_in(i) for i in range(fn.n_in())] == list(args)
            assert [fn.size1_in(i) for i in range(fn.n_in())] == [_size(npm, a) for a in args]


# ------------------------------------------------------------------------------- correct results
@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_in_range_inputs_give_finite_results_equal_on_every_path(system, data):
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    # One parameter vector for the whole batch, or one per point (not for a function of params alone).
    shared = args != ("params",) and data.draw(st.booleans(), label="one params vector for the batch")
    p = _params(data, npm)
    points = []
    for _ in range(data.draw(st.integers(1, 3), label="batch size")):
        points.append(_in_range(data, system, npm, fname, p if shared else _params(data, npm)))
    f = getattr(npm, fname)
    single = [_outputs(f(*pt)) for pt in points]
    stacked = [np.array([pt[i] for pt in points]) if not (a == "params" and shared) else p
               for i, a in enumerate(args)]
    batch = _outputs(f(*stacked))
    for k, (pt, outs) in enumerate(zip(points, single)):
        for s in outs:
            assert np.isfinite(s).all(), (fname, pt, s)
        for s, b in zip(outs, batch):
            _close(s, b[k], POINT_BATCH_TOL)
        for s, c in zip(outs, _casadi_outputs(cam, fname, pt, outs)):
            _close(s, c, CASADI_TOL)


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_out_of_range_configurations_agree_on_every_path(system, data):
    """Far outside the physical ranges (|entries| up to 1e3, and any finite float) nothing raises and the single
    point is the batch's answer, NaN and inf included (a Delta point no chain reaches, a singular
    configuration, an overflow); up to 1e3 CasADi agrees on which entries are not finite."""
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    moderate = data.draw(st.booleans(), label="moderate")
    reals = _reals(-1e3, 1e3) if moderate else st.floats(allow_nan=False, allow_infinity=False)
    p = _params(data, npm)
    values = _assemble(npm, args, _entries(data, npm, args, reals), p)
    f = getattr(npm, fname)
    with np.errstate(all="ignore"):
        single = _outputs(f(*values))
        batch = _outputs(f(*[np.stack([v, v]) for v in values]))
    for s, b in zip(single, batch):
        _close(s, b[0], POINT_BATCH_TOL)
        _close(s, b[1], POINT_BATCH_TOL)
    if moderate:
        for s, c in zip(single, _casadi_outputs(cam, fname, values, single)):
            np.testing.assert_array_equal(np.isfinite(s), np.isfinite(c))


@pytest.mark.parametrize("target", ["X", "q"])
@FAST
@given(data=st.data())
def test_delta_kinematics_are_nan_exactly_where_documented(target, data):
    """Inverse kinematics: chain i is NaN iff its discriminant is negative; forward kinematics: NaN iff the
    spheres do not meet. One point (plain floats, once 'math domain error') as a batch, as CasADi."""
    npm, cam = _modules("delta")
    p = _params(data, npm)
    v = np.array(data.draw(st.lists(_reals(-1.0, 1.0), min_size=3, max_size=3), label=target))
    if target == "X":
        disc = npm.inverse_kinematics_margins(v, p)[0]
        out = npm.inverse_kinematics(v, p)
        expected = ~(disc >= 0)
        with np.errstate(invalid="ignore"):
            batch = npm.inverse_kinematics(v[None], p)[0]
        ref = np.asarray(cam.inverse_kinematics(v, p), dtype=float).ravel()
    else:
        disc = npm.forward_kinematics_margins(v, p)[0]
        out = npm.forward_kinematics(v, p)
        expected = np.full(3, not disc >= 0)
        with np.errstate(invalid="ignore"):
            batch = npm.forward_kinematics(v[None], p)[0]
        ref = np.asarray(cam.forward_kinematics(v, p), dtype=float).ravel()
    np.testing.assert_array_equal(np.isnan(out), expected)
    np.testing.assert_array_equal(np.isfinite(out), ~expected)
    _close(out, batch, POINT_BATCH_TOL)
    np.testing.assert_array_equal(np.isnan(ref), expected)


# ------------------------------------------------------------------------------- clear errors
def _valid_values(npm, args):
    """One point's arguments (zeros; the defaults for params): the tests put the bad values in."""
    return [np.array(npm.DEFAULT_PARAMS, dtype=float) if a == "params" else np.zeros(_size(npm, a)) for a in args]


def _raises(exc, call):
    with pytest.raises(exc) as info:
        call()
    return str(info.value)


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_malformed_shapes_are_refused(system, data):
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    i = data.draw(st.integers(0, len(args) - 1), label="argument")
    name, n = args[i], _size(npm, args[i])
    f, fc = getattr(npm, fname), getattr(cam, fname)
    kind = data.draw(st.sampled_from(["length", "scalar", "deep", "broadcast", "count"]), label="kind")
    values = _valid_values(npm, args)
    if kind == "length":
        m = data.draw(st.integers(0, n + 3).filter(lambda m: m not in (n, 1)), label="entries")
        lead = data.draw(st.sampled_from([(), (2,), (2, 3)]), label="batch")
        values[i] = np.zeros(lead + (m,))
        msg = _raises(ValueError, lambda: f(*values))
        assert msg.startswith(f"{name} must have {n} entries on its last axis"), msg
        if len(lead) < 2:
            cols = values[i].T if lead else values[i]
            msg = _raises(ValueError, lambda: fc(*values[:i], cols, *values[i + 1:]))
            assert msg.startswith(f"{name} must have {n} entries"), msg
    elif kind == "scalar":  # CasADi repeats a scalar, as it always did; numpy wants the last axis
        values[i] = np.float64(values[i].flat[0] if n else 0.0)
        msg = _raises(ValueError, lambda: f(*values))
        assert msg.startswith(f"{name} must have {n} entries on its last axis"), msg
    elif kind == "deep":
        values[i] = np.zeros((2, 2, n))
        msg = _raises(ValueError, lambda: fc(*values))
        assert msg.startswith(f"{name} must have {n} entries"), msg
    elif kind == "broadcast":
        assume(len(args) >= 2)
        j = (i + 1) % len(args)
        values[i] = np.broadcast_to(values[i], (3,) + values[i].shape).copy()
        values[j] = np.broadcast_to(values[j], (4,) + values[j].shape).copy()
        msg = _raises(ValueError, lambda: f(*values))
        assert "do not broadcast" in msg and f"{args[i]} (3, " in msg and f"{args[j]} (4, " in msg, msg
    else:
        msg = _raises(TypeError, lambda: f(*values[:-1]))
        assert repr(args[-1]) in msg, msg
        msg = _raises(TypeError, lambda: fc(*values[:-1]))
        assert ", ".join(args) in msg, msg


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_non_real_values_are_refused(system, data):
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    i = data.draw(st.integers(0, len(args) - 1), label="argument")
    name, n = args[i], _size(npm, args[i])
    bad = data.draw(st.sampled_from([np.full(n, 1j), ["0.5"] * n, [None] * n, [[0.0] * n, [0.0] * (n + 1)],
                                      {"a": 1.0}]), label="value")
    values = _valid_values(npm, args)
    values[i] = bad
    for fn in (getattr(npm, fname), getattr(cam, fname)):
        msg = _raises(TypeError, lambda: fn(*values))
        assert msg.startswith(f"{name} must be an array of real numbers"), msg


def _finite_message(npm, name, index, value):
    entry = npm.ORDERINGS[name][index[-1]]
    return (f"{name} must be finite (no NaN or inf entries); {name}[{', '.join(map(str, index))}] ({entry}) "
            f"is {float(value)!r}")


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_non_finite_entries_are_refused(system, data):
    """NaN, inf, -inf, and an inf cancelling a -inf in the fast path's sum: the ValueError names the argument
    and its first bad entry, the same on every path (CasADi's k columns are numpy's batch of k)."""
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    i = data.draw(st.integers(0, len(args) - 1), label="argument")
    name, n = args[i], _size(npm, args[i])
    assume(n > 0)
    rows = data.draw(st.sampled_from([None, 1, 3]), label="batch")
    values = _valid_values(npm, args)
    bad = np.empty((n,) if rows is None else (rows, n))
    bad[...] = values[i]
    k = data.draw(st.integers(0, bad.size - 1), label="bad entry")
    value = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]), label="bad value")
    if bad.size > 1 and data.draw(st.booleans(), label="a cancelling pair"):
        first, second = sorted((k, (k + 1) % bad.size))
        bad.flat[first], bad.flat[second], k, value = np.inf, -np.inf, first, np.inf
    else:
        bad.flat[k] = value
    values[i] = bad
    index = tuple(int(j) for j in np.unravel_index(k, bad.shape))
    assert _raises(ValueError, lambda: getattr(npm, fname)(*values)) == _finite_message(npm, name, index, value)
    # One CasADi column is one point; k columns side by side are numpy's batch of k.
    column = bad if rows is None else bad.T
    want = _finite_message(npm, name, index[-1:] if rows in (None, 1) else index, value)
    assert _raises(ValueError, lambda: getattr(cam, fname)(*values[:i], column, *values[i + 1:])) == want


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_finite_entries_whose_sum_overflows_are_accepted(system, data):
    """The point path's finiteness test sums each argument: huge finite entries overflow that sum, and must
    still be accepted (with the batch's answer)."""
    npm, _ = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    i = data.draw(st.integers(0, len(args) - 1), label="argument")
    assume(args[i] != "params" and _size(npm, args[i]) > 1)
    values = _valid_values(npm, args)
    values[i] = np.full(_size(npm, args[i]), data.draw(st.sampled_from([1.7e308, -1.7e308])))
    assert not np.isfinite(sum(values[i].tolist()))
    with np.errstate(all="ignore"):
        single = _outputs(getattr(npm, fname)(*values))
        batch = _outputs(getattr(npm, fname)(*[v[None] for v in values]))
    for s, b in zip(single, batch):
        _close(s, b[0], POINT_BATCH_TOL)


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_wrong_parameter_vectors_are_refused(system, data):
    """A wrong length, a NaN or inf, a non-positive mass or length, a value out of its bounds: the same
    ValueError from the numpy point and batch paths, check_params and CasADi, naming the parameter."""
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    assume("params" in args)
    i = args.index("params")
    p = np.array(_params(data, npm))
    bounded = getattr(npm, "PARAM_BOUNDS", {})
    kinds = ["length", "non-finite"] + (["sign"] if npm.POSITIVE_PARAMS else []) + (["bounds"] if bounded else [])
    kind = data.draw(st.sampled_from(kinds), label="kind")
    if kind == "length":
        p = np.resize(p, data.draw(st.sampled_from([p.size - 1, p.size + 1])))
        named = "params must have"
    elif kind == "non-finite":
        k = data.draw(st.integers(0, p.size - 1))
        p[k] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        named = f"params[{k}] ({npm.PARAM_NAMES[k]})"
    elif kind == "sign":
        k = data.draw(st.sampled_from(npm.POSITIVE_PARAMS))
        p[k] = data.draw(st.sampled_from([0.0, -0.0]) | _reals(-1e3, 0.0))
        named = f"parameter {npm.PARAM_NAMES[k]} must be > 0"
    else:
        k = data.draw(st.sampled_from(sorted(bounded)))
        lo, hi = bounded[k]
        p[k] = lo - data.draw(_reals(1e-6, 1e3)) if lo is not None else hi + data.draw(_reals(1e-6, 1e3))
        named = f"parameter {npm.PARAM_NAMES[k]} must"
    values = _valid_values(npm, args)
    point = _raises(ValueError, lambda: getattr(npm, fname)(*values[:i], p, *values[i + 1:]))
    assert named in point, point
    assert _raises(ValueError, lambda: npm.check_params(p)) == point
    ca_point = _raises(ValueError, lambda: getattr(cam, fname)(*values[:i], p, *values[i + 1:]))
    ca_dm = _raises(ValueError, lambda: getattr(cam, fname)(*values[:i], casadi.DM(p), *values[i + 1:]))
    if kind != "length":  # the layouts differ in their words on shapes, not in the parameter checks
        assert ca_point == ca_dm == point
        batch = np.stack([np.asarray(npm.DEFAULT_PARAMS), p])
        msg = _raises(ValueError, lambda: getattr(npm, fname)(*values[:i], batch, *values[i + 1:]))
        assert _raises(ValueError, lambda: getattr(cam, fname)(*values[:i], batch.T, *values[i + 1:])) == msg
    else:
        assert ca_point.startswith("params must have") and ca_dm.startswith("params must have")


@pytest.mark.parametrize("system", SYSTEMS)
@FAST
@given(data=st.data())
def test_casadi_keyword_calls_must_name_every_input(system, data):
    npm, cam = _modules(system)
    fname = data.draw(st.sampled_from(sorted(npm.FUNCTIONS)), label="function")
    args = npm.FUNCTIONS[fname]
    values = dict(zip(args, _valid_values(npm, args)))
    given_names = data.draw(st.lists(st.sampled_from(args), unique=True, max_size=len(args) - 1), label="given")
    fn = getattr(cam, fname)
    if given_names:
        msg = _raises(TypeError, lambda: fn(**{a: values[a] for a in given_names}))
        missing = [a for a in args if a not in given_names]
        assert f"without {missing}" in msg, msg
    else:
        assert _raises(TypeError, fn).startswith(f"{fn.name()}() takes {len(args)} inputs")
    everything = fn(**values)
    positional = _outputs(fn(*values.values()))
    for i, out in enumerate(positional):
        np.testing.assert_array_equal(np.asarray(everything[fn.name_out(i)]), np.asarray(out))


# ------------------------------------------------------------------------------- simulate
@pytest.mark.parametrize("system", PLANTS)
@SLOW
@given(data=st.data())
def test_simulate_in_range_runs_are_finite(system, data):
    """From a valid state in range, with zero input, a short run is finite, starts at x0 and agrees with the
    scipy backend."""
    npm, _ = _modules(system)
    model = Model(system)
    x0 = _in_range(data, system, npm, "forward_dynamics", np.asarray(model.params))[0]
    horizon = data.draw(_reals(0.01, 0.1), label="horizon")
    t = np.linspace(0.0, horizon, 5)
    res = simulate(model, x0, t, backend="casadi", rtol=1e-10, atol=1e-12)
    assert res.x.shape == (5, x0.size) and np.isfinite(res.x).all()
    np.testing.assert_allclose(res.x[0], x0, rtol=0, atol=1e-12)
    ref = simulate(model, x0, t, backend="scipy", rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.x, ref.x, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("system", PLANTS)
@settings(FAST, max_examples=30)
@given(data=st.data())
def test_simulate_refuses_malformed_input(system, data):
    model = Model(system)
    nx = len(model.orderings[model.arguments("forward_dynamics")[0]])
    x0, t = np.zeros(nx), np.linspace(0.0, 0.05, 4)
    kind = data.draw(st.sampled_from(["x0 length", "x0 non-finite", "t nan", "t order", "t short", "params"]),
                     label="kind")
    if kind == "x0 length":
        x0 = np.zeros(data.draw(st.integers(0, nx + 3).filter(lambda m: m != nx)))
    elif kind == "x0 non-finite":
        x0[data.draw(st.integers(0, nx - 1))] = data.draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    elif kind == "t nan":  # an infinite time: test_simulate_refuses_infinite_times
        t[data.draw(st.integers(0, t.size - 1))] = np.nan
    elif kind == "t order":
        t = t[::-1].copy() if data.draw(st.booleans()) else np.array([0.0, 0.02, 0.02, 0.05])
    elif kind == "t short":
        t = data.draw(st.sampled_from([np.array([0.0]), np.array(0.1), np.zeros((2, 2))]))
    else:
        npm = model.numpy
        k = data.draw(st.sampled_from(npm.POSITIVE_PARAMS))
        bad = np.array(model.params)
        bad[k] = data.draw(st.sampled_from([0.0, -1.0, np.nan]))
        msg = _raises(ValueError, lambda: model.with_params(bad))
        assert npm.PARAM_NAMES[k] in msg, msg
        plant = model.plant()
        msg = _raises(ValueError, lambda: Plant(plant.name, plant.nx, plant.nu, plant.f_numpy, plant.f_casadi,
                                                bad, model=model))
        assert npm.PARAM_NAMES[k] in msg, msg
        return
    backend = data.draw(st.sampled_from(["casadi", "scipy"]), label="backend")
    msg = _raises(ValueError, lambda: simulate(model, x0, t, backend=backend))
    assert re.match(r"^(x0|t) ", msg) and msg.split()[0] == kind.split()[0], msg


@pytest.mark.parametrize("t", [[0.0, 0.01, np.inf], [-np.inf, 0.0, 0.01]], ids=["last", "first"])
def test_simulate_refuses_infinite_times(t):
    model = Model("ballplate")
    with np.errstate(all="ignore"):
        msg = _raises(ValueError, lambda: simulate(model, np.zeros(8), np.array(t), backend="casadi"))
    assert msg.startswith("t "), msg
