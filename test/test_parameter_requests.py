"""
Malformed and oversized parameter requests from a foreign client: answered, refused, harmless.

* rclpy's parameter service raises on an unknown ``ParameterValue.type`` code
  (``ValueError: 42 is not a valid Parameter.Type``); the nodes' guard
  (:mod:`rimless_ros.ros.parameter_guard`, installed by ``shutdown.node_main``)
  answers it with an unsuccessful result naming the parameter, the code and the
  valid codes, and the node then still accepts a valid change.
* Every string parameter has a length bound (``ParamSpec.max_length``): a 16 MiB
  ``frame_id`` is refused with one line naming the parameter, the length and the
  bound, nothing changes and the nodes stay small (RSS).

The live tests start the real executables (loopback profile, conftest) and talk to
them with raw service clients; every wait is for the reply itself, at most
``ros_helpers.DISCOVERY_TIMEOUT`` (20 s, >= 5 s: discovery can take ~2.6 s).
"""

import math
import signal

import psutil
import pytest

import ros_helpers

UNKNOWN_CODES = (42, 200)
"""ParameterValue.type codes beyond rcl_interfaces/ParameterType (0..9); the field is uint8."""
HUGE_LENGTH = 16 * 1024 * 1024
"""Characters of the oversized string (the 16 MiB value that once grew the nodes to 1.5 GB)."""
RSS_LIMIT = 300e6
"""Bytes of RSS a node may have after refusing the huge value (a node takes ~100 MB)."""

NODES = {
    # node: (executable, a double parameter, a valid new value, its start value)
    'simulator': ('rimless_simulator', 'alpha', 0.4, math.pi / 6),
    'analyzer': ('rimless_analyzer', 'noise_floor', 1e-6, None),
}


# -- the checks, in-process --------------------------------------------------

def test_type_code_error_names_the_parameter_the_code_and_the_valid_codes():
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
    from rimless_ros.ros.parameter_guard import type_code_error
    for code in range(ParameterType.PARAMETER_STRING_ARRAY + 1):
        assert type_code_error(ParameterMsg(name='alpha', value=ParameterValue(type=code))) \
            is None
    for code in UNKNOWN_CODES + (ParameterType.PARAMETER_STRING_ARRAY + 1, 255):
        reason = type_code_error(ParameterMsg(name='alpha', value=ParameterValue(type=code)))
        assert "'alpha'" in reason and f'code {code};' in reason
        assert '0 (not_set)' in reason and '9 (string_array)' in reason
        assert '\n' not in reason


def test_every_string_parameter_has_a_length_bound_checked_first():
    from rimless_ros.model.params import ParameterError
    from rimless_ros.ros import parameters as p
    strings = [s for specs in p.node_parameters().values() for s in specs if s.kind == 'string']
    assert {s.name for s in strings} == {'model', 'frame_id', 'rerun', 'rerun_path',
                                         'rerun_url'}
    for spec in strings:
        assert spec.max_length is not None
        if spec.choices:  # a name's bound; below it a wrong choice gets the choices
            assert spec.max_length == p.MAX_NAME_LENGTH
            cut = r"must be one of .*, got 'x+\.\.\.x+' \(256 characters\)$"
            with pytest.raises(ParameterError, match=cut):
                p.check_value(spec, 'x' * spec.max_length)
        else:
            p.check_value(spec, 'x' * spec.max_length)  # at the bound: accepted
            assert f'at most {spec.max_length} characters' in spec.constraints
        for length in (spec.max_length + 1, HUGE_LENGTH):
            with pytest.raises(ParameterError) as info:
                p.check_value(spec, 'x' * length)
            text = str(info.value)
            assert text == (f'{spec.name} must be a string of at most {spec.max_length} '
                            f'characters, got one of {length} characters')
    assert p.SPECS['frame_id'].max_length == p.MAX_NAME_LENGTH == 256
    assert p.ANALYZER_SPECS['rerun_path'].max_length == p.MAX_PATH_LENGTH == 4096
    with pytest.raises(ValueError, match='needs a max_length'):
        p.ParamSpec('name', 'string', '', '', 'a name', '', 'immediately')


def test_simulator_validation_refuses_a_long_frame_id_and_start_up_a_long_path():
    from rimless_ros.model.params import ParameterError
    from rimless_ros.ros import analyzer_state as state
    from rimless_ros.ros import parameters as p
    values = {s.name: s.default for s in p.SIMULATOR_PARAMETERS}
    values['theta_dot0'] = p.startup_theta_dot0(values)
    assert p.validate(values)['frame_id'] == ''
    values['frame_id'] = 'f' * (p.MAX_NAME_LENGTH + 1)
    with pytest.raises(ParameterError, match='frame_id must be a string of at most 256'):
        p.validate(values)
    too_long = 'd/' * p.MAX_PATH_LENGTH
    assert state.startup_error('file', too_long) == (
        f'rerun_path must be a string of at most 4096 characters, got one of '
        f'{len(too_long)} characters')
    assert 'rerun_url must be' in state.startup_error('grpc', 'x.rrd', too_long)
    assert state.startup_error('off', 'x.rrd', p.DEFAULT_RERUN_URL) is None


