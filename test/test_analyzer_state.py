"""The analyzer node's rules without ROS (ros/analyzer_state.py)."""

import json
import math

import pytest

from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.model import simulation
from rimless_ros.model.params import WheelParams
from rimless_ros.ros import analyzer_state as state


def test_settings_take_only_their_parameters_and_are_checked():
    s = state.Settings.of({'noise_floor': 1e-9, 'abs_noise_floor': 1e-12,
                           'energy_publish_rate': 100.0, 'rerun': 'off'})
    assert s == state.Settings(1e-9, 1e-12, 100.0)
    assert state.settings_error(s) is None
    changed = s.with_values([('noise_floor', 0.5), ('use_sim_time', True)])
    assert changed == state.Settings(0.5, 1e-12, 100.0) and s.rel_floor == 1e-9
    assert 'noise_floor must be a double in [0, 0.001], got 0.5' in state.settings_error(changed)
    assert 'abs_noise_floor' in state.settings_error(s.with_values([('abs_noise_floor', 0.0)]))
    bad_rate = s.with_values([('energy_publish_rate', math.inf)])
    assert 'energy_publish_rate' in state.settings_error(bad_rate)


def test_startup_errors_name_the_value():
    assert state.startup_error('off', '') is None
    assert "got 'bogus'" in state.startup_error('bogus', 'x.rrd')
    assert 'rerun_path' in state.startup_error('file', '')


def test_energy_throttle_publishes_the_latest_once_per_period():
    th = state.EnergyThrottle(rate=10.0)
    assert th.take_due(0.0) is None  # nothing offered
    th.offer(state.EnergyPair(1.0, 2.0))
    th.offer(state.EnergyPair(3.0, 4.0))
    assert th.take_due(0.0) == state.EnergyPair(3.0, 4.0)  # the latest
    th.offer(state.EnergyPair(5.0, 6.0))
    assert th.take_due(0.05) is None  # the period is 1 / 10 Hz = 0.1 s
    assert th.take_due(0.1) == state.EnergyPair(5.0, 6.0)
    th.offer(state.EnergyPair(7.0, 8.0))
    assert th.take_due(5.0) is not None  # after a quiet spell: one, no burst
    th.offer(state.EnergyPair(7.0, 8.0))
    assert th.take_due(5.05) is None
    th.set_rate(0.0)
    assert th.take_due(10.0) is None  # rate 0: the node publishes every sample itself


def _records(run_id, n):
    sim = simulation.simulate(WheelParams(math.pi / 6, 0.1), 'linear', n)
    return [ImpactRecord(impact=i, mass=1.0, leg_length=1.0, gravity=9.81, model='linear',
                         run_id=run_id) for i in sim.impacts]


def test_run_filter_holds_back_unannounced_runs_and_counts_the_refused():
    f = state.RunFilter()
    ours, new, junk = _records(7, 3), _records(8, 2), _records(666, 2)
    assert all(f.admit(r) for r in ours)  # no status yet: everything passes
    assert f.announce(7) == []
    assert not f.admit(junk[0]) and not f.admit(new[0]) and not f.admit(junk[1])
    assert f.admit(ours[2])
    # The status of run 8 arrives after its first impact: released in order; junk refused.
    assert f.announce(8) == [new[0]]
    assert f.foreign == 2
    assert f.admit(new[1]) and not f.held


def test_run_filter_is_bounded():
    f = state.RunFilter()
    f.announce(1)
    junk = _records(2, 1)[0]
    for _ in range(state.MAX_HELD + 5):
        f.admit(junk)
    assert len(f.held) == state.MAX_HELD and f.foreign == 5
    assert f.announce(3) == [] and f.foreign == state.MAX_HELD + 5


def test_counters_report_the_dropped_impacts_and_the_run_loss():
    """Drops of junk publishers are counted; those before an analysed record are run loss."""
    from rimless_ros.analysis.sample_loss import GridLossDetector
    from rimless_ros.ros.inputs import INPUT_KEYS
    from rimless_ros.ros.joint_state_buffer import JointStateBuffer
    counters = state.Counters()
    gid = {'implementation_identifier': 'rmw_fastrtps_cpp', 'data': b'\x07' * 16}
    steps = [counters.gaps.take({'publication_sequence_number': s, 'publisher_gid': gid})
             for s in (1, 2, 6)]
    assert steps == [0, 0, 3]
    record = _records(7, 3)[2]
    text = counters.on_run_drop(steps[-1], record)
    assert text.startswith('3 impact records of the analysed run were dropped before step 3 of '
                           'run 7') and 'real data loss' in text
    counters.gaps.take({'publication_sequence_number': 9})  # no gid (Jazzy): not checked
    values = dict(state.counter_values(counters, JointStateBuffer(), dict.fromkeys(INPUT_KEYS, 0),
                                       GridLossDetector(), 0, state.RunFilter(), 100.0))
    assert {k: values[k] for k in ('impacts_dropped', 'run_impacts_dropped',
                                   'impact_publishers_forgotten', 'impacts_unchecked')} == {
        'impacts_dropped': '3', 'run_impacts_dropped': '3', 'impact_publishers_forgotten': '0',
        'impacts_unchecked': '1'}


def test_summaries_json_is_strict_with_the_reason():
    rows = [{'segment': 0, 'theta_dot_minus_last': 1e300 * 1e300, 'q_bar_est': math.nan,
             'alpha': 0.5}]
    text = state.summaries_json(rows)
    assert 'NaN' not in text and 'Infinity' not in text
    got = json.loads(text)[0]
    assert got['theta_dot_minus_last'] is None and got['q_bar_est'] is None
    assert got['alpha'] == 0.5
    assert set(got['not_finite']) == {'theta_dot_minus_last', 'q_bar_est'}
    assert 'inf' in got['not_finite']['theta_dot_minus_last']


@pytest.mark.parametrize('status,run_id', [({'run_id': '42'}, 42), ({}, None),
                                           ({'run_id': 'abc'}, None)])
def test_status_run_id(status, run_id):
    assert state.status_run_id(status) == run_id
