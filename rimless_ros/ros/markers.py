"""
The wheel for RViz2 and Foxglove: a ``visualization_msgs/MarkerArray`` on ``/rimless/markers``.

Frame :data:`FRAME` (``world``): x horizontal downhill, z up, y = z x x out of
the wheel's plane (the wheel moves in y = 0), the frame of the model
(:func:`rimless_ros.model.hybrid.initial_foot`, :func:`rimless_ros.model.hybrid.next_foot`):
the first stance's hub is at the origin and the slope is drawn, falling by
phi.  Set it as RViz2's Fixed Frame (Foxglove: the 3D panel's display frame);
no TF is needed because every marker is in that frame.

What is drawn (namespace: content), one message with every marker each time
(fixed ids: a new message replaces the old markers):

* ``spokes``: the n = floor(2 pi / alpha) spokes of
  :func:`rimless_ros.model.geometry.wheel_geometry`, hub -> end, length l;
* ``stance_leg``: the stance leg (k = 0, hub -> stance foot), wider and red;
* ``marker_spoke``: the body-fixed marker spoke (shows the rolling);
* ``hub``: the point mass at foot + l (sin(theta), cos(theta));
* ``ground``: the terrain, a polyline through the kept footholds, reaching
  :data:`GROUND_REACH` leg lengths before the first and beyond the current foot;
* ``footholds``: the feet of the last :data:`MAX_FOOTHOLDS` stances;
* ``hub_path``: the hub's arcs of the last :data:`HUB_PATH_STANCES` stances
  (exact: on the circle of radius l about each stance's foot) and of the stance
  in progress.

:class:`WheelTrack` and :func:`wheel_primitives` are pure (no ROS): the
stances a simulator goes through -> :class:`Primitive` lists; :func:`marker_array`
turns them into messages; :class:`MarkerPublisher` is the simulator's handle
(latched, depth 1, at most :data:`MARKER_RATE` messages per wall second, none while
nobody subscribes).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import functools
import math
from typing import Any, Deque, List, Optional, Sequence, Tuple

import numpy as np

from rimless_ros.model.geometry import hub_position, spoke_count, wheel_geometry
from rimless_ros.ros import topics
from rimless_ros.ros import wire
from rimless_ros.ros.wheel_tf import tf_frames, TfPublisher

FRAME = 'world'
"""frame_id of every marker: x horizontal downhill, z up [m] (the model's world frame)."""

MARKER_RATE = 25.0
"""Most /rimless/markers messages per second of wall time (steady clock), whatever
real_time_factor is: a viewer needs no more, and the cost stays bounded at rtf 0."""

MAX_FOOTHOLDS = 64
"""Footholds (stances) kept for the ground and the foothold markers (64 steps: tens of l)."""

HUB_PATH_STANCES = 16
"""Stances whose hub arcs are drawn (bounds the message: <= 17 * 16 points)."""

POINT_CACHE = 4096
"""geometry_msgs/Point messages kept for reuse: the footholds and finished hub arcs repeat in
every message until they leave the track, and building a Point costs more than a lookup."""

HUB_PATH_POINTS_PER_STANCE = 16
"""Points per hub arc (the arc is smooth)."""

GROUND_REACH = 4.0
"""The ground is drawn this many leg lengths before the first and beyond the current foot."""

Color = Tuple[float, float, float, float]
Point = Tuple[float, float]


@dataclass(frozen=True)
class Primitive:
    """
    One marker in the wheel's plane: kind, points (x, z) [m] in :data:`FRAME`, size, color.

    ``kind``: ``line_list`` (point pairs), ``line_strip``, ``sphere_list``;
    ``size``: line width or sphere diameter [m]; ``color``: RGBA in [0, 1].
    """

    ns: str
    kind: str
    points: Tuple[Point, ...]
    size: float
    color: Color


@dataclass(frozen=True)
class StanceView:
    """The part of a :class:`rimless_ros.model.hybrid.Stance` the drawing needs."""

    foot_x: float
    foot_z: float
    alpha: float
    phi: float
    leg_length: float
    theta0: float
    wheel_offset: float


def stance_view(stance: Any) -> StanceView:
    """Return the :class:`StanceView` of a hybrid-model stance (its foot and parameters)."""
    p = stance.params
    return StanceView(float(stance.foot_x), float(stance.foot_z), p.alpha, p.phi, p.leg_length,
                      float(stance.theta0), float(stance.wheel_offset))


def hub_arc(view: StanceView, theta_end: float) -> List[Point]:
    """Return the hub's arc from theta0 to ``theta_end`` [rad]: on the circle l about the foot."""
    theta = np.linspace(view.theta0, theta_end, HUB_PATH_POINTS_PER_STANCE)
    hub = hub_position(view.foot_x, view.foot_z, theta, view.leg_length)
    return [(float(x), float(z)) for x, z in hub]


class WheelTrack:
    """
    The stances of one run as the markers see them: footholds, hub arcs, present state.

    :meth:`start` begins a run, :meth:`enter` a new stance (after an impact),
    :meth:`at` sets the present (sim time and the stance's theta); all bounded.
    """

    def __init__(self) -> None:
        """Start empty: nothing to draw before :meth:`start`."""
        self.footholds: Deque[Tuple[float, float, float]] = deque(maxlen=MAX_FOOTHOLDS)
        self.arcs: Deque[List[Point]] = deque(maxlen=HUB_PATH_STANCES)
        self.current: Optional[StanceView] = None
        self.theta_end = 0.0
        self._stance: Any = None
        self._present: Optional[Tuple[float, float]] = (0.0, 0.0)  # (theta, wheel), or None
        self.time = 0.0

    def start(self, stance: Any) -> None:
        """Forget the run so far; ``stance`` (its first) is the present, at its start."""
        self.footholds.clear()
        self.arcs.clear()
        self.current = None
        self.enter(stance)

    def enter(self, stance: Any) -> None:
        """Begin ``stance`` (a hybrid Stance); the one in progress ends at its theta_end."""
        view = stance_view(stance)
        if self.current is not None:
            self.arcs.append(hub_arc(self.current, self.theta_end))
        self.current = view
        self.theta_end = float(stance.theta_end)
        self.footholds.append((view.foot_x, view.foot_z, view.phi))
        self._present = (view.theta0, view.theta0 + view.wheel_offset)
        self.time = float(stance.t0)
        self._stance = stance

    def restart(self, stance: Any) -> None:
        """Go on with ``stance``, the one in progress restarted part-way (a push): same foot."""
        self.theta_end = float(stance.theta_end)
        self._stance = stance
        self._present = None

    def at(self, time: float) -> None:
        """Set the present to sim time ``time`` [s] of the current stance (clipped to it)."""
        self.time = float(time)
        self._present = None  # evaluated when drawn (:attr:`theta`), not at every tick

    def _joint(self) -> Tuple[float, float]:
        if self._present is None:
            theta, wheel, _ = self._stance.sample_joint(np.array([self.time]))
            self._present = (float(np.atleast_1d(theta)[0]), float(np.atleast_1d(wheel)[0]))
        return self._present

    @property
    def theta(self) -> float:
        """Return the stance angle theta [rad] at :attr:`time` (from the vertical)."""
        return self._joint()[0]

    @property
    def wheel(self) -> float:
        """Return the wheel's body rotation [rad] at :attr:`time` (the ``wheel`` joint)."""
        return self._joint()[1]


def ground_points(footholds: Sequence[Tuple[float, float, float]], leg_length: float,
                  reach: float = GROUND_REACH) -> List[Point]:
    """
    Return the ground polyline: back along the first slope, the footholds, ahead along the last.

    ``footholds``: (x, z, phi) of each kept stance's foot [m, m, rad], oldest first.
    """
    x0, z0, phi0 = footholds[0]
    x1, z1, phi1 = footholds[-1]
    back = reach * leg_length
    pts = [(x0 - back * math.cos(phi0), z0 + back * math.sin(phi0))]
    pts += [(x, z) for x, z, _ in footholds]
    pts.append((x1 + back * math.cos(phi1), z1 - back * math.sin(phi1)))
    return pts


SPOKE_COLOR: Color = (0.55, 0.55, 0.6, 1.0)
STANCE_COLOR: Color = (0.85, 0.15, 0.1, 1.0)
MARK_COLOR: Color = (0.1, 0.45, 0.85, 1.0)
HUB_COLOR: Color = (0.1, 0.1, 0.1, 1.0)
GROUND_COLOR: Color = (0.35, 0.25, 0.15, 1.0)
FOOT_COLOR: Color = (0.9, 0.6, 0.0, 1.0)
PATH_COLOR: Color = (0.2, 0.6, 0.2, 0.8)


def wheel_primitives(track: WheelTrack) -> List[Primitive]:
    """
    Return the markers of the present state of ``track`` (empty before its first stance).

    Sizes scale with the leg length l: line widths l / 50 (stance leg l / 25),
    hub diameter l / 8, foothold diameter l / 20.
    """
    view = track.current
    if view is None:
        return []
    ell = view.leg_length
    n = spoke_count(view.alpha)
    one = np.ones(1)
    geo = wheel_geometry(np.array([track.theta]), np.array([track.wheel]), view.foot_x * one,
                         view.foot_z * one, view.alpha * one, ell * one, n)
    hub = (float(geo['hub_x'][0]), float(geo['hub_z'][0]))
    spokes: List[Point] = []
    for x, z in zip(geo['end_x'][0].tolist(), geo['end_z'][0].tolist()):
        spokes += [hub, (x, z)]
    stance_end = (float(geo['end_x'][0, 0]), float(geo['end_z'][0, 0]))
    mark_end = (float(geo['mark_x'][0]), float(geo['mark_z'][0]))
    path: List[Point] = [p for arc in track.arcs for p in arc]
    path += hub_arc(view, track.theta)
    return [
        Primitive('spokes', 'line_list', tuple(spokes), ell / 50.0, SPOKE_COLOR),
        Primitive('stance_leg', 'line_list', (hub, stance_end), ell / 25.0, STANCE_COLOR),
        Primitive('marker_spoke', 'line_list', (hub, mark_end), ell / 40.0, MARK_COLOR),
        Primitive('hub', 'sphere_list', (hub,), ell / 8.0, HUB_COLOR),
        Primitive('ground', 'line_strip', tuple(ground_points(track.footholds, ell)),
                  ell / 50.0, GROUND_COLOR),
        Primitive('footholds', 'sphere_list', tuple((x, z) for x, z, _ in track.footholds),
                  ell / 20.0, FOOT_COLOR),
        Primitive('hub_path', 'line_strip', tuple(path), ell / 100.0, PATH_COLOR),
    ]


@functools.lru_cache(maxsize=POINT_CACHE)
def point_message(x: float, z: float) -> Any:
    """Return geometry_msgs/Point(x, 0, z) (cached: shared by messages, never modified)."""
    from geometry_msgs.msg import Point as PointMsg
    return PointMsg(x=x, y=0.0, z=z)


def marker_array(primitives: Sequence[Primitive], stamp_sec: int, stamp_nanosec: int,
                 frame_id: str = FRAME) -> Any:
    """
    Return the visualization_msgs/MarkerArray of ``primitives`` (one Marker each, id 0).

    Points (x, z) become geometry_msgs/Point(x, 0, z); the pose is the identity,
    ``lifetime`` 0 (kept until replaced), action ADD.
    """
    from visualization_msgs.msg import Marker, MarkerArray
    kinds = {'line_list': Marker.LINE_LIST, 'line_strip': Marker.LINE_STRIP,
             'sphere_list': Marker.SPHERE_LIST}
    out = MarkerArray()
    for prim in primitives:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp.sec = stamp_sec
        m.header.stamp.nanosec = stamp_nanosec
        m.ns = prim.ns
        m.id = 0
        m.type = kinds[prim.kind]
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = float(prim.size)
        m.color.r, m.color.g, m.color.b, m.color.a = prim.color
        m.points = [point_message(x, z) for x, z in prim.points]
        out.markers.append(m)
    return out


class MarkerPublisher:
    """
    The simulator's marker output: latched ``/rimless/markers`` at <= :data:`MARKER_RATE` Hz.

    Calls: :meth:`start` with a run's first stance, :meth:`enter` with each new
    stance (after its impact), :meth:`at` with the sim time reached, and
    :meth:`tick` at every tick of the simulator's timer (also while paused or
    stopped).  A tick publishes only when the state has changed and 1 / rate s
    of wall time have passed since the last message, so the last message
    (latched) is the present also after the run stops or pauses.  No timer of
    its own: every timer costs rclpy's executor two more wake-ups per period,
    and the present changes only at the simulator's ticks anyway.  Where
    ``visualization_msgs`` is not installed the node logs it once and publishes
    nothing; where ``tf2_msgs`` is (a distro install), /tf and robot_description
    too (:mod:`rimless_ros.ros.wheel_tf`).
    """

    def __init__(self, node: Any, rate: float = MARKER_RATE) -> None:
        """Create the latched publisher on ``node``; at most ``rate`` messages per wall second."""
        self.track = WheelTrack()
        self._dirty = False
        self._period = 1.0 / rate
        self._next = -math.inf  # steady time [s] from which the next message may go
        try:
            from visualization_msgs.msg import MarkerArray
        except ImportError:
            self._pub = None
            node.get_logger().info(
                f'visualization_msgs is not installed: no {topics.MARKERS.name} for RViz2 '
                '/ Foxglove (pip install ros-visualization-msgs, or the distro package)')
            return
        self._pub = node.create_publisher(MarkerArray, topics.MARKERS.name,
                                          topics.MARKERS.qos())
        self._tf = TfPublisher(node)

    def start(self, stance: Any) -> None:
        """Begin a run at its first ``stance``."""
        self.track.start(stance)
        self._dirty = True

    def enter(self, stance: Any) -> None:
        """Begin ``stance`` (the one after an impact)."""
        self.track.enter(stance)
        self._dirty = True

    def at(self, time: float) -> None:
        """Record that sim time reached ``time`` [s] (in the current stance)."""
        self.track.at(time)
        self._dirty = True

    def tick(self, now: float) -> None:
        """Publish the present if it is due at steady time ``now`` [s] (:meth:`publish`)."""
        if now >= self._next and self.publish():
            self._next = now + self._period

    def publish(self) -> bool:
        """
        Publish the present if it changed since the last message; return whether it did.

        Nothing is built while no subscription matches (no viewer, no recorder): the
        state stays marked as changed, so a viewer that joins gets the present at
        the next tick (and the latched, older message at once).
        """
        if self._pub is None or not self._dirty or not self._pub.get_subscription_count():
            return False
        self._dirty = False
        track, view = self.track, self.track.current
        sec, nanosec = wire.seconds_to_stamp_fields(track.time)
        self._pub.publish(marker_array(wheel_primitives(track), sec, nanosec))
        if self._tf.available and view is not None:
            frames = tf_frames(view.foot_x, view.foot_z, track.theta, track.wheel,
                               view.leg_length, FRAME)
            self._tf.publish(frames, view.alpha, view.leg_length, sec, nanosec)
        return True
