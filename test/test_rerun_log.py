"""
Tests of rimless_ros.rerun_views.rerun_logger: a simulated walk logged to .rrd and read back.

The recording is checked against closed forms: the logged linearized energy
E(x) (eq. 3.03) is constant within each linear stance, the R_bar estimate is
cos(alpha) (eq. 2.14), the feet advance by 2 l sin(alpha/2) along the slope,
and the hub is foot + l (sin(theta), cos(theta)).
"""

import dataclasses
import math
import os
import select
import shutil
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from rimless_ros.analysis.pipeline import AnalysisPipeline
from rimless_ros.analysis.records import ImpactRecord
from rimless_ros.model import hybrid as model, simulation
from rimless_ros.model import theory
from rimless_ros.model.params import WheelParams
from rimless_ros.rerun_views.rerun_logger import RerunLogger
from rimless_ros.rerun_views.wheel_geometry import spoke_count

from rrd_reader import positions, read_rrd, text_log, verify

ALPHA = math.pi / 6.0
PHI = 0.1
RATE = 200.0
STEPS = 25
RUN_ID = 12345


def feed(logger, result, rate=RATE, late_impacts=False):
    """Feed a SimulationResult through the analysis pipeline into ``logger`` in time order."""
    pipe = AnalysisPipeline(sink=logger)
    p = result.params
    pipe.on_status({'status': 'walking', 'reason': 'walking', 'alpha': repr(p.alpha),
                    'phi': repr(p.phi), 'mass': repr(p.mass),
                    'leg_length': repr(p.leg_length), 'gravity': repr(p.gravity),
                    'model': result.model, 'run_id': str(RUN_ID), 'step': '0',
                    'time': '0.0'})
    samples = result.sample(rate)
    impacts = list(result.impacts)
    wheel = samples['theta'] + np.array(
        [result.stances[k].wheel_offset for k in samples['stance']])
    j = 0
    lag = 3 if late_impacts else 0
    for k, t in enumerate(samples['time']):
        # With late_impacts, an impact record arrives `lag` samples after its time.
        limit = samples['time'][k - lag] if k >= lag else -1.0
        while j < len(impacts) and impacts[j].time <= limit:
            pipe.on_impact(ImpactRecord(impacts[j], p.mass, p.leg_length, p.gravity,
                                        result.model, RUN_ID))
            j += 1
        pipe.on_joint_state(float(t), float(samples['theta'][k]), float(wheel[k]),
                            float(samples['theta_dot'][k]))
    for impact in impacts[j:]:
        pipe.on_impact(ImpactRecord(impact, p.mass, p.leg_length, p.gravity, result.model,
                                    RUN_ID))
    pipe.on_status({'status': result.status, 'reason': result.reason, 'run_id': str(RUN_ID)})
    pipe.close()
    return samples


@pytest.fixture(scope='module')
def linear_run(tmp_path_factory):
    params = WheelParams(alpha=ALPHA, phi=PHI)
    result = simulation.simulate(params, 'linear', STEPS)
    path = str(tmp_path_factory.mktemp('rrd') / 'linear.rrd')
    logger = RerunLogger('file', path, batch_size=64)
    samples = feed(logger, result)
    return params, result, samples, path, read_rrd(path)


def test_file_verifies(linear_run):
    proc = verify(linear_run[3])
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_entities_and_blueprint(linear_run):
    rrd = linear_run[4]
    expected = ['/world/ground', '/world/wheel/spokes', '/world/wheel/stance_leg',
                '/world/wheel/hub', '/world/wheel/foot', '/world/hub_path',
                '/world/wheel/marker_spoke', '/phase/trajectory', '/plots/angle/theta',
                '/plots/angle/theta_dot', '/plots/energy/kinetic', '/plots/energy/potential',
                '/plots/energy/linearized', '/plots/energy/nonlinear',
                '/stability/step_error/minus', '/stability/step_error/plus',
                '/stability/gain/r_bar/estimate', '/stability/gain/r_bar/theory',
                '/stability/gain/q_bar/estimate', '/stability/gain/eigenvalue/estimate',
                '/stability/gain/eigenvalue/theory', '/stability/period/measured',
                '/stability/period/theory', '/events']
    missing = [e for e in expected if e not in rrd.entities]
    assert not missing
    assert rrd.blueprints >= 1
    assert {'sim_time', 'step'} <= rrd.timelines['/plots/angle/theta']
    assert {'sim_time', 'step'} <= rrd.timelines['/stability/gain/r_bar/estimate']


def test_series_values_match_simulation(linear_run):
    _, _, samples, _, rrd = linear_run
    t, theta = rrd.scalars('/plots/angle/theta')
    np.testing.assert_allclose(t, samples['time'], atol=1e-9)
    np.testing.assert_allclose(theta, samples['theta'], rtol=0, atol=1e-15)
    _, theta_dot = rrd.scalars('/plots/angle/theta_dot')
    np.testing.assert_allclose(theta_dot, samples['theta_dot'], rtol=0, atol=1e-15)


