"""
Output files of ``rimless sweep`` (and every writer on :mod:`rimless_ros.output.files`).

* the tables (.npz, .parquet, .csv) hold the computed floats bit for bit,
  whatever the batch size;
* :func:`rimless_ros.output.files.replacing`: the new file takes the old one's
  place only when complete; an exception leaves the old file and no partial one;
* only regular files are written: a device, a FIFO or a socket, also through
  a symbolic link, is refused before any work and left as it was; a link to
  a regular file is followed;
* a full disk (ENOSPC, injected) is exit status 1 with one line, the old file
  kept and no partial one;
* Ctrl-C (SIGINT to the process group, as a terminal sends it), SIGTERM and
  SIGKILL of ``rimless sweep`` while it writes leave the old file.
"""

from __future__ import annotations

import errno
import io
import math
import os
import signal
import socket
import stat
import subprocess
import time

import numpy as np
import pyarrow.csv
import pyarrow.parquet
import pytest
from rimless_ros.cli import sweep
from rimless_ros.cli.main import main as rimless_main
from rimless_ros.output import files

from ros_helpers import child_env, executable_command

ALPHA = np.linspace(0.01, math.pi / 2 - 0.01, 40)
PHI = np.linspace(0.001, 1.0, 30)

SPECIAL = np.array([math.inf, -math.inf, -0.0, 0.0, 5e-324, 2.2250738585072014e-308,
                    1.7976931348623157e308, -1e300, 0.1, 1 / 3])
"""Floats a shortest-repr text must carry exactly: infinities, signed zero, subnormals."""


@pytest.fixture(scope='module')
def maps():
    return sweep.compute_maps(ALPHA, PHI, math.sqrt(9.81))


def _parts(directory):
    return [name for name in os.listdir(directory) if name.endswith('.part')]


def _expected_table(alpha, phi, maps):
    """Return the long table the .csv/.parquet must hold, from the arrays (alpha-major)."""
    a, p = np.meshgrid(alpha, phi, indexing='ij')
    table = {'alpha': a.ravel(), 'phi': p.ravel()}
    for key in sweep.SWEEP_FIELDS:
        value = maps[key]
        table[key] = np.repeat(value, len(phi)) if key in sweep.ALPHA_FIELDS else value.ravel()
    return table


def _read_table(path):
    """Read a .csv or .parquet back with pyarrow; return {column: numpy array}."""
    table = (pyarrow.csv.read_csv(path) if path.endswith('.csv')
             else pyarrow.parquet.read_table(path))
    return {name: table[name].to_numpy() for name in table.column_names}


def _assert_same_bits(back, expected):
    assert list(back) == list(expected)
    for key, values in expected.items():
        got = back[key]
        if values.dtype == bool:  # written as 0/1
            assert got.dtype.kind in 'iu' and set(np.unique(got)) <= {0, 1}, key
            got = got.astype(bool)
        assert got.dtype == values.dtype and got.tobytes() == values.tobytes(), key


# ------------------------------------------------------------------ exactness

@pytest.mark.parametrize('suffix', ['.csv', '.parquet', '.npz'])
def test_every_format_reads_back_bit_for_bit(maps, tmp_path, suffix):
    special = {key: value.copy() for key, value in maps.items()}
    special['F'][0, :SPECIAL.size] = SPECIAL
    special['t_star'][1, :SPECIAL.size] = SPECIAL[::-1]
    special['phi_max'][2:2 + SPECIAL.size] = SPECIAL
    assert np.isnan(special['t_nonlinear']).any()  # cells without a gait: NaN
    path = str(tmp_path / f'm{suffix}')
    sweep.save(path, ALPHA, PHI, special)
    if suffix == '.npz':
        with np.load(path) as back:
            assert sorted(back.files) == sorted(('alpha', 'phi') + sweep.SWEEP_FIELDS)
            for key, value in {'alpha': ALPHA, 'phi': PHI, **special}.items():
                assert back[key].dtype == value.dtype
                assert back[key].tobytes() == value.tobytes(), key
        return
    _assert_same_bits(_read_table(path), _expected_table(ALPHA, PHI, special))
    if suffix == '.csv':  # plain text any reader takes: numbers, nan, inf; no quotes
        text = open(path).read()
        assert text.splitlines()[0] == ','.join(('alpha', 'phi') + sweep.SWEEP_FIELDS)
        assert '"' not in text and ',nan,' in text and ',-inf,' in text
        back = np.genfromtxt(path, delimiter=',', names=True)
        np.testing.assert_array_equal(back['F'], special['F'].ravel())


