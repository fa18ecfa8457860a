"""
Record the rimless topics to a rosbag2 (MCAP) bag, and analyze a bag offline.

``rimless record --out BAG [--duration S] [--steps N] [--topics T ...]``
    An rclpy node with *raw* subscriptions: the serialized CDR bytes go
    straight into a rosbag2 directory (``metadata.yaml`` + ``BAG.mcap``),
    stamped with the receive time, with the type names, the message
    definitions (rosbags typestore) and the publishers' offered QoS profiles,
    so that ``ros2 bag play`` re-offers ``/rimless/impact`` as transient_local.

``rimless replay BAG --rrd out.rrd [--json]``
    Reads a bag (a rosbag2 directory in MCAP or sqlite3 storage, or a bare
    ``.mcap`` / ``.db3`` file; recorded by us or by ``ros2 bag record``) in
    log-time order, decodes it with the bag's own message definitions and
    :mod:`rimless_ros.ros.wire`, and feeds the same
    :class:`rimless_ros.core.pipeline.AnalysisPipeline` the live analyzer uses,
    with a :class:`rimless_ros.visualization.rerun_logger.RerunLogger` as sink.

The physics lives in :mod:`rimless_ros.core.step_analysis` / :mod:`rimless_ros.core.pipeline`;
this module is glue: bag I/O, the recorder node and the command line.  See
``docs/bags.md`` for the layout, the JSON keys and how bad bags are handled.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import importlib
import math
import os
from pathlib import Path
import sys
import time
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

from rimless_ros.cli.main import finite_float, positive_int, UsageError
from rimless_ros.ros import topics
from rimless_ros.ros import wire


BAG_VERSION = 8
"""rosbag2 metadata version written: 8 is read by Jazzy and by Kilted (9 only by Kilted)."""

CHUNK_FLUSH_PERIOD = 1.0
"""[s] The recorder closes the current MCAP chunk at least this often, so that a
recorder killed without a chance to finalize (SIGKILL, power loss) loses at most
about this much data: replay reads the complete chunks of such a file."""


TOPIC_SPECS = topics.BY_NAME
"""The simulator's topics, recorded by default (plus ``/rimless/analysis/*``)."""

SUBSCRIPTION_DEPTH = 1000
"""keep_last depth of every recorder subscription: absorbs bursts (transient_local
history of 1000 impacts, fast simulation) while the bag is written."""


class BagError(UsageError):
    """A bag cannot be read or written; reported as one line with exit status 2."""


def default_typestore() -> Any:
    """
    Return the rosbags typestore of the newest ROS 2 distro rosbags knows (>= Jazzy).

    Kilted's and Jazzy's definitions of the standard messages used here are
    identical (same RIHS01 type hashes), so either store writes definitions
    that both distros accept; the recorder also checks each topic's hash
    against the one announced in the ROS graph.
    """
    from rosbags.typesys import get_typestore, Stores
    for name in ('ROS2_KILTED', 'ROS2_JAZZY'):
        store = getattr(Stores, name, None)
        if store is not None:
            return get_typestore(store)
    raise BagError('rosbags has no ROS 2 Jazzy/Kilted typestore; rosbags >= 0.10 is needed')


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------

def qos_to_rosbags(depth: int, reliable: bool, transient_local: bool,
                   liveliness: int = 1, deadline_ns: int = 2 ** 63 - 1,
                   lifespan_ns: int = 2 ** 63 - 1,
                   lease_ns: int = 2 ** 63 - 1) -> Any:
    """
    Build a rosbags ``Qos`` (keep_last ``depth``) for ``offered_qos_profiles``.

    Durations are in ns; 2**63 - 1 is rmw's "infinite", written as
    sec 9223372036, nsec 854775807 like ``ros2 bag record`` does.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)

    def qtime(ns: int) -> Any:
        return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)
    return Qos(history=QosHistory.KEEP_LAST, depth=int(depth),
               reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               durability=(QosDurability.TRANSIENT_LOCAL if transient_local
                           else QosDurability.VOLATILE),
               deadline=qtime(deadline_ns), lifespan=qtime(lifespan_ns),
               liveliness=QosLiveliness(liveliness),
               liveliness_lease_duration=qtime(lease_ns),
               avoid_ros_namespace_conventions=False)


def spec_qos(topic: str) -> Any:
    """Return the contract's offered QoS of ``topic`` (reliable keep_last 10 if unknown)."""
    spec = TOPIC_SPECS.get(topic, topics.TopicSpec(topic, '', 10))
    return qos_to_rosbags(spec.depth, True, spec.transient_local)


