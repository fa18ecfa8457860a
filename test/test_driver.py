"""
The simulator's driver loop (ros/driver.py) without DDS: samples, impacts, budget, max_steps.

The reference is a second :class:`HybridSimulator` stepped on its own (the exact
core), so impacts agree exactly; the grid is k / rate, its stamps k / rate
rounded to the nanosecond.
"""

import math

import numpy as np
import pytest
from rimless_ros.model import theory
from rimless_ros.model.hybrid import AT_REST, HybridSimulator
from rimless_ros.model.params import WheelParams
from rimless_ros.ros import driver
from rimless_ros.ros import wire
from rimless_ros.ros.sample_schedule import FIRST_BURST, SampleSchedule

PARAMS = WheelParams(alpha=0.45, phi=0.08)
RATE = 100.0


class Out:
    """What advance() hands over: (stance, k0, n) per sample batch, records per impact."""

    def __init__(self):
        self.samples = []
        self.records = []

    def sample(self, stance, k0, n):
        self.samples.append((stance, k0, n))

    def impact(self, record):
        self.records.append(record)


def _setup(burst_limit=10000, params=PARAMS, theta_dot0=None):
    sim = HybridSimulator(params, 'nonlinear', theta_dot0)
    run = driver.Run(run_id=7, theta_dot0=sim.stance.theta_dot0)
    return sim, SampleSchedule(RATE, 0.0, burst_limit), run, Out()


def _advance(sim, schedule, run, out, t_target, max_steps=0):
    return driver.advance(sim, schedule, run, t_target, math.floor(t_target * RATE), max_steps,
                          out.sample, out.impact)


def test_impacts_and_samples_follow_the_core_exactly():
    """Every impact up to t, as the core steps them; the grid up to t, each in its stance."""
    sim, schedule, run, out = _setup()
    ref = HybridSimulator(PARAMS, 'nonlinear')
    want = []
    while True:
        t_end = ref.stance.t_end
        if t_end > 3.0:
            break
        want.append(ref.step())
    assert 3 <= len(want) < FIRST_BURST  # one call, within the first tick's impact budget
    assert _advance(sim, schedule, run, out, 3.0) == len(want)
    assert [r.impact for r in out.records] == want
    assert {r.run_id for r in out.records} == {7}
    assert run.sim_time == 3.0 and run.stopped_reason is None
    # The samples: the grid k = 0..300, contiguous, each batch within its stance.
    ks = [k for _, k0, n in out.samples for k in range(k0, k0 + n)]
    assert ks == list(range(0, 301))
    for stance, k0, n in out.samples:
        assert stance.t0 <= k0 / RATE and (k0 + n - 1) / RATE <= stance.t_end


def test_max_steps_holds_the_run_at_that_impact():
    sim, schedule, run, out = _setup()
    _advance(sim, schedule, run, out, 1e3, max_steps=4)
    assert [r.impact.step for r in out.records] == [1, 2, 3, 4]
    assert run.sim_time == out.records[-1].impact.time
    assert run.stopped_reason == 'stopped: max_steps = 4 reached'
    # No sample after the held impact.
    assert max(k0 + n - 1 for _, k0, n in out.samples) == math.floor(run.sim_time * RATE)


def test_impact_budget_ends_the_tick_at_an_impact():
    """burst_limit 2: two impacts per call, sim time at the second, the rest next call."""
    sim, schedule, run, out = _setup(burst_limit=2)
    assert schedule.max_impacts() == 2
    assert _advance(sim, schedule, run, out, 1e3) == 2
    assert run.sim_time == out.records[-1].impact.time
    assert _advance(sim, schedule, run, out, 1e3) == 2
    assert [r.impact.step for r in out.records] == [1, 2, 3, 4]


def test_sim_time_never_goes_back():
    sim, schedule, run, out = _setup()
    _advance(sim, schedule, run, out, 1.0)
    assert _advance(sim, schedule, run, out, 0.5) == 0
    assert run.sim_time == 1.0


