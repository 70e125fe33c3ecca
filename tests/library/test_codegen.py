"""The code generator: printers against sympy's own evaluation, steps, headers, determinism."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
import sympy as sp

from dynagen.codegen.files import read_stamp, stamp, write_if_changed
from dynagen.codegen.printers import printer_for
from dynagen.codegen.render import render_system
from dynagen.codegen.spec import Argument, Assign, FunctionSpec, Output, Parameter, Solve, SystemSpec

a, b, c = sp.symbols("a b c", real=True)
EXPRS = [
    sp.sin(a) ** 2 * sp.sqrt(b) + sp.Rational(1, 3) * a,
    1 / (a + b) + a ** -3 + 1 / sp.sqrt(b),
    sp.atan2(a, b) + sp.Abs(a - b) * sp.exp(-c),
    a ** sp.Rational(5, 6) - sp.Rational(1, 2) * b**2 / a,
    (a * b - c) ** 2 / (1 + c**2) + sp.cos(a) ** -2,
]


@pytest.mark.parametrize("backend", ["numpy", "casadi", "math"])
@pytest.mark.parametrize("k", range(len(EXPRS)))
def test_printer_matches_sympy_evaluation(backend, k, rng):
    import casadi

    e = EXPRS[k]
    text = printer_for(backend).doprint(e)
    for _ in range(5):
        va, vb, vc = rng.uniform(0.2, 2.0, 3)
        env = {"numpy": np, "casadi": casadi, "math": math, "a": va, "b": vb, "c": vc}
        got = float(eval(text, env))  # noqa: S307 - evaluating our own printer's output
        ref = float(e.evalf(30, subs={a: va, b: vb, c: vc}))
        assert math.isclose(got, ref, rel_tol=1e-13), (text, got, ref)


def test_float_atoms_are_refused():
    with pytest.raises(TypeError, match="Float"):
        printer_for("numpy").doprint(sp.Float(0.1) * a)


def test_unknown_backend():
    with pytest.raises(ValueError, match="unknown backend 'c'"):
        printer_for("c")


def _toy_system():
    x = sp.symbols("x0:3", real=True)
    p = sp.Symbol("k", positive=True)
    t = sp.symbols("t0:4")
    s = sp.symbols("s0:2")
    A = sp.Matrix([[x[0] + p, 1], [x[1], x[2] + 3]])
    B = sp.Matrix([[1, x[2]], [2, 0]])
    arg = Argument("x", x, "a state")
    par = Argument("params", (p,), "parameters")
    f_solve = FunctionSpec("solved", (arg, par), (Output("X", sp.Matrix(2, 2, list(t)), "A^-1 B"),), "Solve.",
                           (Solve(t, A, B, "A X = B"),))
    f_assign = FunctionSpec("chained", (arg, par), (Output("y", sp.Matrix([s[1] * p, s[0]]), "out"),), "Assign.",
                            (Assign((s[0],), (sp.sin(x[0]) * x[1],)), Assign((s[1],), (s[0] ** 2 + x[2],))))
    f_scalar = FunctionSpec("scalar", (arg, par), (Output("e", sp.Matrix([x[0] * x[1] * p]), "e"),), "Scalar.")
    return SystemSpec("toy", "Toy", "tests/library/test_codegen.py", (Parameter("k", p, 2.0, "1", "gain"),),
                      {"x": arg}, (f_solve, f_assign, f_scalar))


def _load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def toy(tmp_path):
    written = render_system(_toy_system(), "feedbeef", tmp_path)
    assert all(written.values())
    return _load(tmp_path / "toy_numpy.py", "toy_numpy"), _load(tmp_path / "toy_casadi.py", "toy_casadi"), tmp_path


def test_steps_evaluate_correctly(toy, rng):
    npm, cam, _ = toy
    for _ in range(5):
        x = rng.uniform(-1, 1, 3)
        k = np.array([2.0])
        A = np.array([[x[0] + 2, 1], [x[1], x[2] + 3]])
        B = np.array([[1, x[2]], [2, 0]])
        np.testing.assert_allclose(npm.solved(x, k), np.linalg.solve(A, B), rtol=1e-13)
        np.testing.assert_allclose(np.asarray(cam.solved(x, k)), np.linalg.solve(A, B), rtol=1e-13)
        s0 = np.sin(x[0]) * x[1]
        np.testing.assert_allclose(npm.chained(x, k), [(s0**2 + x[2]) * 2, s0], rtol=1e-14)
        np.testing.assert_allclose(np.asarray(cam.chained(x, k)).ravel(), [(s0**2 + x[2]) * 2, s0], rtol=1e-14)
    xs = rng.uniform(-1, 1, (4, 5, 3))
    assert npm.solved(xs, [2.0]).shape == (4, 5, 2, 2)
    assert npm.scalar(xs, [2.0]).shape == (4, 5)
    np.testing.assert_allclose(npm.scalar(xs, [2.0]), xs[..., 0] * xs[..., 1] * 2)


def test_rendering_is_deterministic_and_write_if_changed(toy):
    _, _, out = toy
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    written = render_system(_toy_system(), "feedbeef", out)
    assert not any(written.values())
    assert mtimes == {p.name: p.stat().st_mtime_ns for p in out.iterdir()}


def test_header_names_source_template_and_hash(toy):
    _, _, out = toy
    st = read_stamp(out / "toy_numpy.py")
    assert st == {"source": "tests/library/test_codegen.py", "template": "numpy_module.py.jinja", "input-hash": "feedbeef"}
    assert "DO NOT EDIT" in (out / "toy_casadi.py").read_text().splitlines()[0]


def test_stamp_roundtrip_for_markdown(tmp_path):
    text = stamp("# title\n", "r.md", "derivations/x.py", "t.jinja", "abc123")
    assert write_if_changed(tmp_path / "r.md", text)
    assert not write_if_changed(tmp_path / "r.md", text)
    assert read_stamp(tmp_path / "r.md")["input-hash"] == "abc123"


def test_argument_named_like_a_symbol_is_not_shadowed(tmp_path):
    """A state argument ``x`` whose first symbol is also ``x`` (the ball position) must still work."""
    x, y = sp.symbols("x y")
    arg = Argument("x", (x, y), "state")
    par = Argument("params", (), "none")
    fn = FunctionSpec("f", (arg, par), (Output("o", sp.Matrix([x * y, x]), "o"),), "f")
    render_system(SystemSpec("shadow", "S", "t", (), {}, (fn,)), "h", tmp_path)
    mod = _load(tmp_path / "shadow_numpy.py", "shadow_numpy")
    np.testing.assert_allclose(mod.f(np.array([2.0, 3.0]), np.zeros(0)), [6.0, 2.0])


def test_output_named_like_a_parameter_is_not_shadowed(tmp_path):
    """A parameter ``M`` (a mass) beside the output ``M`` (the mass matrix): the output must not overwrite it."""
    import casadi

    r = sp.Symbol("r")
    M = sp.Symbol("M", positive=True)
    q = Argument("q", (r,), "coordinate")
    par = Argument("params", (M,), "mass")
    expr = sp.Matrix([[M, 0], [0, M * r**2 + 1]])
    fn = FunctionSpec("mass_matrix", (q, par), (Output("M", expr, "inertia"),), "M")
    spec = SystemSpec("clash", "C", "t", (Parameter("M", M, 2.0, "kg", "mass"),), {}, (fn,))
    render_system(spec, "h", tmp_path)
    want = [[2.0, 0.0], [0.0, 2.0 * 9.0 + 1.0]]
    for backend in ("numpy", "casadi"):
        mod = _load(tmp_path / f"clash_{backend}.py", f"clash_{backend}")
        for qq in (np.array([3.0]), np.array([[3.0], [3.0]])):
            got = mod.mass_matrix(qq, np.array([2.0])) if backend == "numpy" else \
                np.asarray(mod.mass_matrix(casadi.DM(qq[0]), casadi.DM([2.0])))
            np.testing.assert_allclose(np.broadcast_to(got, np.shape(got)), np.broadcast_to(want, np.shape(got)))


def test_unknown_symbol_in_expression_is_refused(tmp_path):
    x, z = sp.symbols("x z")
    fn = FunctionSpec("f", (Argument("x", (x,), "x"),), (Output("o", sp.Matrix([x * z]), "o"),), "f")
    with pytest.raises(ValueError, match=r"symbols \['z'\] are neither inputs nor step targets"):
        render_system(SystemSpec("bad", "B", "t", (), {}, (fn,)), "h", tmp_path)


def test_large_batches_are_evaluated_in_slices_with_the_same_result(toy, rng):
    """Batches above the slice size (4096) go through the chunked path: same numbers, same shapes, with
    broadcasting of per-row parameters."""
    npm, _, _ = toy
    xs = rng.uniform(-1, 1, (3, 5000, 3))
    ks = rng.uniform(1.0, 3.0, (5000, 1))
    out = npm.solved(xs, ks)
    assert out.shape == (3, 5000, 2, 2)
    for i, j in [(0, 0), (1, 4095), (1, 4096), (2, 4999)]:
        np.testing.assert_allclose(out[i, j], npm.solved(xs[i, j], ks[j]), rtol=1e-13)
    y = npm.chained(xs, [2.0])
    np.testing.assert_allclose(y[2, 4500], npm.chained(xs[2, 4500], [2.0]), rtol=1e-14)
    np.testing.assert_allclose(npm.scalar(xs, [2.0]), xs[..., 0] * xs[..., 1] * 2, rtol=1e-14)


# ------------------------------------------------------------------------------- input validation
def test_math_printer_keeps_numpys_domain():
    """Outside a function's domain the single-point printer gives what numpy gives, NaN, never raises."""
    p = printer_for("math")
    assert p.doprint(sp.sqrt(a)) == "(math.sqrt(a) if a >= 0 else math.nan)"
    assert p.doprint(sp.sqrt(a + b)) == "_sqrt(a + b)"
    assert p.doprint(sp.sqrt(3) * a) == "math.sqrt(3)*a"
    assert p.doprint(sp.asin(a)) == "_asin(a)" and p.doprint(sp.acos(a)) == "_acos(a)"
    # Python's ** gives a complex number for a negative base; math.pow raises (and the module falls back).
    assert p.doprint(a ** sp.Rational(5, 6)) == "math.pow(a, 5/6)"
    assert p.helpers == {"_sqrt", "_asin", "_acos"}


