"""
Issue 11's last pending behaviour, driven with the real ``ros2`` tools: fails today.

A terminal's Ctrl-C of ``ros2 launch`` (SIGINT to the whole process group): launch
forwards a second SIGINT to the nodes, which then print a KeyboardInterrupt traceback
in ``destroy_node`` and exit -2.  The fix (a shutdown guard in the nodes' ``main()``,
launch's OnProcessExit) is the hardening work; once it has landed this test moves into
``test_ros2cli.py`` and this file is deleted.  The rest of issue 11 is tested there
(``TestIssue11``).
"""

import pytest
from ros2cli_env import assert_stopped_cleanly, ros2_tools, start_launch

pytestmark = [pytest.mark.ros, pytest.mark.slow]

__all__ = ['ros2_tools']  # the session fixture, imported for pytest


def test_launch_stopped_by_terminal_ctrl_c(ros2_tools):
    """Ctrl-C in the terminal of ``ros2 launch``: SIGINT to the whole group, exit 0."""
    launch, pids = start_launch(ros2_tools, 'alpha:=0.4', 'phi:=0.12')
    try:
        launch.interrupt_group()
        assert_stopped_cleanly(launch, list(pids.values()), 'Ctrl-C (SIGINT to the group)')
    finally:
        launch.kill()
