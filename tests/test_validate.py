"""The checks of twolink_mj/validate.py: one helper per kind, each naming its parameter."""

from __future__ import annotations

import math

import pytest

from twolink_mj.errors import ConfigError
from twolink_mj.validate import finite, non_negative, one_of, pair, positive, whole


@pytest.mark.parametrize("value, expected", [(1, 1), (7, 7), (3.0, 3), (10**12, 10**12)])
def test_whole_numbers_pass_as_ints(value, expected):
    got = whole("horizon", value)
    assert got == expected and type(got) is int


@pytest.mark.parametrize("value", [0, -2, 1.5, True, math.nan, math.inf, "3", None])
def test_anything_else_is_refused_naming_the_parameter(value):
    with pytest.raises(ConfigError) as exc:
        whole("horizon", value)
    assert str(exc.value) == f"horizon = {value!r} must be a whole number >= 1"
    assert exc.value.param == "horizon"


def test_the_lower_bound_and_what_is_counted_are_in_the_message():
    assert whole("delay", 0, 0, of="periods") == 0
    with pytest.raises(ConfigError, match=r"^delay = -1 must be a whole number of periods >= 0$"):
        whole("delay", -1, 0, of="periods")


def test_one_of_lists_the_valid_values():
    assert one_of("hold", "torque", ("torque", "synthetic")) == "torque"
    with pytest.raises(ConfigError) as exc:
        one_of("hold", "v", ("torque", "synthetic"))
    assert str(exc.value) == "hold = 'v'; valid: ('torque', 'synthetic')"
    assert exc.value.param == "hold"


def test_the_number_checks_name_their_parameter():
    for check, value in ((finite, math.nan), (positive, 0.0), (non_negative, -1.0)):
        with pytest.raises(ConfigError) as exc:
            check("timestep", value)
        assert str(exc.value).startswith("timestep = ") and exc.value.param == "timestep"
    assert pair("q0", 0.5) == (0.5, 0.5)
    with pytest.raises(ConfigError) as exc:
        pair("q0", (1.0, 2.0, 3.0))
    assert exc.value.param == "q0"
