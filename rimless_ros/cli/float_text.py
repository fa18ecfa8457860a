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
(:func:`compact`).  :func:`format_words` gives the same text as 4 uint64
words per value (:data:`SKIP` NULs, the text, then an optional separator
byte), in a new array or in place into a caller's (strided) layout; the
``rimless sweep`` CSV writer (:mod:`rimless_ros.cli.sweep_csv`) copies them
into its rows 12 words at a time.  The digits are built in about 55 numpy
passes: the double-double product, then four 4-digit groups looked up in a
table of their ASCII bytes; trailing zeros beyond the last group (about 1
value in 10^4) are stripped on the few values that have them.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Optional, Tuple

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
_LEAD_POINT = _LEAD | _POINT
"""The same with the decimal point in byte 7 (all values but those with 16 zero digits)."""
SKIP = 5
"""Leading bytes of the first word that are always NUL (not part of the output)."""
_END_AT = 8 * (SKIP + WIDTH - 24)
"""Bit offset of the separator byte in the last word (after a 3-digit exponent)."""
_STRIP = 10 ** 4
_QUADS = np.array([_word(f'{q:04d}') for q in range(_STRIP)]
                  + [_word(f'{q:04d}'.rstrip('0')) for q in range(_STRIP)], dtype=np.uint64)
"""4 ASCII digits of q (index q < 10^4), or with trailing zeros stripped (index q + _STRIP)."""
_QUADS_HIGH = _QUADS << np.uint64(32)
"""The same in the 4 high bytes of the word."""
_QUADS_HIGH_STRIPPED = _QUADS_HIGH[_STRIP:]
"""The last group, trailing zeros always stripped (index q)."""

# Tables over the decimal exponent e are indexed by e itself: e < 0 from the
# end (numpy's take wraps negative indices once), which saves an index pass.
_E = np.arange(_K_MIN, _K_MAX + 1)


def _by_exponent(values: np.ndarray) -> np.ndarray:
    """Return ``values`` (one per e in [_K_MIN, _K_MAX]) as a table indexed by e."""
    table = np.empty_like(values)
    table[_E % _E.size] = values
    return table


_EXPONENT = _by_exponent(np.array([_word(f'e{k:+03d}' if k else '') for k in _E],
                                  dtype=np.uint64))
"""Last word: 'e+XX' / 'e-XXX' for exponent k (index k), nothing for k = 0."""

_P_HI_HIGH = _SPLIT * _P_HI - (_SPLIT * _P_HI - _P_HI)
_P_HI_LOW = _P_HI - _P_HI_HIGH
"""Dekker's split of the table's high parts (the 26-bit halves), computed once."""


def _scale(table: np.ndarray) -> np.ndarray:
    """Return 10^(16 - e) from a table over k in [_K_MIN, _K_MAX], indexed by e (nan outside)."""
    k = 16 - _E
    inside = (k >= _K_MIN) & (k <= _K_MAX)
    values = np.full(_E.size, np.nan)
    values[inside] = table[k[inside] - _K_MIN]
    return _by_exponent(values)


_SCALE_HI, _SCALE_LO = _scale(_P_HI), _scale(_P_LO)
_SCALE_HI_HIGH, _SCALE_HI_LOW = _scale(_P_HI_HIGH), _scale(_P_HI_LOW)
"""10^(16 - e) as a double-double (hi, lo) and Dekker's halves of hi, indexed by e."""