def test_linearized_energy_flat_in_stance_and_jumps_at_impacts(linear_run):
    params, result, samples, _, rrd = linear_run
    _, energy = rrd.scalars('/plots/energy/linearized')
    stance = samples['stance']
    means = []
    for k in np.unique(stance):
        e = energy[stance == k]
        # Eq. (3.05)-(3.06): dE/dt = x^T W0 A x = 0 in a linear stance (round-off only).
        assert np.ptp(e) <= 1e-12 * params.p_max
        means.append(e.mean())
    # At an impact K drops by (1 - cos^2 alpha) K^- (eq. 2.10) and the stance angle
    # jumps from theta^- to theta^+ about the new foot: P (eq. 3.01) rises by
    # m g l (theta^-^2 - theta^+^2) / 2 = m g l alpha phi.
    k_plus = theory.kinetic_energy(params, result.column('theta_dot_plus'))
    k_minus = theory.kinetic_energy(params, result.column('theta_dot_minus'))
    jump = k_plus - k_minus + params.p_max * ALPHA * PHI
    np.testing.assert_allclose(np.diff(means), jump[:len(means) - 1], rtol=1e-9)
    assert np.all(np.diff(means) < 0.0)


def test_r_bar_estimate_reaches_cos_alpha(linear_run):
    rrd = linear_run[4]
    _, r_est = rrd.scalars('/stability/gain/r_bar/estimate')
    _, r_theory = rrd.scalars('/stability/gain/r_bar/theory')
    _, eig = rrd.scalars('/stability/gain/eigenvalue/estimate')
    assert len(r_est) >= STEPS // 2
    np.testing.assert_allclose(r_est[-5:], math.cos(ALPHA), rtol=1e-6)
    np.testing.assert_allclose(r_theory, math.cos(ALPHA), rtol=1e-15)
    np.testing.assert_allclose(eig[-5:], math.cos(ALPHA) ** 2, rtol=1e-6)


def test_step_errors_fall_at_cos_alpha(linear_run):
    rrd = linear_run[4]
    steps, log_err = rrd.scalars('/stability/step_error/minus', timeline='step')
    good = np.isfinite(log_err)
    # Eq. (2.09): Delta theta_dot^-_{i+1} = cos^2(alpha) Delta theta_dot^-_i to first
    # order in the error (the start is 1.5x the steady rate: use the last steps).
    slope = np.polyfit(steps[good][-8:], log_err[good][-8:], 1)[0]
    assert slope == pytest.approx(2.0 * math.log10(math.cos(ALPHA)), rel=1e-3)


def test_wheel_geometry_on_the_slope(linear_run):
    params, result, samples, _, rrd = linear_run
    ell = params.leg_length
    times, feet = rrd.latest('/world/wheel/foot', 'Points2D:positions')
    feet = positions(feet)
    _, hubs = rrd.latest('/world/wheel/hub', 'Points2D:positions')
    hubs = positions(hubs)
    np.testing.assert_allclose(times, samples['time'], atol=1e-9)
    # Foot of stance k: initial foot + k * 2 l sin(alpha/2) along the slope.
    x0, z0 = model.initial_foot(params)
    k = samples['stance']
    stride = 2.0 * ell * math.sin(ALPHA / 2.0)
    foot_x = x0 + k * stride * math.cos(PHI)
    foot_z = z0 - k * stride * math.sin(PHI)
    # Rerun stores 2D positions as float32: compare to ~1e-7 relative.
    tol = {'rtol': 0, 'atol': 4e-7 * (1.0 + np.max(np.abs(feet)))}
    np.testing.assert_allclose(feet[:, 0], foot_x, **tol)
    np.testing.assert_allclose(-feet[:, 1], foot_z, **tol)
    np.testing.assert_allclose(hubs[:, 0], foot_x + ell * np.sin(samples['theta']), **tol)
    np.testing.assert_allclose(-hubs[:, 1], foot_z + ell * np.cos(samples['theta']), **tol)
    # The stance foot is on the ground line through the initial foot at slope phi.
    # The ground is static geometry (issue 9: logged once, not at every impact).
    line = np.array(rrd.static_value('/world/ground', 'LineStrips2D:strips')[0])
    direction = line[-1] - line[0]
    normal = np.array([-direction[1], direction[0]]) / np.hypot(*direction)
    assert np.max(np.abs((feet - line[0]) @ normal)) < tol['atol']
    _, spokes = rrd.latest('/world/wheel/spokes', 'LineStrips2D:strips')
    assert len(spokes[0]) == spoke_count(ALPHA) == 12


def test_events_logged(linear_run):
    texts = text_log(linear_run[4])
    assert any(t.startswith('status: walking') for t in texts)


