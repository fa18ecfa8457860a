"""
The environment of a ROS process: loopback-only by default, or multi-host (docs/network.md).

Loopback-only is the shipped Fast DDS profile ``config/fastdds_loopback.xml``:
no built-in transports, shared memory plus UDPv4 allowed on 127.0.0.1 only,
every locator and the initial peers on 127.0.0.1.  It is applied through
``FASTDDS_DEFAULT_PROFILES_FILE`` (Fast DDS 3.x; ``FASTRTPS_DEFAULT_PROFILES_FILE``
for Fast DDS 2.x, ROS 2 Jazzy) with ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``:
with ``LOCALHOST``, rmw_fastrtps replaces the profile's transports by its own
UDP transport on 0.0.0.0 (every interface), which is how issue 8's remote
static peer reached the simulator.

Multi-host drops the shipped profile and uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``
with optional ``ROS_STATIC_PEERS`` (the other hosts' addresses).

Pure: no rclpy import, nothing is changed in place.
"""

from __future__ import annotations

import importlib.metadata
import os
from typing import Dict, Iterable, Mapping, Optional

PACKAGE = 'rimless_ros'
PROFILE_FILE = 'fastdds_loopback.xml'
"""Name of the loopback profile in the package's ``config`` directory."""

PROFILE_VARS = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')
"""Fast DDS 3.x reads the first (and warns about the second); Fast DDS 2.x only the second."""

LOOPBACK_RANGE = 'SYSTEM_DEFAULT'
"""Discovery range with the profile: rmw_fastrtps then leaves its transports alone."""

MULTIHOST_RANGE = 'SUBNET'
"""Discovery range of the multi-host settings (multicast on the subnet + static peers)."""

# Variables that would make rmw_fastrtps or Fast DDS override the profile's transports:
# ROS_LOCALHOST_ONLY=1 (deprecated) turns the range into LOCALHOST, static peers are
# only added by rmw with LOCALHOST/SUBNET (and are meaningless on loopback), and
# FASTDDS_BUILTIN_TRANSPORTS selects built-in transports.
_LOOPBACK_DROPPED = ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS', 'FASTDDS_BUILTIN_TRANSPORTS')

_FAST_DDS_2_DISTROS = ('humble', 'iron', 'jazzy')


class ProfileNotFound(FileNotFoundError):
    """The shipped profile is neither in the package share dir nor in the source tree."""


def _source_tree_profile() -> str:
    """Return ``<source tree>/config/fastdds_loopback.xml`` (next to this package)."""
    here = os.path.dirname(os.path.abspath(__file__))
    return os.path.join(os.path.dirname(os.path.dirname(here)), 'config', PROFILE_FILE)


def _share_dir_profile() -> Optional[str]:
    """Return the profile in the ament share dir of the package, or None when not indexed."""
    try:
        from ament_index_python.packages import get_package_share_directory
        from ament_index_python.packages import PackageNotFoundError
    except ImportError:
        return None
    try:
        share = get_package_share_directory(PACKAGE)
    except (PackageNotFoundError, ValueError, LookupError):
        return None
    return os.path.join(share, 'config', PROFILE_FILE)


def profile_path() -> str:
    """
    Return the absolute path of the shipped loopback profile.

    The package share dir (``ros2 pkg prefix rimless_ros``/share/rimless_ros/config,
    a colcon or ``make venv`` install) comes first, then the source tree.
    Raises :class:`ProfileNotFound` naming both places when neither has it.
    """
    candidates = [path for path in (_share_dir_profile(), _source_tree_profile()) if path]
    for path in candidates:
        if os.path.isfile(path):
            return os.path.realpath(path)
    raise ProfileNotFound(f'{PROFILE_FILE} not found (looked in: {", ".join(candidates)})')


def _uses_fast_dds_2(env: Mapping[str, str]) -> bool:
    """Tell whether the ROS install has Fast DDS 2.x (which reads FASTRTPS_*), e.g. Jazzy."""
    distro = env.get('ROS_DISTRO', '').lower()
    if distro:
        return distro in _FAST_DDS_2_DISTROS
    for dist in ('ros-fastrtps', 'fastrtps'):  # PyPI wheels of the ROS packages
        try:
            importlib.metadata.version(dist)
            return True
        except importlib.metadata.PackageNotFoundError:
            continue
    return False


def _is_shipped_profile(path: Optional[str]) -> bool:
    """Tell whether ``path`` names a file called like the shipped profile (any install)."""
    return bool(path) and os.path.basename(path) == PROFILE_FILE


def ros_env(base_env: Mapping[str, str], multihost: bool = False,
            static_peers: Iterable[str] = ()) -> Dict[str, str]:
    """
    Return a copy of ``base_env`` set up for loopback-only or multi-host DDS.

    Loopback (default): ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp`` (the profile is
    Fast DDS XML), the profile file variables (see :data:`PROFILE_VARS`),
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT``; ``ROS_STATIC_PEERS``,
    ``ROS_LOCALHOST_ONLY`` and ``FASTDDS_BUILTIN_TRANSPORTS`` are removed.
    ``static_peers`` must be empty: a peer on another host is unreachable by design.

    Multi-host: the shipped profile is removed from the profile variables (a
    profile of the user's own is kept), ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``,
    and ``ROS_STATIC_PEERS`` = ``static_peers`` joined with ``;`` when given
    (else an existing ``ROS_STATIC_PEERS`` is kept).

    ``ROS_DOMAIN_ID`` is left alone in both cases.
    """
    env = dict(base_env)
    peers = [str(peer).strip() for peer in static_peers if str(peer).strip()]
    if not multihost:
        if peers:
            raise ValueError(f'static_peers={peers!r}: loopback-only DDS reaches no other host; '
                             'use multihost=True')
        path = profile_path()
        for key in _LOOPBACK_DROPPED:
            env.pop(key, None)
        env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
        env['FASTDDS_DEFAULT_PROFILES_FILE'] = path
        if _uses_fast_dds_2(env):
            env['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
        else:
            env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)  # Fast DDS 3 warns about it
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = LOOPBACK_RANGE
        return env
    for key in PROFILE_VARS:
        if _is_shipped_profile(env.get(key)):
            env.pop(key)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = MULTIHOST_RANGE
    env.pop('ROS_LOCALHOST_ONLY', None)
    if peers:
        env['ROS_STATIC_PEERS'] = ';'.join(peers)
    return env