def _scaled_digits(ax: np.ndarray, e: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return n = round(ax * 10^(16 - e)) as int64 and the rounding remainder.

    n is within 0.5 + 1e-15 of the exact product (double-double arithmetic);
    the remainder (the product minus n, in [-0.5, 0.5] up to 1e-15) decides
    whether a product that rounds to 10^16 is below it.  The rounded product
    p is an integer (p >= 10^16 > 2^53) where n has 17 digits; elsewhere n
    is off and :func:`_fix_exponent` takes the value again.
    """
    p = ax * _SCALE_HI.take(e)
    c = ax * _SPLIT
    a_hi = c - (c - ax)
    a_lo = ax - a_hi
    b_hi = _SCALE_HI_HIGH.take(e)
    b_lo = _SCALE_HI_LOW.take(e)
    # err = ((a_hi * b_hi - p) + a_hi * b_lo + a_lo * b_hi) + a_lo * b_lo
    # + ax * lo, in place (left to right, as written).
    err = np.multiply(a_hi, b_hi)
    err -= p
    term = np.multiply(a_hi, b_lo, out=c)
    err += term
    err += np.multiply(a_lo, b_hi, out=term)
    err += np.multiply(a_lo, b_lo, out=term)
    err += np.multiply(ax, _SCALE_LO.take(e), out=term)
    step = np.rint(err)
    n = p.astype(np.int64)
    n += step.astype(np.int64)
    err -= step
    return n, err


def format_floats(x: np.ndarray) -> np.ndarray:
    """Return the text of every value of 1-D ``x`` as a NUL-padded (n, WIDTH) uint8 matrix."""
    return format_words(x).view(np.uint8)[:, SKIP:SKIP + WIDTH]


_SPECIAL = (b'nan', b'inf', b'-inf', b'0', b'-0')


def _special_words() -> np.ndarray:
    words = np.zeros((len(_SPECIAL) + 1, 4), dtype=np.uint64)
    for k, text in enumerate(_SPECIAL):
        words.view(np.uint8)[k, SKIP:SKIP + len(text)] = np.frombuffer(text, np.uint8)
    return words


_SPECIAL_WORDS = _special_words()
"""The words of :data:`_SPECIAL` (and a row of zeros for values that use repr)."""


def format_words(x: np.ndarray, out: Optional[np.ndarray] = None, end: bytes = b'') -> np.ndarray:
    """
    Return the text of every value of ``x`` as an (x.size, 4) uint64 matrix.

    Its bytes (row after row) are those of :func:`format_floats` with
    :data:`SKIP` NULs before and 3 after each text, the first of which is
    ``end`` (one byte, e.g. a separator) if given.  ``out``, if given, is a
    uint64 array of shape (..., 4) with x.size rows (e.g. a strided view into
    a wider NUL-padded row layout, see :mod:`rimless_ros.cli.sweep`) that
    receives the words, row k for value k of ``x`` in C order.
    """
    x = np.asarray(x, dtype=float)
    if out is None:
        x = x.ravel()
        out = np.empty((x.size, 4), dtype=np.uint64)
    else:
        x = x.reshape(out.shape[:-1])
    end_word = np.uint64(int.from_bytes(end, 'little') << _END_AT)
    ax = np.abs(x)
    if not x.size:
        return out
    if ax.min() >= 1e-280 and ax.max() <= 1e280:  # False with a nan
        _format_regular(x, ax, out, end_word)
        return out
    idx = np.nonzero(~((ax >= 1e-280) & (ax <= 1e280)))  # nan, inf, 0 and the rare
    special = x[idx]
    x = x.copy()
    x[idx] = 1.5  # (not 1.0: n = 10^16 exactly would take _fix_exponent's slow path)
    _format_regular(x, np.abs(x), out, end_word)
    code = np.full(special.size, len(_SPECIAL), dtype=np.intp)  # repr (subnormal, huge)
    for k, mask in enumerate((np.isnan(special), special == np.inf, special == -np.inf,
                              (special == 0.0) & ~np.signbit(special),
                              (special == 0.0) & np.signbit(special))):
        code[mask] = k
    table = _SPECIAL_WORDS.copy()
    table[:, 3] |= end_word
    out[idx] = table.take(code, axis=0)
    # Finite magnitudes outside [1e-280, 1e280] (subnormals, near overflow): rare.
    text = out.view(np.uint8)
    rare = code == len(_SPECIAL)
    for at, value in zip(zip(*(i[rare].tolist() for i in idx)), special[rare].tolist()):
        raw = np.frombuffer(repr(value).encode(), dtype=np.uint8)
        text[at + (slice(SKIP, SKIP + raw.size),)] = raw
    return out


def _format_regular(x: np.ndarray, ax: np.ndarray, out: np.ndarray,
                    end_word: np.uint64) -> None:
    """Write to ``out`` the words of values with 1e-280 <= ``ax`` = abs(``x``) <= 1e280."""
    e = np.floor(np.log10(ax)).astype(np.intp)
    n, rest = _scaled_digits(ax, e)
    # log10 may be one off next to powers of ten (n outside [10^16, 10^17)),
    # and a product may round up to 10^17 (that is 1.0000000000000000 x
    # 10^(e+1), exactly): fix those few values.
    if n.min() <= 10 ** 16 or n.max() >= 10 ** 17:
        bad = np.nonzero((n <= 10 ** 16) | (n >= 10 ** 17))
        n_bad, e_bad = _fix_exponent(ax[bad], e[bad], n[bad], rest[bad])
        n[bad] = n_bad
        e[bad] = e_bad
    # n = d0 d1...d8 d9...d16 = d0, then four 4-digit groups q1..q4; each
    # group's 4 ASCII bytes come from a table (:data:`_QUADS`).  Integer
    # division by a constant is cheap in numpy (libdivide); ``%`` is not.
    high = n // 10 ** 8
    d0 = high // 10 ** 8
    m1 = high - d0 * 10 ** 8
    m2 = n - high * 10 ** 8
    q1 = m1 // 10 ** 4
    q2 = m1 - q1 * 10 ** 4
    q3 = m2 // 10 ** 4
    q4 = m2 - q3 * 10 ** 4
    if x.min() < 0.0:
        d0 += 10 * (x < 0.0)
    # Trailing zeros: the last group is always stripped; where it is 0000
    # (about 1 value in 10^4) the others may be too, below.
    out[..., 0] = _LEAD_POINT.take(d0)
    np.bitwise_or(_QUADS.take(q1), _QUADS_HIGH.take(q2), out=out[..., 1])
    np.bitwise_or(_QUADS.take(q3), _QUADS_HIGH_STRIPPED.take(q4), out=out[..., 2])
    out[..., 3] = (_EXPONENT | end_word).take(e) if end_word else _EXPONENT.take(e)
    if not q4.all():
        at = np.nonzero(q4 == 0)
        m1, m2, q1, q2, q3 = m1[at], m2[at], q1[at], q2[at], q3[at]
        tail_zero = (m2 == 0) * _STRIP  # the last 8 digits are 0
        q1 += (q2 == 0) * tail_zero
        q2 += tail_zero
        out[at + (0,)] = _LEAD.take(d0[at]) | ((m1 | m2) != 0) * _POINT
        out[at + (1,)] = _QUADS.take(q1) | _QUADS_HIGH.take(q2)
        out[at + (2,)] = _QUADS.take(q3 + _STRIP)


def _fix_exponent(ax: np.ndarray, e: np.ndarray, n: np.ndarray,
                  rest: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return (n, e) with 10^16 <= n < 10^17 for values whose exponent e was off."""
    for _ in range(4):
        below = (n < 10 ** 16) | ((n == 10 ** 16) & (rest < 0.0))
        up = n == 10 ** 17  # rounded up from below 10^17: 1.0000000000000000 x 10^(e+1)
        n[up] = 10 ** 16
        e = e + up
        redo = below | (n > 10 ** 17)
        if not redo.any():
            break
        e = e + (n > 10 ** 17) - below
        n[redo], rest[redo] = _scaled_digits(ax[redo], e[redo])
    return n, e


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