class BagWriter:
    """
    A rosbag2 bag in MCAP storage, written with rosbags; topics are added lazily.

    Log timestamps are made strictly increasing (a tie is moved by 1 ns) so
    that every reader, whatever its tie-breaking, replays the receive order.
    """

    def __init__(self, path: str, typestore: Optional[Any] = None,
                 custom_data: Optional[Dict[str, str]] = None) -> None:
        """Create the bag directory ``path`` (must not exist) and open it for writing."""
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{path!r} exists already; not overwriting (choose another --out)')
        parent = self.path.parent
        if not parent.is_dir():
            raise BagError(f'cannot create bag {path!r}: directory {str(parent)!r} '
                           'does not exist')
        self.typestore = typestore if typestore is not None else default_typestore()
        try:
            self._writer = Writer(self.path, version=BAG_VERSION,
                                  storage_plugin=StoragePlugin.MCAP)
            for key, value in (custom_data or {}).items():
                self._writer.set_custom_data(key, value)
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise BagError(f'cannot create bag {path!r}: {exc}') from None
        self._connections: Dict[str, Any] = {}
        self.counts: Dict[str, int] = {}
        self._last_ns = -1
        self._last_flush = time.monotonic()
        self.closed = False

    @property
    def mcap_path(self) -> Path:
        """Path of the ``.mcap`` storage file inside the bag directory."""
        return self.path / f'{self.path.name}.mcap'

    def has_topic(self, topic: str) -> bool:
        """Return whether ``topic`` has a connection in the bag."""
        return topic in self._connections

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Any] = ()) -> None:
        """Register ``topic`` with its type (definition from the typestore) and offered QoS."""
        if topic in self._connections:
            return
        if msgtype not in self.typestore.fielddefs:
            raise BagError(f'message type {msgtype!r} of topic {topic!r} is not in the '
                           'rosbags typestore')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self.typestore,
            offered_qos_profiles=list(offered_qos) or [spec_qos(topic)])
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, timestamp_ns: Optional[int] = None) -> int:
        """Write serialized CDR ``data`` on ``topic``; return the log time used [ns]."""
        stamp = time.time_ns() if timestamp_ns is None else int(timestamp_ns)
        stamp = max(stamp, self._last_ns + 1)
        self._last_ns = stamp
        self._writer.write(self._connections[topic], stamp, data)
        self.counts[topic] += 1
        return stamp

    def flush_chunk(self, force: bool = False) -> None:
        """
        Close the pending MCAP chunk if :data:`CHUNK_FLUSH_PERIOD` has passed.

        rosbags keeps up to 1 MiB of messages in memory before writing a chunk;
        closing chunks regularly bounds what a hard kill can lose.  Uses the
        storage's ``close_chunk`` when it has one (rosbags' MCAP writer).
        """
        now = time.monotonic()
        if not force and now - self._last_flush < CHUNK_FLUSH_PERIOD:
            return
        self._last_flush = now
        storage = getattr(self._writer, 'storage', None)
        chunk = getattr(storage, 'chunk', None)
        close_chunk = getattr(storage, 'close_chunk', None)
        if close_chunk is not None and chunk is not None and getattr(chunk, 'msgs', None):
            close_chunk()
            bio = getattr(storage, 'bio', None)
            if bio is not None:
                bio.flush()

    def close(self) -> None:
        """Finalize: MCAP summary and footer, then ``metadata.yaml`` (idempotent)."""
        if self.closed:
            return
        self.closed = True
        self._writer.close()


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------