def test_late_impact_resends_the_wheel(tmp_path):
    params = WheelParams(alpha=ALPHA, phi=PHI)
    result = simulation.simulate(params, 'linear', 6)
    path = str(tmp_path / 'late.rrd')
    samples = feed(RerunLogger('file', path, batch_size=2), result, late_impacts=True)
    rrd = read_rrd(path)
    _, hubs = rrd.latest('/world/wheel/hub', 'Points2D:positions')
    hubs = positions(hubs)
    # The hub never jumps, although samples past each impact were sent before it.
    step = np.hypot(*np.diff(hubs, axis=0).T)
    v_max = np.max(np.abs(samples['theta_dot'])) * params.leg_length
    assert np.max(step) <= 1.01 * v_max / RATE


def test_parameter_change_event_and_ground_vertex(tmp_path):
    params = WheelParams(alpha=ALPHA, phi=PHI)
    sim = model.HybridSimulator(params, 'nonlinear')
    path = str(tmp_path / 'change.rrd')
    logger = RerunLogger('file', path, params=params)
    impacts = [sim.step(), None]
    sim.request_params(params.replace(phi=0.15))
    impacts[1] = sim.step()
    for impact in impacts:
        logger.log_impact(ImpactRecord(impact, 1.0, 1.0, 9.81, 'nonlinear', 1), None)
    logger.close()
    rrd = read_rrd(path)
    assert any('phi 0.1 -> 0.15' in t for t in text_log(rrd))
    ground = rrd.static_value('/world/ground', 'LineStrips2D:strips')  # static (issue 9)
    assert len(ground[0]) == 4  # uphill end, first foot, foot where phi changed, end


def test_bad_mode_and_targets(tmp_path):
    with pytest.raises(ValueError, match='mode'):
        RerunLogger('disk', str(tmp_path / 'x.rrd'))
    with pytest.raises(ValueError, match='.rrd'):
        RerunLogger('file', str(tmp_path / 'x.txt'))
    with pytest.raises(ValueError, match='does not exist'):
        RerunLogger('file', str(tmp_path / 'no' / 'x.rrd'))
    with pytest.raises(ValueError, match='rerun\\+http'):
        RerunLogger('grpc', 'http://127.0.0.1:9876')
    with pytest.raises(ValueError, match='batch_size'):
        RerunLogger('file', str(tmp_path / 'x.rrd'), batch_size=0)
    assert not (tmp_path / 'x.rrd').exists()


def test_unwritable_targets_are_one_line_value_errors(tmp_path, monkeypatch):
    import rerun as rr
    target = tmp_path / 'dir.rrd'
    target.mkdir()
    with pytest.raises(ValueError, match='is a directory'):
        RerunLogger('file', str(target))

    def fail(self, path, **kw):
        raise RuntimeError('Failed to create file: Is a directory (os error 21)\nmore')
    monkeypatch.setattr(rr.RecordingStream, 'save', fail)
    with pytest.raises(ValueError) as info:
        RerunLogger('file', str(tmp_path / 'x.rrd'))
    assert 'Failed to create file' in str(info.value) and '\n' not in str(info.value)
    assert 'x.rrd' in str(info.value)


def test_off_mode_is_a_no_op(tmp_path):
    logger = RerunLogger('off')
    logger.log_joint_states(0.0, 0.1, 0.1, 1.0)
    logger.log_event(0.0, 'x')
    logger.close()
    logger.close()
    assert logger.recording is None


def test_close_is_idempotent_and_array_input(tmp_path):
    path = str(tmp_path / 'arr.rrd')
    params = WheelParams(alpha=ALPHA, phi=PHI)
    logger = RerunLogger('file', path, params=params, batch_size=8)
    t = np.linspace(0.0, 0.1, 50)
    logger.log_joint_states(t, params.theta_plus + t, params.theta_plus + t, np.ones_like(t))
    logger.close()
    logger.close()
    logger.log_joint_states(1.0, 0.0, 0.0, 0.0)  # after close: ignored
    assert verify(path).returncode == 0
    times, theta = read_rrd(path).scalars('/plots/angle/theta')
    np.testing.assert_allclose(theta, params.theta_plus + t, atol=1e-15)


def _mlg_run(params, mdl='nonlinear', steps=4, theta_dot0=None):
    """Return (simulation, ImpactRecords) of a run with the mass etc. of ``params``."""
    result = simulation.simulate(params, mdl, steps, theta_dot0=theta_dot0)
    recs = [ImpactRecord(i, params.mass, params.leg_length, params.gravity, mdl, RUN_ID)
            for i in result.impacts]
    return result, recs