@pytest.mark.parametrize('batch_cells', [1, 7, 30, 31, 1 << 17])
def test_the_table_does_not_depend_on_the_batch_size(maps, batch_cells, monkeypatch):
    # One batch of the whole grid is the reference: parts of grid lines,
    # whole lines, more than one line, one cell per batch.
    reference = io.BytesIO()
    monkeypatch.setattr(sweep, 'TABLE_BATCH_CELLS', ALPHA.size * PHI.size)
    sweep.write_csv(reference, ALPHA, PHI, maps)
    monkeypatch.setattr(sweep, 'TABLE_BATCH_CELLS', batch_cells)
    batches = list(sweep.table_batches(ALPHA, PHI, maps, batch_cells))
    assert max(b.num_rows for b in batches) == min(batch_cells, ALPHA.size * PHI.size)
    memory = io.BytesIO()
    sweep.write_csv(memory, ALPHA, PHI, maps)
    assert memory.getvalue() == reference.getvalue()


# ------------------------------------------------------------------- replacing

def test_replacing_swaps_in_the_complete_file_only(tmp_path):
    path = tmp_path / 'out.csv'
    path.write_bytes(b'old')
    with pytest.raises(ZeroDivisionError):
        with files.replacing(str(path)) as fh:
            fh.write(b'new, half written')
            assert _parts(tmp_path)
            1 / 0
    assert path.read_bytes() == b'old' and not _parts(tmp_path)
    with files.replacing(str(path)) as fh:
        fh.write(b'new')
    assert path.read_bytes() == b'new' and not _parts(tmp_path)
    # The mode of a new file is what open() gives (0666 minus the umask).
    umask = os.umask(0o022)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    # A symbolic link to a regular file is followed: its target gets the text.
    link = tmp_path / 'link.csv'
    link.symlink_to(path)
    with files.replacing(str(link)) as fh:
        fh.write(b'through the link')
    assert link.is_symlink() and path.read_bytes() == b'through the link'


def test_check_writable_names_the_problem(tmp_path):
    files.check_writable(str(tmp_path / 'new.csv'))
    with pytest.raises(OSError, match='does not exist or is not writable'):
        files.check_writable(str(tmp_path / 'missing' / 'm.csv'))
    (tmp_path / 'd.csv').mkdir()
    with pytest.raises(OSError, match='is a directory'):
        files.check_writable(str(tmp_path / 'd.csv'))
    if os.geteuid() != 0:  # root may write anything
        locked = tmp_path / 'locked.csv'
        locked.write_text('x')
        locked.chmod(0o444)
        with pytest.raises(OSError, match='not writable'):
            files.check_writable(str(locked))


# -------------------------------------------------------------- not a file

@pytest.fixture
def non_files(tmp_path):
    """Return {name: (path, kind, stat test)}: a FIFO, a socket, links to them and /dev/null."""
    fifo = tmp_path / 'fifo.csv'
    os.mkfifo(fifo)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock_path = tmp_path / 's.npz'
    sock.bind(str(sock_path))
    made = {'fifo': (fifo, 'a FIFO', stat.S_ISFIFO),
            'socket': (sock_path, 'a socket', stat.S_ISSOCK)}
    for name, target, kind, test in (('link to fifo', fifo, 'a FIFO', stat.S_ISFIFO),
                                     ('link to /dev/null', '/dev/null', 'a character device',
                                      stat.S_ISCHR)):
        link = tmp_path / f'{name.replace(" ", "_").replace("/", "")}.csv'
        link.symlink_to(target)
        made[name] = (link, kind, test)
    chain = tmp_path / 'chain.parquet'  # a link to a link to /dev/null
    chain.symlink_to(made['link to /dev/null'][0])
    made['link to a link to /dev/null'] = (chain, 'a character device', stat.S_ISCHR)
    yield made
    sock.close()


def test_a_non_file_is_refused_and_left_as_it_was(non_files):
    for name, (path, kind, test) in non_files.items():
        with pytest.raises(OSError, match=f'it is {kind}'):
            files.check_writable(str(path))
        with pytest.raises(OSError, match=f'it is {kind}'):
            with files.replacing(str(path)) as fh:
                fh.write(b'never')
        assert test(os.stat(path).st_mode), name
        assert not _parts(os.path.dirname(os.path.realpath(path)))


def test_a_path_made_a_fifo_while_writing_is_not_replaced(tmp_path):
    path = tmp_path / 'm.csv'
    with pytest.raises(OSError, match='it is a FIFO'):
        with files.replacing(str(path)) as fh:
            fh.write(b'text')
            os.mkfifo(path)  # as another process could
    assert stat.S_ISFIFO(os.stat(path).st_mode) and not _parts(tmp_path)


def test_sweep_refuses_a_non_file_before_computing(non_files, tmp_path):
    # Exit status 2 (bad input): refused before computing the 4000 x 4000 maps
    # (a failed write after computing is status 1).
    for name, (path, kind, test) in non_files.items():
        out = str(path)
        proc = subprocess.run(
            executable_command('rimless') + ['sweep', '--out', out, '--alpha-n', '4000',
                                             '--phi-n', '4000', '--quiet'],
            capture_output=True, text=True, env=child_env(), stdin=subprocess.DEVNULL,
            timeout=60)
        assert proc.returncode == 2, (name, proc.stderr)
        assert proc.stderr.strip() == (
            f'rimless sweep: error: cannot write {out!r}: it is {kind}'
            + ('' if name in ('fifo', 'socket') else
               f' (the link leads to {os.path.realpath(path)!r})')
            + '; only a regular file is written'), name
        assert proc.stdout == ''
        assert test(os.stat(path).st_mode), name
    assert not _parts(tmp_path)


