"""
Session-wide safety net: keep every ROS process of the tests on this host.

Even a bare ``pytest`` (without ``make test``) gets localhost-only discovery
(forced, and ROS_STATIC_PEERS dropped), a random ROS domain for the session, a
private ROS log dir and an ament index that points at the running
interpreter's prefix.  ROS_DOMAIN_ID, ROS_LOG_DIR and AMENT_PREFIX_PATH are
kept when already set.  This runs at import time, i.e. before any test module
can import ``rclpy``; child processes inherit ``os.environ``.
"""

import os
import random
import sys
import tempfile

# Never let a test node discover (or be discovered by) other hosts.
if os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') not in ('LOCALHOST', 'OFF'):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 100)))
if not os.environ.get('ROS_LOG_DIR'):
    os.environ['ROS_LOG_DIR'] = tempfile.mkdtemp(prefix='rimless-roslog-')
if not os.environ.get('AMENT_PREFIX_PATH'):
    os.environ['AMENT_PREFIX_PATH'] = sys.prefix


def pytest_configure(config):
    """Register the project's markers (also listed in setup.cfg)."""
    config.addinivalue_line(
        'markers', 'ros: test starts ROS 2 nodes/processes (localhost discovery only)')
    config.addinivalue_line(
        'markers', 'slow: slow test (e.g. colcon build); deselect with -m "not slow"')


def pytest_report_header(config):
    """Show the ROS isolation settings in the pytest header."""
    keys = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_LOG_DIR',
            'AMENT_PREFIX_PATH')
    return ['ros env: ' + ' '.join('%s=%s' % (k, os.environ.get(k)) for k in keys)]
