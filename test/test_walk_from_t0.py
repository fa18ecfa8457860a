"""
``rimless demo --rrd`` records the walk from t = 0, also on a loaded machine.

The simulator starts paused at sim time 0; the demo resumes it only once the
analyzer is subscribed and spinning (rimless_ros.ros.demo_driver).  Two busy
loops, started here and ended by PID, load the machine while the demo runs;
the .rrd must then hold the first joint-state sample at sim time 0, at the
start of a stance (theta = phi - alpha/2, the simulator's initial posture),
and the first impact at the time of the exact hybrid model.

On rough terrain (``--terrain-sigma``) every trial is recorded whole: the
demo pauses the simulator after each fall and resets only once the analyzer
has the trial's last sample (rimless_ros.ros.demo_driver.TerrainDriver), so
the samples of all trials form one grid from t = 0 without a gap, and each
trial's first sample is its first stance's at the first grid instant after
its reset, on the slopes the simulator draws for that trial.
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from rimless_ros.analysis.trial_stats import trial_terrain
from rimless_ros.model import hybrid, theory
from rimless_ros.model.params import WheelParams
from rimless_ros.ros.parameters import SIMULATOR_PARAMETERS

from ros_helpers import executable_command, NodeProcess
from rrd_reader import read_rrd

pytestmark = pytest.mark.ros

TIMEOUT = 180.0
STEPS = 5
ALPHA, PHI = math.pi / 6.0, 0.1
RATE = next(s.default for s in SIMULATOR_PARAMETERS if s.name == 'publish_rate')
"""[Hz of sim time] The simulator's joint-state rate (its default)."""


def _busy_loops(count):
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
            for _ in range(count)]


def _run_loaded(args, rrd):
    """Run ``rimless demo ARGS --rrd RRD`` beside two busy loops (ended by PID)."""
    loops = _busy_loops(2)
    try:
        with NodeProcess(executable_command('rimless') + ['demo'] + args + ['--rrd', rrd]) as proc:
            code = proc.wait(TIMEOUT)
        assert code == 0, proc.output()
    finally:
        for loop in loops:
            os.kill(loop.pid, 9)
            loop.wait()
    return read_rrd(rrd)


def test_demo_recording_starts_at_t0_on_a_loaded_machine(tmp_path):
    """First joint-state sample at sim time 0 and the first impact where the model has it."""
    data = _run_loaded(['--steps', str(STEPS), '--alpha', repr(ALPHA), '--phi', repr(PHI),
                        '--real-time-factor', '1'], str(tmp_path / 'demo.rrd'))
    times, theta = data.scalars('/plots/angle/theta')
    assert times.size > 0
    assert times.min() == 0.0, f'first joint-state sample at t = {times.min()} s'
    first = theta[times.argmin()]
    # The simulator starts a stance at theta = phi - alpha/2 (model.hybrid).
    assert first == pytest.approx(PHI - ALPHA / 2.0, abs=1e-9)
    impact = hybrid.HybridSimulator(WheelParams(alpha=ALPHA, phi=PHI), 'nonlinear').step()
    impact_times, _ = data.scalars('/stability/impact/theta_dot_minus')
    assert impact_times.size == STEPS
    # The first impact of the exact model (the simulator's own), to its event tolerance.
    assert impact_times.min() == pytest.approx(impact.time, abs=1e-9)
    # Every sample of the walk before it is there: the stance from t = 0 is complete.
    assert ((times >= 0.0) & (times < impact.time)).sum() >= math.floor(impact.time * RATE)


TRIALS = 3
SIGMA = 0.12
"""[rad] The terrain of the docs' recording (chain MFPT ~33 forward impacts per trial)."""


def _first_stance(trial):
    """Return the simulator of trial ``trial`` at its start (t = 0 of the run) in the core."""
    params = WheelParams(alpha=ALPHA, phi=PHI)
    return hybrid.HybridSimulator(params, 'nonlinear',
                                  theory.theta_dot_plus_eq(params, 'nonlinear'),
                                  terrain=trial_terrain(PHI, SIGMA, ALPHA, 0, trial))


def test_terrain_demo_records_every_trial_whole_on_a_loaded_machine(tmp_path):
    """Samples of all trials on one gap-free grid from t = 0; each trial starts at its reset."""
    data = _run_loaded(['--trials', str(TRIALS), '--terrain-sigma', repr(SIGMA),
                        '--alpha', repr(ALPHA), '--phi', repr(PHI)], str(tmp_path / 't.rrd'))
    times, theta = data.scalars('/plots/angle/theta')
    trial, _ = data.scalars('/plots/angle/theta', timeline='trial')
    dt = 1.0 / RATE
    assert times[0] == 0.0, f'first joint-state sample at t = {times[0]} s'
    # The sim time stands still from a fall's pause to the reset: one grid, no gap
    # (sim_time is stored in whole nanoseconds).
    np.testing.assert_allclose(np.diff(times), dt, rtol=0.0, atol=2e-9)
    assert sorted(set(trial.astype(int))) == list(range(TRIALS))
    assert np.all(np.diff(trial) >= 0)
    # The first stance of trial 0 starts at theta = phi_0 - alpha/2 on its own slope.
    sim0 = _first_stance(0)
    assert theta[0] == pytest.approx(sim0.stance.theta0, abs=1e-9)
    impact_times, _ = data.scalars('/stability/impact/theta_dot_minus')
    steps, _ = data.scalars('/stability/impact/theta_dot_minus', timeline='step')
    impact_trial, _ = data.scalars('/stability/impact/theta_dot_minus', timeline='trial')
    for k in range(TRIALS):
        sim = _first_stance(k)
        stance = sim.stance
        first_impact = sim.step()
        mine = (impact_trial == k) & (steps == 1)
        assert mine.sum() == 1, f'trial {k}: no first impact in the recording'
        # The run started one first-stance duration (the core's, from 0) before it.
        t_reset = float(impact_times[mine][0]) - first_impact.time
        t_first = times[trial == k].min()
        assert t_reset - 2e-9 <= t_first <= t_reset + dt + 2e-9, (k, t_reset, t_first)
        if k == 0:
            assert t_reset == pytest.approx(0.0, abs=2e-9)
        th, _, _ = stance.sample_joint(np.array([t_first - t_reset]))
        assert theta[times == t_first][-1] == pytest.approx(float(th[0]), abs=1e-7)