def test_energies_computed_from_the_stance_only_when_missing(tmp_path, monkeypatch):
    # m, l, g != 1, 1, 9.81 so that they matter; energies not given are
    # computed with the parameters of each sample's stance (eqs. 3.005, 3.01, 3.03).
    from rimless_ros.analysis import step_analysis as analysis
    from rimless_ros.rerun_views import wheel_geometry
    params = WheelParams(alpha=ALPHA, phi=PHI, mass=2.0, leg_length=0.7, gravity=9.81)
    result, recs = _mlg_run(params)
    samples = result.sample(RATE)
    path = str(tmp_path / 'energy.rrd')
    logger = RerunLogger('file', path, params=params, batch_size=4096)
    for rec in recs:
        logger.log_impact(rec, None)
    logger.log_joint_states(samples['time'], samples['theta'], samples['theta'],
                            samples['theta_dot'])
    logger.close()
    rrd = read_rrd(path)
    expected = analysis.energies(params, samples['theta'], samples['theta_dot'])
    for key, entity in (('kinetic', 'kinetic'), ('potential', 'potential'),
                        ('potential_linearized', 'potential_linearized'),
                        ('energy_linearized', 'linearized'), ('energy_nonlinear', 'nonlinear')):
        _, value = rrd.scalars(f'/plots/energy/{entity}')
        np.testing.assert_allclose(value, expected[key], rtol=1e-12)
    np.testing.assert_allclose(expected['kinetic'],
                               0.5 * 2.0 * 0.49 * samples['theta_dot'] ** 2, rtol=1e-15)
    # Given energies (as the pipeline passes them) are logged as given and
    # nothing is recomputed.
    calls = []
    monkeypatch.setattr(wheel_geometry, 'stance_energies',
                        lambda *a: calls.append(a) or analysis.energies(*a))
    path2 = str(tmp_path / 'given.rrd')
    logger = RerunLogger('file', path2, params=params, batch_size=4096)
    given = {key: np.full(samples['time'].shape, 7.0 + k) for k, key in enumerate(expected)}
    logger.log_joint_states(samples['time'], samples['theta'], samples['theta'],
                            samples['theta_dot'], given)
    logger.close()
    assert calls == []
    _, value = read_rrd(path2).scalars('/plots/energy/linearized')
    np.testing.assert_array_equal(value, given['energy_linearized'])


def test_plot_ranges_from_the_closed_forms():
    from rimless_ros.model.hybrid import default_theta_dot0
    from rimless_ros.rerun_views.blueprint import plot_ranges
    params = WheelParams(alpha=ALPHA, phi=PHI, mass=2.0, leg_length=0.7)
    ranges = plot_ranges(params, 'linear')
    v0 = default_theta_dot0(params, 'linear')
    v_eq = theory.theta_dot_minus_eq(params, 'linear')
    totals = [2.0 * 0.49 * v * v / 2 + 2.0 * 9.81 * 0.7 * f(th)
              for th, v in ((params.theta_plus, v0), (params.theta_minus, v_eq))
              for f in (lambda x: 1.0 - x * x / 2, math.cos)]
    lo, hi = ranges['energy_total']
    assert lo < min(totals) and max(totals) < hi
    assert hi - lo <= 1.3 * max(max(totals) - min(totals), 0.02 * params.p_max) + 1e-12
    e0 = math.log10(abs(v0 - math.cos(ALPHA) * v_eq))
    assert ranges['step_error'][1] == pytest.approx(e0 + 1.0, rel=1e-12)


@pytest.mark.parametrize('with_analysis', [True, False])
def test_no_theory_gain_line_without_a_gait(tmp_path, with_analysis):
    # phi < phi_min: no steady gait, so Q_bar, the eigenvalue and T* have no
    # closed form (None); R_bar = cos(alpha) exists for any impact.
    phi = 0.5 * theory.phi_min(ALPHA, 'nonlinear')
    params = WheelParams(alpha=ALPHA, phi=phi)
    assert not theory.walks(params, 'nonlinear')
    _, recs = _mlg_run(params, steps=5, theta_dot0=3.0)
    path = str(tmp_path / 'nogait.rrd')
    logger = RerunLogger('file', path, params=params)
    pipe = AnalysisPipeline()
    for rec in recs:
        logger.log_impact(rec, pipe.on_impact(rec) if with_analysis else None)
    logger.close()
    rrd = read_rrd(path)
    for name in ('q_bar', 'eigenvalue'):
        assert 'Scalars:scalars' not in rrd.entities.get(f'/stability/gain/{name}/theory', {})
    assert 'Scalars:scalars' not in rrd.entities.get('/stability/period/theory', {})
    _, r_bar = rrd.scalars('/stability/gain/r_bar/theory')
    np.testing.assert_allclose(r_bar, math.cos(ALPHA), rtol=1e-15)
    assert len(r_bar) == len(recs)


