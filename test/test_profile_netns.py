"""
The DDS profile fallback, seen from inside a network namespace of the test's own.

The test runs this file as a probe (``python test_profile_netns.py CASE``) under
``unshare -n``: a namespace with ``lo`` up and a veth pair whose two ends both
stay inside it, with addresses of RFC 5737 TEST-NET-2 (198.51.100.0/24) that
exist only there, so "every interface" has a non-loopback interface to mean.
Nothing else lives in the namespace: its ``/proc/net/udp`` and
``/proc/net/igmp`` are the simulator's sockets and multicast memberships alone.

* (a) ``FASTDDS_DEFAULT_PROFILES_FILE`` names a missing file: the simulator
  refuses with one line, exit status 2, and makes no socket at all (strace of
  ``socket``/``bind``: no AF_INET/AF_INET6 socket);
* (b) the shipped ``config/fastdds_loopback.xml`` with
  ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` (``dds_profile.ros_env``):
  every UDP socket of the running simulator is bound to 127.0.0.1, none on
  UDPv6, and no multicast group is joined beyond the kernel's all-hosts group
  224.0.0.1 (on any interface);
* (c) no profile variable at all: what docs/network.md says, Fast DDS's
  defaults: sockets on 0.0.0.0 (every interface) and the multicast group
  239.255.0.1 joined on the non-loopback interfaces; the control that shows the
  checks of (b) would see a leak.

Root (``unshare -n``, ``ip link``) is needed; the test skips with the reason otherwise.
"""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time

import pytest

PROBE_TIMEOUT = 60.0
"""Seconds the probe waits for the simulator's start-up line (discovery is not needed)."""
STOP_TIMEOUT = 10.0
"""Seconds the simulator gets after SIGINT before SIGKILL."""
ADDRESSES = ('198.51.100.1/24', '198.51.100.2/24')
"""RFC 5737 TEST-NET-2 addresses of the two veth ends (inside the namespace only)."""
ALL_HOSTS = '224.0.0.1'
"""The group the kernel joins on every multicast interface by itself."""
FAST_DDS_MULTICAST = '239.255.0.1'
"""Fast DDS's default discovery multicast group."""
STARTED = 'simulating alpha='
"""The simulator's start-up line (after the participant and every socket exist)."""

NETNS_SETUP = ('ip link set lo up && ip link add v0 type veth peer name v1 && '
               f'ip addr add {ADDRESSES[0]} dev v0 && ip addr add {ADDRESSES[1]} dev v1 && '
               'ip link set v0 up && ip link set v1 up')

pytestmark = pytest.mark.ros


# -- the probe (runs inside the namespace) --------------------------------------------

def _hex_ipv4(text):
    """Return the dotted address of a /proc/net hex IPv4 address (host byte order)."""
    return socket.inet_ntoa(bytes.fromhex(text)[::-1])


def udp_sockets(path='/proc/net/udp'):
    """Return the (address, port) of every UDP socket of /proc/net/udp (this namespace)."""
    with open(path) as f:
        rows = f.read().splitlines()[1:]
    out = []
    for row in rows:
        address, port = row.split()[1].split(':')
        out.append([_hex_ipv4(address) if len(address) == 8 else address, int(port, 16)])
    return out


def multicast_groups(path='/proc/net/igmp'):
    """Return {device: [group, ...]} of /proc/net/igmp (this namespace)."""
    groups = {}
    device = None
    with open(path) as f:
        for line in f.read().splitlines()[1:]:
            if not line.startswith('\t'):
                device = line.split()[1]
                groups[device] = []
            else:
                groups[device].append(_hex_ipv4(line.split()[0]))
    return groups