def _domain_system():
    """Functions undefined (or overflowing) somewhere: the single-point and the batch path must agree there."""
    x = sp.symbols("x0:2", real=True)
    arg = Argument("x", x, "a point")
    fns = [
        FunctionSpec("root", (arg,), (Output("r", sp.Matrix([sp.sqrt(x[0]), sp.sqrt(x[0] - x[1])]), "roots"),),
                     "Square roots."),
        FunctionSpec("arcs", (arg,), (Output("s", sp.Matrix([sp.asin(x[0]), sp.acos(x[1])]), "arcs"),), "Arcs."),
        FunctionSpec("power", (arg,), (Output("p", sp.Matrix([x[0] ** sp.Rational(5, 6), x[1] ** 2]), "p"),),
                     "A fractional and an overflowing power."),
        FunctionSpec("quotient", (arg,), (Output("q", sp.Matrix([1 / x[0], sp.cos(x[0] * x[1])]), "q"),),
                     "A division and the cosine of a product that can overflow."),
    ]
    return SystemSpec("dom", "Domain", "tests/library/test_codegen.py", (), {"x": arg}, tuple(fns))


@pytest.fixture
def domain(tmp_path):
    render_system(_domain_system(), "d0", tmp_path)
    return _load(tmp_path / "dom_numpy.py", "dom_numpy"), _load(tmp_path / "dom_casadi.py", "dom_casadi"), tmp_path


