"""The one "number or dash" rule (grasplog.schemas.ground.text.number)."""

from __future__ import annotations

import math

import numpy as np
from grasplog.schemas.ground.text import ASCII_DASH, DASH, INFINITY, number


def test_a_number_is_formatted_with_its_spec():
    assert number(2.71828) == "2.718"
    assert number(np.float64(0.5), ".1%") == "50.0%"
    assert number(3, ".2f") == "3.00"


def test_unknown_is_a_dash_of_the_medium():
    for unknown in (None, math.nan, np.nan):
        assert number(unknown) == DASH
        assert number(unknown, dash=ASCII_DASH) == "-"


def test_infinite_is_the_infinity_sign_or_a_dash():
    assert number(math.inf, infinity=INFINITY) == "∞"
    assert number(-math.inf, infinity=INFINITY) == "-∞"
    assert number(math.inf, dash=ASCII_DASH, infinity="inf") == "inf"
    assert number(math.inf) == DASH  # no infinity sign asked for: unknown to the reader
