"""
``rimless sweep``: maps of T*, the nonlinear period and gait existence over (alpha, phi).

The maps are computed row chunk by row chunk into preallocated arrays
(:func:`rimless_ros.core.theory.sweep`) and written at the speed they are
computed:

* ``.npz``: the arrays as they are (``np.savez``, no zlib; ``--compress``
  for ``np.savez_compressed``), plus a ``.json`` summary;
* ``.csv``: long format, one row per cell, built by a vectorized formatter
  (:mod:`rimless_ros.cli.float_text`: 17 significant digits, reads back to
  the same floats) in chunks of :data:`CSV_CHUNK_CELLS` cells, laid out by
  :data:`CSV_THREADS` worker threads while the calling thread writes them in
  order (same bytes for any number of threads) and starts their write-back.

A grid that needs more than :data:`SWEEP_MEMORY_CAP` bytes of maps
(:data:`SWEEP_BYTES_PER_CELL` per cell) is refused with exit status 2.
"""

from __future__ import annotations

import argparse
import math
import os
import stat
import sys
import threading
from typing import Any, BinaryIO, Deque, Dict, List, Optional

import numpy as np

from rimless_ros.cli.args import (add_physics_arguments, finite_float, format_value,
                                  positive_int, print_json, UsageError)
from rimless_ros.core.params import WheelParams
from rimless_ros.core.reporting import dumps

SWEEP_FIELDS = ('phi_min_linear', 'phi_min_nonlinear', 'phi_max', 'F', 't_star',
                't_nonlinear', 'walks_linear', 'walks_nonlinear')
ALPHA_FIELDS = SWEEP_FIELDS[:3]
"""Maps over alpha only (1-D); the others are over alpha x phi (2-D)."""

SWEEP_BYTES_PER_CELL = 3 * 8 + 2 * 1
"""Bytes of maps per grid cell: F, t_star, t_nonlinear (float64), walks_* (bool)."""

SWEEP_MEMORY_CAP = 2 ** 30
"""Largest memory [bytes] the maps may take (1 GiB: about 41 M cells, e.g. 6400 x 6400)."""

SWEEP_MAX_CELLS = SWEEP_MEMORY_CAP // SWEEP_BYTES_PER_CELL
"""Largest --alpha-n x --phi-n accepted."""

COMPUTE_CHUNK_CELLS = 200_000
"""Cells per :func:`theory.sweep` call (bounds its temporaries)."""

CSV_CHUNK_CELLS = 8192
"""Cells formatted per CSV chunk (about 1.8 MB of row buffer, cache-friendly)."""

CSV_TASK_CHUNKS = 4
"""Chunks per task handed to a CSV worker thread (about 5.6 MB of text)."""

CSV_THREADS = 2
"""Threads that lay out CSV chunks while the calling thread writes them."""


