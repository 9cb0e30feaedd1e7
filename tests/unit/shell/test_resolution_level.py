"""Export resolutions snap to the R10 preferred numbers (ISO 3): equivalent requests share one level."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from core.shell.design import MIN_RESOLUTION, resolution_level


def test_the_levels_are_the_r10_numbers_and_a_few_per_cent_name_one() -> None:
    # ISO 3's R10 series, rounded values, between 5 mm and 5 m
    r10 = [1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0]
    expected = sorted({round(v * 10.0 ** d, 6) for d in range(-3, 1) for v in r10 if 0.005 <= v * 10.0 ** d <= 5})
    got = sorted({resolution_level(h) for h in [0.005 * 1.01 ** k for k in range(700)] if h <= 5.0})
    assert got == expected
    assert {resolution_level(h) for h in (1.00, 1.01, 1.02, 1.03, 1.04, 1.05)} == {1.0}
    assert resolution_level(0.001) == MIN_RESOLUTION


@given(st.floats(min_value=MIN_RESOLUTION, max_value=5.0))
def test_a_level_is_its_own_level_and_within_an_eighth_of_the_ask(h: float) -> None:
    level = resolution_level(h)
    assert resolution_level(level) == level
    assert abs(math.log10(level / h)) <= 0.05 + 0.005  # half a step of the series (rounded values: a little more)
