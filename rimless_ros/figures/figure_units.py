"""
Units and files of the figure data: ``{part: {column: array}}`` as CSV tables or ``.npz``.

A part whose columns are 1-D arrays of one length is written as a CSV
table, any other part (grids) as ``.npz``.  :data:`UNITS` names the unit of
every column (the CSV headers and the npz ``units`` entry come from it).

Every file (data and images) is written through
:func:`rimless_ros.output.files.replacing`: complete and ``fsync``-ed, or not at
all (a full disk leaves the previous file, or none).  A failure is an OSError
whose ``filename`` is the file (:func:`write_failure` spells it in one line).
"""

from __future__ import annotations

import contextlib
from typing import Any, BinaryIO, Dict, Iterator, List, Optional, Sequence

import numpy as np

from rimless_ros.output import files
from rimless_ros.output.reporting import one_line

Data = Dict[str, Dict[str, np.ndarray]]
"""One figure's data: ``{part: {column: array}}``."""

UNITS = {
    'alpha': 'rad', 'phi': 'rad', 'theta': 'rad', 'theta_dot': 'rad/s',
    'x': 'm', 'z': 'm', 'time': 's', 'step': '-', 'stance': '-',
    'x_nonlinear': 'm', 'z_nonlinear': 'm', 'x_linear': 'm', 'z_linear': 'm',
    'theta_minus': 'rad', 'theta_plus': 'rad', 'mass': 'kg', 'leg_length': 'm',
    'gravity': 'm/s^2', 'omega': '1/s',
    'energy_linearized': 'J', 'energy_nonlinear': 'J', 'energy_eq': 'J',
    'error_minus': 'rad/s', 'error_plus': 'rad/s', 'step_plus': '-',
    'theta_dot_minus': 'rad/s', 'theta_dot_plus': 'rad/s',
    'theta_dot_minus_eq': 'rad/s', 'theta_dot_plus_eq': 'rad/s',
    't_star': 's', 't_star_edge': 's', 'phi_edge': 'rad', 't_nonlinear': 's',
    'phi_min_linear': 'rad', 'phi_min_nonlinear': 'rad', 'phi_max': 'rad',
    'no_gait': 'bool', 'no_posture': 'bool', 'walks_nonlinear': 'bool',
    'walks_linear': 'bool', 'lift_off': 'bool',
    'k_i': 'J', 'k_next': 'J', 'k_eq': 'J', 'delta_e': 'J', 'epsilon': '-',
    'k_grid': 'J', 'map_nonlinear': 'J', 'map_linear': 'J',
    't_star_sim': 's', 't_nonlinear_sim': 's', 'phi_sim': 'rad',
    'eigenvalue': '-', 'estimate_nonlinear': '-', 'estimate_linear': '-',
    'relative_difference': '-', 'difference': 's',
    'q_bar_4_07': '-', 'q_bar_4_12': '-', 'q_bar_matrix': '-', 'phi_values': 'rad',
    'foot_x': 'm', 'foot_z': 'm', 'hub_x': 'm', 'hub_z': 'm', 'spoke_angle': 'rad',
}
"""Unit of every data column (SI; '-' dimensionless; 'bool' masks)."""


def unit(column: str, units: Optional[Dict[str, str]] = None) -> str:
    """Return the unit of a data column (``units``, default :data:`UNITS`; suffixed keys: stem)."""
    units = UNITS if units is None else units
    if column in units:
        return units[column]
    for suffix in ('_nonlinear', '_linear'):
        if column.endswith(suffix) and column[:-len(suffix)] in units:
            return units[column[:-len(suffix)]]
    raise KeyError(f'no unit for data column {column!r}')


def is_table(part: Dict[str, np.ndarray]) -> bool:
    """Whether a data part is a CSV table (1-D columns of one length)."""
    arrays = [np.asarray(v) for v in part.values()]
    return all(a.ndim == 1 for a in arrays) and len({a.size for a in arrays}) == 1


@contextlib.contextmanager
def complete_file(path: str) -> Iterator[BinaryIO]:
    """
    Yield a binary file that becomes ``path`` once complete (:func:`files.replacing`).

    An OSError (a full disk, at a write or at the ``fsync``) is raised again
    with ``filename`` = ``path``; ``path`` is then as it was before.
    """
    try:
        with files.replacing(path) as fh:
            yield fh
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or one_line(exc), path) from None


def write_failure(exc: OSError) -> str:
    """Return the one-line message of a failed figure write: ``cannot write 'FILE': why``."""
    where = f' {exc.filename!r}' if exc.filename else ''
    return f'cannot write{where}: {exc.strerror or one_line(exc)}'


def write_data(out_dir: str, name: str, data: Data,
               units: Optional[Dict[str, str]] = None) -> list:
    """
    Write each part of ``data`` as ``<name>_<part>.csv`` or ``.npz``; return the paths.

    The CSV header and the ``.npz`` ``units`` array name each column's unit (``units``,
    default :data:`UNITS`).
    """
    import os
    paths = []
    for part, columns in data.items():
        stem = os.path.join(out_dir, f'{name}_{part}')
        if is_table(columns):
            header = ', '.join(f'{c} [{unit(c, units)}]' for c in columns)
            table = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
            with complete_file(stem + '.csv') as fh:
                np.savetxt(fh, table, delimiter=',', header=header, fmt='%.17g')
            paths.append(stem + '.csv')
        else:
            labels = np.array([f'{c} [{unit(c, units)}]' for c in columns])
            with complete_file(stem + '.npz') as fh:
                np.savez_compressed(fh, units=labels,
                                    **{c: np.asarray(v) for c, v in columns.items()})
            paths.append(stem + '.npz')
    return paths


def save_figure(plt: Any, fig: Any, out_dir: str, name: str, formats: Sequence[str],
                dpi: int) -> List[str]:
    """
    Save ``fig`` as ``<name>.<fmt>`` for every format (reproducible PDF/SVG), close it.

    Each file complete or not at all (:func:`complete_file`).
    """
    import os
    files = []
    try:
        for fmt in formats:
            path = os.path.join(out_dir, f'{name}.{fmt}')
            with complete_file(path) as fh:
                fig.savefig(fh, format=fmt, dpi=dpi if fmt == 'png' else None,
                            metadata={'Date': None} if fmt in ('pdf', 'svg') else None)
            files.append(path)
    finally:
        plt.close(fig)
    return files
