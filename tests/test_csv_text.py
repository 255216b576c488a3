"""The text of every CSV and program (``format_rows``, drawn by numpy) is byte-identical to Python's ``%``."""

import numpy as np
import pytest

from robotpolish.outputs.exporters.joint_csv import fixed_columns_text
from robotpolish.outputs.exporters.number_text import format_rows

SPECIAL = [0.0, -0.0, 0.5, -0.5, 1.5, 2.5, 99.5, -99.5, 0.0009765625, -0.0009765625, 1e-12, -1e-12, 5e-7, 1.5e-6,
           1 / 3, 9.9999999995, 9.9999999994999, 0.9999999995, 123456789.123456789, 4503599627.3705, 1e14,
           np.nan, np.inf, -np.inf]


def _reference(columns, digits):
    """Python's own ``%``."""
    row = ",".join("%d" if d is None else f"%.{d}f" for d in digits) + "\n"
    return (row * len(columns)) % tuple(np.asarray(columns, float).reshape(len(columns), -1).ravel().tolist())


@pytest.mark.parametrize("digits", [[6, 9, 9, 9, None, 9], [0, 1, 3, 12, None, 15], [9, 9, 2, 2, None, None]])
def test_fixed_columns_text_matches_python_formatting(digits):
    rng = np.random.default_rng(7)
    n = 20000
    cols = np.column_stack([rng.normal(0, 3, n), rng.uniform(-1000, 1000, n), np.round(rng.normal(0, 1, n), 9),
                            np.ldexp(rng.integers(-2 ** 20, 2 ** 20, n), -rng.integers(0, 30, n)),
                            rng.integers(-1, 40, n).astype(float), rng.normal(0, 1e-9, n)])
    cols[: len(SPECIAL), 0] = SPECIAL
    cols[: len(SPECIAL), 3] = SPECIAL[::-1]
    cols[rng.integers(0, n, 300), 5] = np.nan
    for j, d in enumerate(digits):
        if d is None:  # %d takes finite values only
            cols[:, j] = np.where(np.isfinite(cols[:, j]), cols[:, j], -1.0)
    assert fixed_columns_text(cols, digits) == _reference(cols, digits)


def test_fixed_columns_text_edges():
    assert fixed_columns_text(np.zeros((0, 3)), [1, 2, None]) == ""
    assert fixed_columns_text(np.array([[1.0]]), [None]) == "1\n"
    assert fixed_columns_text(np.array([-0.0, -0.7, 2.9]), [None]) == "0\n0\n2\n"
    big = np.array([[1e300, -2.5], [1.0, 2 ** 53 + 2.0]])  # beyond exact integers: Python's own text
    assert fixed_columns_text(big, [3, None]) == _reference(big, [3, None])


@pytest.mark.parametrize("row_format", [
    '    {"positions": [%.9f, %.9f], "velocities": [%.9f, %.9f], "time_from_start": {"sec": %d, "nanosec": %d}},\n',
    "  servoj([%.6f, %.6f, %.6f], t=%.4f, lookahead_time=0.1, gain=300)\n",
    "    SPTP XP%d\n    TIME_BLOCK PART = %.6f\n",
    "%4d:J P[%d] %dmsec CNT100    ;\n",  # a width: Python's own formatting
    "100%% at %f and %.0f;\n",
])
def test_format_rows_matches_python_formatting(row_format):
    """Every exporter's rows: the drawn characters equal Python's ``%`` for the same format."""
    k = row_format.replace("%%", "").count("%")
    rng = np.random.default_rng(11)
    cols = rng.normal(0, 50, (5000, k))
    cols[: len(SPECIAL), 0] = SPECIAL
    cols[:, -1] = np.abs(np.round(cols[:, -1] * 1e3))  # integer-valued last column (%d in some formats)
    cols = np.where(np.isfinite(cols), cols, 1.0) if "%d" in row_format else cols
    assert format_rows(row_format, cols) == (row_format * len(cols)) % tuple(cols.ravel().tolist())
    assert format_rows(row_format, cols[:0]) == ""


@pytest.mark.parametrize("digits", list(range(0, 23, 2)) + [30])
def test_fixed_point_of_every_magnitude(digits):
    """Values from 1e-25 to 1e25, halves and near-halves at the digit, integers and their
    neighbours, both signs: every field equals Python's ``"%.<digits>f"``."""
    rng = np.random.default_rng(digits)
    n = 6000
    x = rng.uniform(1, 10, n) * 10.0 ** rng.integers(-25, 26, n) * rng.choice([-1, 1], n)
    ties = (rng.integers(-10 ** 6, 10 ** 6, 500) + 0.5) / 10.0 ** min(digits, 15)
    near = np.concatenate([np.nextafter(ties, np.inf), np.nextafter(ties, -np.inf)])
    whole = rng.integers(-2 ** 53, 2 ** 53, 300).astype(float)
    x = np.concatenate([x, ties, near, whole, np.nextafter(whole, np.inf), SPECIAL])
    assert fixed_columns_text(x[:, None], [digits]) == _reference(x[:, None], [digits])


def test_integer_fields_truncate_like_int():
    x = np.array([0.0, -0.0, 0.99, -0.99, 1.5, -1.5, 2 ** 62, -(2 ** 62), 9.1e18, 123456789.9])
    assert fixed_columns_text(x[:, None], [None]) == _reference(x[:, None], [None])
    for bad in (np.nan, np.inf):  # Python refuses them, whichever formatter runs
        with pytest.raises((ValueError, OverflowError)):
            fixed_columns_text(np.array([[bad]]), [None])