def configure_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``sweep`` options to ``p``."""
    p.add_argument('--out', required=True, help='output .csv, or .npz (+ .json summary)')
    p.add_argument('--alpha-min', type=finite_float, default=0.01, help='[rad] (0.01)')
    p.add_argument('--alpha-max', type=finite_float, default=math.pi / 2.0 - 0.01,
                   help='[rad] (pi/2 - 0.01)')
    p.add_argument('--alpha-n', type=positive_int, default=200, help='grid points (200)')
    p.add_argument('--phi-min', type=finite_float, default=0.001, help='[rad] (0.001)')
    p.add_argument('--phi-max', type=finite_float, default=1.0, help='[rad] (1.0)')
    p.add_argument('--phi-n', type=positive_int, default=200, help='grid points (200)')
    add_physics_arguments(p, slope=False)
    p.add_argument('--compress', action='store_true',
                   help='.npz with zlib (smaller, several times slower to write)')
    p.add_argument('--quiet', action='store_true', help='no progress bar')
    p.add_argument('--json', action='store_true', help='summary as JSON')


def check_grid(alpha_n: int, phi_n: int) -> None:
    """Refuse a grid whose maps exceed :data:`SWEEP_MEMORY_CAP` (one-line UsageError)."""
    cells = alpha_n * phi_n
    if cells > SWEEP_MAX_CELLS:
        raise UsageError(
            f'--alpha-n x --phi-n = {alpha_n} x {phi_n} = {cells} cells is more than '
            f'{SWEEP_MAX_CELLS} (the maps take {SWEEP_BYTES_PER_CELL} bytes per cell, at '
            f'most {SWEEP_MEMORY_CAP // 2 ** 20} MiB in memory)')


def compute_maps(alpha: np.ndarray, phi: np.ndarray, omega: float,
                 quiet: bool = True) -> Dict[str, np.ndarray]:
    """Return the :data:`SWEEP_FIELDS` maps, filled chunk by chunk into preallocated arrays."""
    from rimless_ros.cli.progress import progress_bar
    from rimless_ros.core import theory
    na, nph = len(alpha), len(phi)
    maps: Dict[str, np.ndarray] = {}
    rows = max(1, COMPUTE_CHUNK_CELLS // max(1, nph))
    with progress_bar('sweep', total=na, unit='row', enabled=not quiet) as bar:
        for start in range(0, na, rows):
            chunk = theory.sweep(alpha[start:start + rows], phi, omega)
            for key in SWEEP_FIELDS:
                value = chunk[key]
                if key not in maps:
                    shape = (na,) if key in ALPHA_FIELDS else (na, nph)
                    maps[key] = np.empty(shape, dtype=value.dtype)
                maps[key][start:start + len(value)] = value
            bar.update(len(chunk['phi_max']))
    return maps


def run(args: argparse.Namespace) -> int:
    """``rimless sweep``: maps of T*, the nonlinear period and gait existence."""
    for alpha in (args.alpha_min, args.alpha_max):
        WheelParams(alpha=alpha, phi=0.0, mass=args.mass, leg_length=args.leg_length,
                    gravity=args.gravity)
    if not args.alpha_min < args.alpha_max:
        raise UsageError(f'--alpha-min ({args.alpha_min}) must be < --alpha-max '
                         f'({args.alpha_max})')
    if not args.phi_min < args.phi_max:
        raise UsageError(f'--phi-min ({args.phi_min}) must be < --phi-max ({args.phi_max})')
    if not args.phi_min >= 0.0 or not args.phi_max < math.pi / 2.0:
        raise UsageError(f'--phi-min/--phi-max must lie in [0, pi/2) rad, got '
                         f'{args.phi_min}, {args.phi_max}')
    check_grid(args.alpha_n, args.phi_n)
    out = args.out
    if not (out.endswith('.csv') or out.endswith('.npz')):
        raise UsageError(f'--out must end in .csv or .npz, got {out!r}')
    out_dir = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(out_dir) or not os.access(out_dir, os.W_OK):
        raise UsageError(f'cannot write {out!r}: directory {out_dir!r} does not exist or is '
                         'not writable')
    omega = math.sqrt(args.gravity / args.leg_length)
    alpha = np.linspace(args.alpha_min, args.alpha_max, args.alpha_n)
    phi = np.linspace(args.phi_min, args.phi_max, args.phi_n)
    maps = compute_maps(alpha, phi, omega, quiet=args.quiet)
    summary = sweep_summary(alpha, phi, maps)
    summary.update(out=out, omega=omega, gravity=args.gravity, leg_length=args.leg_length)
    try:
        if out.endswith('.npz'):
            write_npz(out, alpha, phi, maps, compress=args.compress)
            with open(out[:-4] + '.json', 'w') as fh:
                fh.write(dumps(summary, indent=2))
        else:
            with open(out, 'wb') as fh:
                write_csv(fh, alpha, phi, maps)
    except OSError as exc:
        raise UsageError(f'cannot write {out!r}: {exc.strerror}') from None
    if args.json:
        print_json(summary)
    else:
        print(f'wrote {out}: {len(alpha)} x {len(phi)} grid')
        for key, value in summary.items():
            print(f'  {key}: {format_value(value)}')
    return 0


def sweep_summary(alpha: Any, phi: Any, maps: Dict[str, Any]) -> Dict[str, Any]:
    """Summarize a sweep: counts and ranges (JSON-ready)."""
    exists = maps['phi_min_nonlinear'] < maps['phi_max']
    alpha_crit: Optional[float] = None
    if exists.any() and not exists.all():
        alpha_crit = float(alpha[np.nonzero(exists)[0].max()])

    def rng(a: Any) -> List[Optional[float]]:
        finite = a[np.isfinite(a)]
        return [float(finite.min()), float(finite.max())] if finite.size else [None, None]
    return {
        'alpha_n': int(len(alpha)), 'phi_n': int(len(phi)),
        'alpha_range': [float(alpha[0]), float(alpha[-1])],
        'phi_range': [float(phi[0]), float(phi[-1])],
        'cells_walking_linear': int(maps['walks_linear'].sum()),
        'cells_walking_nonlinear': int(maps['walks_nonlinear'].sum()),
        't_star_range': rng(maps['t_star']),
        't_nonlinear_range': rng(maps['t_nonlinear']),
        'largest_alpha_with_forming_interval': alpha_crit,
    }


def write_npz(path: str, alpha: np.ndarray, phi: np.ndarray, maps: Dict[str, np.ndarray],
              compress: bool = False) -> None:
    """Write the grid and maps as an ``.npz`` (zlib only with ``compress``)."""
    save = np.savez_compressed if compress else np.savez
    save(path, alpha=alpha, phi=phi, **maps)


def write_csv(fh: BinaryIO, alpha: np.ndarray, phi: np.ndarray,
              maps: Dict[str, np.ndarray], threads: int = CSV_THREADS) -> None:
    """
    Write the long-format CSV: a header, then one row per cell (alpha-major).

    Columns: alpha, phi, the :data:`SWEEP_FIELDS` (walks_* as 0/1).  Each
    value is formatted once: the alpha and phi columns and the 1-D maps per
    grid line, the 2-D float maps per chunk of :data:`CSV_CHUNK_CELLS` cells
    (:func:`float_text.format_words`); the rows of a chunk are laid out as one
    NUL-padded byte matrix (from a template that holds the phi texts and the
    separators) and written without the padding.  ``threads`` workers lay out
    tasks of :data:`CSV_TASK_CHUNKS` chunks while this thread writes them in
    order (numpy releases the GIL in its loops, the file write in the system
    call); at most 2 x ``threads`` tasks are in flight, and the bytes do not
    depend on ``threads`` (0: no worker threads).
    """
    from rimless_ros.cli import float_text
    fh.write((','.join(('alpha', 'phi') + SWEEP_FIELDS) + '\n').encode())
    na, nph = len(alpha), len(phi)
    layout = _CsvLayout(alpha, phi, maps)
    rows = max(1, CSV_CHUNK_CELLS // nph)  # whole grid lines per block ...
    cols = min(nph, CSV_CHUNK_CELLS)        # ... or part of one, for very long lines

    local = threading.local()  # each thread's block, reused while its span shape holds

    def chunk(i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        # The template bytes (phi, separators, padding) are never written
        # below: a block of the same shape and columns needs no new copy.
        key = (i1 - i0, j0, j1)
        if getattr(local, 'key', None) != key:
            local.block = np.empty((i1 - i0, j1 - j0, layout.width), dtype=np.uint8)
            local.block[...] = layout.template[j0:j1]
            local.key = key
        block = local.block
        block[:, :, layout.alpha] = layout.alpha_text[i0:i1, None, :]
        block[:, :, layout.lines] = layout.lines_text[i0:i1, None, :]
        # F, t_star, t_nonlinear in one call (fewer, longer numpy passes):
        # words (3, cells, 4), straight into the rows.
        at = layout.float_words
        words = block.reshape(-1, layout.width).view(np.uint64)[:, at:at + 12]
        values = np.stack([maps[key][i0:i1, j0:j1] for key in ('F', 't_star', 't_nonlinear')])
        float_text.format_words(values, out=words.reshape(-1, 3, 4).transpose(1, 0, 2),
                                end=b',')
        for key, at in zip(('walks_linear', 'walks_nonlinear'), layout.walks):
            block[:, :, at] = maps[key][i0:i1, j0:j1]
            block[:, :, at] += ord('0')
        flat = block.reshape(-1)
        return flat[flat != 0]

    spans = [(i0, min(na, i0 + rows), j0, min(nph, j0 + cols))
             for i0 in range(0, na, rows) for j0 in range(0, nph, cols)]
    out = _Writeback(fh)
    if threads <= 0:  # everything in this thread
        for span in spans:
            out.write(chunk(*span))
        return

    def task(batch: List[Any]) -> List[np.ndarray]:
        return [chunk(*span) for span in batch]
    # A task of CSV_TASK_CHUNKS chunks per hand-over between threads: on a
    # busy machine each wake-up of a waiting thread can cost a time slice.
    batches = [spans[k:k + CSV_TASK_CHUNKS] for k in range(0, len(spans), CSV_TASK_CHUNKS)]
    from collections import deque
    from concurrent.futures import Future, ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=threads, thread_name_prefix='sweep-csv') as pool:
        pending: Deque[Future] = deque()
        for batch in batches:
            if len(pending) >= 2 * threads:
                for text in pending.popleft().result():
                    out.write(text)
            pending.append(pool.submit(task, batch))
        while pending:
            for text in pending.popleft().result():
                out.write(text)


class _Writeback:
    """
    Write chunks to a binary file and start the kernel's write-back of each.

    On Linux, ``sync_file_range(SYNC_FILE_RANGE_WRITE)`` after each chunk
    (without waiting for it) keeps the dirty page cache of a large CSV small
    and does the block allocation as the file grows, in this thread, instead
    of all at once in ``close()`` (ext4 flushes a truncated and rewritten
    file there) or when the kernel throttles the writer.  Elsewhere, or for
    a pipe or an in-memory file, it only writes.
    """

    def __init__(self, fh: BinaryIO) -> None:
        self.fh = fh
        self.fd: Optional[int] = None
        self.pos = 0
        sync_file_range = _sync_file_range()
        if sync_file_range is None:
            return
        try:
            fd, pos = fh.fileno(), fh.tell()
            regular = stat.S_ISREG(os.fstat(fd).st_mode)
        except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is both
            return
        if regular:
            self.fd, self.pos, self.sync_file_range = fd, pos, sync_file_range

    def write(self, data: np.ndarray) -> None:
        """Write ``data`` (a uint8 array) and start its write-back."""
        self.fh.write(data)
        if self.fd is not None:
            self.sync_file_range(self.fd, self.pos, data.nbytes, _SYNC_FILE_RANGE_WRITE)
            self.pos += data.nbytes


_SYNC_FILE_RANGE_WRITE = 2
"""From <fcntl.h>: start write-out of the range's dirty pages, do not wait."""