@dataclass
class BagMessage:
    """One message of a bag: topic, type name, log time [ns] and decoded message."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


@dataclass
class BagContents:
    """What a bag holds, before reading its messages."""

    path: str
    storage: str
    topics: Dict[str, Tuple[str, int]]
    """topic -> (type name, message count from the bag's metadata; -1 = unknown)."""
    message_count: int
    """Total messages per the metadata (-1 when unknown, e.g. a truncated file)."""
    truncated: bool = False
    warnings: List[str] = field(default_factory=list)


MCAP_MAGIC = b'\x89MCAP0\r\n'
SQLITE_MAGIC = b'SQLite format 3\x00'


def _sniff(path: Path) -> str:
    """Return 'mcap', 'sqlite3' or '' from the first bytes of a file."""
    try:
        with path.open('rb') as fh:
            head = fh.read(16)
    except OSError as exc:
        raise BagError(f'cannot read {str(path)!r}: {exc.strerror}') from None
    if head.startswith(MCAP_MAGIC):
        return 'mcap'
    if head.startswith(SQLITE_MAGIC):
        return 'sqlite3'
    return ''


def _storage_files(path: Path) -> Tuple[Optional[Path], str]:
    """
    Resolve a bag path to what rosbags opens: (path for AnyReader or None, storage).

    A directory with ``metadata.yaml`` is opened as a rosbag2 bag.  A directory
    without it (a recorder killed before finalizing) falls back to its single
    ``.mcap`` file.  A bare file is recognized by its magic bytes.
    """
    if not path.exists():
        raise BagError(f'bag {str(path)!r} does not exist')
    if path.is_dir():
        meta = path / 'metadata.yaml'
        if meta.is_file():
            storage = ''
            # rosbags parses the YAML; here we only peek at the storage plugin name.
            text = meta.read_text(errors='replace')
            for line in text.splitlines():
                if 'storage_identifier:' in line:
                    storage = line.split(':', 1)[1].strip()
            return path, storage or 'unknown'
        mcaps = sorted(path.glob('*.mcap'))
        if len(mcaps) == 1:
            return mcaps[0], 'mcap'
        raise BagError(f'{str(path)!r} is not a rosbag2 bag: no metadata.yaml '
                       f'(and {len(mcaps)} .mcap files)')
    kind = _sniff(path)
    if not kind:
        raise BagError(f'{str(path)!r} is not a bag: neither MCAP nor sqlite3 '
                       '(expected a rosbag2 directory, a .mcap or a .db3 file)')
    return path, kind


def _bare_path(path: Path, kind: str) -> Path:
    """Give a bare file the suffix of its content (rosbags picks the storage by suffix)."""
    want = '.mcap' if kind == 'mcap' else '.db3'
    if path.is_dir() or path.suffix == want:
        return path
    import tempfile
    link = Path(tempfile.mkdtemp(prefix='rimless-bag-')) / f'bag{want}'
    link.symlink_to(path.resolve())
    return link


class BagReader:
    """
    Read a bag in log-time order with its own message definitions.

    Uses rosbags' AnyReader (rosbag2 directory in MCAP/sqlite3 storage, bare
    ``.mcap``/``.db3``).  An MCAP file without a valid footer/summary (a
    truncated or unfinalized recording) is read sequentially with the
    ``mcap`` library instead: every complete chunk is read, the rest is
    dropped with a warning (:attr:`BagContents.truncated`).
    """

    def __init__(self, path: str, topics: Optional[Sequence[str]] = None) -> None:
        """Open ``path`` (raises :class:`BagError` with a one-line reason)."""
        self.path = Path(path)
        self.wanted = set(topics) if topics is not None else None
        target, storage = _storage_files(self.path)
        self._reader: Any = None
        self._fallback: Optional[Path] = None
        self._schema_names: Dict[int, str] = {}
        self._link: Optional[Path] = None
        self.contents = BagContents(path=str(path), storage=storage, topics={},
                                    message_count=-1)
        self._open(target, storage)

    def _open(self, target: Path, storage: str) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.rosbag2 import ReaderError
        from rosbags.serde import SerdeError
        from rosbags.typesys import TypesysError
        errors = (AnyReaderError, ReaderError, SerdeError, TypesysError, OSError, ValueError,
                  KeyError, TypeError, AssertionError, IndexError, UnicodeDecodeError)
        opened = _bare_path(target, storage) if storage in ('mcap', 'sqlite3') else target
        if opened != target:
            self._link = opened
        try:
            reader = AnyReader([opened], default_typestore=default_typestore())
            reader.open()
        except errors as exc:
            reason = _reason(exc)
            mcap_file = self._mcap_of(target)
            if mcap_file is not None and _sniff(mcap_file) == 'mcap' and _looks_truncated(
                    mcap_file):
                self._open_truncated(mcap_file, reason)
                return
            self.close()
            raise BagError(f'cannot read bag {str(self.path)!r}: {reason}') from None
        self._reader = reader
        topics: Dict[str, Tuple[str, int]] = {}
        for conn in reader.connections:
            msgtype, count = topics.get(conn.topic, (conn.msgtype, 0))
            topics[conn.topic] = (msgtype, count + int(conn.msgcount))
        self.contents.topics = topics
        self.contents.message_count = int(reader.message_count)

    @staticmethod
    def _mcap_of(target: Path) -> Optional[Path]:
        if target.is_dir():
            mcaps = sorted(target.glob('*.mcap'))
            return mcaps[0] if len(mcaps) == 1 else None
        return target

    def _open_truncated(self, mcap_file: Path, reason: str) -> None:
        self._fallback = mcap_file
        self.contents.truncated = True
        self.contents.storage = 'mcap'
        self.contents.warnings.append(
            f'{str(mcap_file)!r} is truncated or was not finalized ({reason}); '
            'analyzing the readable prefix (complete chunks only)')
        # Topic list: a first pass over the readable records (schemas, channels).
        channels: Dict[str, Tuple[str, int]] = {}
        for record in _mcap_records(mcap_file, self.contents.warnings, quiet=True):
            kind = type(record).__name__
            if kind == 'Channel':
                channels[record.topic] = (self._schema_names.get(record.schema_id, ''), -1)
            elif kind == 'Schema':
                self._schema_names[record.id] = record.name
        self.contents.topics = channels

    def __enter__(self) -> 'BagReader':
        """Return self (the bag is opened by the constructor)."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Close the bag."""
        self.close()

    def close(self) -> None:
        """Close the underlying reader."""
        if self._reader is not None:
            try:
                self._reader.close()
            except Exception:  # noqa: B902 - closing must not mask the real outcome
                pass
            self._reader = None
        if self._link is not None:
            # The suffix-giving symlink of a bare file (see _bare_path) and its directory.
            try:
                self._link.unlink()
                self._link.parent.rmdir()
            except OSError:
                pass
            self._link = None

    def total(self, topics: Sequence[str]) -> int:
        """Messages on ``topics`` per the metadata (-1 when unknown)."""
        counts = [self.contents.topics.get(t, ('', 0))[1] for t in topics]
        return -1 if any(c < 0 for c in counts) else sum(counts)

    def messages(self, topics: Sequence[str]) -> Iterator[BagMessage]:
        """Yield the decoded messages on ``topics`` in log-time order."""
        if self._fallback is not None:
            yield from self._messages_truncated(topics)
            return
        from rosbags.highlevel import AnyReaderError
        from rosbags.rosbag2 import ReaderError
        from rosbags.serde import SerdeError
        reader = self._reader
        conns = [c for c in reader.connections if c.topic in topics]
        if not conns:
            return
        try:
            for conn, stamp, raw in reader.messages(connections=conns):
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except (AnyReaderError, SerdeError) as exc:
                    self.contents.warnings.append(
                        f'undecodable message on {conn.topic} at log time {stamp} ns: '
                        f'{_reason(exc)}')
                    continue
                yield BagMessage(conn.topic, conn.msgtype, int(stamp), msg)
        except (ReaderError, AnyReaderError, OSError, ValueError, KeyError, IndexError,
                AssertionError) as exc:
            raise BagError(f'cannot read bag {str(self.path)!r}: {_reason(exc)}') from None

    def _messages_truncated(self, topics: Sequence[str]) -> Iterator[BagMessage]:
        """Sequential read of a footer-less MCAP; decode with its own schemas."""
        from rosbags.serde import SerdeError
        from rosbags.typesys import get_typestore, Stores, TypesysError
        schemas: Dict[int, Any] = {}
        channels: Dict[int, Tuple[str, str]] = {}
        store = get_typestore(Stores.EMPTY)
        registered: set = set()
        for record in _mcap_records(self._fallback, self.contents.warnings):
            kind = type(record).__name__
            if kind == 'Schema':
                schemas[record.id] = record
            elif kind == 'Channel':
                schema = schemas.get(record.schema_id)
                if schema is None or record.topic not in topics:
                    continue
                if schema.name not in registered:
                    try:
                        store.register(_types_from_schema(schema))
                    except (TypesysError, ValueError, AssertionError) as exc:
                        self.contents.warnings.append(
                            f'cannot parse the definition of {schema.name}: {_reason(exc)}')
                        continue
                    registered.add(schema.name)
                channels[record.id] = (record.topic, schema.name)
            elif kind == 'Message' and record.channel_id in channels:
                topic, msgtype = channels[record.channel_id]
                try:
                    msg = store.deserialize_cdr(record.data, msgtype)
                except SerdeError as exc:
                    self.contents.warnings.append(
                        f'undecodable message on {topic}: {_reason(exc)}')
                    continue
                yield BagMessage(topic, msgtype, int(record.log_time), msg)


def _types_from_schema(schema: Any) -> Dict[str, Any]:
    """Parse an MCAP ros2msg/ros2idl schema into rosbags type definitions."""
    from rosbags.typesys import get_types_from_idl, get_types_from_msg
    text = schema.data.decode() if isinstance(schema.data, bytes) else schema.data
    if schema.encoding == 'ros2msg':
        return get_types_from_msg(text, schema.name)
    sep = '=' * 80 + '\n'
    typs: Dict[str, Any] = {}
    if text.startswith(f'{sep}IDL: '):
        for part in text.split(sep)[1:]:
            typs.update(get_types_from_idl(part.split('\n', 1)[1]))
    else:
        typs.update(get_types_from_idl(text))
    return typs


def _mcap_records(path: Path, warnings: List[str], quiet: bool = False) -> Iterator[Any]:
    """Yield the records of an MCAP file up to the first unreadable one."""
    from mcap.stream_reader import StreamReader
    size = path.stat().st_size
    with path.open('rb') as fh:
        try:
            for record in StreamReader(fh, record_size_limit=2 ** 31).records:
                yield record
        except Exception as exc:  # noqa: B902 - any decoding failure ends the readable prefix
            # EndOfFile, struct.error, zstd/lz4 errors...: an incomplete record.
            if not quiet:
                detail = _reason(exc) if exc.args else type(exc).__name__
                warnings.append(f'stopped reading {str(path)!r} at byte {fh.tell()} of '
                                f'{size}: incomplete or corrupt record ({detail})')


def _looks_truncated(path: Path) -> bool:
    """Return whether an MCAP file lacks its closing magic (cut or not finalized)."""
    try:
        size = path.stat().st_size
        with path.open('rb') as fh:
            fh.seek(max(0, size - len(MCAP_MAGIC)))
            return fh.read() != MCAP_MAGIC
    except OSError:
        return False


def _reason(exc: BaseException) -> str:
    """One-line text of an exception (no traceback)."""
    text = ' '.join(str(a) for a in exc.args) if exc.args else type(exc).__name__
    return ' '.join(text.split()) or type(exc).__name__


# ---------------------------------------------------------------------------
# replay
# ---------------------------------------------------------------------------

REPLAY_TOPICS = (topics.JOINT_STATES.name, topics.IMPACT.name, topics.STATUS.name)
"""Topics replay decodes and feeds to the pipeline."""

REQUIRED_TOPIC = topics.IMPACT.name
"""The analysis needs the impacts (the return map of sec. IV); joint states are optional."""


@dataclass
class ReplayResult:
    """
    Outcome of :func:`replay_bag` (the ``--json`` summary is :meth:`summary`).

    ``analyses`` holds what ``AnalysisPipeline.on_impact`` returned for each
    impact (``ImpactAnalysis``, in order); ``segment_summaries`` is
    ``AnalysisPipeline.summaries()`` and ``final`` its last entry (the final
    estimates); ``step_gaps`` is the number of missing steps counted by the
    pipeline's analyzer (``StepAnalyzer.total_gap``).
    """

    bag: str
    storage: str
    truncated: bool
    messages: Dict[str, int]
    impacts: int
    joint_states: int
    statuses: int
    segments: int
    runs: int
    first_step: Optional[int]
    last_step: Optional[int]
    step_gaps: int
    analyses: List[Any]
    segment_summaries: List[Dict[str, Any]]
    final: Dict[str, Any]
    warnings: List[str]
    topics_in_bag: Dict[str, str]
    rrd: Optional[str] = None

    def summary(self) -> Dict[str, Any]:
        """Return the ``--json`` object (keys documented in docs/bags.md)."""
        return {
            'bag': self.bag, 'storage': self.storage, 'truncated': self.truncated,
            'rrd': self.rrd, 'messages': dict(self.messages),
            'messages_total': sum(self.messages.values()),
            'impacts': self.impacts, 'joint_states': self.joint_states,
            'statuses': self.statuses, 'segments': self.segments, 'runs': self.runs,
            'first_step': self.first_step, 'last_step': self.last_step,
            'step_gaps': self.step_gaps, 'final': _plain(self.final),
            'segment_summaries': _plain(self.segment_summaries),
            'topics_in_bag': dict(self.topics_in_bag), 'warnings': list(self.warnings),
        }


def _plain(value: Any) -> Any:
    """Convert dataclasses/numpy values of the pipeline's estimates to JSON-ready data."""
    import dataclasses
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _plain(dataclasses.asdict(value))
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, 'item') and not isinstance(value, (str, bytes)):
        try:
            value = value.item()
        except (TypeError, ValueError):
            return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def make_pipeline(sink: Any) -> Any:
    """Return ``rimless_ros.core.pipeline.AnalysisPipeline(sink=sink)`` (BagError if missing)."""
    try:
        module = importlib.import_module('rimless_ros.core.pipeline')
        cls = getattr(module, 'AnalysisPipeline')
    except (ImportError, AttributeError) as exc:
        raise BagError(f'the analysis pipeline is not available ({_reason(exc)})') from None
    return cls(sink=sink)


