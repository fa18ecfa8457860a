"""
The ``rimless record`` node: raw subscriptions whose CDR bytes go into a bag.

A topic is subscribed when it shows up in the ROS graph (polled every
:data:`GRAPH_POLL_PERIOD` s), with a QoS adapted to its publishers
(reliable/transient_local only if all of them offer it), so late-joining
transient_local history (``/rimless/impact``, ``/rimless/status``) is
recorded too.  The bag is any object with the :class:`BagSink` methods
(:class:`rimless_ros.bags.writer.BagWriter`); this module knows nothing of
rosbags.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any, Callable, Dict, Optional, Protocol, Sequence, Set

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from rimless_ros.output.reporting import missing_dependency
from rimless_ros.ros import topics
from rimless_ros.ros.parameter_guard import guard_parameter_services

SUBSCRIPTION_DEPTH = 1000
"""keep_last depth of every recorder subscription: absorbs bursts (transient_local
history of 1000 impacts, fast simulation) while the bag is written."""

GRAPH_POLL_PERIOD = 0.2
"""[s] How often the ROS graph is checked for new topics to record."""

INFINITE_NS = 2 ** 63 - 1
"""rmw's "infinite" duration [ns]."""


class BagSink(Protocol):
    """What the node needs of a bag (:class:`rimless_ros.bags.writer.BagWriter`)."""

    def type_hash(self, msgtype: str) -> Optional[str]:
        """Return the RIHS01 hash of the bag's definition of ``msgtype`` (None: none)."""

    def add_topic(self, topic: str, msgtype: str,
                  offered_qos: Sequence[Dict[str, Any]] = ()) -> None:
        """Register ``topic``; ``offered_qos``: one dict per publisher profile."""

    def write(self, topic: str, data: bytes, timestamp_ns: Optional[int] = None) -> int:
        """Write serialized CDR ``data`` with the receive time; return the log time [ns]."""


def message_class(msgtype: str) -> Any:
    """Import the rclpy message class of 'pkg/msg/Type'."""
    pkg, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def offered_qos(profile: QoSProfile, default_depth: int) -> Dict[str, Any]:
    """
    Return a publisher's discovered QoS as bag QoS fields (``BagWriter.add_topic``).

    Keys: ``depth``, ``reliable``, ``transient_local``, ``liveliness`` and the
    durations ``deadline_ns``, ``lifespan_ns``, ``lease_ns`` (infinite =
    2**63 - 1).  Discovery carries no history depth: ``default_depth`` then.
    """
    liveliness = int(profile.liveliness.value)
    return {
        'depth': profile.depth if profile.depth > 0 else default_depth,
        'reliable': profile.reliability == ReliabilityPolicy.RELIABLE,
        'transient_local': profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
        'liveliness': liveliness if liveliness in (0, 1, 3, 4, 5) else 1,
        'deadline_ns': _ns(profile.deadline), 'lifespan_ns': _ns(profile.lifespan),
        'lease_ns': _ns(profile.liveliness_lease_duration),
    }


def _ns(duration: Any) -> int:
    """Nanoseconds of an rclpy Duration (rmw infinite -> 2**63 - 1)."""
    ns = int(getattr(duration, 'nanoseconds', 0))
    return ns if ns > 0 else INFINITE_NS


def _stderr_warning(text: str) -> None:
    sys.stderr.write(f'rimless_record: warning: {text}\n')