def test_a_huge_value_of_the_wrong_type_is_quoted_short():
    import array
    from rimless_ros.ros import parameters as p
    reason = p.type_error_reason('alpha', 'double', 'string', 'f' * HUGE_LENGTH)
    assert reason.startswith("alpha must be a double in (0, pi/2) rad, got the string 'fff")
    assert reason.endswith(f"fff' ({HUGE_LENGTH} characters)") and len(reason) < 200
    reason = p.type_error_reason('alpha', 'double', 'double_array',
                                 array.array('d', [0.5] * 10 ** 6))
    assert reason.endswith('0.5, ...]) (1000000 items)') and len(reason) < 200
    assert p.type_error_reason('alpha', 'double', 'string', 'abc').endswith("string 'abc'")


@pytest.mark.ros
def test_the_guard_answers_each_parameter_in_order_in_process():
    """SetParameters: the unknown code refused alone, the others as rclpy answers them."""
    import rclpy
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    from rclpy.context import Context
    from rimless_ros.ros.parameter_guard import guard_parameter_services
    from rimless_ros.ros.simulator_node import SimulatorNode
    context = Context()
    rclpy.init(args=[], context=context)
    node = SimulatorNode(context=context)
    try:
        names = guard_parameter_services(node)
        assert sorted(n.rsplit('/', 1)[1] for n in names) == sorted(
            ['describe_parameters', 'get_parameters', 'get_parameter_types',
             'list_parameters', 'set_parameters', 'set_parameters_atomically'])
        assert guard_parameter_services(node) == []  # idempotent
        services = {s.service_name.rsplit('/', 1)[1]: s for s in node.services}
        request = SetParameters.Request(parameters=[
            ParameterMsg(name='alpha', value=ParameterValue(type=42, double_value=0.3)),
            ParameterMsg(name='phi', value=ParameterValue(type=3, double_value=0.05)),
            ParameterMsg(name='mass', value=ParameterValue(type=200))])
        results = services['set_parameters'].callback(request, SetParameters.Response()).results
        assert [r.successful for r in results] == [False, True, False]
        assert 'code 42' in results[0].reason and 'code 200' in results[2].reason
        assert node.get_parameter('phi').value == 0.05
        assert node.get_parameter('alpha').value == pytest.approx(math.pi / 6, rel=1e-15)
        atomic = SetParametersAtomically.Request(parameters=[
            ParameterMsg(name='phi', value=ParameterValue(type=3, double_value=0.07)),
            ParameterMsg(name='alpha', value=ParameterValue(type=42))])
        result = services['set_parameters_atomically'].callback(
            atomic, SetParametersAtomically.Response()).result
        assert not result.successful and 'nothing was changed' in result.reason
        assert node.get_parameter('phi').value == 0.05

        def raises(request, response):
            raise RuntimeError('unforeseen\nfailure')
        # A failure no check foresaw: every parameter answered, one line.
        services['set_parameters'].callback = raises
        guard_parameter_services(node)
        results = services['set_parameters'].callback(
            SetParameters.Request(parameters=request.parameters[1:]),
            SetParameters.Response()).results
        assert [r.successful for r in results] == [False, False]
        assert results[0].reason.endswith('RuntimeError: unforeseen failure')
    finally:
        node.destroy_node()
        context.try_shutdown()


# -- the real nodes ------------------------------------------------------------

def _raw_request(srv_type, name, code, value=None):
    from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterValue
    v = ParameterValue(type=code)
    if value is not None:
        v.double_value = value
    return srv_type.Request(parameters=[ParameterMsg(name=name, value=v)])


def _rss(pid):
    proc = psutil.Process(pid)
    return proc.memory_info().rss + sum(c.memory_info().rss
                                        for c in proc.children(recursive=True))


