"""
rimless_ros: simulation and stability analysis of the passive rimless wheel.

The physics follows F. Asano, "Stability Principle Underlying Passive Dynamic
Walking of Rimless Wheel" (equation numbers in docstrings refer to it).  The
modules :mod:`rimless_ros.core.params`, :mod:`rimless_ros.core.hybrid`,
:mod:`rimless_ros.core.theory` and :mod:`rimless_ros.core.step_analysis` import no ROS.
"""

__version__ = '0.1.0'