class RecorderNode(Node):
    """
    Node ``rimless_record``: raw subscriptions written to a :class:`BagSink`.

    ``topics`` None records :data:`rimless_ros.ros.topics.BY_NAME` and every
    ``/rimless/analysis/*`` topic; ``steps`` stops (:attr:`done`) after that
    many valid impacts: those that pass the analyzer's input rules
    (:func:`rimless_ros.ros.inputs.decode_impact`) and, once a valid
    ``/rimless/status`` has named the run (``run_id``), belong to that run.
    Every message is written to the bag; only the count is selective, so
    foreign junk cannot end a recording early.  ``warn(text)`` reports a
    topic that cannot be recorded (once per topic).
    """

    def __init__(self, bag: BagSink, topics_to_record: Optional[Sequence[str]] = None,
                 steps: Optional[int] = None,
                 warn: Callable[[str], None] = _stderr_warning) -> None:
        """Create the node and start polling the graph."""
        super().__init__('rimless_record')
        self.bag = bag
        self.explicit = list(topics_to_record) if topics_to_record is not None else None
        self.steps = steps
        self.impacts = 0
        self.run_id: Optional[int] = None
        """The run named by the latest valid /rimless/status (None: not known yet)."""
        self.done = False
        self.draining = False
        self.last_impact_time: Optional[float] = None
        self._warn_text = warn
        self._recorded: Dict[str, Any] = {}
        self._warned: Set[str] = set()
        # A foreign client's malformed parameter request (an unknown type code) would
        # raise inside rclpy's parameter service and end the recording: answer it.
        guard_parameter_services(self)
        self.create_timer(GRAPH_POLL_PERIOD, self.poll_graph)

    def wanted(self, topic: str) -> bool:
        """Return whether ``topic`` is to be recorded."""
        if self.explicit is not None:
            return topic in self.explicit
        return topic in topics.BY_NAME or topic.startswith(topics.ANALYSIS_PREFIX)

    def poll_graph(self) -> None:
        """Subscribe to wanted topics that appeared in the graph."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or not self.wanted(topic):
                continue
            spec = topics.BY_NAME.get(topic)
            expected = spec.msgtype if spec is not None else None
            msgtype = expected if expected in types else (types[0] if types else None)
            if msgtype is None or (expected is not None and msgtype != expected):
                self._warn(topic, f'{topic}: type {types} is not {expected}; not recorded')
                continue
            want_hash = self.bag.type_hash(msgtype)
            if want_hash is None:
                self._warn(topic, f'{topic}: no message definition for {msgtype}; '
                                  'not recorded')
                continue
            try:
                cls = message_class(msgtype)
            except ImportError as exc:
                if not missing_dependency(exc):
                    raise
                self._warn(topic, f'{topic}: cannot import {msgtype}; not recorded')
                continue
            except (AttributeError, ValueError):
                self._warn(topic, f'{topic}: cannot import {msgtype}; not recorded')
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if infos:
                self._subscribe(topic, msgtype, cls, infos, want_hash)

    def _warn(self, topic: str, text: str) -> None:
        if topic not in self._warned:
            self._warned.add(topic)
            self._warn_text(text)

    def _subscribe(self, topic: str, msgtype: str, cls: Any, infos: Sequence[Any],
                   want_hash: str) -> None:
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                      for i in infos)
        qos = QoSProfile(depth=SUBSCRIPTION_DEPTH)
        qos.reliability = (ReliabilityPolicy.RELIABLE if reliable
                           else ReliabilityPolicy.BEST_EFFORT)
        qos.durability = (DurabilityPolicy.TRANSIENT_LOCAL if latched
                          else DurabilityPolicy.VOLATILE)
        for info in infos:
            have = str(getattr(info, 'topic_type_hash', '') or '')
            if have.startswith('RIHS01_') and have != want_hash:
                self._warn(topic, f'{topic}: publisher {info.node_name} has type hash {have}, '
                                  f'the bag definition of {msgtype} has {want_hash}')
        spec = topics.BY_NAME.get(topic)
        offered = [offered_qos(i.qos_profile, spec.depth if spec else 10) for i in infos]
        # Publishers that agree on reliability and durability: one profile is enough.
        if len({(o['reliable'], o['transient_local']) for o in offered}) == 1:
            offered = offered[:1]
        self.bag.add_topic(topic, msgtype, offered)
        self._recorded[topic] = self.create_subscription(
            cls, topic, lambda data, t=topic: self.on_message(t, data), qos, raw=True)

    def on_message(self, topic: str, data: bytes) -> None:
        """
        Write one serialized message with its receive time.

        After the ``steps``-th impact (sim time t_N), later impacts are
        dropped but ``/joint_states`` is still written until a sample stamped
        t >= t_N arrives (:attr:`done`): reliable topics are delivered
        independently, so samples of the last stance may arrive after its
        impact.  :attr:`draining` tells that the limit is reached.
        """
        if self.done:
            return
        # Impacts are counted on the history (from the run's first impact) when it is
        # recorded, else on the latest topic: each impact once.
        counted = (topics.IMPACT_HISTORY.name if topics.IMPACT_HISTORY.name in self._recorded
                   else topics.IMPACT.name)
        if topic in (topics.IMPACT.name, topics.IMPACT_HISTORY.name):
            if self.draining:
                return
            self.bag.write(topic, data)
            if topic != counted:
                return
            record = _valid_impact(data)
            if record is None or (self.run_id is not None and record.run_id != self.run_id):
                return  # refused by the analyzer's rules, or another run's
            self.impacts += 1
            if self.steps is not None and self.impacts >= self.steps:
                self.last_impact_time = float(record.impact.time)
                self.draining = True
                self.done = topics.JOINT_STATES.name not in self._recorded
            return
        self.bag.write(topic, data)
        if topic == topics.STATUS.name:
            self.run_id = _status_run_id(data, self.run_id)
        if self.draining and topic == topics.JOINT_STATES.name:
            stamp = _joint_state_time(data)
            if stamp is None or stamp >= self.last_impact_time:
                self.done = True


def _valid_impact(data: bytes) -> Optional[Any]:
    """Return the ImpactRecord of a serialized impact if the analyzer accepts it, else None."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from rimless_ros.ros import inputs
    try:
        return inputs.decode_impact(deserialize_message(data, JointState))
    except inputs.InputError:
        return None
    except Exception:  # noqa: B902 - bytes that do not even deserialize: not an impact
        return None


def _status_run_id(data: bytes, previous: Optional[int]) -> Optional[int]:
    """Return the run_id of a serialized valid /rimless/status (``previous`` if none)."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from rclpy.serialization import deserialize_message

    from rimless_ros.ros import inputs
    try:
        status = inputs.decode_status(deserialize_message(data, DiagnosticStatus))
    except Exception:  # noqa: B902 - refused (InputError) or undecodable: keep the run
        return previous
    text = status.get('run_id', '')
    return int(float(text)) if text not in ('', None) else previous


def _joint_state_time(data: bytes) -> Optional[float]:
    """Return the header stamp [s] of a serialized /joint_states message (None: malformed)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from rimless_ros.ros import wire
    try:
        return wire.stamp_to_seconds(deserialize_message(data, JointState).header.stamp)
    except Exception:  # noqa: B902
        return None