@pytest.mark.parametrize("name, x", [
    ("root", [-1.0, 2.0]), ("root", [4.0, 1.0]), ("arcs", [1.5, -2.0]), ("arcs", [0.5, 0.25]),
    ("power", [-8.0, 1e200]), ("power", [8.0, 3.0]), ("quotient", [0.0, 1.0]), ("quotient", [1e200, 1e200]),
    ("quotient", [-0.0, 5e-324]),
])
def test_single_point_gives_the_batch_answer_outside_the_domain(domain, name, x):
    import casadi

    npm, cam, _ = domain
    with np.errstate(all="ignore"):
        point = getattr(npm, name)(np.array(x))
        batch = getattr(npm, name)(np.array([x, x]))
    assert point.dtype == float  # never a complex number
    np.testing.assert_array_equal(point, batch[0])
    np.testing.assert_array_equal(point, batch[1])
    ref = np.asarray(getattr(cam, name)(casadi.DM(x)), dtype=float).ravel()
    np.testing.assert_array_equal(np.isnan(point), np.isnan(ref))


def test_helpers_are_defined_only_where_used(toy, domain):
    assert "def _sqrt" not in (toy[2] / "toy_numpy.py").read_text()
    text = (domain[2] / "dom_numpy.py").read_text()
    assert "def _sqrt" in text and "def _asin" in text and "def _acos" in text