def test_sweep_follows_a_link_to_a_regular_file(tmp_path):
    target = tmp_path / 'data' / 'maps.csv'
    target.parent.mkdir()
    target.write_text('old')
    link = tmp_path / 'maps.csv'
    link.symlink_to(target)
    assert rimless_main(['sweep', '--out', str(link), '--alpha-n', '5', '--phi-n', '4',
                         '--quiet', '--json']) == 0
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert len(target.read_text().splitlines()) == 1 + 5 * 4


@pytest.mark.parametrize('suffix, room', [('.npz', 5000), ('.parquet', 5000),
                                          ('.csv', 100_000), ('.csv', 0)])
def test_a_full_disk_is_exit_1_and_the_old_file_stays(tmp_path, capsys, full_disk, suffix,
                                                      room):
    out = tmp_path / f'maps{suffix}'
    out.write_bytes(b'old maps')
    full_disk.room = room
    status = rimless_main(['sweep', '--out', str(out), '--alpha-n', '60', '--phi-n', '50',
                           '--quiet'])
    captured = capsys.readouterr()
    assert status == 1 and captured.out == ''
    assert captured.err == (f'rimless sweep: error: cannot write {str(out)!r}: '
                            f'{os.strerror(errno.ENOSPC)}\n')
    assert out.read_bytes() == b'old maps' and not _parts(tmp_path)
    assert not (tmp_path / 'maps.json').exists()


def test_a_failing_fsync_is_exit_1_and_no_file(tmp_path, capsys, monkeypatch):
    """A file system that reports the full disk only at fsync (NFS, thin volumes)."""
    def fsync(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    monkeypatch.setattr(files.os, 'fsync', fsync)
    out = tmp_path / 'maps.parquet'
    assert rimless_main(['sweep', '--out', str(out), '--alpha-n', '6', '--phi-n', '5',
                         '--quiet']) == 1
    assert os.strerror(errno.ENOSPC) in capsys.readouterr().err
    assert not out.exists() and not _parts(tmp_path)


@pytest.mark.parametrize('suffix', ['.csv', '.npz'])
def test_metastability_sweep_on_a_full_disk_leaves_no_file(tmp_path, capsys, full_disk,
                                                           suffix):
    from rimless_ros.cli import metastability
    out = tmp_path / f'mfpt{suffix}'
    full_disk.room = 10
    status = metastability.main(['--alpha', '0.6', '--phi', '0.07', '--sweep', '--sigma-min',
                                 '0.04', '--sigma-max', '0.08', '--sigma-n', '2', '--grid',
                                 '50', '--out', str(out), '--quiet'])
    err = capsys.readouterr().err
    assert status == 1 and len(err.strip().splitlines()) == 1
    assert os.strerror(errno.ENOSPC) in err
    assert not out.exists() and not _parts(tmp_path)


# ----------------------------------------------------------- signals, end to end

def _start_sweep(out):
    """Start a ``rimless sweep`` whose write lasts a few seconds, in its own process group."""
    def preexec():
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # even from a background job
    return subprocess.Popen(
        executable_command('rimless') + ['sweep', '--out', str(out), '--alpha-n', '2600',
                                         '--phi-n', '2600', '--quiet'],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=child_env(),
        stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=preexec)


def _writing(proc, directory, timeout=120.0):
    """Wait until the sweep has written 4 MB or more of its .part file."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.stderr.read()
        parts = _parts(directory)
        with_size = [os.path.getsize(os.path.join(directory, p)) for p in parts
                     if os.path.exists(os.path.join(directory, p))]
        if with_size and max(with_size) >= 4 << 20:
            return
        time.sleep(0.01)
    raise AssertionError('the sweep did not start writing in time')


@pytest.mark.slow
@pytest.mark.parametrize('how, status, message', [
    ('ctrl-c', 130, 'rimless sweep: interrupted'),
    ('sigterm', 143, 'rimless sweep: terminated; the output was not written'),
    ('sigkill', -signal.SIGKILL, None),
])
def test_a_stopped_sweep_leaves_the_old_file(tmp_path, how, status, message):
    out = tmp_path / 'maps.csv'
    out.write_bytes(b'old maps')
    proc = _start_sweep(out)
    try:
        _writing(proc, tmp_path)
        if how == 'ctrl-c':
            os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C: the whole group
        else:
            os.kill(proc.pid, signal.SIGTERM if how == 'sigterm' else signal.SIGKILL)
        proc.wait(timeout=60)
        stderr = proc.stderr.read()
        assert proc.returncode == status, stderr
        assert 'Traceback' not in stderr
        if message:
            assert stderr.strip() == message
        assert out.read_bytes() == b'old maps'
        if how != 'sigkill':  # SIGKILL runs no cleanup: the hidden .part stays
            assert not _parts(tmp_path)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