def _require_impacts(path: str, contents: BagContents) -> None:
    """Raise :class:`BagError` unless the bag has a JointState ``/rimless/impact`` topic."""
    impact_type = contents.topics.get(REQUIRED_TOPIC, ('', 0))[0]
    if REQUIRED_TOPIC in contents.topics and impact_type in ('', topics.MSG_JOINT_STATE):
        return
    listing = ', '.join(f'{t} ({ty})' for t, (ty, _) in sorted(contents.topics.items()))
    where = (f'the readable prefix of the truncated bag {path!r}' if contents.truncated
             else f'bag {path!r}')
    raise BagError(f'{where} has no {REQUIRED_TOPIC} ({topics.MSG_JOINT_STATE}) topic; '
                   f'it holds: {listing or "no topics"}')


def replay_bag(path: str, sink: Any = None, pipeline: Any = None,
               progress: Optional[Callable[[int, int], None]] = None) -> ReplayResult:
    """
    Feed a bag's messages to an analysis pipeline in log-time order.

    ``pipeline`` defaults to ``AnalysisPipeline(sink=sink)``; it receives
    ``on_joint_state(t, theta, wheel_rotation, theta_dot)`` ([s], [rad],
    [rad], [rad/s]), ``on_impact(record)`` and ``on_status(dict)`` exactly as
    the live analyzer does.  ``progress(done, total)`` is called now and then
    (total = -1 when the bag's metadata is unavailable).  Raises
    :class:`BagError` for an unreadable bag or one without impacts.
    """
    with BagReader(path) as reader:
        contents = reader.contents
        topics_in_bag = {t: ty for t, (ty, _) in contents.topics.items()}
        _require_impacts(path, contents)
        wanted = [t for t in REPLAY_TOPICS
                  if contents.topics.get(t, ('', 0))[0] in ('', TOPIC_SPECS[t].msgtype)]
        for topic in REPLAY_TOPICS:
            if topic not in wanted and topic in contents.topics:
                contents.warnings.append(
                    f'ignoring {topic}: type {contents.topics[topic][0]}, expected '
                    f'{TOPIC_SPECS[topic].msgtype}')
        if pipeline is None:
            pipeline = make_pipeline(sink)
        total = reader.total(wanted)
        counts = dict.fromkeys(wanted, 0)
        analyses: List[Any] = []
        n_impacts = n_joint = n_status = 0
        runs: set = set()
        first_step: Optional[int] = None
        last_step: Optional[int] = None
        bad = 0
        done = 0
        for item in reader.messages(wanted):
            done += 1
            counts[item.topic] += 1
            try:
                if item.topic == topics.JOINT_STATES.name:
                    sample = wire.parse_joint_state(item.msg)
                    if sample is not None:
                        n_joint += 1
                        pipeline.on_joint_state(*sample)
                elif item.topic == topics.IMPACT.name:
                    record = wire.parse_impact(item.msg)
                    n_impacts += 1
                    step = record.impact.step
                    runs.add(record.run_id)
                    first_step = step if first_step is None else first_step
                    last_step = step
                    out = pipeline.on_impact(record)
                    if out is not None:
                        analyses.append(out)
                else:
                    n_status += 1
                    pipeline.on_status(wire.parse_status(item.msg))
            except (wire.MessageFormatError, AttributeError, IndexError, TypeError,
                    ValueError) as exc:
                # A message of the right type but not our layout (another publisher).
                bad += 1
                if bad <= 3:
                    contents.warnings.append(f'skipped a malformed {item.topic} message at '
                                             f'log time {item.log_time_ns} ns: {_reason(exc)}')
            if progress is not None and (done % 2000 == 0):
                progress(done, total)
        if progress is not None:
            progress(done, total if total >= 0 else done)
        if bad > 3:
            contents.warnings.append(f'{bad} malformed messages skipped in total')
        if n_impacts == 0:
            what = 'the readable prefix of ' if contents.truncated else ''
            raise BagError(f'{what}bag {path!r} contains no decodable {REQUIRED_TOPIC} '
                           'messages; nothing to analyze')
        summaries = _plain(pipeline.summaries()) if hasattr(pipeline, 'summaries') else []
        # Steps missing from the impact stream, as the analyzer counts them
        # (StepAnalyzer.total_gap: the sum of the per-impact ``gap``).
        gaps = int(getattr(getattr(pipeline, 'analyzer', None), 'total_gap', 0))
        return ReplayResult(
            bag=str(path), storage=contents.storage, truncated=contents.truncated,
            messages=counts, impacts=n_impacts, joint_states=n_joint, statuses=n_status,
            segments=len(summaries), runs=len(runs), first_step=first_step,
            last_step=last_step, step_gaps=gaps, analyses=analyses,
            segment_summaries=summaries, final=summaries[-1] if summaries else {},
            warnings=contents.warnings, topics_in_bag=topics_in_bag)