def test_spoke_count_follows_alpha_within_one_batch(tmp_path):
    # One batch spans an alpha change (pi/6 -> pi/4): each frame is drawn
    # with the spoke count of its own stance (12, then 8).
    params = WheelParams(alpha=ALPHA, phi=PHI)
    sim = model.HybridSimulator(params, 'nonlinear')
    stances = [sim.stance]
    impacts = [sim.step()]
    stances.append(sim.stance)
    sim.request_params(params.replace(alpha=math.pi / 4))
    impacts.append(sim.step())
    stances.append(sim.stance)
    impacts.append(sim.step())
    path = str(tmp_path / 'spokes.rrd')
    logger = RerunLogger('file', path, params=params, batch_size=4096)
    for impact in impacts:
        logger.log_impact(ImpactRecord(impact, 1.0, 1.0, 9.81, 'nonlinear', RUN_ID), None)
    t = np.concatenate([np.linspace(s.t0, s.t_end, 9)[1:-1] for s in stances])
    theta = np.concatenate([s.sample(np.linspace(s.t0, s.t_end, 9)[1:-1])[0] for s in stances])
    logger.log_joint_states(t, theta, theta, np.ones_like(t))
    logger.close()
    times, strips = read_rrd(path).latest('/world/wheel/spokes', 'LineStrips2D:strips')
    change = impacts[1].time
    counts = np.array([len(v) for v in strips])
    assert len(times) == len(t)
    assert spoke_count(ALPHA) == 12 and spoke_count(math.pi / 4) == 8
    np.testing.assert_array_equal(counts[times < change], 12)
    np.testing.assert_array_equal(counts[times > change], 8)


def test_no_phase_trail_before_the_parameters_are_known(tmp_path):
    # omega = sqrt(g/l) is unknown before a status or impact: no guessed trail.
    path = str(tmp_path / 'noparams.rrd')
    logger = RerunLogger('file', path, batch_size=4)
    t = np.linspace(0.0, 0.1, 10)
    logger.log_joint_states(t, 0.1 + t, 0.1 + t, np.ones_like(t))
    logger.close()
    rrd = read_rrd(path)
    assert 'Points2D:positions' not in rrd.entities.get('/phase/trajectory', {})
    _, theta = rrd.scalars('/plots/angle/theta')
    np.testing.assert_allclose(theta, 0.1 + t, atol=1e-15)
    # With the parameters (l = 0.7) the trail is (theta, theta_dot / omega).
    params = WheelParams(alpha=ALPHA, phi=PHI, leg_length=0.7)
    path = str(tmp_path / 'params.rrd')
    logger = RerunLogger('file', path, params=params, batch_size=4)
    logger.log_joint_states(t, 0.1 + t, 0.1 + t, np.ones_like(t))
    logger.close()
    _, pts = read_rrd(path).latest('/phase/trajectory', 'Points2D:positions')
    np.testing.assert_allclose(positions(pts)[:, 1], -1.0 / math.sqrt(9.81 / 0.7), rtol=1e-6)


SCRIPT = textwrap.dedent("""
    import math, signal, sys
    from rimless_ros.model.params import WheelParams
    from rimless_ros.rerun_views.rerun_logger import RerunLogger
    mode, path = sys.argv[1], sys.argv[2]
    if mode != 'default':
        # SIGTERM -> SystemExit, so that finally blocks and atexit hooks run.
        signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(0))
    p = WheelParams(alpha=math.pi / 6, phi=0.1)
    logger = RerunLogger('file', path, params=p, batch_size=16)
    k = 0
    try:
        while True:
            t = k * 1e-3
            logger.log_joint_states(t, 0.1 * math.sin(t), t, 1.0)
            k += 1
            if k == 64:
                print('ready', flush=True)
    finally:
        if mode == 'finally':
            logger.close()
""")


def _default_sigint():
    """Child pre-exec: SIGINT at its default action (a background job inherits it ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _kill_group(proc):
    """SIGKILL the whole process group of ``proc`` (it was started in a new session)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


@pytest.mark.parametrize('sig, mode', [(signal.SIGINT, 'atexit'), (signal.SIGTERM, 'atexit'),
                                       (signal.SIGTERM, 'finally'),
                                       (signal.SIGINT, 'finally')])
