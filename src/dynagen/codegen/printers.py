"""Code printers: the only place where sympy expressions become source text.

Two backends share one rule set for powers, so that the numpy and CasADi
modules evaluate the same operations in the same order:

* integer powers stay ``b**k`` for ``k > 0`` and become ``1/(b**k)`` for
  ``k < 0`` (numpy's float power with a negative float exponent is slower and
  CasADi would build a ``pow`` node instead of a division);
* ``b**(1/2)`` is ``sqrt(b)`` and ``b**(-1/2)`` is ``1/sqrt(b)``;
* rationals print as exact float divisions ``(p/q)``. sympy ``Float`` atoms
  are refused: a derivation must keep numbers symbolic (parameters) or
  rational, otherwise the printed code would carry 15-digit constants.

The ``math`` printer of the numpy modules' single-point path also keeps its
functions' results where numpy's are outside their domains: NaN, not an
exception (see :class:`MathPrinter`).
"""

from __future__ import annotations

import sympy as sp
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.pycode import PythonCodePrinter

__all__ = ["NumpyPrinter", "MathPrinter", "CasadiPrinter", "printer_for"]


class _PowMixin:
    """Shared printing of powers and numbers for both backends."""

    _sqrt_name = "sqrt"

    def _print_Pow(self, expr, rational=False):  # noqa: N802 (sympy's naming)
        base, exp = expr.as_base_exp()
        b = self.parenthesize(base, PRECEDENCE['Pow'], strict=True)
        if exp == sp.Rational(1, 2):
            return f"{self._sqrt_name}({self._print(base)})"
        if exp == -sp.Rational(1, 2):
            return f"(1/{self._sqrt_name}({self._print(base)}))"
        if exp.is_Integer:
            k = int(exp)
            if k == -1:
                return f"(1/{b})"
            if k < 0:
                return f"(1/{b}**{-k})"
            return f"{b}**{k}"
        return f"{b}**{self.parenthesize(exp, PRECEDENCE['Pow'], strict=True)}"

    def _print_Rational(self, expr):  # noqa: N802
        if expr.q == 1:
            return str(expr.p)
        return f"{expr.p}/{expr.q}"

    def _print_Half(self, expr):  # noqa: N802
        return "1/2"

    def _print_Float(self, expr):  # noqa: N802
        raise TypeError(
            f"a Float {expr} reached the code printer; keep numbers rational or make them parameters"
        )


class NumpyPrinter(_PowMixin, NumPyPrinter):
    """sympy's numpy printer with the shared power rules; functions print as ``numpy.<name>``."""

    _sqrt_name = "numpy.sqrt"

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})


class CasadiPrinter(_PowMixin, PythonCodePrinter):
    """Prints expressions as CasADi ``SX`` arithmetic (``casadi.sin``, ``casadi.sqrt``, ...)."""

    _sqrt_name = "casadi.sqrt"
    _kf = {
        name: f"casadi.{target}"
        for name, target in {
            "sin": "sin", "cos": "cos", "tan": "tan", "asin": "asin", "acos": "acos",
            "atan": "atan", "atan2": "atan2", "sinh": "sinh", "cosh": "cosh", "tanh": "tanh",
            "exp": "exp", "log": "log", "Abs": "fabs", "sign": "sign",
        }.items()
    }

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})

    def _print_known_func(self, expr):
        return f"{self._kf[expr.func.__name__]}({', '.join(self._print(a) for a in expr.args)})"

    def _print_Function(self, expr):  # noqa: N802
        if expr.func.__name__ in self._kf:
            return self._print_known_func(expr)
        raise TypeError(f"no CasADi equivalent for the function {expr.func}")

    _print_Abs = _print_Function
    _print_sign = _print_Function
    _print_atan2 = _print_Function


class MathPrinter(_PowMixin, PythonCodePrinter):
    """Plain-float arithmetic with the ``math`` module: the single-point fast path of the numpy modules.

    numpy ufuncs on 0-d values pay a per-call overhead that ``math`` on Python
    floats does not, so one state is evaluated this way.

    Where numpy returns NaN outside a function's domain, ``math`` raises; the
    point path must give the batch path's answer (the Delta's inverse
    kinematics promises NaN for an unreachable point), so:

    * ``sqrt`` of a symbol prints inline as ``(math.sqrt(s) if s >= 0 else
      math.nan)`` (one comparison on the fast path), of any other expression
      as the module's helper ``_sqrt(...)``; of what sympy knows to be
      non-negative (a number) as plain ``math.sqrt``;
    * ``asin`` and ``acos`` print as the helpers ``_asin`` and ``_acos``;
    * a non-integer exponent prints as ``math.pow``, which raises on a
      negative base where Python's ``**`` would silently return a complex
      number (the numpy module then re-evaluates on its batch path, as it
      does for a division by zero or an overflow).

    ``helpers`` collects the helper names printed, for the module to define.
    """

    _sqrt_name = "math.sqrt"

    def __init__(self):
        super().__init__({"fully_qualified_modules": True, "allow_unknown_functions": False})
        self.helpers = set()

    def _helper(self, name, arg) -> str:
        self.helpers.add(name)
        return f"{name}({self._print(arg)})"

    def _root(self, base) -> str:
        if base.is_nonnegative:
            return f"math.sqrt({self._print(base)})"
        if base.is_Symbol:
            b = self._print(base)
            return f"(math.sqrt({b}) if {b} >= 0 else math.nan)"
        return self._helper("_sqrt", base)

    def _print_Pow(self, expr, rational=False):  # noqa: N802
        base, exp = expr.as_base_exp()
        if exp == sp.Rational(1, 2):
            return self._root(base)
        if exp == -sp.Rational(1, 2):
            return f"(1/{self._root(base)})"
        if not exp.is_Integer:
            return f"math.pow({self._print(base)}, {self._print(exp)})"
        return super()._print_Pow(expr, rational)

    def _print_asin(self, expr):  # noqa: N802
        return self._helper("_asin", expr.args[0])

    def _print_acos(self, expr):  # noqa: N802
        return self._helper("_acos", expr.args[0])

    def _print_sign(self, expr):  # noqa: N802 - math has no sign
        a = self._print(expr.args[0])
        return f"(({a} > 0) - ({a} < 0))"


def printer_for(backend: str):
    """Printer instance for ``backend`` in ``{"numpy", "math", "casadi"}``."""
    if backend == "numpy":
        return NumpyPrinter()
    if backend == "math":
        return MathPrinter()
    if backend == "casadi":
        return CasadiPrinter()
    raise ValueError(f"unknown backend {backend!r}; expected 'numpy', 'math' or 'casadi'")
