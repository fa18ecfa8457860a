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
``'%.16e'``, on random values, random bit patterns and special values).
Non-finite values are ``nan``, ``inf``, ``-inf``; zero is ``0`` (``-0`` for
-0.0); magnitudes outside [1e-280, 1e280] (never produced by the sweep) use
Python's ``repr``.

The text is returned as a (n, :data:`WIDTH`) uint8 matrix padded with NUL
bytes anywhere (:func:`pack` shrinks one to the longest text), so that
callers can lay several matrices side by side and remove all NULs at once
(:func:`compact`).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Tuple

import numpy as np

WIDTH = 24
"""
Bytes per formatted value: sign, d0, point; d1-d8; d9-d16 (built as 8-byte
words); 'e', exponent sign, 2-3 digits."""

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


def _word(text: str) -> int:
    """Return up to 8 ASCII characters as a little-endian uint64 value (first char lowest)."""
    return int.from_bytes(text.encode().ljust(8, b'\0'), 'little')


_LEAD = np.array([_word('\0' * 5 + (sign or '\0') + str(d))
                  for sign in ('', '-') for d in range(10)], dtype=np.uint64)
"""First word of a value: sign and d0 in bytes 5, 6 (index d0 + 10 for negative values)."""
_POINT = np.uint64(_word('\0' * 7 + '.'))
_SKIP = 5
"""Leading bytes of the first word that are always NUL (not part of the output)."""
_EXPONENT = np.array([_word(f'e{k:+03d}' if k else '') for k in range(_K_MIN, _K_MAX + 1)],
                     dtype=np.uint64)
"""Last word: 'e+XX' / 'e-XXX' for exponent k (index k - _K_MIN), nothing for k = 0."""
_ASCII_ZEROS = np.uint64(0x3030303030303030)
_BYTE_MASKS = np.array([(1 << (8 * k)) - 1 for k in range(9)], dtype=np.uint64)
"""_BYTE_MASKS[k] keeps the k lowest bytes of a uint64 (the first k digits)."""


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
    ax = np.abs(x)
    regular = np.isfinite(x) & (ax >= 1e-280) & (ax <= 1e280)
    if regular.all():
        return _format_regular(x)
    out = np.zeros((x.size, WIDTH), dtype=np.uint8)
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
    # n = d0 d1...d8 d9...d16: d0 alone, then two 8-digit groups, each turned
    # into its 8 ASCII bytes at once (SWAR: lane-wise division by 10^4, 100,
    # 10 with multiply-shift, exact for these ranges).
    d0 = n // 10 ** 16
    rest = n - d0 * 10 ** 16
    m1 = (rest // 10 ** 8).astype(np.uint64)
    m2 = (rest - (rest // 10 ** 8) * 10 ** 8).astype(np.uint64)
    x1, x2 = _eight_digits(m1), _eight_digits(m2)
    kept2 = 8 - _trailing_zero_bytes(x2)
    kept1 = np.where(kept2 > 0, 8, 8 - _trailing_zero_bytes(x1))
    out = np.zeros((x.size, 4), dtype=np.uint64)
    out[:, 0] = _LEAD.take(d0 + 10 * (x < 0.0)) | (kept1 > 0) * _POINT
    out[:, 1] = (x1 + _ASCII_ZEROS) & _BYTE_MASKS.take(kept1)
    out[:, 2] = (x2 + _ASCII_ZEROS) & _BYTE_MASKS.take(kept2)
    out[:, 3] = _EXPONENT.take(e - _K_MIN)
    return out.view(np.uint8)[:, _SKIP:_SKIP + WIDTH]


def _eight_digits(v: np.ndarray) -> np.ndarray:
    """Return the 8 decimal digit values of v < 10^8 (uint64) as bytes, first digit lowest."""
    x = v // np.uint64(10000) | (v % np.uint64(10000)) << np.uint64(32)
    q = ((x * np.uint64(10486)) >> np.uint64(20)) & np.uint64(0x0000007F0000007F)  # // 100
    x = q | (x - q * np.uint64(100)) << np.uint64(16)
    q = ((x * np.uint64(103)) >> np.uint64(10)) & np.uint64(0x000F000F000F000F)  # // 10
    return q | (x - q * np.uint64(10)) << np.uint64(8)


def _trailing_zero_bytes(x: np.ndarray) -> np.ndarray:
    """Return how many of the last digits (highest bytes) of :func:`_eight_digits` are 0."""
    count = (x == 0).astype(np.int64)
    for k in range(1, 8):  # below 2^(8k): bytes k ... 7 are zero
        count += x < np.uint64(1 << (8 * k))
    return count


def pack(matrix: np.ndarray) -> np.ndarray:
    """Return the texts of a NUL-padded matrix left-aligned in a matrix as wide as the longest."""
    texts = [bytes(row).replace(b'\0', b'') for row in matrix]
    width = max((len(t) for t in texts), default=0)
    out = np.zeros((len(texts), width), dtype=np.uint8)
    for k, text in enumerate(texts):
        out[k, :len(text)] = np.frombuffer(text, dtype=np.uint8)
    return out


def compact(matrix: np.ndarray) -> bytes:
    """Return the bytes of a NUL-padded uint8 matrix, row after row, without the NULs."""
    return np.ascontiguousarray(matrix).tobytes().translate(None, b'\0')