def test_a_finished_run_stops_at_its_halt_time():
    """Below phi_min the wheel comes to rest: sim time ends at halt_time, not at the target."""
    params = WheelParams(alpha=0.45, phi=0.5 * theory.phi_min(0.45, 'nonlinear'))
    sim, schedule, run, out = _setup(params=params)
    for _ in range(1000):
        _advance(sim, schedule, run, out, 1e3)
        if sim.done:
            break
    assert sim.status == AT_REST
    _advance(sim, schedule, run, out, 1e3)
    assert run.sim_time == sim.halt_time < 1e3


def test_impact_record_carries_both_stances_parameters():
    """m, l, g of the stance that ends and of the one that begins (the requested ones)."""
    sim, _, _, _ = _setup()
    sim.request_params(PARAMS.replace(mass=2.0, alpha=0.4))
    ended = sim.stance
    impact = sim.step()
    record = driver.impact_record(impact, ended, sim, 7)
    assert (record.mass, record.mass_next) == (1.0, 2.0)
    assert (record.impact.alpha, record.impact.alpha_next) == (0.45, 0.4)
    assert (record.leg_length_next, record.gravity_next) == (1.0, 9.81)


def test_stance_samples_are_the_stance_on_the_grid():
    sim, _, _, _ = _setup()
    stance = sim.stance
    samples = driver.stance_samples(stance, 3, 5, RATE)
    times = np.arange(3, 8) / RATE
    theta, wheel, theta_dot = stance.sample_joint(times)
    assert samples.theta == theta.tolist() and samples.theta_dot == theta_dot.tolist()
    assert samples.wheel == wheel.tolist()
    assert list(zip(samples.sec, samples.nanosec)) == [
        wire.seconds_to_stamp_fields(t) for t in times.tolist()]


def test_max_steps_change():
    run = driver.Run(run_id=1, theta_dot0=1.0)
    assert not driver.max_steps_change(run, 5, 3)
    assert run.stopped_reason == 'stopped: max_steps = 3 reached (lowered at step 5)'
    assert not driver.max_steps_change(run, 5, 5)
    assert run.stopped_reason == 'stopped: max_steps = 5 reached'
    assert driver.max_steps_change(run, 5, 8)  # raised: resumes
    assert run.stopped_reason is None
    assert not driver.max_steps_change(run, 5, 0)  # unlimited, was running: nothing to do


@pytest.mark.parametrize('paused', [False, True])
def test_status_values_have_every_status_key(paused):
    sim, _, run, _ = _setup()
    settings = {'terrain_sigma': 0.0, 'phi': PARAMS.phi, 'terrain_seed': 0}
    values = driver.status_values(sim, run, paused, 2, settings)
    assert set(values) == set(wire.STATUS_KEYS)
    assert values['reason'] == ('paused' if paused else 'walking')
    assert (values['run_id'], values['trial'], values['alpha']) == (7, 2, 0.45)


def test_status_gate_passes_changes_at_once_and_throttles_step_updates():
    """Changes go out at once, step/time updates every STATUS_PERIOD, none over an unacked one."""
    gate = driver.StatusGate()
    period, wait = driver.STATUS_PERIOD, driver.STATUS_ACK_WAIT
    walking = {'status': 'walking', 'paused': False, 'step': 1, 'time': 0.5}
    assert gate.offer(walking, 0.0) == walking
    update = dict(walking, step=2, time=0.9)
    assert gate.offer(update, 0.5 * period) is None
    assert gate.pending and gate.release(0.9 * period) is None
    latest = dict(walking, step=3, time=1.2)
    assert gate.offer(latest, 0.95 * period) is None  # the latest update replaces the held
    assert gate.release(period) == latest and not gate.pending
    # A pause (any key but step and time) is published at once, however soon.
    paused = dict(latest, paused=True)
    assert gate.offer(paused, 1.01 * period) == paused
    # Unless a reader has not acknowledged the last message: then held, with its own
    # step and time (later plain updates do not replace it; a newer change does), and
    # sent once acknowledged, or after STATUS_ACK_WAIT without an acknowledgement.
    reset = {'status': 'walking', 'paused': True, 'run_id': 2, 'step': 0, 'time': 1.2}
    assert gate.offer(reset, 1.02 * period, acked=False) is None
    assert gate.offer(dict(reset, step=1, time=1.5), 1.03 * period, acked=False) is None
    assert gate.release(1.01 * period + 0.5 * wait, acked=False) is None
    assert gate.release(1.04 * period, acked=True) == reset
    resumed = dict(reset, paused=False, step=2, time=1.8)
    assert gate.offer(resumed, 1.05 * period, acked=False) is None
    assert gate.release(1.04 * period + wait, acked=False) == resumed