def test_non_finite_entries_are_refused_on_both_paths(toy):
    npm, _, _ = toy
    for bad in (np.nan, np.inf, -np.inf):
        x = np.array([0.1, bad, 0.3])
        want = rf"^x must be finite \(no NaN or inf entries\); x\[1\] \(x1\) is {bad!r}$"
        with pytest.raises(ValueError, match=want):
            npm.solved(x, [2.0])
        xs = np.zeros((3, 3))
        xs[2, 1] = bad
        with pytest.raises(ValueError, match=rf"; x\[2, 1\] \(x1\) is {bad!r}$"):
            npm.solved(xs, [2.0])
    with pytest.raises(ValueError, match=r"params must be finite .*; params\[0\] \(k\) is nan"):
        npm.chained(np.zeros(3), [np.nan])
    with pytest.raises(ValueError, match=r"params\[1, 0\] \(k\) is inf"):
        npm.chained(np.zeros(3), [[1.0], [np.inf]])


def test_cancelling_infinities_are_refused_and_overflowing_sums_accepted(toy):
    """The point path's fast test is one sum per argument: inf + -inf is NaN (refused); finite entries whose
    sum overflows must still pass (the exact look finds no bad entry)."""
    npm, _, _ = toy
    with pytest.raises(ValueError, match=r"x\[0\] \(x0\) is inf"):
        npm.scalar(np.array([np.inf, -np.inf, 0.0]), [2.0])
    x = np.array([1.7e308, 1.7e308, 1.7e308])
    assert sum(x.tolist()) == np.inf
    with np.errstate(all="ignore"):
        np.testing.assert_array_equal(npm.scalar(x, [2.0]), npm.scalar(x[None], [2.0])[0])
        np.testing.assert_array_equal(npm.chained(x, [2.0]), npm.chained(x[None], [2.0])[0])


@pytest.mark.parametrize("value, what", [
    (np.array([1j, 0.0, 0.0]), "dtype complex128"), (["a", "b", "c"], "dtype <U1"), ([None, 0.0, 0.0], "NoneType"),
    ([[0.0, 0.0, 0.0], [0.0]], "inhomogeneous"), ({"x0": 1.0}, "dict"),
])
def test_arguments_must_be_real_numbers(toy, value, what):
    npm, cam, _ = toy
    with pytest.raises(TypeError, match=rf"^x must be an array of real numbers, got .*{what}"):
        npm.solved(value, [2.0])
    with pytest.raises(TypeError, match=rf"^x must be an array of real numbers, got .*{what}"):
        cam.solved(value, [2.0])


