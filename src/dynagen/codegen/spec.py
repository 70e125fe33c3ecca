"""What a derivation hands to the code generator.

A derivation (a script in ``derivations/``) builds a :class:`SystemSpec` and
returns it; it never formats code or opens files. The spec says *what* to
compute, in which order the inputs come and what they mean; the renderer
(:mod:`dynagen.codegen.render`) decides how each backend writes it.

The pieces:

* :class:`Parameter` -- one entry of the system's parameter vector.
* :class:`Argument` -- one input of a generated function: an ordered tuple
  of symbols that the function receives as the last axis of one array.
* :class:`Assign` / :class:`Solve` -- named intermediate steps. Structured
  expressions (the Delta's platform point, Phi_X, Phi_q, J) are computed
  once as named symbols and reused, instead of being substituted into one
  flat tree.
* :class:`Output` -- a named sympy Matrix over the arguments and the step
  symbols. A column ``(n, 1)`` is emitted as a vector of shape ``(..., n)``,
  a ``(1, 1)`` matrix as a scalar of shape ``(...)``, anything else as
  ``(..., r, c)``.
* :class:`FunctionSpec` -- name, arguments, steps, outputs, docstring.
* :class:`Document` -- a report rendered from a jinja template and a context
  of plain strings, numbers, lists and dicts (latex already printed).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp

__all__ = [
    "Parameter",
    "Argument",
    "Assign",
    "Solve",
    "Output",
    "FunctionSpec",
    "Document",
    "SystemSpec",
    "derivation_report",
]


@dataclass(frozen=True)
class Parameter:
    """One entry of a system's parameter vector.

    Attributes
    ----------
    name : str
        Python name, used in ``PARAM_NAMES`` (e.g. ``"m"``, ``"I_b"``).
    symbol : sympy.Symbol
        The symbol used in the derivation.
    default : float
        Value from the slides' table (SI units).
    unit : str
        SI unit, for docstrings and the report.
    description : str
        What it is, with the slide table it comes from.
    positive : bool
        If true the runtime refuses values ``<= 0`` (masses, lengths, inertias).
    bounds : (float or None, float or None), optional
        Closed interval ``[lo, hi]`` the runtime enforces besides ``positive`` (``None``: unbounded on that side).
    """

    name: str
    symbol: sp.Symbol
    default: float
    unit: str
    description: str
    positive: bool = True
    bounds: tuple | None = None


@dataclass(frozen=True)
class Argument:
    """One array input of a generated function.

    Attributes
    ----------
    name : str
        Argument name (``"q"``, ``"x"``, ``"tau"``, ``"params"``).
    symbols : tuple of sympy.Symbol
        Ordered symbols; entry ``k`` of the array's last axis is ``symbols[k]``.
    description : str
        Meaning and units, repeated in every generated docstring.
    units : tuple of str, optional
        SI unit of each entry (empty: not declared); carried by the generated module's ``UNITS``.
    """

    name: str
    symbols: tuple
    description: str
    units: tuple = ()

    @property
    def size(self) -> int:
        return len(self.symbols)


@dataclass(frozen=True)
class Assign:
    """Intermediate step ``targets[k] = exprs[k]``."""

    targets: tuple
    exprs: tuple
    comment: str = ""


@dataclass(frozen=True)
class Solve:
    """Intermediate step ``targets = A^{-1} b`` by a linear solve (never a symbolic inverse).

    ``A`` is ``(n, n)`` and ``b`` is ``(n, k)``; ``targets`` holds the ``n k``
    symbols of the solution in row-major order (``targets[i*k + j] = X[i, j]``).
    """

    targets: tuple
    A: sp.Matrix
    b: sp.Matrix
    comment: str = ""


@dataclass(frozen=True)
class Output:
    """A named result. ``expr`` is a sympy Matrix; see the module docstring for shapes.

    ``kind`` overrides the shape read from ``expr``: ``"vector"`` keeps a (1, 1) column a vector of one
    entry, ``"matrix"`` keeps a column or a (1, 1) a matrix (an input matrix B of one input is (n, 1)).
    """

    name: str
    expr: sp.Matrix
    description: str
    kind: str | None = None

    def __post_init__(self):
        if self.kind not in (None, "vector", "matrix", "scalar"):
            raise ValueError(f"Output {self.name}: kind must be 'vector', 'matrix' or 'scalar', got {self.kind!r}")
        if self.kind == "vector" and sp.Matrix(self.expr).shape[1] != 1:
            raise ValueError(f"Output {self.name}: kind 'vector' needs a column, got {sp.Matrix(self.expr).shape}")
        if self.kind == "scalar" and sp.Matrix(self.expr).shape != (1, 1):
            raise ValueError(f"Output {self.name}: kind 'scalar' needs a 1x1, got {sp.Matrix(self.expr).shape}")


@dataclass(frozen=True)
class FunctionSpec:
    """One generated function.

    Attributes
    ----------
    name : str
        Python name in the numpy module (``"mass_matrix"``); the CasADi
        function is called ``"<system>_<name>"``.
    args : tuple of Argument
        In call order. ``params`` is always last.
    outputs : tuple of Output
        The numpy function returns one array, or a tuple when there are several.
    doc : str
        One-line summary, then the slide equation it implements.
    steps : tuple of Assign or Solve
        Intermediate named quantities, evaluated in order before the outputs.
    """

    name: str
    args: tuple
    outputs: tuple
    doc: str
    steps: tuple = ()


@dataclass(frozen=True)
class Document:
    """A report rendered from ``template`` (a file in ``codegen/templates``) with ``context``."""

    filename: str
    template: str
    context: dict


def derivation_report(filename: str, *, title: str, source: str | None, parameter_table: str | None, parameters,
                      comparisons, sections=(), equations=(), system: str | None = None) -> Document:
    """The generic derivation report (``derivation_report.md.jinja``).

    Parameters
    ----------
    filename : str
        Output name in ``generated/`` (``"delta.md"``).
    title : str
        Heading.
    parameter_table : str or None
        The table the parameters come from (the slides' "Table 1", say), named in the heading.
    source : str or None
        The derivation script; ``None`` lets the renderer name the script it is called for.
    parameters : sequence of Parameter
    comparisons : sequence of dynagen.symbolic.report.Comparison
        The slides' claims against the derivation, in report order.
    sections : sequence of dict
        Free sections ``{"title": ..., "body": markdown}``.
    equations : sequence of dict
        Derived equations ``{"name": ..., "what": ..., "latex": ...}``.
    system : str, optional
        How the errata name the system (``"Delta robot"``); default: ``title`` up to its first colon.

    Raises
    ------
    ValueError
        A comparison that differs and is not classified (:meth:`Comparison.classify`): the errata list every
        disagreement, with what kind of error it is.

    Notes
    -----
    The classified comparisons also go to ``<stem>.findings.json`` (written beside the report), where
    ``dynagen errata`` collects them; each links to its comparison's anchor in the report.
    """
    unclassified = [c.ref for c in comparisons if not c.agrees and not c.finding]
    if unclassified:
        raise ValueError(f"{filename}: the comparisons {unclassified} differ from the slides but are not "
                         "classified; call .classify(id, tag, printed, right) on each (dynagen.findings.TAGS)")
    label = system or title.split(":")[0].strip()
    findings = [{**c.finding, "where": f"{label}, {c.ref}",
                 "evidence": f"[{filename}: {c.ref}]({filename}#{c.finding['id']})"}
                for c in comparisons if c.finding]
    context = {
        "title": title,
        "parameter_table": parameter_table,
        "parameters": [{"name": p.name, "default": p.default, "unit": p.unit, "description": p.description}
                       for p in parameters],
        "comparisons": [c.as_dict() for c in comparisons],
        "findings": findings,
        "sections": list(sections),
        "equations": list(equations),
    }
    if source is not None:
        context["source"] = source
    return Document(filename, "derivation_report.md.jinja", context)


@dataclass
class SystemSpec:
    """Everything one derivation produces.

    Attributes
    ----------
    name : str
        System name, prefix of the generated files and CasADi functions.
    title : str
        Human title.
    source : str
        Repository-relative path of the derivation script.
    parameters : tuple of Parameter
        The single parameter ordering of the system.
    orderings : dict of str to Argument
        The state / input / coordinate orderings, written once and repeated
        in every generated docstring.
    functions : tuple of FunctionSpec
    documents : tuple of Document
    constants : dict of str to Any
        Extra plain-Python constants written into the generated modules.
    inputs : tuple of Path
        Data files the derivation read (a URDF): hashed with the script.
    """

    name: str
    title: str
    source: str
    parameters: tuple = ()
    orderings: dict = field(default_factory=dict)
    functions: tuple = ()
    documents: tuple = ()
    constants: dict = field(default_factory=dict)
    inputs: tuple = ()

    def params_argument(self) -> Argument:
        """The ``params`` argument in the system's one ordering."""
        desc = ", ".join(f"{p.name} [{p.unit}]" for p in self.parameters)
        return Argument("params", tuple(p.symbol for p in self.parameters), f"parameters ({desc})")
