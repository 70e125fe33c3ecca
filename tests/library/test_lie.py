"""Tests for dynagen.symbolic.lie: words over the fields, their labels, mixed derivatives.

Known answers: for a linear system ``f = A x``, ``g = b``, ``h = c x`` the
mixed derivatives ``L_g L_f^k h`` are the Markov parameters ``c A^k b`` and
``ad_f^k g = (-A)^k b``; word counts are those of all words over ``m + 1``
letters.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from dynagen.symbolic.lie import (
    ad,
    ad_label,
    as_drift,
    as_input_fields,
    lie_derivative,
    lie_words,
    mixed_lie_derivative,
    word_label,
)


def test_mixed_lie_derivative_gives_markov_parameters(rng):
    A = rng.integers(-3, 4, size=(3, 3))
    b = rng.integers(-3, 4, size=(3, 1))
    c = rng.integers(-3, 4, size=(1, 3))
    x = sp.symbols("x1:4")
    f, g, h = sp.Matrix(A) * sp.Matrix(x), sp.Matrix(b), (sp.Matrix(c) * sp.Matrix(x))[0]
    for k in range(4):
        markov = (c @ np.linalg.matrix_power(A, k) @ b).item()
        assert mixed_lie_derivative(h, f, g, x, k) == sp.Matrix([markov])
        assert mixed_lie_derivative(h, f, g, x, k) == lie_derivative(lie_derivative(h, f, x, k), g, x)
        assert ad(f, g, x, k) == sp.Matrix(np.linalg.matrix_power(-A, k) @ b)


def test_lie_words_order_and_count():
    words = lie_words(3, 3)
    assert len(words) == sum(3**k for k in range(4))
    assert words[:5] == [(), (0,), (1,), (2,), (0, 0)]
    # by length, then lexicographic
    assert words == sorted(words, key=lambda w: (len(w), w))
    assert lie_words(3, 3, "mixed") == [(), (0,), (1,), (2,), (0, 0), (1, 0), (2, 0), (0, 0, 0), (1, 0, 0),
                                        (2, 0, 0)]
    with pytest.raises(ValueError, match="'all' or 'mixed'"):
        lie_words(2, 1, "some")


def test_labels():
    names = ("f", "g1", "g2")
    assert word_label((), names, "h_1") == "h_1"
    assert word_label((2, 0, 0, 1), names, "h_2") == "L_g2 L_f^2 L_g1 h_2"
    assert [ad_label(k, "g2") for k in range(4)] == ["g2", "ad_f g2", "ad_f^2 g2", "ad_f^3 g2"]


def test_field_normalisation():
    x = sp.symbols("x1:3")
    assert as_drift([x[1], 0], x) == sp.Matrix([x[1], 0])
    with pytest.raises(ValueError, match="drift has 3 rows but there are 2 coordinates"):
        as_drift([1, 2, 3], x)
    G = sp.Matrix([[1, 0], [x[0], 1]])
    assert as_input_fields(G, 2) == [sp.Matrix([1, x[0]]), sp.Matrix([0, 1])]
    assert as_input_fields([[1, x[0]], [0, 1]], 2) == [sp.Matrix([1, x[0]]), sp.Matrix([0, 1])]
    assert as_input_fields(None, 2) == []
    with pytest.raises(ValueError, match="input matrix has 2 rows, expected 3"):
        as_input_fields(G, 3)
    with pytest.raises(ValueError, match="input field has 2 rows, expected 3"):
        as_input_fields([[1, 0]], 3)
