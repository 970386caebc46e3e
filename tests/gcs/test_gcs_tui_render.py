"""Number formatting of the fleet table: what an operator reads at a glance."""

import math

from gcs.tui.render import _num


def test_no_negative_zero_and_unknowns_dash():
    assert _num(-0.01, "6.1f") == "   0.0"
    assert _num(-0.2, "6.1f") == "  -0.2"
    assert _num(-0.4, "3.0f") == "  0"
    assert _num(12.0, "3.0f") == " 12"
    assert _num(math.nan, "6.1f") == "—" and _num(None, "6.1f") == "—"