def test_batch_dimensions_must_broadcast(toy):
    npm, _, _ = toy
    with pytest.raises(ValueError, match=r"do not broadcast: x \(4, 3\), params \(3, 1\)"):
        npm.solved(np.zeros((4, 3)), np.ones((3, 1)))


def test_parameters_are_checked_alike_by_every_path(toy):
    import casadi

    npm, cam, _ = toy
    msg = "parameter k must be > 0 [1], got -1.5"
    for call in (lambda: npm.solved(np.zeros(3), [-1.5]), lambda: npm.solved(np.zeros((2, 3)), [-1.5]),
                 lambda: npm.check_params([-1.5]), lambda: cam.solved(np.zeros(3), [-1.5]),
                 lambda: cam.solved(casadi.DM.zeros(3), casadi.DM([-1.5])),
                 lambda: cam.solved(x=np.zeros(3), params=[-1.5])):
        with pytest.raises(ValueError) as err:
            call()
        assert str(err.value) == msg
    for bad in (0.0, -0.0):
        with pytest.raises(ValueError, match="parameter k must be > 0"):
            cam.scalar(np.zeros(3), [bad])
    with pytest.raises(ValueError) as a:
        npm.scalar(np.zeros(3), [np.inf])
    with pytest.raises(ValueError) as b:
        cam.scalar(np.zeros(3), casadi.DM([np.inf]))
    assert str(a.value) == str(b.value) == "params must be finite (no NaN or inf entries); params[0] (k) is inf"


def test_casadi_keyword_calls_must_name_every_input(toy):
    npm, cam, _ = toy
    with pytest.raises(TypeError, match=r"toy_solved\(\) called by keyword without \['params'\]"):
        cam.solved(x=np.zeros(3))
    with pytest.raises(TypeError, match=r"without \['x', 'params'\]|unknown inputs \['y'\]"):
        cam.solved(y=np.zeros(3))
    with pytest.raises(TypeError, match=r"toy_solved\(\) takes 2 inputs \(x, params\), got 1"):
        cam.solved(np.zeros(3))
    out = cam.solved(x=[0.1, 0.2, 0.3], params=[2.0])
    np.testing.assert_allclose(np.asarray(out["X"]), npm.solved([0.1, 0.2, 0.3], [2.0]), rtol=1e-14)


def test_casadi_numeric_checks(toy):
    import casadi

    npm, cam, _ = toy
    with pytest.raises(ValueError) as a:
        npm.solved(np.array([0.0, 0.0, np.nan]), [2.0])
    with pytest.raises(ValueError) as b:
        cam.solved(casadi.DM([0.0, 0.0, np.nan]), [2.0])
    assert str(a.value) == str(b.value)
    # k columns side by side are k evaluations, checked as a (k, n) batch: the same message as numpy's batch.
    X = np.zeros((3, 4))
    X[1, 3] = np.inf
    with pytest.raises(ValueError) as a:
        npm.solved(X.T, [2.0])
    with pytest.raises(ValueError) as b:
        cam.solved(X, [2.0])
    assert str(a.value) == str(b.value) == "x must be finite (no NaN or inf entries); x[3, 1] (x1) is inf"
    with pytest.raises(ValueError, match=r"^x must have 3 entries: .*got shape \(0, 0\)"):
        cam.solved(casadi.DM(), [2.0])  # CasADi would read an empty value as zeros
    with pytest.raises(ValueError, match=r"^x must have 3 entries: .*got shape \(4,\)"):
        cam.solved(np.zeros(4), [2.0])
    with pytest.raises(ValueError, match=r"as many columns each, got x: 4, params: 3"):
        cam.solved(np.zeros((3, 4)), np.ones((1, 3)))
    # What CasADi accepts stays accepted: a transposed vector, a repeated scalar, columns side by side.
    ref = npm.solved(np.full(3, 0.5), [2.0])
    np.testing.assert_allclose(np.asarray(cam.solved(np.full((1, 3), 0.5), 2.0)), ref, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(cam.solved(0.5, [2.0])), ref, rtol=1e-14)
    cols = np.asarray(cam.scalar(np.full((3, 5), 0.5), [2.0]))
    np.testing.assert_allclose(cols, np.full((1, 5), 0.5), rtol=1e-14)