@pytest.mark.ros
@pytest.mark.parametrize('node_name', sorted(NODES))
def test_malformed_parameter_requests_are_answered_with_a_reason(node_name):
    """Codes 42 and 200 on both set services, a wrong type: answered; a valid change after."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    executable, name, new_value, start_value = NODES[node_name]
    params = {'start_paused': True} if node_name == 'simulator' else {}
    with ros_helpers.start_node(executable, params) as proc, \
            ros_helpers.TestNode('foreign_client') as tn:
        for service, srv_type in (('set_parameters', SetParameters),
                                  ('set_parameters_atomically', SetParametersAtomically)):
            client = tn.node.create_client(srv_type, f'/{node_name}/{service}')
            for code in UNKNOWN_CODES:
                # tn.call waits for this reply (DISCOVERY_TIMEOUT); it used to never come.
                response = tn.call(client, _raw_request(srv_type, name, code, 0.3))
                results = list(response.results) if service == 'set_parameters' else [
                    response.result]
                assert len(results) == 1 and not results[0].successful
                reason = results[0].reason
                assert f"'{name}'" in reason and f'code {code};' in reason, reason
                assert '9 (string_array)' in reason and '\n' not in reason
            # A known type that is not the parameter's: refused with the node's reason
            # (the simulator's names the parameter and its range; the analyzer's is rclpy's).
            wrong = tn.call(client, _raw_request(srv_type, name, ParameterType.PARAMETER_BOOL))
            result = wrong.results[0] if service == 'set_parameters' else wrong.result
            assert not result.successful, result
            if node_name == 'simulator':
                assert result.reason == f'{name} must be a double in (0, pi/2) rad, got the ' \
                    'bool False'
            else:  # Kilted: expected '3' got '1'; Jazzy: expected 'Type.DOUBLE' got ...
                assert result.reason.startswith('Wrong parameter type, expected'), result
        values = ros_helpers.get_parameters(tn, node_name, [name])
        if start_value is not None:
            assert values[name] == pytest.approx(start_value, rel=1e-15)
        # Still serving: a valid change is taken.
        assert ros_helpers.set_parameters(tn, node_name, {name: new_value})[0].successful
        assert ros_helpers.get_parameters(tn, node_name, [name])[name] == new_value
        assert proc.poll() is None, proc.output()
        assert proc.stop(signal.SIGINT) == 0, proc.output()
        assert 'Traceback' not in proc.stderr, proc.output()


@pytest.mark.ros
def test_a_16_mib_string_is_refused_and_the_nodes_stay_small():
    """frame_id (simulator) and rerun_path (analyzer, read-only) of 16 MiB: refused, RSS small."""
    from rcl_interfaces.srv import SetParameters
    with ros_helpers.start_node('rimless_simulator', {'start_paused': True}) as sim, \
            ros_helpers.start_node('rimless_analyzer') as ana, \
            ros_helpers.TestNode('foreign_client') as tn:
        huge = 'f' * HUGE_LENGTH
        result = ros_helpers.set_parameters(tn, 'simulator', {'frame_id': huge})[0]
        assert not result.successful
        assert result.reason == (f'frame_id must be a string of at most 256 characters, '
                                 f'got one of {HUGE_LENGTH} characters')
        assert ros_helpers.get_parameters(tn, 'simulator', ['frame_id'])['frame_id'] == ''
        result = ros_helpers.set_parameters(tn, 'simulator', {'alpha': huge})[0]
        assert not result.successful and len(result.reason) < 200, result.reason[:300]
        assert result.reason.endswith(f' ({HUGE_LENGTH} characters)'), result.reason
        result = ros_helpers.set_parameters(tn, 'analyzer', {'rerun_path': huge})[0]
        assert not result.successful and 'read-only' in result.reason, result.reason
        assert ros_helpers.get_parameters(tn, 'analyzer', ['rerun_path'])['rerun_path'] \
            == 'rimless_analysis.rrd'
        # Both answer the next request: nothing of the value is kept (or published).
        assert ros_helpers.set_parameters(tn, 'simulator', {'frame_id': 'base'})[0].successful
        client = tn.node.create_client(SetParameters, '/analyzer/set_parameters')
        assert tn.call(client, _raw_request(SetParameters, 'noise_floor', 3, 1e-6)).results[
            0].successful
        for proc in (sim, ana):
            assert proc.poll() is None, proc.output()
            assert _rss(proc.pid) < RSS_LIMIT, (proc.pid, _rss(proc.pid))
        for proc in (sim, ana):
            assert proc.stop(signal.SIGINT) == 0, proc.output()
            assert 'Traceback' not in proc.stderr, proc.output()


@pytest.mark.ros
def test_rimless_record_answers_a_malformed_request_and_keeps_recording(tmp_path):
    """``rimless record``'s node too: type code 42 answered, the bag finishes complete."""
    from rcl_interfaces.srv import SetParameters, SetParametersAtomically
    from std_srvs.srv import SetBool
    steps = 5
    bag = tmp_path / 'bag'
    with ros_helpers.start_node('rimless_simulator', {'start_paused': True,
                                                      'real_time_factor': 5.0}) as sim, \
            ros_helpers.TestNode('foreign_client') as tn, \
            ros_helpers.NodeProcess(ros_helpers.executable_command('rimless') + [
                'record', '--out', str(bag), '--steps', str(steps), '--quiet']) as rec:
        for service, srv_type in (('set_parameters', SetParameters),
                                  ('set_parameters_atomically', SetParametersAtomically)):
            client = tn.node.create_client(srv_type, f'/rimless_record/{service}')
            response = tn.call(client, _raw_request(srv_type, 'use_sim_time', 42))
            result = response.results[0] if service == 'set_parameters' else response.result
            assert not result.successful and 'code 42;' in result.reason, result
        assert rec.poll() is None, rec.output()
        # The recorder subscribed to the impacts: resume; it stops after `steps` impacts.
        tn.spin_until(lambda: tn.node.count_subscribers('/rimless/impact/history') >= 1,
                      ros_helpers.DISCOVERY_TIMEOUT, 'the recorder on the impact history')
        pause = tn.node.create_client(SetBool, '/simulator/pause')
        assert tn.call(pause, SetBool.Request(data=False)).success
        assert rec.wait(timeout=60.0) == 0, rec.output()
        assert sim.poll() is None, sim.output()
    assert 'Traceback' not in rec.stderr, rec.output()
    assert (bag / 'metadata.yaml').is_file()
