"""
Vectorized decimal text of float64 arrays that reads back to the same floats.

``repr``/``'%.17g'`` cost 100-300 ns per value in Python, more than the
closed forms of a sweep cost to compute; :func:`format_floats` formats a whole
array with a few dozen numpy passes instead.  Each finite value becomes 17
significant digits, d.dddddddddddddddde+XX with trailing zeros dropped
(``2.5``, ``1.0000000000000001e-02``, ``-3.14159265358979312``), which is
enough to identify any float64 (17 digits > log10(2^53) + 1): the digits come
from an exact double-double product x * 10^k (Dekker's two-product with a
two-double table of powers of ten), so they are within 0.5 + 1e-15 units of
the 17th digit of x and ``float(text) == x`` holds for every value
(``test_cli.py`` checks that, and equality with C's correctly rounded
``'%.16e'``, on random values, random bit patterns and special values).  Non-finite values
are ``nan``, ``inf``, ``-inf``; zero is ``0`` (``-0`` for -0.0); magnitudes
outside [1e-280, 1e280] (never produced by the sweep) use Python's ``repr``.

The text is returned as a (n, :data:`WIDTH`) uint8 matrix padded with NUL
bytes anywhere, so that callers can lay several matrices side by side and
remove all NULs at once (:func:`compact`).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Tuple

import numpy as np

WIDTH = 24
"""Bytes per formatted value: sign, 17 digits, point, 'e', exponent sign, 3 digits."""

_K_MIN, _K_MAX = -300, 300
_SPLIT = 134217729.0  # 2^27 + 1: Dekker's split of a double into two 26-bit halves


def _powers_of_ten() -> Tuple[np.ndarray, np.ndarray]:
    """Return 10^k for k in [_K_MIN, _K_MAX] as double-doubles (hi, lo), exactly rounded."""
    his, los = [], []
    for k in range(_K_MIN, _K_MAX + 1):
        exact = Fraction(10) ** k
        hi = float(exact)
        his.append(hi)
        los.append(float(exact - Fraction(hi)))
    return np.array(his), np.array(los)


_P_HI, _P_LO = _powers_of_ten()


def _split(a: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    c = _SPLIT * a
    high = c - (c - a)
    return high, a - high


def _scaled_digits(ax: np.ndarray, e: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return n = round(ax * 10^(16 - e)) as int64 and whether ax * 10^(16 - e) < 10^16.

    n is within 0.5 + 1e-15 of the exact product (double-double arithmetic).
    """
    k = 16 - e
    hi, lo = _P_HI[k - _K_MIN], _P_LO[k - _K_MIN]
    p = ax * hi
    a_hi, a_lo = _split(ax)
    b_hi, b_lo = _split(hi)
    err = ((a_hi * b_hi - p) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo
    q = np.rint(p)
    rest = (p - q) + (err + ax * lo)
    step = np.rint(rest)
    n = q.astype(np.int64) + step.astype(np.int64)
    below = (n < 10 ** 16) | ((n == 10 ** 16) & (rest - step < 0.0))
    return n, below


def format_floats(x: np.ndarray) -> np.ndarray:
    """Return the text of every value of 1-D ``x`` as a NUL-padded (n, WIDTH) uint8 matrix."""
    x = np.asarray(x, dtype=float).ravel()
    out = np.zeros((x.size, WIDTH), dtype=np.uint8)
    ax = np.abs(x)
    regular = np.isfinite(x) & (ax >= 1e-280) & (ax <= 1e280)
    idx = np.flatnonzero(regular)
    if idx.size:
        out[idx] = _format_regular(x[idx])
    special = ~regular
    if special.any():
        for mask, text in ((np.isnan(x), b'nan'), (x == np.inf, b'inf'),
                           (x == -np.inf, b'-inf'), ((x == 0.0) & ~np.signbit(x), b'0'),
                           ((x == 0.0) & np.signbit(x), b'-0')):
            out[mask, :len(text)] = np.frombuffer(text, dtype=np.uint8)
        # Finite magnitudes outside [1e-280, 1e280] (subnormals, near overflow): rare.
        for k in np.flatnonzero(special & np.isfinite(x) & (x != 0.0)).tolist():
            raw = np.frombuffer(repr(float(x[k])).encode(), dtype=np.uint8)
            out[k, :raw.size] = raw
    return out


def _format_regular(x: np.ndarray) -> np.ndarray:
    ax = np.abs(x)
    e = np.floor(np.log10(ax)).astype(np.int64)
    n, below = _scaled_digits(ax, e)
    for _ in range(3):  # log10 may be one off next to powers of ten: fix the exponent
        # Rounded up to 10^17 from below: 1.0000000000000000 x 10^(e+1), exactly.
        up = n == 10 ** 17
        n[up] = 10 ** 16
        e = e + up
        redo = below | (n > 10 ** 17)
        if not redo.any():
            break
        e = e + (n > 10 ** 17) - below
        n[redo], below[redo] = _scaled_digits(ax[redo], e[redo])
    # Columns are built contiguous (WIDTH, n) and transposed once at the end.
    cols = np.zeros((WIDTH, x.size), dtype=np.uint8)
    cols[0] = (x < 0.0) * ord('-')
    # The 17 digits, last first, in float64 (exact: both halves are < 2^53 and
    # floor(v / 10) of an integer v < 1e9 is exact), which numpy vectorizes.
    high = n // 1_000_000_000
    halves = [high.astype(float), (n - high * 1_000_000_000).astype(float)]
    kept = np.zeros(x.size, dtype=bool)  # a nonzero digit at or after this one
    for j in range(16, -1, -1):
        half = 1 if j >= 8 else 0
        quotient = np.floor(halves[half] / 10.0)
        digit = halves[half] - 10.0 * quotient
        halves[half] = quotient
        if j == 0:
            cols[1] = digit + ord('0')
        else:
            # Trailing zeros of the fraction are dropped.
            kept |= digit != 0.0
            cols[j + 2] = (digit + ord('0')) * kept
    cols[2] = kept * ord('.')  # no point without a fraction
    has_exp = e != 0
    ae = np.abs(e)
    cols[19] = has_exp * ord('e')
    cols[20] = has_exp * np.where(e < 0, ord('-'), ord('+'))
    cols[21] = (has_exp & (ae >= 100)) * (ae // 100 + ord('0'))
    cols[22] = has_exp * ((ae // 10) % 10 + ord('0'))
    cols[23] = has_exp * (ae % 10 + ord('0'))
    return np.ascontiguousarray(cols.T)


def compact(matrix: np.ndarray) -> bytes:
    """Return the bytes of a NUL-padded uint8 matrix, row after row, without the NULs."""
    flat = matrix.ravel()
    return flat[flat != 0].tobytes()
