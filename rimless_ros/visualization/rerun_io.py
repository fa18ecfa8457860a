"""
Rerun plumbing shared by the live logger and the paper's figures.

Where a recording goes (a writable ``.rrd`` path, a viewer URL; one-line
:class:`RecordingPathError` otherwise), and the Arrow fast path for batches of
equal-length 2D line strips.
"""

from __future__ import annotations

import math
import os
from typing import Any, Optional

import numpy as np
import pyarrow as pa
import rerun as rr

from rimless_ros.core.reporting import one_line

DEFAULT_GRPC_URL = 'rerun+http://127.0.0.1:9876/proxy'
"""The local viewer (Rerun's default port, loopback only)."""

_STRIP2D_TYPE = rr.components.LineStrip2DBatch._ARROW_DATATYPE


class RecordingPathError(ValueError):
    """An .rrd target that cannot be written (one-line message naming the path)."""


def check_rrd_path(target: Any) -> str:
    """
    Return ``target`` as a writable .rrd path; raise :class:`RecordingPathError` if not.

    Refused: no path, a name not ending in .rrd, an existing directory, a
    missing or non-writable parent directory, an existing non-writable file.
    """
    if not isinstance(target, (str, os.PathLike)) or not os.fspath(target):
        raise RecordingPathError(f'rerun mode file needs a target .rrd path, got {target!r}')
    path = os.fspath(target)
    if not str(path).endswith('.rrd'):
        raise RecordingPathError(f'rerun target must end in .rrd, got {path!r}')
    if os.path.isdir(path):
        raise RecordingPathError(f'rerun target {path!r} is a directory, not a .rrd file')
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise RecordingPathError(f'rerun target directory does not exist: {parent!r}')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecordingPathError(f'rerun target directory is not writable: {parent!r}')
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise RecordingPathError(f'rerun target {path!r} exists and is not writable')
    return path


def save_recording(rec: rr.RecordingStream, path: str, blueprint: Any = None) -> None:
    """
    Stream ``rec`` to the .rrd file ``path`` (:func:`check_rrd_path` first).

    Rerun reports a file it cannot create as a RuntimeError (e.g. 'Failed to
    create file: ...'); it is raised as a one-line :class:`RecordingPathError`.
    """
    path = check_rrd_path(path)
    try:
        rec.save(path, default_blueprint=blueprint)
    except (RuntimeError, OSError) as exc:
        text = str(exc).strip().splitlines()
        raise RecordingPathError(f'cannot write rerun target {path!r}: '
                                 f'{one_line(text[0]) if text else type(exc).__name__}') \
            from None


def check_grpc_url(target: Optional[str]) -> str:
    """Return the viewer URL ``target`` (default :data:`DEFAULT_GRPC_URL`); ValueError if bad."""
    url = DEFAULT_GRPC_URL if target in (None, '') else str(target)
    if not url.startswith(('rerun://', 'rerun+http://', 'rerun+https://')) or not url.endswith(
            '/proxy'):
        raise ValueError('rerun grpc target must look like rerun+http://127.0.0.1:9876/proxy '
                         f'(scheme rerun://, rerun+http:// or rerun+https://, path /proxy), '
                         f'got {url!r}')
    return url


def strips_array(points: np.ndarray) -> pa.Array:
    """
    Return equal-length 2D line strips (S, P, 2) as the Arrow array of LineStrip2D.

    Rerun's own numpy path builds the offsets in a Python loop over strips;
    with P fixed the offsets are an arange, so this keeps the batch path
    vectorized (the dominant cost of a flush otherwise).
    """
    points = np.ascontiguousarray(points, dtype=np.float32)
    count, per = points.shape[0], points.shape[1]
    value_type = _STRIP2D_TYPE.value_type
    flat = pa.array(points.reshape(-1), type=value_type.value_type)
    inner = pa.FixedSizeListArray.from_arrays(flat, type=value_type)
    offsets = pa.array(np.arange(0, (count + 1) * per, per, dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=_STRIP2D_TYPE)


def log_scalar(rec: rr.RecordingStream, path: str, value: Any) -> None:
    """Log ``value`` as a scalar on ``path`` unless it is None or not finite (no point)."""
    if value is not None and math.isfinite(float(value)):
        rec.log(path, rr.Scalars(float(value)))
