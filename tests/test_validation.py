"""finite_array: exact shapes, finite entries, and messages that say what is accepted."""

import numpy as np
import pytest

from bfr_gym.errors import InputError
from bfr_gym.validation import finite_array


def test_returns_a_float64_array_of_the_shape():
    result = finite_array("q", [1, 2, 3], (3,))
    assert result.dtype == np.float64
    np.testing.assert_array_equal(result, [1.0, 2.0, 3.0])
    matrix = finite_array("frame", np.eye(3, dtype=np.float32), (3, 3))
    assert matrix.dtype == np.float64 and matrix.shape == (3, 3)
    assert finite_array("empty", [], (0,)).shape == (0,)


@pytest.mark.parametrize(
    ("value", "shape", "message"),
    [
        (np.zeros(6), (7,), r"^q must have shape \(7,\), got shape \(6,\)$"),
        (np.zeros((7, 1)), (7,), r"^q must have shape \(7,\), got shape \(7, 1\)$"),
        (1.0, (1,), r"^q must have shape \(1,\), got shape \(\)$"),  # no broadcasting
        (np.zeros(3), (3, 3), r"^q must have shape \(3, 3\), got shape \(3,\)$"),
    ],
)
def test_wrong_shapes_name_the_expected_and_the_actual_shape(value, shape, message):
    with pytest.raises(InputError, match=message):
        finite_array("q", value, shape)


def test_non_finite_entries_are_listed_by_index_and_value():
    with pytest.raises(InputError, match=r"^v must be finite; entries \[1, 3\] are \[nan, inf\]$"):
        finite_array("v", [0.0, np.nan, 2.0, np.inf], (4,))
    with pytest.raises(InputError, match=r"entries \[0, 1\] are \[-inf\]"):  # (row, column) of a matrix
        finite_array("m", [[0.0, -np.inf], [0.0, 0.0]], (2, 2))


@pytest.mark.parametrize("value", ["seven", [1, "a"], {"a": 1}])
def test_non_numeric_input_says_a_numeric_array_is_expected(value):
    with pytest.raises(InputError, match=r"must be a numeric array of shape \(2,\)"):
        finite_array("x", value, (2,))


def test_none_is_not_an_array_of_the_shape():
    with pytest.raises(InputError, match=r"x must have shape \(2,\)"):
        finite_array("x", None, (2,))  # type: ignore[arg-type]


def test_the_input_is_not_modified():
    value = np.array([1.0, np.nan])
    with pytest.raises(InputError):
        finite_array("x", value, (2,))
    assert value[0] == 1.0 and np.isnan(value[1])