class ProgressBar:
    """A one-line progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, label: str, stream: Any = None, enabled: bool = True) -> None:
        """Draw to ``stream`` (stderr); ``enabled=False`` draws nothing."""
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self._last = 0.0

    def __call__(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` messages (total < 0: unknown)."""
        if not self.enabled:
            return
        final = total >= 0 and done >= total
        now = time.monotonic()
        if not final and now - self._last < (0.2 if self.tty else 5.0):
            return
        self._last = now
        if total > 0:
            width = 30
            filled = int(width * min(done, total) / total)
            text = f'{self.label} [{"#" * filled}{"." * (width - filled)}] {done}/{total} msgs'
        else:
            text = f'{self.label} {done} msgs'
        self.stream.write(('\r' + text) if self.tty else (text + '\n'))
        if final and self.tty:
            self.stream.write('\n')
        self.stream.flush()


def configure_replay_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``rimless replay`` arguments."""
    parser.add_argument('bag', metavar='BAG',
                        help='rosbag2 directory (MCAP or sqlite3 storage), or a .mcap/.db3 file')
    parser.add_argument('--rrd', required=True, metavar='OUT.rrd',
                        help='Rerun recording to write (same entities as the live analyzer)')
    parser.add_argument('--json', action='store_true',
                        help='print a JSON summary (keys: docs/bags.md)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')


def run_replay(args: argparse.Namespace) -> int:
    """``rimless replay``: offline analysis of a bag into a Rerun recording."""
    rrd = Path(args.rrd)
    if rrd.suffix != '.rrd':
        raise UsageError(f'--rrd must end in .rrd, got {args.rrd!r}')
    if not rrd.parent.is_dir():
        raise UsageError(f'--rrd {args.rrd!r}: directory {str(rrd.parent)!r} does not exist')
    try:
        rerun_log = importlib.import_module('rimless_ros.visualization.rerun_logger')
    except ImportError as exc:
        raise BagError(f'Rerun logging is not available ({_reason(exc)})') from None
    try:
        rerun_log.check_rrd_path(str(rrd))  # a directory, an unwritable parent, ...
    except ValueError as exc:
        raise UsageError(f'--rrd: {exc}') from None
    # Check the bag before creating the recording, so a bad bag leaves no file behind.
    with BagReader(args.bag) as probe:
        _require_impacts(args.bag, probe.contents)
    try:
        sink = rerun_log.RerunLogger(mode='file', target=str(rrd))
    except (ValueError, OSError) as exc:
        # The logger refuses the target (or Rerun cannot create it): one line, exit 2.
        raise UsageError(f'--rrd: {exc}') from None
    ok = False
    try:
        result = replay_bag(args.bag, sink=sink,
                            progress=ProgressBar('replay', enabled=not args.quiet))
        ok = True
    finally:
        sink.close()
        if not ok:
            try:
                rrd.unlink()
            except OSError:
                pass
    result.rrd = str(rrd)
    for warning in result.warnings:
        sys.stderr.write(f'rimless replay: warning: {warning}\n')
    if args.json:
        from rimless_ros.cli.main import print_json
        print_json(result.summary())
    else:
        print(f'replayed {args.bag}: {result.impacts} impacts '
              f'(steps {result.first_step}..{result.last_step}), {result.joint_states} '
              f'joint states, {result.segments} segments -> {rrd}')
    return 0


# ---------------------------------------------------------------------------
# record
# ---------------------------------------------------------------------------

def _topic_name(text: str) -> str:
    """Argparse type: an absolute ROS topic name."""
    if not text.startswith('/') or any(c.isspace() for c in text) or text.endswith('/'):
        raise argparse.ArgumentTypeError(
            f'expected an absolute topic name such as /joint_states, got {text!r}')
    return text


def configure_record_parser(parser: argparse.ArgumentParser) -> None:
    """Add the ``rimless record`` arguments."""
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to create (must not exist)')
    parser.add_argument('--duration', type=finite_float, default=None, metavar='S',
                        help='stop after S seconds of wall-clock time')
    parser.add_argument('--steps', type=positive_int, default=None, metavar='N',
                        help=f'stop after N messages on {topics.IMPACT.name}')
    parser.add_argument('--topics', nargs='+', type=_topic_name, default=None, metavar='T',
                        help='topics to record (default: the simulator topics '
                             f'{", ".join(TOPIC_SPECS)} and {topics.ANALYSIS_PREFIX}*)')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')


def _message_class(msgtype: str) -> Any:
    """Import the rclpy message class of 'pkg/msg/Type'."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class Recorder:
    """
    The ``rimless record`` node: raw subscriptions written to a :class:`BagWriter`.

    A topic is subscribed when it shows up in the ROS graph, with a QoS
    adapted to its publishers (reliable/transient_local only if all of them
    offer it), so late-joining transient_local history (``/rimless/impact``,
    ``/rimless/status``) is recorded too.
    """

    def __init__(self, node: Any, bag: BagWriter, topics: Optional[Sequence[str]],
                 steps: Optional[int]) -> None:
        """Set up graph polling on ``node``; record ``topics`` (None = defaults)."""
        self.node = node
        self.bag = bag
        self.explicit = list(topics) if topics is not None else None
        self.steps = steps
        self.subscriptions: Dict[str, Any] = {}
        self.types: Dict[str, str] = {}
        self.impacts = 0
        self.done = False
        self.notes: List[str] = []
        self._warned: set = set()
        node.create_timer(0.2, self.poll_graph)

    def wanted(self, topic: str) -> bool:
        """Return whether ``topic`` is to be recorded."""
        if self.explicit is not None:
            return topic in self.explicit
        return topic in TOPIC_SPECS or topic.startswith(topics.ANALYSIS_PREFIX)

    def poll_graph(self) -> None:
        """Subscribe to wanted topics that appeared in the graph."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or not self.wanted(topic):
                continue
            expected = TOPIC_SPECS[topic].msgtype if topic in TOPIC_SPECS else None
            msgtype = expected if expected in types else (types[0] if types else None)
            if msgtype is None or (expected is not None and msgtype != expected):
                self._warn(topic, f'{topic}: type {types} is not {expected}; not recorded')
                continue
            if msgtype not in self.bag.typestore.fielddefs:
                self._warn(topic, f'{topic}: no message definition for {msgtype}; '
                                  'not recorded')
                continue
            try:
                cls = _message_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                self._warn(topic, f'{topic}: cannot import {msgtype}; not recorded')
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            self._subscribe(topic, msgtype, cls, infos)

    def _warn(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self.notes.append(text)
            sys.stderr.write(f'rimless record: warning: {text}\n')

    def _subscribe(self, topic: str, msgtype: str, cls: Any, infos: Sequence[Any]) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for i in infos)
        qos = QoSProfile(depth=SUBSCRIPTION_DEPTH)
        qos.reliability = (ReliabilityPolicy.RELIABLE if reliable
                           else ReliabilityPolicy.BEST_EFFORT)
        qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if latched
                          else DurabilityPolicy.VOLATILE)
        want_hash = self.bag.typestore.hash_rihs01(msgtype)
        for info in infos:
            have = str(getattr(info, 'topic_type_hash', '') or '')
            if have.startswith('RIHS01_') and have != want_hash:
                self._warn(topic, f'{topic}: publisher {info.node_name} has type hash {have}, '
                                  f'the bag definition of {msgtype} has {want_hash}')
        spec = TOPIC_SPECS.get(topic)
        offered = []
        for info in infos:
            q = info.qos_profile
            depth = q.depth if q.depth > 0 else (spec.depth if spec else 10)
            offered.append(qos_to_rosbags(
                depth, q.reliability == ReliabilityPolicy.RELIABLE,
                q.durability == DurabilityPolicy.TRANSIENT_LOCAL,
                liveliness=int(q.liveliness.value) if int(q.liveliness.value) in (0, 1, 3, 4, 5)
                else 1,
                deadline_ns=_ns(q.deadline), lifespan_ns=_ns(q.lifespan),
                lease_ns=_ns(q.liveliness_lease_duration)))
        self.types[topic] = msgtype
        self.bag.add_topic(topic, msgtype, offered[:1] if len(
            {(o.reliability, o.durability) for o in offered}) == 1 else offered)
        self.subscriptions[topic] = self.node.create_subscription(
            cls, topic, lambda data, t=topic: self.on_message(t, data), qos, raw=True)

    def on_message(self, topic: str, data: bytes) -> None:
        """Write one serialized message with its receive time."""
        if self.done:
            return
        self.bag.write(topic, data)
        if topic == topics.IMPACT.name:
            self.impacts += 1
            if self.steps is not None and self.impacts >= self.steps:
                self.done = True


def _ns(duration: Any) -> int:
    """Nanoseconds of an rclpy Duration (rmw infinite -> 2**63 - 1)."""
    ns = int(getattr(duration, 'nanoseconds', 0))
    return ns if ns > 0 else 2 ** 63 - 1


def _progress_line(counts: Dict[str, int], elapsed: float) -> str:
    parts = ', '.join(f'{t} {n}' for t, n in sorted(counts.items()))
    return f'recording {elapsed:6.1f} s: {parts or "waiting for publishers"}'


def run_record(args: argparse.Namespace) -> int:
    """``rimless record``: record the rimless topics to a rosbag2 MCAP bag."""
    if args.duration is not None and not args.duration > 0.0:
        raise UsageError(f'--duration must be in (0, inf) s, got {args.duration!r}')
    out = Path(args.out)
    if out.exists() or out.is_symlink():
        raise BagError(f'{args.out!r} exists already; not overwriting (choose another --out)')
    # Keep discovery on this host unless the user chose otherwise (team rule).
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from rimless_ros import __version__
    bag = BagWriter(args.out, custom_data={'recorder': f'rimless record {__version__}'})
    node = None
    stream = sys.stderr
    tty = stream.isatty()
    reason = 'interrupted'
    try:
        # Jazzy's rclpy.init is no context manager: init/try_shutdown by hand.
        rclpy.init(args=None)
        node = rclpy.create_node('rimless_record')
        recorder = Recorder(node, bag, args.topics, args.steps)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        start = time.monotonic()
        last_print = 0.0
        if not args.quiet:
            stream.write(f'rimless record: recording to {args.out} '
                         f'(ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")})\n')
            stream.flush()
        while True:
            if not rclpy.ok():
                break
            try:
                executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: B902 - see below
                # A SIGTERM/SIGINT shuts the context down, and spin_once may then
                # fail with an RCLError (e.g. creating its timeout timer) instead
                # of ExternalShutdownException; that is an interruption too.
                if rclpy.ok():
                    raise
                break
            now = time.monotonic()
            bag.flush_chunk()
            if recorder.done:
                reason = f'{recorder.impacts} impacts recorded'
                break
            if args.duration is not None and now - start >= args.duration:
                reason = f'{args.duration:g} s elapsed'
                break
            if not args.quiet and now - last_print >= (0.5 if tty else 5.0):
                last_print = now
                line = _progress_line(bag.counts, now - start)
                stream.write(('\r' + line + '\x1b[K') if tty else (line + '\n'))
                stream.flush()
    except (KeyboardInterrupt, ExternalShutdownException):
        reason = 'interrupted'
    finally:
        bag.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    if not args.quiet:
        if tty:
            stream.write('\n')
        stream.write(f'rimless record: {reason}; wrote {args.out}: '
                     f'{sum(bag.counts.values())} messages '
                     f'({", ".join(f"{t} {n}" for t, n in sorted(bag.counts.items()))})\n')
    return 0