def test_checked_functions_compose_like_the_plain_ones(toy):
    """The module attribute is the Function itself with checked calls: graphs (SX, MX, mixed), map,
    jacobian, code generation and pickling work as before; ``function(name)`` is the plain Function."""
    import pickle

    import casadi

    npm, cam, _ = toy
    fn, raw = cam.solved, cam.function("solved")
    assert isinstance(fn, casadi.Function) and type(raw) is casadi.Function
    assert type(fn.unchecked) is casadi.Function and fn.unchecked.name() == raw.name() == "toy_solved"
    x, p = casadi.SX.sym("x", 3), casadi.SX.sym("p", 1)
    y, k = casadi.MX.sym("y", 3), casadi.MX.sym("k", 1)
    composed = casadi.Function("c", [x, p], [casadi.trace(fn(x, p))])
    composed_mx = casadi.Function("cm", [y, k], [casadi.trace(fn(y, k) @ raw(y, k))])
    mixed = casadi.Function("m", [x], [fn(x, casadi.DM([2.0]))])  # numeric params baked in are checked
    pt = np.array([0.1, -0.2, 0.3])
    want = npm.solved(pt, [2.0])
    assert float(composed(pt, 2.0)) == pytest.approx(np.trace(want), rel=1e-14)
    assert float(composed_mx(pt, 2.0)) == pytest.approx(np.trace(want @ want), rel=1e-14)
    np.testing.assert_allclose(np.asarray(mixed(pt)), want, rtol=1e-14)
    with pytest.raises(ValueError, match="parameter k must be > 0"):
        fn(x, casadi.DM([-2.0]))
    np.testing.assert_allclose(np.asarray(fn.map(2)(np.column_stack([pt, pt]), 2.0))[:, 2:], want, rtol=1e-14)
    assert fn.jacobian().n_in() == raw.jacobian().n_in()
    cg = casadi.CodeGenerator("toy_check.c")
    cg.add(fn)
    # Pickled as the plain Function (the unpickling process may not import a module loaded from a file).
    again = pickle.loads(pickle.dumps(fn))
    assert type(again) is casadi.Function
    np.testing.assert_allclose(np.asarray(again(pt, [2.0])), want, rtol=1e-14)


def test_casadi_twin_must_match(tmp_path):
    """The CasADi module validates parameters through its numpy twin, which must come from the same inputs."""
    render_system(_toy_system(), "feedbeef", tmp_path / "a")
    render_system(_toy_system(), "other", tmp_path / "b")
    (tmp_path / "a" / "toy_numpy.py").write_text((tmp_path / "b" / "toy_numpy.py").read_text())
    cam = _load(tmp_path / "a" / "toy_casadi.py", "toy_casadi_mismatched")
    with pytest.raises(ImportError, match="generated from different inputs"):
        cam.solved(np.zeros(3), [2.0])


def test_argument_names_the_wrappers_use_are_refused(tmp_path):
    x = sp.Symbol("x")
    fn = FunctionSpec("f", (Argument("point", (x,), "p"),), (Output("o", sp.Matrix([x]), "o"),), "f")
    with pytest.raises(ValueError, match=r"an argument may not be called \['point'\]"):
        render_system(SystemSpec("clash2", "C", "t", (), {}, (fn,)), "h", tmp_path)
