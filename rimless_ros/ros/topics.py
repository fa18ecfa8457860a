"""
The topics of the rimless graph, with their message types and QoS: the one table.

Every publisher and subscriber of the package (simulator, analyzer, demo,
recorder, replay, tests) takes its topic name, type and QoS from here; the
table is documented in docs/ros.md (REP 2003 QoS for sensor and clock data,
transient_local for the impact history and the latched status).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Tuple


@dataclass(frozen=True)
class TopicSpec:
    """
    Name, type and offered QoS of one topic.

    ``depth`` and ``transient_local`` describe the publisher's profile; DDS
    discovery does not carry history/depth, so the recorder also writes them
    into the bag's ``offered_qos_profiles`` (what ``ros2 bag play`` re-offers).
    """

    name: str
    msgtype: str
    depth: int = 10
    transient_local: bool = False

    def qos(self) -> Any:
        """Return the rclpy QoSProfile: reliable, keep_last(depth), volatile or latched."""
        # Imported here, not at module top: the bag tools read this table
        # (names, types, depths) without needing a ROS runtime.
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        durability = (DurabilityPolicy.TRANSIENT_LOCAL if self.transient_local
                      else DurabilityPolicy.VOLATILE)
        return QoSProfile(depth=self.depth, history=HistoryPolicy.KEEP_LAST,
                          reliability=ReliabilityPolicy.RELIABLE, durability=durability)


MSG_JOINT_STATE = 'sensor_msgs/msg/JointState'
MSG_CLOCK = 'rosgraph_msgs/msg/Clock'
MSG_DIAGNOSTIC_STATUS = 'diagnostic_msgs/msg/DiagnosticStatus'
MSG_DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'
MSG_PARAMETER_EVENT = 'rcl_interfaces/msg/ParameterEvent'
MSG_FLOAT64 = 'std_msgs/msg/Float64'

JOINT_STATES = TopicSpec('/joint_states', MSG_JOINT_STATE, depth=100)
"""Samples of the stance on the sim-time grid.  Depth 100: with reliable delivery a
subscriber that stalls for up to depth / rate (1 s at 100 Hz) loses no sample."""

CLOCK = TopicSpec('/clock', MSG_CLOCK, depth=10)
"""Simulation time (``use_sim_time`` of the analyzer)."""

IMPACT = TopicSpec('/rimless/impact', MSG_JOINT_STATE, depth=1000, transient_local=True)
"""One labelled record per impact (docs/ros.md); the transient_local history lets a
restarted analyzer recover its estimates."""

STATUS = TopicSpec('/rimless/status', MSG_DIAGNOSTIC_STATUS, depth=1, transient_local=True)
"""The simulator's latched status (walking / at_rest / flight / paused, parameters)."""

DIAGNOSTICS = TopicSpec('/diagnostics', MSG_DIAGNOSTIC_ARRAY, depth=10)
"""Counters of both nodes (diagnostic_msgs, as ``diagnostic_aggregator`` expects)."""

PARAMETER_EVENTS = TopicSpec('/parameter_events', MSG_PARAMETER_EVENT, depth=1000)
"""rclpy's parameter events: recorded so that a bag shows every runtime change."""

ANALYSIS_PREFIX = '/rimless/analysis/'
"""Prefix of the analyzer's outputs."""

ANALYSIS_VALUES: Tuple[str, ...] = (
    'r_bar', 'q_bar', 'eigenvalue', 'step_period', 'step_error_minus', 'step_error_plus',
    'energy_linearized', 'energy_kinetic')
"""std_msgs/Float64 topics ``ANALYSIS_PREFIX + name`` of the analyzer."""

ANALYSIS: Dict[str, TopicSpec] = {
    name: TopicSpec(ANALYSIS_PREFIX + name, MSG_FLOAT64, depth=10) for name in ANALYSIS_VALUES}
"""Value name -> spec of the analyzer's Float64 outputs (reliable, keep_last 10)."""

ANALYSIS_SUMMARY = TopicSpec(ANALYSIS_PREFIX + 'summary', MSG_DIAGNOSTIC_STATUS, depth=10)
"""The analyzer's summary (theory next to the estimates)."""

TERRAIN_SLOPE = TopicSpec('/rimless/terrain/slope', MSG_FLOAT64, depth=100)
"""The analyzer's slope phi [rad] of every stance when it begins (rough terrain)."""

TRIALS = TopicSpec('/rimless/trials', MSG_DIAGNOSTIC_STATUS, depth=1, transient_local=True)
"""The analyzer's latched trial record: falls by mode, online MFPT vs the chain's."""

SIMULATOR_TOPICS: Tuple[TopicSpec, ...] = (JOINT_STATES, CLOCK, IMPACT, STATUS, DIAGNOSTICS,
                                           PARAMETER_EVENTS)
"""What ``rimless record`` records by default (plus ``ANALYSIS_PREFIX*``)."""

BY_NAME: Dict[str, TopicSpec] = {spec.name: spec for spec in SIMULATOR_TOPICS}
"""Topic name -> spec, for the recorder and replay."""