def test_status_gate_send_asks_for_the_acknowledgement_after_encoding():
    """A reader matching while the status is encoded holds it; a silent one only for a while."""
    wait = driver.STATUS_ACK_WAIT
    gate, calls, sent = driver.StatusGate(), [], []
    answers = iter([True, False, False, True, True])

    def acked():
        calls.append('acked')
        return next(answers)

    def encode(values):
        calls.append('encode')
        return values['run_id']

    walking = {'status': 'walking', 'paused': False, 'run_id': 1, 'step': 0, 'time': 0.0}
    assert gate.send(0.0, acked, encode, sent.append) is False  # nothing held: not even asked
    assert gate.offer(walking, 0.0) == walking  # the first message
    reset = dict(walking, run_id=2)
    gate.hold(reset)
    assert calls == []
    # Acknowledged, then a reader matched during the encoding: held, not published.
    assert gate.send(0.01, acked, encode, sent.append) is False
    assert calls == ['acked', 'encode', 'acked'] and sent == [] and gate.pending
    # Still unacknowledged: not even encoded again.
    assert gate.send(0.02, acked, encode, sent.append) is False
    assert calls[3:] == ['acked'] and gate.pending
    # Acknowledged before and after the encoding: published, and held no more.
    assert gate.send(0.03, acked, encode, sent.append) is True
    assert calls[4:] == ['acked', 'encode', 'acked'] and sent == [2] and not gate.pending
    # A reader that never acknowledges delays the next change by STATUS_ACK_WAIT, no more.
    gate.hold(dict(walking, run_id=3))
    never = lambda: False  # noqa: E731
    assert gate.send(0.03 + 0.5 * wait, never, encode, sent.append) is False
    assert gate.send(0.03 + wait, never, encode, sent.append) is True and sent == [2, 3]


def test_apply_push_restarts_the_stance_and_refuses_bad_values():
    """A push acts at the run's sim time; NaN, text, lift-off and a finished run are refused."""
    sim, schedule, run, out = _setup()
    _advance(sim, schedule, run, out, 1.0)
    stance = sim.stance
    assert stance.t0 <= run.sim_time < stance.t_end
    theta, theta_dot = (float(x) for x in stance.sample(np.asarray(run.sim_time)))
    record, text = driver.apply_push(sim, run, 0.25)
    assert record == {'stance': float(sim.step_index), 'time': run.sim_time, 'delta': 0.25,
                      'theta': theta, 'theta_dot_before': theta_dot,
                      'theta_dot_after': theta_dot + 0.25, 'run_id': 7.0}
    assert text.startswith(f'push of +0.25 rad/s at t = {run.sim_time:.6g} s (stance '
                           f'{sim.step_index}, ends at impact {sim.step_index + 1})')
    pushed = sim.stance
    for bad, why in ((math.nan, 'finite'), (math.inf, 'finite'), ('0.5', 'number'),
                     (True, 'number'), (1e3, 'lift the leg off')):
        record, text = driver.apply_push(sim, run, bad)
        assert record is None and why in text and '\n' not in text, text
        assert sim.stance is pushed