def _env(case):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from rimless_ros.ros import dds_profile
    env = dict(os.environ)
    for key in dds_profile.PROFILE_VARS + ('ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY'):
        env.pop(key, None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = dds_profile.LOOPBACK_RANGE
    if case == 'missing':
        env['FASTDDS_DEFAULT_PROFILES_FILE'] = '/nonexistent/fastdds_loopback.xml'
    elif case == 'shipped':
        env = dds_profile.ros_env(env)
    return env


def _command():
    import ros_helpers
    return ros_helpers.executable_command('rimless_simulator') + [
        '--ros-args', '-p', 'start_paused:=true']


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def probe(case):
    """Run the simulator in this namespace for ``case``; return what it did (a dict)."""
    env = _env(case)
    with tempfile.TemporaryDirectory(prefix='rimless-netns-') as tmp:
        err_path = os.path.join(tmp, 'stderr')
        if case == 'missing':
            trace = os.path.join(tmp, 'strace')
            cmd = ['strace', '-f', '-qq', '-e', 'trace=socket,bind', '-o', trace] + _command()
            with open(err_path, 'wb') as err:
                rc = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err,
                                    stdin=subprocess.DEVNULL, timeout=PROBE_TIMEOUT).returncode
            with open(trace) as f:
                calls = [ln for ln in f.read().splitlines() if 'AF_INET' in ln]
            with open(err_path) as f:
                return {'rc': rc, 'stderr': f.read(), 'inet_calls': calls,
                        'udp': udp_sockets()}
        with open(err_path, 'wb') as err:
            proc = subprocess.Popen(_command(), env=env, stdout=subprocess.DEVNULL, stderr=err,
                                    stdin=subprocess.DEVNULL, preexec_fn=_default_sigint)
        try:
            deadline = time.monotonic() + PROBE_TIMEOUT
            while True:
                with open(err_path) as f:
                    text = f.read()
                if STARTED in text or proc.poll() is not None:
                    break
                if time.monotonic() > deadline:
                    return {'rc': None, 'stderr': text, 'error': 'no start-up line'}
                time.sleep(0.05)
            result = {'running': proc.poll() is None, 'udp': udp_sockets(),
                      'udp6': udp_sockets('/proc/net/udp6'), 'igmp': multicast_groups()}
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(STOP_TIMEOUT)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        with open(err_path) as f:
            result.update(rc=proc.returncode, stderr=f.read())
        return result


# -- the test --------------------------------------------------------------------------

def _netns_permitted():
    for tool in ('unshare', 'ip', 'strace'):
        if shutil.which(tool) is None:
            return f'no {tool}(1)'
    probe_ns = subprocess.run(['unshare', '-n', 'sh', '-c', NETNS_SETUP], capture_output=True,
                              text=True)
    if probe_ns.returncode != 0:
        return f'cannot make a network namespace with a veth pair: {probe_ns.stderr.strip()}'
    return None


def run_probe(case):
    """Return the probe's result for ``case``, run in a new network namespace."""
    reason = _netns_permitted()
    if reason:
        pytest.skip(reason)
    env = dict(os.environ)
    here = os.path.dirname(os.path.abspath(__file__))
    env['PYTHONPATH'] = os.pathsep.join(p for p in (here, env.get('PYTHONPATH')) if p)
    proc = subprocess.run(
        ['unshare', '-n', 'sh', '-c', NETNS_SETUP + ' && exec "$0" "$1" "$2"',
         sys.executable, os.path.abspath(__file__), case],
        capture_output=True, text=True, timeout=PROBE_TIMEOUT + 2 * STOP_TIMEOUT + 30,
        env=env, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (proc.stdout, proc.stderr)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_missing_profile_refused_with_one_line_and_no_socket():
    result = run_probe('missing')
    assert result['rc'] == 2, result
    lines = result['stderr'].strip().splitlines()
    assert len(lines) == 1, result['stderr']
    assert lines[0] == (
        'rimless_simulator: error: FASTDDS_DEFAULT_PROFILES_FILE=/nonexistent/'
        'fastdds_loopback.xml: no such file; Fast DDS would fall back to its default '
        'transports on every interface (unset it or export '
        'FASTDDS_DEFAULT_PROFILES_FILE=$(rimless dds-profile))')
    assert result['inet_calls'] == [] and result['udp'] == [], result


def test_shipped_profile_binds_loopback_only_and_joins_no_group():
    result = run_probe('shipped')
    assert result['running'] and result['rc'] == 0, result
    assert result['udp'], result  # the participant has sockets: the check is not vacuous
    assert {address for address, _ in result['udp']} == {'127.0.0.1'}, result['udp']
    assert result['udp6'] == [], result
    assert set(result['igmp']) >= {'lo', 'v0', 'v1'}, result['igmp']
    for device, groups in result['igmp'].items():
        assert set(groups) <= {ALL_HOSTS}, (device, groups)
    assert 'Traceback' not in result['stderr'], result['stderr']


def test_no_profile_variable_is_fast_dds_default_as_documented():
    """docs/network.md: without the variables, the sockets are on every interface."""
    result = run_probe('none')
    assert result['running'] and result['rc'] == 0, result
    addresses = {address for address, _ in result['udp']}
    assert '0.0.0.0' in addresses, result['udp']
    joined = {d for d, groups in result['igmp'].items() if FAST_DDS_MULTICAST in groups}
    assert joined & {'v0', 'v1'}, result['igmp']


if __name__ == '__main__':
    print(json.dumps(probe(sys.argv[1])))
