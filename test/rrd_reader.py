"""
Read a Rerun .rrd back for the tests (rerun.chunk.RrdReader; there is no rr.dataframe).

:func:`read_rrd` returns an :class:`Rrd` with the entity paths, their
timelines, and per-entity component columns in file order (later rows
win in the viewer's latest-at queries, so :meth:`Rrd.latest` keeps the last
row per time).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import subprocess
import sys
from typing import Dict, List, Optional, Tuple

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader


@dataclass
class Column:
    """All rows of one component of one entity: times per timeline and values."""

    times: Dict[str, List[float]] = field(default_factory=dict)
    values: List[object] = field(default_factory=list)
    static: bool = False


@dataclass
class Rrd:
    """Contents of a recording store of an .rrd file."""

    entities: Dict[str, Dict[str, Column]]
    timelines: Dict[str, set]
    blueprints: int
    application_id: str

    def column(self, entity: str, component: str) -> Column:
        """Return the column ``component`` (e.g. 'Scalars:scalars') of ``entity``."""
        return self.entities[_norm(entity)][component]

    def scalars(self, entity: str, timeline: str = 'sim_time') -> Tuple[np.ndarray, np.ndarray]:
        """Return (times, values) of a Scalars entity on ``timeline``, in file order."""
        col = self.column(entity, 'Scalars:scalars')
        values = np.array([v[0] if v else np.nan for v in col.values], dtype=float)
        return np.array(col.times[timeline], dtype=float), values

    def latest(self, entity: str, component: str,
               timeline: str = 'sim_time') -> Tuple[np.ndarray, List[object]]:
        """Return sorted times and the last-logged value at each time (latest-at semantics)."""
        col = self.column(entity, component)
        last: Dict[float, object] = {}
        for t, v in zip(col.times[timeline], col.values):
            last[t] = v
        times = np.array(sorted(last))
        return times, [last[t] for t in times]

    def static_value(self, entity: str, component: str) -> object:
        """Return the last static value of a component."""
        col = self.column(entity, component)
        assert col.static, f'{entity} {component} is not static'
        return col.values[-1]


def _norm(path: str) -> str:
    return '/' + path.strip('/')


def _to_seconds(array: pa.Array) -> List[float]:
    if pa.types.is_duration(array.type) or pa.types.is_timestamp(array.type):
        return [v / 1e9 for v in array.cast(pa.int64()).to_pylist()]
    return [float(v) for v in array.to_pylist()]


def read_rrd(path: str, store_index: int = 0) -> Rrd:
    """Read the recording store number ``store_index`` of ``path``."""
    reader = RrdReader(path)
    recordings = reader.recordings()
    store = recordings[store_index]
    entities: Dict[str, Dict[str, Column]] = {}
    timelines: Dict[str, set] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        entity = _norm(chunk.entity_path)
        names = chunk.timeline_names
        timelines.setdefault(entity, set()).update(names)
        times = {name: _to_seconds(batch.column(name)) for name in names}
        comps = entities.setdefault(entity, {})
        for name in batch.schema.names:
            if name in names or name.startswith('rerun.controls'):
                continue
            col = comps.setdefault(name, Column())
            col.static = chunk.is_static
            col.values.extend(batch.column(name).to_pylist())
            for tl, values in times.items():
                col.times.setdefault(tl, []).extend(values)
    return Rrd(entities=entities, timelines=timelines, blueprints=len(reader.blueprints()),
               application_id=store.application_id)


def verify(path: str) -> subprocess.CompletedProcess:
    """Run ``rerun rrd verify path`` with the venv's rerun; return the completed process."""
    rerun = [sys.executable, '-m', 'rerun']
    return subprocess.run(rerun + ['rrd', 'verify', str(path)], capture_output=True,
                          text=True, timeout=120)


def text_log(rrd: Rrd, entity: str = '/events') -> List[str]:
    """Return the texts of a TextLog entity."""
    return [str(v[0]) if isinstance(v, list) else str(v)
            for v in rrd.column(entity, 'TextLog:text').values]


def positions(values: List[object]) -> np.ndarray:
    """Return Points2D positions of single-point rows as an (N, 2) array."""
    return np.array([v[0] for v in values], dtype=float)


def first_or_none(values: List[object]) -> Optional[object]:
    """Return the first element of a list value, or None."""
    return values[0] if values else None
