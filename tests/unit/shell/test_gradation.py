"""Strut lengths graded over a petal by smooth fields (issue 36, item 1): Legendre series over the rows and the
columns, checked against numpy's Legendre polynomials; without gradation the designs are today's, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import legendre
from pydantic import ValidationError

from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.pattern import WALE, strut_pattern
from core.shell.presets import preset


def test_no_gradation_and_zero_coefficients_are_todays_designs() -> None:
    base = preset("pavilion-2019-linear")
    zero = Design(**{**base.model_dump(), "length_grade_rows": (0.0, 0.0), "length_grade_columns": (0.0,)})
    a, b = strut_pattern(base), strut_pattern(zero)
    np.testing.assert_array_equal(a.physical_length, b.physical_length)
    np.testing.assert_array_equal(a.ends, b.ends)
    np.testing.assert_array_equal(evaluate(base, compute="form").result.nodes,  # type: ignore[union-attr]
                                  evaluate(zero, compute="form").result.nodes)  # type: ignore[union-attr]


def test_each_units_struts_are_scaled_by_the_rows_and_the_columns_legendre_series() -> None:
    base = preset("pavilion-2019-linear")
    rows, columns = (0.03, -0.02), (-0.04,)
    graded = Design(**{**base.model_dump(), "length_grade_rows": rows, "length_grade_columns": columns})
    flat, mine = strut_pattern(base), strut_pattern(graded)
    u = 2.0 * mine.row / (base.rows - 1) - 1.0
    v = 2.0 * mine.column / (base.columns - 1) - 1.0
    factor = legendre.legval(u, [1.0, *rows]) * legendre.legval(v, [1.0, *columns])
    np.testing.assert_allclose(mine.physical_length, factor * flat.physical_length, rtol=1e-14)
    stretch = np.where(mine.kind == WALE, graded.wale_stretch, graded.course_stretch)
    np.testing.assert_allclose(mine.drawn_length, mine.physical_length / stretch, rtol=1e-14)
    assert evaluate(graded, compute="form").result.converged  # type: ignore[union-attr]


@pytest.mark.parametrize(("field", "value", "says"), [
    ("length_grade_rows", (1.5,), "must be finite and in [-1, 1]"),
    ("length_grade_rows", (-0.9,), "the factor on the strut lengths ranges"),
    ("length_grade_columns", (0.1, 0.1, 0.1, 0.1, 0.1), "at most 4"),
])
def test_a_gradation_out_of_its_limits_names_the_field(field: str, value: tuple[float, ...], says: str) -> None:
    with pytest.raises(ValidationError) as info:
        Design(**{**preset("pavilion-2019-linear").model_dump(), field: value})
    assert field in str(info.value) and says in str(info.value)