def _sync_file_range() -> Any:
    """Return libc's ``sync_file_range`` (ctypes, releases the GIL), or None off Linux."""
    if not sys.platform.startswith('linux'):
        return None
    import ctypes
    try:
        function = ctypes.CDLL(None, use_errno=True).sync_file_range
    except (AttributeError, OSError):
        return None
    function.argtypes = [ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint]
    function.restype = ctypes.c_int
    return function


class _CsvLayout:
    """
    The NUL-padded byte layout of a CSV row (see :func:`write_csv`).

    Bytes: the texts of alpha, phi and the 1-D maps (each packed to its
    longest text) with their commas, NULs up to a multiple of 8 bytes, then
    F, t_star, t_nonlinear as 4 uint64 words each from word ``float_words`` on
    (written in place by
    :func:`float_text.format_words`, each with its comma), then one word
    ``w,w`` and the newline.  The ``template`` holds the commas, the newline
    and phi_j.
    """

    def __init__(self, alpha: np.ndarray, phi: np.ndarray,
                 maps: Dict[str, np.ndarray]) -> None:
        from rimless_ros.cli import float_text
        texts = [float_text.pack(float_text.format_floats(v))
                 for v in [alpha, phi] + [maps[k] for k in ALPHA_FIELDS]]
        comma = np.full((len(alpha), 1), ord(','), dtype=np.uint8)
        self.alpha_text = texts[0]
        # phi_min_linear, phi_min_nonlinear, phi_max: one field of the grid line.
        self.lines_text = np.concatenate([texts[2], comma, texts[3], comma, texts[4]], axis=1)
        wa, wp, wl = texts[0].shape[1], texts[1].shape[1], self.lines_text.shape[1]
        self.alpha = slice(0, wa)
        phi_slot = slice(wa + 1, wa + 1 + wp)
        self.lines = slice(phi_slot.stop + 1, phi_slot.stop + 1 + wl)
        head = 8 * -(-(self.lines.stop + 1) // 8)
        self.float_words = head // 8
        tail = head + 3 * 32
        self.walks = [tail, tail + 2]
        self.width = tail + 8
        self.template = np.zeros((len(phi), self.width), dtype=np.uint8)
        self.template[:, [wa, phi_slot.stop, self.lines.stop, tail + 1]] = ord(',')
        self.template[:, tail + 3] = ord('\n')
        self.template[:, phi_slot] = texts[1]
