"""Numbers as tables and terminals show them: the one "number or dash" rule.

Every table of grasplog (the terminal's, the report's, the viewer's markdown, the figures'
labels) shows an unknown value (None, NaN) as a dash and an infinite one as an infinity
sign or as a dash, never as ``nan`` or a traceback. Terminal tables use ASCII (``-``,
``inf``); the HTML report and the viewer use the typographic dash and ``∞``.
"""

from __future__ import annotations

import math

DASH = "–"  # en dash: HTML pages, the viewer, the figures
ASCII_DASH = "-"  # terminals
INFINITY = "∞"


def number(x, spec: str = ".3f", *, dash: str = DASH, infinity: str | None = None) -> str:
    """``x`` formatted with the format ``spec``; ``dash`` when it is None or NaN.

    An infinite ``x`` is ``infinity`` (``-`` + ``infinity`` below zero), or ``dash``
    when ``infinity`` is None.
    """
    if x is None:
        return dash
    x = float(x)
    if math.isnan(x):
        return dash
    if math.isinf(x):
        return dash if infinity is None else (infinity if x > 0 else "-" + infinity)
    return format(x, spec)