def test_signal_leaves_a_verified_file(tmp_path, sig, mode):
    script = tmp_path / 'writer.py'
    script.write_text(SCRIPT)
    path = tmp_path / 'signal.rrd'
    proc = subprocess.Popen([sys.executable, str(script), mode, str(path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        assert ready and proc.stdout.readline().strip() == 'ready'
        proc.send_signal(sig)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    check = verify(str(path))
    assert check.returncode == 0, check.stdout + check.stderr
    _, theta = read_rrd(str(path)).scalars('/plots/angle/theta')
    assert len(theta) >= 64


@pytest.mark.slow
def test_headless_screenshot_not_blank(linear_run, tmp_path):
    from PIL import Image

    from rimless_ros.rerun_views.paper_recording import screenshot, ScreenshotError
    if shutil.which('unshare') is None:
        pytest.skip('unshare(1) is not installed')
    probe = subprocess.run(['unshare', '-n', 'true'], capture_output=True)
    if probe.returncode != 0:
        pytest.skip('`unshare -n` is not permitted here: ' + probe.stderr.decode().strip())
    png = tmp_path / 'shot.png'
    try:
        screenshot(linear_run[3], str(png), size='1200x800')
    except ScreenshotError as exc:
        pytest.fail(str(exc))
    pixels = np.asarray(Image.open(png).convert('L'), dtype=float)
    assert pixels.shape[0] >= 400 and pixels.std() > 10.0


def _free_port():
    import socket
    with socket.socket() as sock:
        sock.bind(('127.0.0.1', 0))
        return sock.getsockname()[1]


def test_grpc_mode_streams_to_a_local_server(tmp_path):
    port = _free_port()
    saved = tmp_path / 'served.rrd'
    # A gRPC proxy without viewer that saves what it receives; bound to loopback.
    # `python -m rerun` starts the rerun binary as a child of its own: the server runs
    # in a session of its own, and the whole group is killed in `finally` (killing the
    # wrapper alone would leave the binary running when the test fails).
    server = subprocess.Popen([sys.executable, '-m', 'rerun', '--serve-grpc', '--bind',
                               '127.0.0.1', '--port', str(port), '--save', str(saved)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              start_new_session=True, preexec_fn=_default_sigint)
    try:
        # Unbuffered reads of the log until the server says it listens.
        out = b''
        while b'Listening for gRPC connections' not in out:
            ready, _, _ = select.select([server.stdout], [], [], 30.0)
            assert ready, 'rerun gRPC server did not start: ' + out.decode()
            chunk = os.read(server.stdout.fileno(), 65536)
            assert chunk, 'rerun gRPC server exited: ' + out.decode()
            out += chunk
        assert f'127.0.0.1:{port}'.encode() in out
        params = WheelParams(alpha=ALPHA, phi=PHI)
        result = simulation.simulate(params, 'linear', 4)
        logger = RerunLogger('grpc', f'rerun+http://127.0.0.1:{port}/proxy')
        samples = feed(logger, result)
        assert logger.closed
        os.killpg(server.pid, signal.SIGINT)  # the wrapper and the binary: Ctrl-C
        server.wait(timeout=30)
    finally:
        _kill_group(server)
    rrd = read_rrd(str(saved))
    _, theta = rrd.scalars('/plots/angle/theta')
    np.testing.assert_allclose(theta, samples['theta'], rtol=0, atol=1e-15)
    assert '/world/wheel/spokes' in rrd.entities


def _spoke_angles(geo, n):
    """Return the angles a of the drawn spokes, end = hub - l (sin a, cos a), per sample."""
    dx = geo['hub_x'][:, None] - geo['end_x']
    dz = geo['hub_z'][:, None] - geo['end_z']
    return np.arctan2(dx, dz)


def _wrap(a):
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


@pytest.mark.parametrize('alpha', [math.pi / 6.0, 1.0, 0.9, 2.0 * math.pi / 7.5])
def test_spoke_angles_are_multiples_of_alpha_from_the_stance_leg(alpha):
    from rimless_ros.rerun_views.wheel_geometry import (remainder, spoke_indices,
                                                        wheel_geometry)
    theta = np.linspace(-0.4, 0.5, 7)
    n = spoke_count(alpha)
    assert n == math.floor(2.0 * math.pi / alpha + 1e-9)
    ones = np.ones_like(theta)
    geo = wheel_geometry(theta, theta, 0.0 * ones, 0.0 * ones, alpha * ones, ones, n)
    k = spoke_indices(n)
    # Column 0 is the stance leg (k = 0), ending at the foot (the origin here).
    assert k[0] == 0 and {1, -1} <= set(k.tolist()) and len(set(k.tolist())) == n
    np.testing.assert_allclose(geo['end_x'][:, 0], 0.0, atol=1e-15)
    np.testing.assert_allclose(geo['end_z'][:, 0], 0.0, atol=1e-15)
    # Every spoke at theta - k alpha (exactly, not a fraction of 2 pi / n).
    angles = _spoke_angles(geo, n)
    np.testing.assert_allclose(_wrap(angles - (theta[:, None] - k[None, :] * alpha)), 0.0,
                               atol=1e-12)
    # Sorted around the hub: n - 1 gaps of alpha and one of alpha + r (r = 2 pi - n alpha).
    gaps = np.diff(np.sort(angles[0] % (2.0 * math.pi)))
    gaps = np.append(gaps, 2.0 * math.pi - gaps.sum())
    r = float(remainder(alpha, n))
    assert 0.0 <= r < alpha
    np.testing.assert_allclose(np.sort(gaps), np.sort(np.r_[np.full(n - 1, alpha), alpha + r]),
                               atol=1e-12)
    # The gap is at the top (opposite the stance foot): it starts at spoke k_max.
    np.testing.assert_allclose(geo['gap'], alpha + r, rtol=1e-15)
    np.testing.assert_allclose(_wrap(geo['gap_start'] - (theta - k.max() * alpha)), 0.0,
                               atol=1e-12)


def test_marker_spoke_coincides_with_a_drawn_spoke_after_alpha_changes():
    from rimless_ros.rerun_views.wheel_geometry import remainder, wheel_geometry
    # A walk through three alphas: wheel_offset accumulates each stance's alpha
    # (theta^- - theta^+ = alpha, as the simulator does), so after a change
    # the body-fixed rotation is no multiple of the new alpha.
    params = WheelParams(alpha=ALPHA, phi=PHI)
    sim = model.HybridSimulator(params, 'nonlinear')
    plan = {3: 0.6, 7: math.pi / 4.0, 11: 0.55}  # 10.5, 8 and 11.4 spokes per turn
    stances = [sim.stance]
    for i in range(1, 15):
        if i in plan:
            sim.request_params(sim.params.replace(alpha=plan[i]))
        assert sim.step() is not None
        stances.append(sim.stance)
    previous_k = None
    for st in stances:
        alpha = st.params.alpha
        n = spoke_count(alpha)
        t = np.linspace(st.t0, st.t_end, 5)[:-1]
        theta, wheel, _ = st.sample_joint(t)
        ones = np.ones_like(theta)
        geo = wheel_geometry(theta, wheel, 0.0 * ones, 0.0 * ones, alpha * ones, ones, n)
        spokes = np.stack([geo['end_x'], geo['end_z']], axis=-1)
        mark = np.stack([geo['mark_x'], geo['mark_z']], axis=-1)
        distance = np.min(np.linalg.norm(spokes - mark[:, None, :], axis=-1), axis=1)
        np.testing.assert_allclose(distance, 0.0, atol=1e-12)
        # Within a stance the marker stays on one spoke; from one stance to the
        # next with the same alpha it moves back by exactly one spoke (k -> k - 1:
        # the old stance leg is the leg behind the new one).
        k = geo['mark_k']
        assert np.all(k == k[0])
        if previous_k is not None and previous_k[1] == alpha:
            assert (previous_k[0] - k[0] - 1) % n == 0
        previous_k = (int(k[0]), alpha)
        # The body-fixed spoke number -offset / alpha, rounded, modulo n; with a whole
        # 2 pi / alpha that is the drawn spoke nearest the body rotation (within alpha/2).
        k_raw = np.rint((theta - wheel) / alpha)
        assert np.all((k_raw - k) % n == 0)
        if remainder(alpha, n) == 0.0:
            assert np.all(np.abs(_wrap(theta - k * alpha - wheel)) <= alpha / 2.0 + 1e-12)


def test_logged_marker_spoke_lies_on_a_logged_spoke_after_a_change(tmp_path):
    from demo_recording import write_demo, PARAMS
    path = str(tmp_path / 'change.rrd')
    write_demo(path, steps=16, change=(6, PARAMS.replace(alpha=0.9, phi=0.2)))
    rrd = read_rrd(path)
    times, spokes = rrd.latest('/world/wheel/spokes', 'LineStrips2D:strips')
    m_times, marker = rrd.latest('/world/wheel/marker_spoke', 'LineStrips2D:strips')
    np.testing.assert_array_equal(times, m_times)
    counts = set()
    for strips, mark in zip(spokes, marker):
        ends = np.array([s[1] for s in strips], dtype=float)
        counts.add(len(ends))
        end = np.array(mark[0][1], dtype=float)
        assert np.min(np.linalg.norm(ends - end, axis=1)) < 1e-5  # float32 in Rerun
    assert counts == {12, 6}  # pi/6 -> 12 spokes; 0.9 rad -> floor(6.98) = 6
    # The remainder-gap arc (2 pi - 6 * 0.9 = 0.88 rad) is drawn only with alpha = 0.9.
    g_times, gap = rrd.latest('/world/wheel/gap', 'LineStrips2D:strips')
    after = np.array([len(s) for s in spokes])[np.searchsorted(times, g_times)] == 6
    assert len(g_times) > 0 and all(len(g) == 1 for g in gap) and after.all()


def _trial_result(k):
    """Trial ``k`` of a rough-terrain-like series: its own slope, a few steps, its own run."""
    params = WheelParams(alpha=ALPHA, phi=PHI + 0.01 * (k % 3))
    return simulation.simulate(params, 'nonlinear', 3 + k % 4)


@pytest.mark.parametrize('clock', ['restart', 'continue'])
def test_ten_trials_on_one_forward_timeline(tmp_path, clock):
    # Ten runs through the pipeline, the simulator's clock restarting at 0 at
    # each reset or running on: sim_time never goes back in file order, each
    # instant has one wheel (hub at l from its foot), and the trial timeline
    # numbers the runs 0..9.
    path = str(tmp_path / 'trials.rrd')
    logger = RerunLogger('file', path, batch_size=32)
    pipe = AnalysisPipeline(sink=logger)
    t0, spans = 0.0, []
    for k in range(10):
        result = _trial_result(k)
        p = result.params
        start = 0.0 if clock == 'restart' else t0
        pipe.on_status({'status': 'walking', 'reason': 'reset', 'alpha': repr(p.alpha),
                        'phi': repr(p.phi), 'mass': repr(p.mass),
                        'leg_length': repr(p.leg_length), 'gravity': repr(p.gravity),
                        'model': result.model, 'run_id': str(100 + k), 'step': '0',
                        'time': repr(start)})
        samples = result.sample(RATE, t_max=result.impacts[-1].time)
        wheel = samples['theta'] + np.array(
            [result.stances[j].wheel_offset for j in samples['stance']])
        impacts = list(result.impacts)
        j = 0
        for n, t in enumerate(samples['time']):
            while j < len(impacts) and impacts[j].time <= t:
                pipe.on_impact(ImpactRecord(dataclasses.replace(
                    impacts[j], time=impacts[j].time + start), p.mass, p.leg_length,
                    p.gravity, result.model, 100 + k))
                j += 1
            pipe.on_joint_state(float(t + start), float(samples['theta'][n]),
                                float(wheel[n]), float(samples['theta_dot'][n]))
        spans.append(float(samples['time'][-1]))
        t0 = start + spans[-1]
    pipe.close()
    rrd = read_rrd(path)
    for entity in ('/plots/angle/theta', '/stability/step_error/minus'):
        t, _ = rrd.scalars(entity)
        assert np.all(np.diff(t) >= 0.0), entity
    t, _ = rrd.scalars('/plots/angle/theta')
    # The runs follow each other: the recording lasts as long as all of them.
    assert t[-1] == pytest.approx(sum(spans), abs=1e-9)
    trial, _ = rrd.scalars('/plots/angle/theta', timeline='trial')
    assert set(trial.astype(int)) == set(range(10))
    assert np.all(np.diff(trial) >= 0)
    hub_col = rrd.column('/world/wheel/hub', 'Points2D:positions')
    foot_col = rrd.column('/world/wheel/foot', 'Points2D:positions')
    hub_t = np.array(hub_col.times['sim_time'])
    assert np.all(np.diff(hub_t) >= 0.0)
    # Two wheels share an instant only at a reset: the old run's last sample
    # and the new run's first (the later row, the new wheel, is drawn).
    resets = np.cumsum(spans)[:-1]
    shared = hub_t[1:][np.diff(hub_t) == 0.0]
    assert len(shared) <= 9
    assert all(np.min(np.abs(resets - t)) < 1e-9 for t in shared)
    hub, foot = positions(hub_col.values), positions(foot_col.values)
    np.testing.assert_allclose(np.hypot(*(hub - foot).T), 1.0, rtol=1e-6)


def test_late_samples_of_a_run_keep_their_time_and_trial(tmp_path):
    # The clock runs on across the resets, and the analyzer gets each reset's
    # status and the new run's first impact before the last HELD samples of the
    # run before (three topics, no order between them): every sample keeps its
    # own sim time and the trial of its run.
    held = 20
    path = str(tmp_path / 'late.rrd')
    logger = RerunLogger('file', path, batch_size=8192)
    pipe = AnalysisPipeline(sink=logger)
    start, late = 0.0, []
    raw_t, raw_trial = [], []
    for k in range(3):
        result = _trial_result(k)
        p = result.params
        pipe.on_status({'status': 'walking', 'reason': 'reset', 'alpha': repr(p.alpha),
                        'phi': repr(p.phi), 'mass': repr(p.mass),
                        'leg_length': repr(p.leg_length), 'gravity': repr(p.gravity),
                        'model': result.model, 'run_id': str(200 + k), 'step': '0',
                        'time': repr(start)})
        records = [ImpactRecord(dataclasses.replace(i, time=i.time + start), p.mass,
                                p.leg_length, p.gravity, result.model, 200 + k)
                   for i in result.impacts]
        pipe.on_impact(records[0])
        for sample in late:  # the run before's last samples, after this run's start
            pipe.on_joint_state(*sample)
        samples = result.sample(RATE, t_max=result.impacts[-1].time)
        wheel = samples['theta'] + np.array(
            [result.stances[j].wheel_offset for j in samples['stance']])
        rows = [(float(t + start), float(th), float(w), float(v)) for t, th, w, v in zip(
            samples['time'], samples['theta'], wheel, samples['theta_dot'])]
        # Samples strictly after the reset time (the grid instant of the reset is the
        # run before's, as the simulator publishes it).
        rows = [r for r in rows if k == 0 or r[0] > start]
        for record in records[1:]:
            pipe.on_impact(record)
        for sample in rows[:-held]:
            pipe.on_joint_state(*sample)
        late = rows[-held:]
        raw_t += [r[0] for r in rows]
        raw_trial += [k] * len(rows)
        # The next reset: at the sim time the run got to (its last impact or sample).
        start = max(rows[-1][0], records[-1].impact.time)
    for sample in late:
        pipe.on_joint_state(*sample)
    pipe.close()
    rrd = read_rrd(path)
    t, _ = rrd.scalars('/plots/angle/theta')
    trial, _ = rrd.scalars('/plots/angle/theta', timeline='trial')
    # sim_time is a duration in whole nanoseconds.
    order = np.argsort(raw_t, kind='stable')
    np.testing.assert_allclose(np.sort(t), np.asarray(raw_t)[order], rtol=0.0, atol=1e-9)
    logged = np.argsort(t, kind='stable')
    np.testing.assert_array_equal(trial[logged].astype(int), np.asarray(raw_trial)[order])
